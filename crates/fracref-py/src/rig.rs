//! Bindings of `fracref_core::rig`: `bind` returns the rig as arrays; the `Rig` class holds a
//! bound rig and evaluates frames without the GIL.

use fracref_core::rig::{bind as core_bind, BindPoints, CrackFaces, Embedding, Rig, Weights};
use numpy::{
    IntoPyArray, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{as_rows, as_rows_mut, from_dict, CrackArrays, LowresArrays};
use crate::convert::{index_rows, indices, points, rows_to_py, scalars};
use crate::errors::{input_error, invalid};

from_dict! {
    /// The output vertices to bind, as a dict of arrays: `positions` (n, 3) float64, `piece`
    /// (n,) int64 (the fragment's piece) and `crack_face` (n,) int64 (the low-res crack face
    /// vertex `i` corresponds to, or -1).
    struct PointArrays<'py> {
        positions: PyReadonlyArray2<'py, f64>,
        piece: PyReadonlyArray1<'py, i64>,
        crack_face: PyReadonlyArray1<'py, i64>,
    }
}

impl PointArrays<'_> {
    /// The checked positions, pieces and crack faces (`None` for -1).
    fn rows(&self) -> PyResult<(Vec<[f64; 3]>, Vec<u32>, Vec<Option<u32>>)> {
        Ok((
            points(r#"points["positions"]"#, &self.positions)?,
            indices(r#"points["piece"]"#, &self.piece)?,
            (self.crack_face.as_array().iter())
                .map(|&f| u32::try_from(f).ok())
                .collect(),
        ))
    }
}

/// Stage ⑤: bind output vertices to the low-res tets; returns the rig as a dict of arrays.
#[pyfunction]
fn bind<'py>(
    py: Python<'py>,
    lowres: LowresArrays<'py>,
    crack: CrackArrays<'py>,
    points: PointArrays<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let (rest, tets, tet_piece) = lowres.rows()?;
    let (cv, cf, cp) = crack.rows()?;
    let ct = crack.face_times()?;
    let (x, piece, face) = points.rows()?;
    let rig = py
        .detach(|| {
            core_bind(
                Embedding {
                    rest_positions: &rest,
                    tets: &tets,
                    tet_piece: &tet_piece,
                },
                CrackFaces {
                    vertices: &cv,
                    faces: &cf,
                    face_pieces: &cp,
                    face_times: &ct,
                },
                BindPoints {
                    positions: &x,
                    piece: &piece,
                    crack_face: &face,
                },
            )
        })
        .map_err(input_error)?;
    let d = PyDict::new(py);
    for (name, side) in [("before", &rig.before), ("after", &rig.after)] {
        let tet: Vec<i64> = side.tet.iter().map(|&t| t as i64).collect();
        let nodes: Vec<[i64; 4]> = side.nodes.iter().map(|n| n.map(i64::from)).collect();
        d.set_item(format!("{name}_tet"), tet.into_pyarray(py))?;
        d.set_item(format!("{name}_nodes"), rows_to_py(py, &nodes))?;
        d.set_item(format!("{name}_weights"), rows_to_py(py, &side.weights))?;
    }
    d.set_item("switch_time", rig.switch_time.into_pyarray(py))?;
    d.set_item("node_count", rig.node_count)?;
    Ok(d)
}

/// One side (`before` or `after`) of a `fracref.rig.Rig`, from its attributes `{side}_tet` (n,)
/// int64, `{side}_nodes` (n, 4) int64 and `{side}_weights` (n, 4) float64.
fn weights(rig: &Bound<'_, PyAny>, side: &str) -> PyResult<Weights> {
    let get = |key: &str| rig.getattr(format!("{side}_{key}"));
    let w: PyReadonlyArray2<'_, f64> = get("weights")?.extract()?;
    let wa = w.as_array();
    if wa.ncols() != 4 {
        return Err(invalid(format!(
            "{side}_weights: expected shape (n, 4), got {:?}",
            wa.shape()
        )));
    }
    Ok(Weights {
        tet: indices(&format!("{side}_tet"), &get("tet")?.extract()?)?,
        nodes: index_rows::<4>(&format!("{side}_nodes"), &get("nodes")?.extract()?)?,
        weights: wa
            .rows()
            .into_iter()
            .map(|r| [r[0], r[1], r[2], r[3]])
            .collect(),
    })
}

