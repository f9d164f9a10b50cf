//! Bindings of `fracref_core::field`: one Python class, `Field`, holding any separation field.

use std::sync::Arc;

use fracref_core::field::band::BLOCK_NODES;
use fracref_core::field::{
    preset as core_preset, sample_many, strength_many, BandOptions, Compose, ComposeOp, NarrowBand,
    Outside, PresetParams, SeparationField, StrengthField, StrengthOnly, StressField,
    StressOptions, Uniform, Volume, VolumeOptions, Voxelized,
};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{index_rows, points, surface_arrays};
use crate::errors::{input_error, invalid};
use numpy::{PyArrayMethods, PyUntypedArrayMethods};

/// A separation field ψ (and the strength s behind it), sampled in Rust. Other bindings (refine)
/// take it as an argument and sample it without the GIL.
#[pyclass(name = "Field", module = "fracref._core", frozen)]
#[derive(Clone)]
pub struct PyField {
    /// The field.
    pub inner: Arc<dyn SeparationField>,
    /// A short human-readable description (`repr`).
    pub label: String,
}

impl PyField {
    fn from_strength(s: Arc<dyn StrengthField>) -> Self {
        PyField {
            label: s.describe(),
            inner: Arc::new(StrengthOnly(s)),
        }
    }

    fn strength_source(&self, role: &str) -> PyResult<Arc<dyn StrengthField>> {
        self.inner.strength_field().ok_or_else(|| {
            invalid(format!(
                "{role}: {} is a separation field with a stress proxy already; give a strength \
                 field (a preset, a volume, a voxelized mesh or a combination)",
                self.label
            ))
        })
    }
}

fn vec3(name: &str, v: Option<Vec<f64>>) -> PyResult<Option<[f64; 3]>> {
    v.map(|v| {
        <[f64; 3]>::try_from(v.as_slice())
            .map_err(|_| invalid(format!("{name}: expected 3 numbers, got {}", v.len())))
    })
    .transpose()
}

#[pymethods]
impl PyField {
    /// A constant field ψ = s = `strength` (no stress proxy).
    #[staticmethod]
    fn uniform(strength: f64) -> PyResult<Self> {
        if !(strength > 0.0 && strength <= 1.0) {
            return Err(invalid(format!(
                "strength = {strength}: a uniform strength must be in (0, 1]"
            )));
        }
        Ok(PyField {
            inner: Arc::new(Uniform { strength }),
            label: format!("uniform({strength})"),
        })
    }

    /// A procedural strength preset (ψ = s); see `fracref_core::field::preset`.
    #[staticmethod]
    /// `contrast`, `seed`, `center`: None for `PresetParams::default()`'s.
    #[pyo3(signature = (name, *, scale=None, s_min=None, contrast=None, seed=None, axis=None, center=None, strength=None))]
    #[allow(clippy::too_many_arguments)]
    fn preset(
        name: &str,
        scale: Option<f64>,
        s_min: Option<f64>,
        contrast: Option<f64>,
        seed: Option<u64>,
        axis: Option<Vec<f64>>,
        center: Option<Vec<f64>>,
        strength: Option<f64>,
    ) -> PyResult<Self> {
        let d = PresetParams::default();
        let params = PresetParams {
            scale,
            s_min,
            contrast: contrast.unwrap_or(d.contrast),
            seed: seed.unwrap_or(d.seed),
            axis: vec3("axis", axis)?,
            center: vec3("center", center)?.unwrap_or(d.center),
            strength,
        };
        let s = core_preset(name, &params).map_err(|e| input_error(&e))?;
        Ok(Self::from_strength(s))
    }

