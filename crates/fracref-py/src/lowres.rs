//! Bindings of `fracref_core::lowres` and the node-duplication kernel.

use fracref_core::lowres::{extract_crack as core_extract, Crack, ExtractOptions, LowresAnimation};
use fracref_core::mesh::tet::{duplicate_nodes as core_duplicate, RestFaces};
use fracref_core::refine::RefinedCrack;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::collections::HashSet;

use crate::convert::{frames, index_rows, indices, points, rows_to_py, scalars};
use crate::errors::{lowres_error, problem_list};

#[allow(clippy::too_many_arguments)]
pub(crate) fn animation(
    rest_positions: PyReadonlyArray2<'_, f64>,
    tets: PyReadonlyArray2<'_, i64>,
    times: PyReadonlyArray1<'_, f64>,
    frame_positions: PyReadonlyArray3<'_, f64>,
    crack_tets: Option<PyReadonlyArray2<'_, i64>>,
    crack_times: Option<PyReadonlyArray1<'_, f64>>,
    node_origin: Option<PyReadonlyArray1<'_, i64>>,
) -> PyResult<LowresAnimation> {
    Ok(LowresAnimation {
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
    })
}

/// Every problem of an animation as `(key, message)` pairs; empty when valid.
#[pyfunction]
#[pyo3(signature = (rest_positions, tets, times, frames, crack_tets=None, crack_times=None, node_origin=None))]
#[allow(clippy::too_many_arguments)]
fn validate_lowres<'py>(
    py: Python<'py>,
    rest_positions: PyReadonlyArray2<'py, f64>,
    tets: PyReadonlyArray2<'py, i64>,
    times: PyReadonlyArray1<'py, f64>,
    frames: PyReadonlyArray3<'py, f64>,
    crack_tets: Option<PyReadonlyArray2<'py, i64>>,
    crack_times: Option<PyReadonlyArray1<'py, f64>>,
    node_origin: Option<PyReadonlyArray1<'py, i64>>,
) -> PyResult<Bound<'py, PyList>> {
    let anim = animation(
        rest_positions,
        tets,
        times,
        frames,
        crack_tets,
        crack_times,
        node_origin,
    )?;
    let problems = py.detach(|| anim.validate());
    problem_list(py, &problems)
}

/// Stage ①: the crack network and pieces, as a dict of arrays. Raises `LowresError`.
#[pyfunction]
#[pyo3(signature = (rest_positions, tets, times, frames, crack_tets=None, crack_times=None, node_origin=None, *, separation_tolerance=1e-3))]
#[allow(clippy::too_many_arguments)]
fn extract_crack<'py>(
    py: Python<'py>,
    rest_positions: PyReadonlyArray2<'py, f64>,
    tets: PyReadonlyArray2<'py, i64>,
    times: PyReadonlyArray1<'py, f64>,
    frames: PyReadonlyArray3<'py, f64>,
    crack_tets: Option<PyReadonlyArray2<'py, i64>>,
    crack_times: Option<PyReadonlyArray1<'py, f64>>,
    node_origin: Option<PyReadonlyArray1<'py, i64>>,
    separation_tolerance: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let anim = animation(
        rest_positions,
        tets,
        times,
        frames,
        crack_tets,
        crack_times,
        node_origin,
    )?;
    let options = ExtractOptions {
        separation_tolerance,
    };
    let crack = py
        .detach(|| core_extract(&anim, &options))
        .map_err(|p| lowres_error(py, &p))?;
    crack_dict(py, &crack)
}

fn crack_dict<'py>(py: Python<'py>, crack: &Crack) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("vertices", rows_to_py(py, &crack.vertices))?;
    let as_i64 = |v: &[u32]| v.iter().map(|&x| x as i64).collect::<Vec<_>>();
    d.set_item("vertex_node", as_i64(&crack.vertex_node).into_pyarray(py))?;
    let faces: Vec<[i64; 3]> = crack.faces.iter().map(|f| f.map(i64::from)).collect();
    d.set_item("faces", rows_to_py(py, &faces))?;
    let face_tets: Vec<[i64; 2]> = crack.face_tets.iter().map(|f| f.map(i64::from)).collect();
    d.set_item("face_tets", rows_to_py(py, &face_tets))?;
    let face_pieces: Vec<[i64; 2]> = crack.face_pieces.iter().map(|f| f.map(i64::from)).collect();
    d.set_item("face_pieces", rows_to_py(py, &face_pieces))?;
    d.set_item("face_times", crack.face_times.clone().into_pyarray(py))?;
    d.set_item("face_row", as_i64(&crack.face_row).into_pyarray(py))?;
    d.set_item("tet_piece", as_i64(&crack.tet_piece).into_pyarray(py))?;
    d.set_item("piece_count", crack.piece_count)?;
    let edges: Vec<[i64; 2]> = crack
        .edges
        .iter()
        .map(|e| e.vertices.map(i64::from))
        .collect();
    d.set_item("edges", rows_to_py(py, &edges))?;
    let kinds: Vec<u8> = crack.edges.iter().map(|e| e.kind.code()).collect();
    d.set_item("edge_kind", kinds.into_pyarray(py))?;
    let on_cage: Vec<bool> = crack.edges.iter().map(|e| e.on_cage).collect();
    d.set_item("edge_on_cage", on_cage.into_pyarray(py))?;
    Ok(d)
}

/// The low-res crack of an animation as a `RefinedCrack` dict, unchanged.
#[pyfunction]
#[pyo3(signature = (rest_positions, tets, times, frames, crack_tets=None, crack_times=None, node_origin=None))]
#[allow(clippy::too_many_arguments)]
fn unrefined_crack<'py>(
    py: Python<'py>,
    rest_positions: PyReadonlyArray2<'py, f64>,
    tets: PyReadonlyArray2<'py, i64>,
    times: PyReadonlyArray1<'py, f64>,
    frames: PyReadonlyArray3<'py, f64>,
    crack_tets: Option<PyReadonlyArray2<'py, i64>>,
    crack_times: Option<PyReadonlyArray1<'py, f64>>,
    node_origin: Option<PyReadonlyArray1<'py, i64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let anim = animation(
        rest_positions,
        tets,
        times,
        frames,
        crack_tets,
        crack_times,
        node_origin,
    )?;
    let crack = py
        .detach(|| core_extract(&anim, &ExtractOptions::default()))
        .map_err(|p| lowres_error(py, &p))?;
    crate::refine::refined_dict(py, &RefinedCrack::from_crack(&crack))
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
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "node_origin[{i}] is out of range"
            )));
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
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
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
    m.add_function(wrap_pyfunction!(validate_lowres, m)?)?;
    m.add_function(wrap_pyfunction!(extract_crack, m)?)?;
    m.add_function(wrap_pyfunction!(duplicate_nodes, m)?)?;
    m.add_function(wrap_pyfunction!(rest_vertices, m)?)?;
    m.add_function(wrap_pyfunction!(unrefined_crack, m)?)?;
    Ok(())
}