/// A bound rig, evaluated in Rust (stage ⑥).
#[pyclass(name = "Rig", module = "fracref._core", frozen)]
pub struct PyRig {
    pub(crate) inner: Rig,
}

impl PyRig {
    /// A frame `(N, 3)` float64 as node rows, checked against the rig's node count.
    fn frame_rows<'a>(&self, frame: &'a PyReadonlyArray2<'_, f64>) -> PyResult<&'a [[f64; 3]]> {
        let f = frame.as_array();
        if f.ncols() != 3 || f.nrows() != self.inner.node_count {
            return Err(input_error(fracref_core::rig::RigError::Length {
                what: "frame (rows of node positions)",
                got: f.nrows(),
                expected: self.inner.node_count,
            }));
        }
        let flat = frame
            .as_slice()
            .map_err(|_| invalid("frame: not C-contiguous"))?;
        Ok(as_rows(flat))
    }
}

#[pymethods]
impl PyRig {
    /// Rebuild from a `fracref.rig.Rig` (the arrays `bind` returns); checks shapes and node ids.
    #[new]
    fn new(rig: &Bound<'_, PyAny>) -> PyResult<Self> {
        let switch_time: PyReadonlyArray1<'_, f64> = rig.getattr("switch_time")?.extract()?;
        let inner = Rig {
            node_count: rig.getattr("node_count")?.extract()?,
            before: weights(rig, "before")?,
            after: weights(rig, "after")?,
            switch_time: scalars(&switch_time),
        };
        inner.validate().map_err(input_error)?;
        Ok(PyRig { inner })
    }

    /// Positions (n, 3) float64 of every output vertex at `time` for node positions `frame`
    /// (N, 3) float64.
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        frame: PyReadonlyArray2<'py, f64>,
        time: f64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let nodes = self.frame_rows(&frame)?;
        let out = PyArray2::<f64>::zeros(py, [self.inner.len(), 3], false);
        {
            let mut guard = out.readwrite();
            let slice = guard.as_slice_mut().expect("a new C-contiguous array");
            let rows = as_rows_mut(slice);
            let rig = &self.inner;
            py.detach(|| rig.evaluate_into(nodes, time, rows))
                .map_err(input_error)?;
        }
        debug_assert_eq!(out.shape(), [self.inner.len(), 3]);
        Ok(out)
    }

    /// Evaluate into `out` (n, 3) float32 (rounded from the float64 result) and return the
    /// bounding box of each run `offsets[i]:offsets[i + 1]` as (P, 2, 3) float32 (min, max).
    fn evaluate_f32<'py>(
        &self,
        py: Python<'py>,
        frame: PyReadonlyArray2<'py, f64>,
        time: f64,
        out: &Bound<'py, PyArray2<f32>>,
        offsets: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<Bound<'py, numpy::PyArray3<f32>>> {
        let nodes = self.frame_rows(&frame)?;
        let runs: Vec<usize> = offsets
            .as_array()
            .iter()
            .map(|&o| o.max(0) as usize)
            .collect();
        if runs.first() != Some(&0)
            || runs.last() != Some(&self.inner.len())
            || runs.windows(2).any(|w| w[0] > w[1])
        {
            return Err(invalid("offsets must rise from 0 to the vertex count"));
        }
        let mut guard = out.readwrite();
        if guard.as_array().shape() != [self.inner.len(), 3] {
            return Err(invalid(format!(
                "out: expected shape ({}, 3), got {:?}",
                self.inner.len(),
                guard.as_array().shape()
            )));
        }
        let slice = guard
            .as_slice_mut()
            .map_err(|_| invalid("out: not C-contiguous"))?;
        let rows = as_rows_mut(slice);
        let rig = &self.inner;
        let bounds = py
            .detach(|| {
                rig.evaluate_with(nodes, time, rows, |x| x.map(|c| c as f32))?;
                Ok(fracref_core::rig::run_bounds(rows, &runs))
            })
            .map_err(|e: fracref_core::rig::RigError| input_error(e))?;
        let flat: Vec<f32> = bounds.iter().flatten().flatten().copied().collect();
        Ok(numpy::PyArray1::from_vec(py, flat)
            .reshape([bounds.len(), 2, 3])
            .expect("P × 2 × 3"))
    }

    /// Number of output vertices.
    fn __len__(&self) -> usize {
        self.inner.len()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(bind, m)?)?;
    m.add_class::<PyRig>()?;
    Ok(())
}
