//! Bindings of `fracref_core::refine`.

use fracref_core::refine::{
    guard::intersecting_pairs, refine_crack as core_refine, RefineError, RefineOptions,
    RefineStats, RefinedCrack, Surface,
};
use numpy::{IntoPyArray, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{index_rows, points, rows_to_py, triangle_mesh};
use crate::errors::lowres_error;
use crate::field::PyField;
use crate::lowres::PyAnimation;

/// A `RefinedCrack` as the dict of arrays `fracref.refine.RefinedCrack.from_dict` takes.
pub fn refined_dict<'py>(py: Python<'py>, c: &RefinedCrack) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let wide = |rows: &[[u32; 2]]| rows.iter().map(|r| r.map(i64::from)).collect::<Vec<_>>();
    let faces: Vec<[i64; 3]> = c.faces.iter().map(|f| f.map(i64::from)).collect();
    d.set_item("vertices", rows_to_py(py, &c.vertices))?;
    d.set_item("faces", rows_to_py(py, &faces))?;
    d.set_item("face_pieces", rows_to_py(py, &wide(&c.face_pieces)))?;
    d.set_item("face_tets", rows_to_py(py, &wide(&c.face_tets)))?;
    d.set_item("face_times", c.face_times.clone().into_pyarray(py))?;
    let ids = |v: &[u32]| v.iter().map(|&x| x as i64).collect::<Vec<_>>();
    d.set_item("face_source", ids(&c.face_source).into_pyarray(py))?;
    d.set_item(
        "vertex_source_face",
        ids(&c.vertex_source_face).into_pyarray(py),
    )?;
    d.set_item("vertex_source_bary", rows_to_py(py, &c.vertex_source_bary))?;
    let kinds: Vec<u8> = c.vertex_kind.iter().map(|&k| k as u8).collect();
    d.set_item("vertex_kind", kinds.into_pyarray(py))?;
    Ok(d)
}

fn stats_dict<'py>(py: Python<'py>, s: &RefineStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("flow_seconds", s.flow_seconds)?;
    d.set_item("remesh_seconds", s.remesh_seconds)?;
    d.set_item("guard_seconds", s.guard_seconds)?;
    d.set_item("travel_seconds", s.travel_seconds)?;
    d.set_item("travel_moves", s.travel_moves)?;
    d.set_item("travel_distance", s.travel_distance)?;
    d.set_item("split_seconds", s.split_seconds)?;
    d.set_item("insert_seconds", s.insert_seconds)?;
    d.set_item("flip_seconds", s.flip_seconds)?;
    d.set_item("total_seconds", s.total_seconds)?;
    d.set_item("vertices_in", s.vertices_in)?;
    d.set_item("vertices_out", s.vertices_out)?;
    d.set_item("faces_out", s.faces_out)?;
    d.set_item("splits", s.splits)?;
    d.set_item("insertions", s.insertions)?;
    d.set_item("flips", s.flips)?;
    d.set_item("refused", s.refused)?;
    d.set_item("rejected", s.rejected)?;
    d.set_item("energies", s.energies.clone())?;
    d.set_item("target_edge", s.target_edge)?;
    d.set_item("max_edge", s.max_edge)?;
    Ok(d)
}

/// A refinement error as `fracref.errors.InputError` (bad input) or `FracrefError` (a bug).
fn refine_error(py: Python<'_>, e: &RefineError) -> PyErr {
    let class = match e {
        RefineError::Cancelled(_) => return crate::cancel::cancelled_error(),
        RefineError::Invariant(_) | RefineError::Intersection(..) => "FracrefError",
        _ => "InputError",
    };
    crate::errors::fracref_error(py, class, e)
}

/// Stage ③: refine the crack of an animation. Returns `(refined crack dict, stats dict)`.
/// Raises `LowresError` for a bad animation, `InputError` for bad options or surface.
#[pyfunction]
#[pyo3(signature = (
    animation, field, surface_vertices=None, surface_faces=None, *, target_edge=0.0, max_edge=0.0,
    coarse_factor=4.0, vertex_budget=100_000, iterations=6, flow_steps=8, travel_sweeps=4, candidates=4,
    resolve_tolerance=1e-3, cage_margin=0.0, seed=0, check_invariants=false
))]
#[allow(clippy::too_many_arguments)]
fn refine_crack<'py>(
    py: Python<'py>,
    animation: PyRef<'py, PyAnimation>,
    field: PyRef<'py, PyField>,
    surface_vertices: Option<PyReadonlyArray2<'py, f64>>,
    surface_faces: Option<PyReadonlyArray2<'py, i64>>,
    target_edge: f64,
    max_edge: f64,
    coarse_factor: f64,
    vertex_budget: usize,
    iterations: usize,
    flow_steps: usize,
    travel_sweeps: usize,
    candidates: usize,
    resolve_tolerance: f64,
    cage_margin: f64,
    seed: u64,
    check_invariants: bool,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let anim = animation.inner.clone();
    let surface = match (surface_vertices, surface_faces) {
        (Some(v), Some(f)) => Some((
            points("surface_vertices", &v)?,
            index_rows::<3>("surface_faces", &f)?,
        )),
        (None, None) => None,
        _ => {
            return Err(pyo3::exceptions::PyValueError::new_err(
                "give both surface_vertices and surface_faces, or neither",
            ))
        }
    };
    let options = RefineOptions {
        target_edge,
        max_edge,
        coarse_factor,
        vertex_budget,
        iterations,
        flow_steps,
        travel_sweeps,
        candidates,
        resolve_tolerance,
        cage_margin,
        seed,
        check_invariants,
    };
    let inner = field.inner.clone();
    let result = py.detach(|| {
        let crack = fracref_core::lowres::extract_crack(&anim, &Default::default())
            .map_err(Err::<RefineError, _>)?;
        let exterior = match &surface {
            Some((v, f)) => Some(Surface::checked(v, f).map_err(Ok)?),
            None => None,
        };
        core_refine(&crack, &anim, inner.as_ref(), exterior.as_ref(), &options).map_err(Ok)
    });
    match result {
        Ok(r) => Ok((refined_dict(py, &r.crack)?, stats_dict(py, &r.stats)?)),
        Err(Ok(e)) => Err(refine_error(py, &e)),
        Err(Err(problems)) => Err(lowres_error(py, &problems)),
    }
}

/// Every intersecting face pair `(i, j)`, `i < j`, of a triangle mesh (exact predicates, BVH):
/// a `(k, 2)` int64 array, empty when the mesh is intersection-free.
#[pyfunction]
fn crack_intersections<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, i64>,
) -> PyResult<Bound<'py, numpy::PyArray2<i64>>> {
    let (v, f) = triangle_mesh(&vertices, &faces)?;
    let pairs = py.detach(|| intersecting_pairs(&v, &f));
    let rows: Vec<[i64; 2]> = pairs.iter().map(|&(a, b)| [a as i64, b as i64]).collect();
    Ok(rows_to_py(py, &rows))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(refine_crack, m)?)?;
    m.add_function(wrap_pyfunction!(crack_intersections, m)?)?;
    Ok(())
}
