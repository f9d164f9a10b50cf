//! NumPy ⇄ Rust conversions. Inputs arrive C-contiguous with the documented dtype (the Python
//! layer ensures it with `np.ascontiguousarray`); shapes are checked here.

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3,
};
use pyo3::prelude::*;

use crate::errors::invalid;

pub fn shape_error(name: &str, expected: &str, shape: &[usize]) -> PyErr {
    invalid(format!("{name}: expected shape {expected}, got {shape:?}"))
}

/// `(n, K)` float64 → `Vec<[f64; K]>`.
pub fn float_rows<const K: usize>(
    name: &str,
    a: &PyReadonlyArray2<'_, f64>,
) -> PyResult<Vec<[f64; K]>> {
    let v = a.as_array();
    if v.ncols() != K {
        return Err(shape_error(name, &format!("(n, {K})"), v.shape()));
    }
    Ok(v.rows()
        .into_iter()
        .map(|r| std::array::from_fn(|k| r[k]))
        .collect())
}

/// `(n, 3)` float64 → `Vec<[f64; 3]>`.
pub fn points(name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<[f64; 3]>> {
    float_rows::<3>(name, a)
}

/// `(f, n, 3)` float64 → frame-major `Vec<[f64; 3]>`.
pub fn frames(name: &str, a: &PyReadonlyArray3<'_, f64>) -> PyResult<Vec<[f64; 3]>> {
    let v = a.as_array();
    if v.shape()[2] != 3 {
        return Err(shape_error(name, "(f, n, 3)", v.shape()));
    }
    let flat = v
        .as_slice()
        .ok_or_else(|| invalid(format!("{name}: not contiguous")))?;
    Ok(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// `(n, K)` int64 → `Vec<[u32; K]>`; negative or oversized ids are a `ValueError`.
pub fn index_rows<const K: usize>(
    name: &str,
    a: &PyReadonlyArray2<'_, i64>,
) -> PyResult<Vec<[u32; K]>> {
    let v = a.as_array();
    if v.ncols() != K {
        return Err(shape_error(name, &format!("(n, {K})"), v.shape()));
    }
    let mut out = Vec::with_capacity(v.nrows());
    for (i, r) in v.rows().into_iter().enumerate() {
        let mut row = [0u32; K];
        for (k, &x) in r.iter().enumerate() {
            row[k] = u32::try_from(x)
                .map_err(|_| invalid(format!("{name}[{i}, {k}] = {x} is not a valid index")))?;
        }
        out.push(row);
    }
    Ok(out)
}

/// A triangle mesh: `(n, 3)` float64 vertices and `(m, 3)` int64 faces whose ids all name a
/// vertex; a `ValueError` names the first face that does not.
pub fn triangle_mesh(
    vertices: &PyReadonlyArray2<'_, f64>,
    faces: &PyReadonlyArray2<'_, i64>,
) -> PyResult<(Vec<[f64; 3]>, Vec<[u32; 3]>)> {
    let v = points("vertices", vertices)?;
    let f = index_rows::<3>("faces", faces)?;
    if let Some((i, t)) = f
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&x| x as usize >= v.len()))
    {
        return Err(invalid(format!(
            "faces[{i}] = {t:?} refers to a vertex beyond the {} vertices",
            v.len()
        )));
    }
    Ok((v, f))
}

/// `(n,)` int64 → `Vec<u32>`.
pub fn indices(name: &str, a: &PyReadonlyArray1<'_, i64>) -> PyResult<Vec<u32>> {
    a.as_array()
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            u32::try_from(x).map_err(|_| invalid(format!("{name}[{i}] = {x} is not a valid index")))
        })
        .collect()
}

/// An optional surface given as both arrays or neither: `(n, 3)` vertices, `(m, 3)` faces.
pub fn surface_arrays(
    vertices: Option<PyReadonlyArray2<'_, f64>>,
    faces: Option<PyReadonlyArray2<'_, i64>>,
) -> PyResult<Option<(Vec<[f64; 3]>, Vec<[u32; 3]>)>> {
    match (vertices, faces) {
        (Some(v), Some(f)) => Ok(Some((
            points("surface_vertices", &v)?,
            index_rows::<3>("surface_faces", &f)?,
        ))),
        (None, None) => Ok(None),
        _ => Err(invalid(
            "give both surface_vertices and surface_faces, or neither",
        )),
    }
}

/// `(n,)` float64 → `Vec<f64>`.
pub fn scalars(a: &PyReadonlyArray1<'_, f64>) -> Vec<f64> {
    a.as_array().iter().copied().collect()
}

