//! Bindings of `fracref_core::refine`.

use fracref_core::refine::RefinedCrack;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::rows_to_py;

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
