//! Bindings of `fracref_core::lowres` and the node-duplication kernel.

use std::collections::HashSet;
use std::sync::Arc;

use fracref_core::lowres::{extract_crack as core_extract, Crack, ExtractOptions, LowresAnimation};
use fracref_core::mesh::tet::{duplicate_nodes as core_duplicate, RestFaces};
use fracref_core::refine::RefinedCrack;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert::{frames, index_rows, indices, points, rows_to_py, scalars};
use crate::errors::{invalid, lowres_error, problem_list};

/// A low-res animation converted once into Rust; every low-res binding takes one.
#[pyclass(name = "Animation", module = "fracref._core", frozen)]
pub struct PyAnimation {
    /// The animation (shared with work running without the GIL).
    pub inner: Arc<LowresAnimation>,
}

#[pymethods]
impl PyAnimation {
    /// Convert the arrays of a `fracref.lowres.LowresAnimation` (dtypes already canonical).
    #[new]
    #[pyo3(signature = (rest_positions, tets, times, frame_positions, crack_tets=None, crack_times=None, node_origin=None))]
    fn new(
        rest_positions: PyReadonlyArray2<'_, f64>,
        tets: PyReadonlyArray2<'_, i64>,
        times: PyReadonlyArray1<'_, f64>,
        frame_positions: PyReadonlyArray3<'_, f64>,
        crack_tets: Option<PyReadonlyArray2<'_, i64>>,
        crack_times: Option<PyReadonlyArray1<'_, f64>>,
        node_origin: Option<PyReadonlyArray1<'_, i64>>,
    ) -> PyResult<Self> {
        let anim = LowresAnimation {
            rest_positions: points("rest_positions", &rest_positions)?,
            tets: index_rows::<4>("tets", &tets)?,
            times: scalars(&times),
            frames: frames("frames", &frame_positions)?,
            crack_tets: crack_tets
                .map(|a| index_rows::<2>("crack_tets", &a))
                .transpose()?,
            crack_times: crack_times.map(|a| scalars(&a)),
            node_origin: node_origin
                .map(|a| indices("node_origin", &a))
                .transpose()?,
        };
        Ok(PyAnimation {
            inner: Arc::new(anim),
        })
    }

    /// Every problem as `(key, message)` pairs; empty when valid.
    fn validate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let anim = self.inner.clone();
        let problems = py.detach(|| anim.validate());
        problem_list(py, &problems)
    }

    /// Stage ①: the crack network and pieces, as a dict of arrays. Raises `LowresError`.
    #[pyo3(signature = (*, separation_tolerance=1e-3))]
    fn extract_crack<'py>(
        &self,
        py: Python<'py>,
        separation_tolerance: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let crack = self.crack(py, separation_tolerance)?;
        crack_dict(py, &crack)
    }

    /// The low-res crack as a `RefinedCrack` dict, unchanged (no refinement).
    fn unrefined_crack<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let crack = self.crack(py, ExtractOptions::default().separation_tolerance)?;
        crate::refine::refined_dict(py, &RefinedCrack::from_crack(&crack))
    }
}

impl PyAnimation {
    /// Stage ① without the GIL; problems become a `LowresError`.
    pub fn crack(&self, py: Python<'_>, separation_tolerance: f64) -> PyResult<Crack> {
        let anim = self.inner.clone();
        let options = ExtractOptions {
            separation_tolerance,
        };
        py.detach(|| core_extract(&anim, &options))
            .map_err(|p| lowres_error(py, &p))
    }
}