/// A `#[derive(FromPyObject)]` struct read from a dict: every field is the item of its name.
macro_rules! from_dict {
    ($(#[$doc:meta])* $vis:vis struct $name:ident<'py> { $($(#[$a:meta])* $f:ident: $t:ty,)* }) => {
        $(#[$doc])*
        #[derive(FromPyObject)]
        $vis struct $name<'py> { $(#[pyo3(item)] $(#[$a])* $f: $t,)* }
    };
}
pub(crate) use from_dict;

from_dict! {
    /// A crack network as a dict of arrays: `vertices` (n, 3) float64, `faces` (m, 3) int64,
    /// `face_pieces` (m, 2) int64 (the pieces behind and in front of each face) and, where the
    /// binding needs them, `face_times` (m,) float64. Bad arrays are named `crack["faces"]` etc.
    pub struct CrackArrays<'py> {
        vertices: PyReadonlyArray2<'py, f64>,
        faces: PyReadonlyArray2<'py, i64>,
        face_pieces: PyReadonlyArray2<'py, i64>,
        #[pyo3(default)]
        face_times: Option<PyReadonlyArray1<'py, f64>>,
    }
}

/// The checked rows of a [`CrackArrays`]: vertices, faces, face pieces.
type CrackRows = (Vec<[f64; 3]>, Vec<[u32; 3]>, Vec<[u32; 2]>);

impl CrackArrays<'_> {
    pub fn rows(&self) -> PyResult<CrackRows> {
        Ok((
            points(r#"crack["vertices"]"#, &self.vertices)?,
            index_rows::<3>(r#"crack["faces"]"#, &self.faces)?,
            index_rows::<2>(r#"crack["face_pieces"]"#, &self.face_pieces)?,
        ))
    }

    /// The face times, which `bind` needs and `assemble` does not.
    pub fn face_times(&self) -> PyResult<Vec<f64>> {
        (self.face_times.as_ref().map(scalars))
            .ok_or_else(|| invalid(r#"crack["face_times"] is missing"#))
    }
}

from_dict! {
    /// The low-res tet mesh as a dict of arrays: `rest_positions` (N, 3) float64, `tets` (T, 4)
    /// int64 and `tet_piece` (T,) int64 (the crack's piece of each tet). Bad arrays are named
    /// `lowres["tets"]` etc.
    pub struct LowresArrays<'py> {
        rest_positions: PyReadonlyArray2<'py, f64>,
        tets: PyReadonlyArray2<'py, i64>,
        tet_piece: PyReadonlyArray1<'py, i64>,
    }
}

impl LowresArrays<'_> {
    /// The checked rest positions, tets and tet pieces.
    pub fn rows(&self) -> PyResult<(Vec<[f64; 3]>, Vec<[u32; 4]>, Vec<u32>)> {
        Ok((
            points(r#"lowres["rest_positions"]"#, &self.rest_positions)?,
            index_rows::<4>(r#"lowres["tets"]"#, &self.tets)?,
            indices(r#"lowres["tet_piece"]"#, &self.tet_piece)?,
        ))
    }
}

/// A flat slice of length kK viewed as k rows of K (same layout, no copy).
pub fn as_rows<T, const K: usize>(flat: &[T]) -> &[[T; K]] {
    assert_eq!(flat.len() % K, 0);
    // SAFETY: `[T; K]` has the size of K `T`s and the alignment of one, so a slice of kK `T`s
    // is a valid slice of k rows with the same lifetime.
    unsafe { std::slice::from_raw_parts(flat.as_ptr().cast::<[T; K]>(), flat.len() / K) }
}

/// [`as_rows`] for a mutable slice.
pub fn as_rows_mut<T, const K: usize>(flat: &mut [T]) -> &mut [[T; K]] {
    assert_eq!(flat.len() % K, 0);
    // SAFETY: as in `as_rows`; the borrow is exclusive for the same lifetime.
    unsafe { std::slice::from_raw_parts_mut(flat.as_mut_ptr().cast::<[T; K]>(), flat.len() / K) }
}

/// Rows of `K` values → a `(n, K)` array.
pub fn rows_to_py<'py, T: numpy::Element + Copy, const K: usize>(
    py: Python<'py>,
    rows: &[[T; K]],
) -> Bound<'py, PyArray2<T>> {
    let flat: Vec<T> = rows.iter().flatten().copied().collect();
    PyArray1::from_vec(py, flat)
        .reshape([rows.len(), K])
        .expect("length is rows × K")
}
