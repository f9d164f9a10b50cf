//! Bindings of `fracref_core::refine`.

use fracref_core::refine::{
    refine_crack as core_refine, RefineError, RefineOptions, RefineStats, RefinedCrack, Surface,
};
use numpy::{IntoPyArray, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{rows_to_py, surface_arrays};
use crate::defaults::{fields, or_default};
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
    let d = fields! {
        py, s, flow_seconds, remesh_seconds, guard_seconds, travel_seconds, travel_moves,
        travel_distance, split_seconds, insert_seconds, flip_seconds, total_seconds, vertices_in,
        vertices_out, faces_out, splits, insertions, flips, refused, rejected, target_edge, max_edge
    };
    d.set_item("energies", s.energies.clone())?;
    Ok(d)
}

/// A refinement error as `fracref.errors.InputError` (bad input) or `FracrefError` (a bug).
fn refine_error(e: &RefineError) -> PyErr {
    match e {
        RefineError::Cancelled(_) => crate::cancel::cancelled_error(),
        RefineError::Invariant(_) | RefineError::Intersection(..) => {
            crate::errors::FracrefError::new_err(e.to_string())
        }
        _ => crate::errors::invalid(e.to_string()),
    }
}

/// Stage ③: refine the crack of an animation. Returns `(refined crack dict, stats dict)`.
/// Every option left `None` takes `RefineOptions::default()`'s value.
/// Raises `LowresError` for a bad animation, `InputError` for bad options or surface.
#[pyfunction]
#[pyo3(signature = (
    animation, field, surface_vertices=None, surface_faces=None, *, target_edge=None, max_edge=None,
    coarse_factor=None, vertex_budget=None, iterations=None, flow_steps=None, travel_sweeps=None,
    candidates=None, resolve_tolerance=None, cage_margin=None, seed=None, check_invariants=None
))]
#[allow(clippy::too_many_arguments)]
fn refine_crack<'py>(
    py: Python<'py>,
    animation: PyRef<'py, PyAnimation>,
    field: PyRef<'py, PyField>,
    surface_vertices: Option<PyReadonlyArray2<'py, f64>>,
    surface_faces: Option<PyReadonlyArray2<'py, i64>>,
    target_edge: Option<f64>,
    max_edge: Option<f64>,
    coarse_factor: Option<f64>,
    vertex_budget: Option<usize>,
    iterations: Option<usize>,
    flow_steps: Option<usize>,
    travel_sweeps: Option<usize>,
    candidates: Option<usize>,
    resolve_tolerance: Option<f64>,
    cage_margin: Option<f64>,
    seed: Option<u64>,
    check_invariants: Option<bool>,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let anim = animation.inner.clone();
    let surface = surface_arrays(surface_vertices, surface_faces)?;
    let options = or_default! {
        RefineOptions: target_edge, max_edge, coarse_factor, vertex_budget, iterations,
        flow_steps, travel_sweeps, candidates, resolve_tolerance, cage_margin, seed,
        check_invariants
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
        Err(Ok(e)) => Err(refine_error(&e)),
        Err(Err(problems)) => Err(lowres_error(py, &problems)),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(refine_crack, m)?)?;
    Ok(())
}
