//! Bindings of `fracref_core::export`: a `SequenceWriter` holds the static parts of an OBJ or
//! PLY sequence and writes batches of frames, evaluated by a bound `Rig`, without the GIL.

use std::path::PathBuf;

use fracref_core::export::{
    move_normals as core_move_normals, smooth_fans as core_smooth_fans, write_frames, FrameJob,
    SequenceMesh, Topology,
};
use numpy::{
    PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

use crate::convert::{as_rows, as_rows_mut, index_rows, shape_error};
use crate::errors::{input_error, invalid};
use crate::rig::PyRig;

fn offsets(name: &str, a: &PyReadonlyArray1<'_, i64>) -> PyResult<Vec<usize>> {
    a.as_array()
        .iter()
        .map(|&o| usize::try_from(o).map_err(|_| invalid(format!("{name}: {o} is negative"))))
        .collect()
}

/// The static parts of an OBJ or PLY sequence (topology, UVs, groups, materials).
#[pyclass(name = "SequenceWriter", module = "fracref._core", frozen)]
pub struct PySequenceWriter {
    inner: SequenceMesh,
}

#[pymethods]
impl PySequenceWriter {
    /// `format` "obj" or "ply"; `offsets` / `face_offsets` (P + 1,) int64; `faces` (m, 3)
    /// int64 local to their fragment; `face_kind` (m,) uint8; for OBJ `corner_uv` (m, 3, 2)
    /// float64 and `names` (P group names).
    #[new]
    #[pyo3(signature = (format, offsets, face_offsets, faces, face_kind, corner_uv=None, names=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        format: &str,
        offsets: PyReadonlyArray1<'_, i64>,
        face_offsets: PyReadonlyArray1<'_, i64>,
        faces: PyReadonlyArray2<'_, i64>,
        face_kind: PyReadonlyArray1<'_, u8>,
        corner_uv: Option<PyReadonlyArray3<'_, f64>>,
        names: Option<Vec<String>>,
    ) -> PyResult<Self> {
        let off = self::offsets("offsets", &offsets)?;
        let foff = self::offsets("face_offsets", &face_offsets)?;
        let faces = index_rows::<3>("faces", &faces)?;
        let kind: Vec<u8> = face_kind.as_array().iter().copied().collect();
        let topo = Topology {
            offsets: &off,
            face_offsets: &foff,
            faces: &faces,
            face_kind: &kind,
        };
        let inner = match format {
            "obj" => {
                let uv = corner_uv.ok_or_else(|| invalid("obj needs corner_uv"))?;
                if uv.shape()[1..] != [3, 2] {
                    return Err(invalid(format!(
                        "corner_uv: expected shape (m, 3, 2), got {:?}",
                        uv.shape()
                    )));
                }
                let flat = uv
                    .as_slice()
                    .map_err(|_| invalid("corner_uv: not C-contiguous"))?;
                let uv: Vec<[[f64; 2]; 3]> = flat
                    .chunks_exact(6)
                    .map(|c| [[c[0], c[1]], [c[2], c[3]], [c[4], c[5]]])
                    .collect();
                let names = names.ok_or_else(|| invalid("obj needs names"))?;
                py.detach(|| SequenceMesh::obj(topo, &uv, &names))
            }
            "ply" => py.detach(|| SequenceMesh::ply(topo)),
            other => return Err(invalid(format!("format {other:?}: use obj or ply"))),
        }
        .map_err(input_error)?;
        Ok(PySequenceWriter { inner })
    }

    /// Write frames: `frames` (k, N, 3) float64 node positions at `times` (k,), evaluated by
    /// `rig` and written to `folder/files[j]` with comment `headers[j]`, in parallel over
    /// frames. Returns the bytes written per file.
    #[allow(clippy::too_many_arguments)]
    fn write(
        &self,
        py: Python<'_>,
        rig: &Bound<'_, PyRig>,
        frames: PyReadonlyArray3<'_, f64>,
        times: PyReadonlyArray1<'_, f64>,
        folder: PathBuf,
        files: Vec<String>,
        headers: Vec<String>,
    ) -> PyResult<Vec<u64>> {
        let rig = &rig.get().inner;
        let shape = frames.shape().to_vec();
        let k = shape[0];
        if shape[2] != 3
            || shape[1] != rig.node_count
            || times.len() != k
            || files.len() != k
            || headers.len() != k
        {
            return Err(invalid(format!(
                "frames {:?}, {} times, {} files, {} headers: expected ({k}, {}, 3) and {k} of each",
                shape,
                times.len(),
                files.len(),
                headers.len(),
                rig.node_count
            )));
        }
        if rig.len() != self.inner.vertex_count() {
            return Err(invalid(format!(
                "the rig binds {} vertices but the fragments have {}",
                rig.len(),
                self.inner.vertex_count()
            )));
        }
        let flat = frames
            .as_slice()
            .map_err(|_| invalid("frames: not C-contiguous"))?;
        let nodes: Vec<[f64; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let times: Vec<f64> = times.as_array().iter().copied().collect();
        let jobs: Vec<FrameJob> = files
            .into_iter()
            .zip(headers)
            .map(|(file, header)| FrameJob { file, header })
            .collect();
        let n = rig.node_count;
        let mesh = &self.inner;
        py.detach(|| {
            write_frames(mesh, &folder, &jobs, |j, out| {
                rig.evaluate_with(&nodes[j * n..(j + 1) * n], times[j], out, |x| {
                    x.map(|c| c as f32)
                })
            })
        })
        .map_err(input_error)
    }

    /// Write one file `folder/file` from given positions (n, 3) float64 (e.g. the rest pose),
    /// with comment `header`. Returns the bytes written.
    fn write_positions(
        &self,
        py: Python<'_>,
        positions: PyReadonlyArray2<'_, f64>,
        folder: PathBuf,
        file: String,
        header: String,
    ) -> PyResult<u64> {
        let p = positions.as_array();
        if p.ncols() != 3 || p.nrows() != self.inner.vertex_count() {
            return Err(invalid(format!(
                "positions: expected shape ({}, 3), got {:?}",
                self.inner.vertex_count(),
                p.shape()
            )));
        }
        let rows: Vec<[f32; 3]> = p
            .rows()
            .into_iter()
            .map(|r| [r[0] as f32, r[1] as f32, r[2] as f32])
            .collect();
        let jobs = [FrameJob { file, header }];
        let mesh = &self.inner;
        py.detach(|| {
            write_frames(mesh, &folder, &jobs, |_, out| {
                out.copy_from_slice(&rows);
                Ok::<(), String>(())
            })
        })
        .map(|b| b[0])
        .map_err(input_error)
    }

    /// Number of vertices per frame.
    fn __len__(&self) -> usize {
        self.inner.vertex_count()
    }
}

fn rows<'a, T: numpy::Element, const K: usize>(
    name: &str,
    a: &'a PyReadonlyArray2<'_, T>,
) -> PyResult<&'a [[T; K]]> {
    let shape = a.shape();
    if shape[1] != K {
        return Err(shape_error(name, &format!("(n, {K})"), shape));
    }
    let flat = a
        .as_slice()
        .map_err(|_| invalid(format!("{name}: not C-contiguous")))?;
    Ok(as_rows(flat))
}