fn crack_dict<'py>(py: Python<'py>, crack: &Crack) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let ids = |v: &[u32]| v.iter().map(|&x| x as i64).collect::<Vec<_>>();
    let pairs = |v: &[[u32; 2]]| v.iter().map(|f| f.map(i64::from)).collect::<Vec<_>>();
    let faces: Vec<[i64; 3]> = crack.faces.iter().map(|f| f.map(i64::from)).collect();
    let edges: Vec<[u32; 2]> = crack.edges.iter().map(|e| e.vertices).collect();
    let kinds: Vec<u8> = crack.edges.iter().map(|e| e.kind.code()).collect();
    let on_cage: Vec<bool> = crack.edges.iter().map(|e| e.on_cage).collect();
    d.set_item("vertices", rows_to_py(py, &crack.vertices))?;
    d.set_item("vertex_node", ids(&crack.vertex_node).into_pyarray(py))?;
    d.set_item("faces", rows_to_py(py, &faces))?;
    d.set_item("face_tets", rows_to_py(py, &pairs(&crack.face_tets)))?;
    d.set_item("face_pieces", rows_to_py(py, &pairs(&crack.face_pieces)))?;
    d.set_item("face_times", crack.face_times.clone().into_pyarray(py))?;
    d.set_item("face_row", ids(&crack.face_row).into_pyarray(py))?;
    d.set_item("tet_piece", ids(&crack.tet_piece).into_pyarray(py))?;
    d.set_item("piece_count", crack.piece_count)?;
    d.set_item("edges", rows_to_py(py, &pairs(&edges)))?;
    d.set_item("edge_kind", kinds.into_pyarray(py))?;
    d.set_item("edge_on_cage", on_cage.into_pyarray(py))?;
    Ok(d)
}

/// The rest vertex of every node (twins share one, named by the smallest twin).
#[pyfunction]
#[pyo3(signature = (rest_positions, node_origin=None))]
fn rest_vertices<'py>(
    py: Python<'py>,
    rest_positions: PyReadonlyArray2<'py, f64>,
    node_origin: Option<PyReadonlyArray1<'py, i64>>,
) -> PyResult<Bound<'py, numpy::PyArray1<i64>>> {
    let anim = LowresAnimation {
        rest_positions: points("rest_positions", &rest_positions)?,
        node_origin: node_origin
            .map(|a| indices("node_origin", &a))
            .transpose()?,
        ..Default::default()
    };
    if let Some(origin) = &anim.node_origin {
        if let Some(i) = origin
            .iter()
            .position(|&o| o as usize >= anim.rest_positions.len())
        {
            return Err(invalid(format!("node_origin[{i}] is out of range")));
        }
    }
    let rest = anim.rest_vertices().map_err(|p| lowres_error(py, &[p]))?;
    Ok(rest
        .of_node
        .iter()
        .map(|&x| x as i64)
        .collect::<Vec<_>>()
        .into_pyarray(py))
}

/// Duplicate nodes along the faces between the given tet pairs. Returns `(tets, node_origin)`.
#[pyfunction]
fn duplicate_nodes<'py>(
    py: Python<'py>,
    tets: PyReadonlyArray2<'py, i64>,
    rest_vertex: PyReadonlyArray1<'py, i64>,
    separated_pairs: PyReadonlyArray2<'py, i64>,
) -> PyResult<(
    Bound<'py, numpy::PyArray2<i64>>,
    Bound<'py, numpy::PyArray1<i64>>,
)> {
    let tets = index_rows::<4>("tets", &tets)?;
    let rest_vertex = indices("rest_vertex", &rest_vertex)?;
    let pairs = index_rows::<2>("separated_pairs", &separated_pairs)?;
    if let Some((i, _)) = tets
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&v| v as usize >= rest_vertex.len()))
    {
        return Err(invalid(format!(
            "tets[{i}] refers to a node beyond rest_vertex ({} nodes)",
            rest_vertex.len()
        )));
    }
    let (out, origin) = py.detach(|| {
        let faces = RestFaces::build(&tets, &rest_vertex);
        let wanted: HashSet<(u32, u32)> =
            pairs.iter().map(|&[a, b]| (a.min(b), a.max(b))).collect();
        let flags: Vec<bool> = faces
            .interior
            .iter()
            .map(|[a, b]| wanted.contains(&(a.tet, b.tet)))
            .collect();
        core_duplicate(&tets, &rest_vertex, &faces, &flags)
    });
    let out: Vec<[i64; 4]> = out.iter().map(|t| t.map(i64::from)).collect();
    let origin: Vec<i64> = origin.iter().map(|&x| x as i64).collect();
    Ok((rows_to_py(py, &out), origin.into_pyarray(py)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyAnimation>()?;
    m.add_function(wrap_pyfunction!(duplicate_nodes, m)?)?;
    m.add_function(wrap_pyfunction!(rest_vertices, m)?)?;
    Ok(())
}
