//! Bindings of `fracref_core::mesh`: surface checks.

use fracref_core::mesh::tri::{
    self_intersections as core_self_intersections, signed_volume, surface_problems as core_problems,
};
use numpy::PyReadonlyArray2;
use pyo3::prelude::*;

use crate::convert::{index_rows, points, rows_to_py, triangle_mesh};

/// Every problem of a closed surface (V #V×3, F #F×3) as messages; empty when valid.
#[pyfunction]
fn surface_problems(
    py: Python<'_>,
    vertices: PyReadonlyArray2<'_, f64>,
    faces: PyReadonlyArray2<'_, i64>,
) -> PyResult<Vec<String>> {
    let v = points("vertices", &vertices)?;
    let f = index_rows::<3>("faces", &faces)?;
    Ok(py
        .detach(|| core_problems(&v, &f))
        .iter()
        .map(|p| p.to_string())
        .collect())
}

/// Signed enclosed volume of a closed surface.
#[pyfunction]
fn surface_volume(
    py: Python<'_>,
    vertices: PyReadonlyArray2<'_, f64>,
    faces: PyReadonlyArray2<'_, i64>,
) -> PyResult<f64> {
    let (v, f) = triangle_mesh(&vertices, &faces)?;
    Ok(py.detach(|| signed_volume(&v, &f)))
}

/// Whether each of `points` (n × 3) lies inside the closed surface (V, F): `mesh::inside`'s
/// ray parity, through the triangle BVH.
#[pyfunction]
fn surface_contains<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, i64>,
    points_in: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, numpy::PyArray1<bool>>> {
    use numpy::IntoPyArray;
    use rayon::prelude::*;

    let (v, f) = triangle_mesh(&vertices, &faces)?;
    let x = points("points", &points_in)?;
    let inside: Vec<bool> = py.detach(|| {
        let surface = fracref_core::mesh::bvh::TriangleBvh::build(&v, &f);
        x.par_iter().map(|&p| surface.contains(p)).collect()
    });
    Ok(inside.into_pyarray(py))
}

/// Every face pair `(i, j)`, `i < j`, ascending, that intersects other than along what the two
/// share (exact, touching counts; a BVH): a `(k, 2)` int64 array, empty when there is none.
#[pyfunction]
fn self_intersections<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, i64>,
) -> PyResult<Bound<'py, numpy::PyArray2<i64>>> {
    let (v, f) = triangle_mesh(&vertices, &faces)?;
    let pairs = py.detach(|| core_self_intersections(&v, &f));
    let wide: Vec<[i64; 2]> = pairs.iter().map(|p| p.map(i64::from)).collect();
    Ok(rows_to_py(py, &wide))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(self_intersections, m)?)?;
    m.add_function(wrap_pyfunction!(surface_contains, m)?)?;
    m.add_function(wrap_pyfunction!(surface_problems, m)?)?;
    m.add_function(wrap_pyfunction!(surface_volume, m)?)?;
    Ok(())
}