fn flat<'a, T: numpy::Element>(name: &str, a: &'a PyReadonlyArray1<'_, T>) -> PyResult<&'a [T]> {
    a.as_slice()
        .map_err(|_| invalid(format!("{name}: not contiguous")))
}

/// The arrays of a `fracref.export.normals.NormalMotion`, read from its attributes: `quads`
/// (Q, 4) int64 node quadruples; `before`, `after` (k,) int64 the quadruple of each value
/// before and after its `switch` (k,) float64 time; `m_before`, `m_after` (k, 3) float64 the
/// rest normals through those quadruples' rest edges.
#[derive(FromPyObject)]
struct Motion<'py> {
    quads: PyReadonlyArray2<'py, i64>,
    before: PyReadonlyArray1<'py, i64>,
    after: PyReadonlyArray1<'py, i64>,
    m_before: PyReadonlyArray2<'py, f64>,
    m_after: PyReadonlyArray2<'py, f64>,
    switch: PyReadonlyArray1<'py, f64>,
}

/// Normals moved by the rig into `out` (k, 3) float32: see `fracref_core::export::move_normals`.
#[pyfunction]
fn move_normals(
    py: Python<'_>,
    frame: PyReadonlyArray2<'_, f64>,
    motion: Motion<'_>,
    time: f64,
    out: &Bound<'_, numpy::PyArray2<f32>>,
) -> PyResult<()> {
    let m = &motion;
    let (frame, quads) = (
        rows::<f64, 3>("frame", &frame)?,
        rows::<i64, 4>("motion.quads", &m.quads)?,
    );
    let (qb, qa, sw) = (
        flat("motion.before", &m.before)?,
        flat("motion.after", &m.after)?,
        flat("motion.switch", &m.switch)?,
    );
    let (mb, ma) = (
        rows::<f64, 3>("motion.m_before", &m.m_before)?,
        rows::<f64, 3>("motion.m_after", &m.m_after)?,
    );
    let mut guard = out.readwrite();
    let o = guard
        .as_slice_mut()
        .map_err(|_| invalid("out: not C-contiguous"))?;
    if o.len() % 3 != 0 {
        return Err(invalid("out: expected shape (k, 3)"));
    }
    let o = as_rows_mut(o);
    py.detach(|| core_move_normals(frame, quads, qb, qa, mb, ma, sw, time, o))
        .map_err(input_error)
}

/// The smooth fan of every face corner, (3m,) uint32: see
/// `fracref_core::export::smooth_fans`. `faces` (m, 3) uint32 (global vertex ids), `kind`
/// (m,) uint8, `unit_normals` (m, 3) float64.
#[pyfunction]
fn smooth_fans<'py>(
    py: Python<'py>,
    faces: PyReadonlyArray2<'py, u32>,
    kind: PyReadonlyArray1<'py, u8>,
    unit_normals: PyReadonlyArray2<'py, f64>,
    cos_crease: f64,
) -> PyResult<Bound<'py, numpy::PyArray1<u32>>> {
    let (f, k, n) = (
        rows::<u32, 3>("faces", &faces)?,
        flat("kind", &kind)?,
        rows::<f64, 3>("unit_normals", &unit_normals)?,
    );
    let fan = py
        .detach(|| core_smooth_fans(f, k, n, cos_crease))
        .map_err(input_error)?;
    Ok(numpy::PyArray1::from_vec(py, fan))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySequenceWriter>()?;
    m.add_function(wrap_pyfunction!(move_normals, m)?)?;
    m.add_function(wrap_pyfunction!(smooth_fans, m)?)?;
    Ok(())
}
