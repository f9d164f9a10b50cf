//! Bindings of `fracref_core::rig`: `bind` returns the rig as arrays; the `Rig` class holds a
//! bound rig and evaluates frames without the GIL.

use fracref_core::rig::{bind as core_bind, BindPoints, CrackFaces, Embedding, Rig, Weights};
use numpy::{
    IntoPyArray, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{index_rows, indices, points, rows_to_py, scalars};
use crate::errors::{input_error, invalid};

/// Stage ⑤: bind output vertices to the low-res tets; returns the rig as a dict of arrays.
///
/// `point_crack_face[i]` is the low-res crack face vertex `i` corresponds to, or -1.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn bind<'py>(
    py: Python<'py>,
    rest_positions: PyReadonlyArray2<'py, f64>,
    tets: PyReadonlyArray2<'py, i64>,
    tet_piece: PyReadonlyArray1<'py, i64>,
    crack_vertices: PyReadonlyArray2<'py, f64>,
    crack_faces: PyReadonlyArray2<'py, i64>,
    crack_face_pieces: PyReadonlyArray2<'py, i64>,
    crack_face_times: PyReadonlyArray1<'py, f64>,
    point_positions: PyReadonlyArray2<'py, f64>,
    point_piece: PyReadonlyArray1<'py, i64>,
    point_crack_face: PyReadonlyArray1<'py, i64>,
) -> PyResult<Bound<'py, PyDict>> {
    let rest = points("rest_positions", &rest_positions)?;
    let tets = index_rows::<4>("tets", &tets)?;
    let tet_piece = indices("tet_piece", &tet_piece)?;
    let cv = points("crack_vertices", &crack_vertices)?;
    let cf = index_rows::<3>("crack_faces", &crack_faces)?;
    let cp = index_rows::<2>("crack_face_pieces", &crack_face_pieces)?;
    let ct = scalars(&crack_face_times);
    let x = points("point_positions", &point_positions)?;
    let piece = indices("point_piece", &point_piece)?;
    let face: Vec<Option<u32>> = point_crack_face
        .as_array()
        .iter()
        .map(|&f| u32::try_from(f).ok())
        .collect();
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

fn weights(
    tet: &PyReadonlyArray1<'_, i64>,
    nodes: &PyReadonlyArray2<'_, i64>,
    w: &PyReadonlyArray2<'_, f64>,
    name: &str,
) -> PyResult<Weights> {
    let wa = w.as_array();
    if wa.ncols() != 4 {
        return Err(invalid(format!(
            "{name}_weights: expected shape (n, 4), got {:?}",
            wa.shape()
        )));
    }
    Ok(Weights {
        tet: indices(&format!("{name}_tet"), tet)?,
        nodes: index_rows::<4>(&format!("{name}_nodes"), nodes)?,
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
    /// Rebuild from the arrays `bind` returns; checks shapes and node ids.
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        node_count: usize,
        before_tet: PyReadonlyArray1<'_, i64>,
        before_nodes: PyReadonlyArray2<'_, i64>,
        before_weights: PyReadonlyArray2<'_, f64>,
        after_tet: PyReadonlyArray1<'_, i64>,
        after_nodes: PyReadonlyArray2<'_, i64>,
        after_weights: PyReadonlyArray2<'_, f64>,
        switch_time: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Self> {
        let inner = Rig {
            node_count,
            before: weights(&before_tet, &before_nodes, &before_weights, "before")?,
            after: weights(&after_tet, &after_nodes, &after_weights, "after")?,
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
        let rows = as_rows_mut_f32(slice);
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

/// A flat `[f64]` of length 3k viewed as k rows (same layout, no copy).
fn as_rows(flat: &[f64]) -> &[[f64; 3]] {
    assert_eq!(flat.len() % 3, 0);
    // SAFETY: `[f64; 3]` has the size of three `f64` and the alignment of one, so a slice of
    // 3k `f64` is a valid slice of k rows with the same lifetime.
    unsafe { std::slice::from_raw_parts(flat.as_ptr().cast::<[f64; 3]>(), flat.len() / 3) }
}

/// [`as_rows`] for a mutable slice.
fn as_rows_mut(flat: &mut [f64]) -> &mut [[f64; 3]] {
    assert_eq!(flat.len() % 3, 0);
    // SAFETY: as in `as_rows`; the borrow is exclusive for the same lifetime.
    unsafe { std::slice::from_raw_parts_mut(flat.as_mut_ptr().cast::<[f64; 3]>(), flat.len() / 3) }
}

/// [`as_rows_mut`] for `f32`.
fn as_rows_mut_f32(flat: &mut [f32]) -> &mut [[f32; 3]] {
    assert_eq!(flat.len() % 3, 0);
    // SAFETY: as in `as_rows`: `[f32; 3]` has the size of three `f32` and the alignment of one.
    unsafe { std::slice::from_raw_parts_mut(flat.as_mut_ptr().cast::<[f32; 3]>(), flat.len() / 3) }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(bind, m)?)?;
    m.add_class::<PyRig>()?;
    Ok(())
}
