//! Bindings of `fracref_core::assemble`.

use fracref_core::assemble::{
    assemble as core_assemble, validate_fragments as core_validate, AssembleError, AssembleOptions,
    FaceKind, Fragment, FragmentProblem, PieceLookup,
};
use fracref_core::refine::{RefinedCrack, VertexKind};
use numpy::{IntoPyArray, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert::{index_rows, points, rows_to_py, CrackArrays, LowresArrays};

/// A `fracref.assemble.AssembleError` (`DegenerateCrackError` for a degenerate crack) with the
/// core message.
fn assemble_error(e: &AssembleError) -> PyErr {
    use crate::errors::{AssembleError as PyAssembleError, DegenerateCrackError};
    match e {
        AssembleError::Cancelled(_) => crate::cancel::cancelled_error(),
        AssembleError::Degenerate { .. } => DegenerateCrackError::new_err(e.to_string()),
        _ => PyAssembleError::new_err(e.to_string()),
    }
}

fn fragment_dict<'py>(py: Python<'py>, f: &Fragment) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let faces: Vec<[i64; 3]> = f.faces.iter().map(|t| t.map(i64::from)).collect();
    d.set_item("piece", f.piece)?;
    d.set_item("vertices", rows_to_py(py, &f.vertices))?;
    d.set_item("faces", rows_to_py(py, &faces))?;
    let kinds: Vec<u8> = f.face_kind.iter().map(|&k| k as u8).collect();
    d.set_item("face_kind", kinds.into_pyarray(py))?;
    let src: Vec<i64> = f.face_source.iter().map(|&x| i64::from(x)).collect();
    d.set_item("face_source", src.into_pyarray(py))?;
    let vcf: Vec<i64> = f
        .vertex_crack_face
        .iter()
        .map(|c| c.map_or(-1, i64::from))
        .collect();
    d.set_item("vertex_crack_face", vcf.into_pyarray(py))?;
    let bary: Vec<f64> = f.corner_bary.iter().flatten().flatten().copied().collect();
    d.set_item(
        "corner_bary",
        bary.into_pyarray(py).reshape([f.faces.len(), 3, 3])?,
    )?;
    Ok(d)
}

/// Cut E with a crack network and close every piece; see `fracref.assemble.assemble`.
#[pyfunction]
#[pyo3(signature = (vertices, faces, crack, lowres, *, perturbation = 1e-9, max_attempts = 6, boundary_extension = 1e-7, validate = true))]
#[allow(clippy::too_many_arguments)]
fn assemble<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, i64>,
    crack: CrackArrays<'py>,
    lowres: LowresArrays<'py>,
    perturbation: f64,
    max_attempts: usize,
    boundary_extension: f64,
    validate: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let ev = points("vertices", &vertices)?;
    let ef = index_rows::<3>("faces", &faces)?;
    let (cv, cf, cp) = crack.rows()?;
    let (lp, lt, tp) = lowres.rows()?;
    let (nv, nf) = (cv.len(), cf.len());
    let crack = RefinedCrack {
        vertices: cv,
        faces: cf,
        face_pieces: cp,
        face_tets: vec![[0, 0]; nf],
        face_times: vec![0.0; nf],
        face_source: (0..nf as u32).collect(),
        vertex_source_face: vec![0; nv],
        vertex_source_bary: vec![[1.0, 0.0, 0.0]; nv],
        vertex_kind: vec![VertexKind::Interior; nv],
    };
    let lookup = PieceLookup {
        positions: &lp,
        tets: &lt,
        tet_piece: &tp,
    };
    let options = AssembleOptions {
        perturbation,
        max_attempts,
        boundary_extension,
        validate,
    };
    let out = py
        .detach(|| core_assemble(&ev, &ef, &crack, &lookup, &options))
        .map_err(|e| assemble_error(&e))?;
    let d = PyDict::new(py);
    let list = PyList::empty(py);
    for f in &out.fragments {
        list.append(fragment_dict(py, f)?)?;
    }
    d.set_item("fragments", list)?;
    d.set_item("exterior_volume", out.exterior_volume)?;
    d.set_item("crack_offset", out.crack_offset.to_vec())?;
    d.set_item("intersection_points", out.intersection_points)?;
    Ok(d)
}

/// Problems of a fragment set as `(code, message)`: `meshes` is a list of `(piece, vertices,
/// faces)`; the code is the surface problem's (`SurfaceProblem::code`) or `"volume"`.
#[pyfunction]
#[pyo3(signature = (meshes, exterior_volume = None))]
fn validate_fragments(
    py: Python<'_>,
    meshes: Vec<(u32, PyReadonlyArray2<'_, f64>, PyReadonlyArray2<'_, i64>)>,
    exterior_volume: Option<f64>,
) -> PyResult<Vec<(&'static str, String)>> {
    let mut frags = Vec::with_capacity(meshes.len());
    for (i, (piece, v, f)) in meshes.iter().enumerate() {
        let vertices = points(&format!("fragment {i} vertices"), v)?;
        let faces = index_rows::<3>(&format!("fragment {i} faces"), f)?;
        let n = faces.len();
        frags.push(Fragment {
            piece: *piece,
            vertices,
            faces,
            face_kind: vec![FaceKind::Exterior; n],
            face_source: vec![0; n],
            vertex_crack_face: Vec::new(),
            corner_bary: Vec::new(),
        });
    }
    Ok(py
        .detach(|| core_validate(&frags, exterior_volume))
        .iter()
        .map(|p| match p {
            FragmentProblem::Surface { problem, .. } => (problem.code(), p.to_string()),
            FragmentProblem::Volume { .. } => ("volume", p.to_string()),
        })
        .collect())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(assemble, m)?)?;
    m.add_function(wrap_pyfunction!(validate_fragments, m)?)?;
    Ok(())
}