    /// A strength volume from raw `values` (nx, ny, nz) with sample (0,0,0) at `origin`.
    /// `outside`: `None` clamps to the nearest boundary value, a number is a constant strength.
    #[staticmethod]
    #[pyo3(signature = (values, origin, spacing, value_range, s_min, *, invert=false, outside=None))]
    #[allow(clippy::too_many_arguments)]
    fn volume(
        py: Python<'_>,
        values: PyReadonlyArray3<'_, f64>,
        origin: Vec<f64>,
        spacing: Vec<f64>,
        value_range: (f64, f64),
        s_min: f64,
        invert: bool,
        outside: Option<f64>,
    ) -> PyResult<Self> {
        let a = values.as_array();
        let dims = [a.shape()[0], a.shape()[1], a.shape()[2]];
        let flat: Vec<f64> = a.iter().copied().collect();
        let options = VolumeOptions {
            origin: vec3("origin", Some(origin))?.expect("given"),
            spacing: vec3("spacing", Some(spacing))?.expect("given"),
            value_range: [value_range.0, value_range.1],
            s_min,
            invert,
            outside: outside.map_or(Outside::Clamp, Outside::Constant),
        };
        let v = py
            .detach(|| Volume::new(&flat, dims, &options))
            .map_err(|e| input_error(&e))?;
        Ok(Self::from_strength(Arc::new(v)))
    }

    /// Strength `inside` inside the closed mesh (`vertices` (n, 3), `faces` (m, 3)), `outside`
    /// elsewhere, blended over `width` across the surface.
    #[staticmethod]
    #[pyo3(signature = (vertices, faces, inside, outside, width, *, voxel=None))]
    fn voxelized(
        py: Python<'_>,
        vertices: PyReadonlyArray2<'_, f64>,
        faces: PyReadonlyArray2<'_, i64>,
        inside: f64,
        outside: f64,
        width: f64,
        voxel: Option<f64>,
    ) -> PyResult<Self> {
        let v = points("vertices", &vertices)?;
        let f = index_rows::<3>("faces", &faces)?;
        let field = py
            .detach(|| Voxelized::new(&v, &f, inside, outside, width, voxel))
            .map_err(|e| input_error(&e))?;
        Ok(Self::from_strength(Arc::new(field)))
    }

    /// Combine strength fields: `op` is "min", "max", "multiply" or "blend" (with `weights`).
    #[staticmethod]
    #[pyo3(signature = (fields, op, weights=None))]
    fn combine(
        fields: Vec<PyRef<'_, PyField>>,
        op: &str,
        weights: Option<Vec<f64>>,
    ) -> PyResult<Self> {
        let op = match (op, weights) {
            ("min", None) => ComposeOp::Min,
            ("max", None) => ComposeOp::Max,
            ("multiply", None) => ComposeOp::Multiply,
            ("blend", Some(w)) => ComposeOp::Blend(w),
            ("blend", None) => ComposeOp::Blend(vec![1.0; fields.len()]),
            ("min" | "max" | "multiply", Some(_)) => {
                return Err(invalid(format!(
                    "weights are only used by op=\"blend\", not {op:?}"
                )))
            }
            _ => {
                return Err(invalid(format!(
                    "op = {op:?}: use \"min\", \"max\", \"multiply\" or \"blend\""
                )))
            }
        };
        let inputs = fields
            .iter()
            .map(|f| f.strength_source("combine"))
            .collect::<PyResult<Vec<_>>>()?;
        let c = Compose::new(inputs, op).map_err(|e| input_error(&e))?;
        Ok(Self::from_strength(Arc::new(c)))
    }

    /// ψ = s · (1 + (d/w)²) for this strength field and a crack (`crack_vertices` (n, 3),
    /// `crack_faces` (m, 3)); precomputed on a sparse narrow band unless `narrow_band=False`.
    /// `surface_*`: the optional closed exterior surface E (s = 1 outside it).
    #[pyo3(signature = (crack_vertices, crack_faces, *, width=None, narrow_band=true, band_radius=None, voxel=None, eager_band=false, surface_vertices=None, surface_faces=None, surface_width=None, surface_voxel=None))]
    #[allow(clippy::too_many_arguments)]
    fn with_stress(
        &self,
        py: Python<'_>,
        crack_vertices: PyReadonlyArray2<'_, f64>,
        crack_faces: PyReadonlyArray2<'_, i64>,
        width: Option<f64>,
        narrow_band: bool,
        band_radius: Option<f64>,
        voxel: Option<f64>,
        eager_band: bool,
        surface_vertices: Option<PyReadonlyArray2<'_, f64>>,
        surface_faces: Option<PyReadonlyArray2<'_, i64>>,
        surface_width: Option<f64>,
        surface_voxel: Option<f64>,
    ) -> PyResult<Self> {
        let strength = self.strength_source("with_stress")?;
        let v = points("crack_vertices", &crack_vertices)?;
        let f = index_rows::<3>("crack_faces", &crack_faces)?;
        let surface = surface_arrays(surface_vertices, surface_faces)?;
        let options = StressOptions {
            width,
            surface,
            surface_width,
            surface_voxel,
        };
        let built = py.detach(|| -> Result<PyField, fracref_core::field::FieldError> {
            let direct = Arc::new(StressField::new(strength, &v, &f, &options)?);
            if !narrow_band {
                return Ok(PyField {
                    label: direct.describe(),
                    inner: direct,
                });
            }
            let band = NarrowBand::build(
                direct,
                &BandOptions {
                    radius: band_radius,
                    voxel,
                    eager: eager_band,
                },
            )?;
            Ok(PyField {
                label: band.describe(),
                inner: Arc::new(band),
            })
        });
        built.map_err(|e| input_error(&e))
    }

    /// The narrow band's size when this field is one, else `None`: a dict with `voxel`,
    /// `radius`, `blocks` (the cover), `filled` (blocks filled so far), `bytes` (held now) and
    /// `bytes_filled` (held once every block is filled).
    fn band_info<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(band) = self.inner.narrow_band() else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("voxel", band.voxel())?;
        d.set_item("radius", band.radius())?;
        d.set_item("blocks", band.block_count())?;
        d.set_item("filled", band.filled_count())?;
        d.set_item("bytes", band.memory_bytes())?;
        d.set_item(
            "bytes_filled",
            band.memory_bytes() + (band.block_count() - band.filled_count()) * BLOCK_NODES * 4,
        )?;
        Ok(Some(d))
    }

    /// Fill every block of the narrow band now (in parallel); nothing for other fields.
    fn fill_band(&self, py: Python<'_>) {
        let field = self.inner.clone();
        py.detach(|| {
            if let Some(band) = field.narrow_band() {
                band.fill_all();
            }
        });
    }

    /// Whether ψ = s (a pure strength field that can be combined or given a stress proxy).
    fn is_strength(&self) -> bool {
        self.inner.strength_field().is_some()
    }

    /// ψ and ∇ψ at `points` (n × 3): returns `(psi (n,), grad (n, 3))`. Parallel, deterministic.
    fn sample<'py>(
        &self,
        py: Python<'py>,
        points_in: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, numpy::PyArray2<f64>>)> {
        // Contiguous input: one flat pass; the gradients go out without a copy.
        let x = match points_in.as_slice() {
            Ok(flat) if points_in.is_c_contiguous() && points_in.shape()[1] == 3 => {
                flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
            }
            _ => points("points", &points_in)?,
        };
        let field = self.inner.clone();
        let (psi, grad) = py.detach(|| sample_many(field.as_ref(), &x));
        let n = grad.len();
        let grad = grad
            .into_flattened()
            .into_pyarray(py)
            .reshape([n, 3])
            .expect("length is rows × 3");
        Ok((psi.into_pyarray(py), grad))
    }

    /// The strength s at `points` (n × 3).
    fn strength<'py>(
        &self,
        py: Python<'py>,
        points_in: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = points("points", &points_in)?;
        let field = self.inner.clone();
        let s: Vec<f64> = py.detach(|| strength_many(field.as_ref(), &x));
        Ok(s.into_pyarray(py))
    }

    fn __repr__(&self) -> String {
        format!("Field({})", self.label)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyField>()?;
    Ok(())
}
