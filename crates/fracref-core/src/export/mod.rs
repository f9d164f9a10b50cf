//! Stage ⑦ in Rust: per-frame OBJ and PLY sequences, formatted and written in parallel over
//! frames.
//!
//! A [`SequenceMesh`] holds what does not change between frames (topology, texture
//! coordinates, groups and materials), formatted once; [`write_frames`] then evaluates each
//! frame's positions, formats only its vertex block and writes the file, one frame per task.
//!
//! The layouts are those of `fracref.export.files`:
//! - **OBJ**: `# header`, `mtllib fracref.mtl`, then per fragment its `v` lines (positions as
//!   the shortest decimal that reads back as the same `f32`), its `vt` lines (one per face
//!   corner), `g NAME`, and its faces `f v/vt …` under `usemtl exterior` / `usemtl fracture`.
//! - **PLY**: binary little-endian; `float x y z` per vertex; per face `uchar 3`, three `int`
//!   vertex ids, `int fragment`, `uchar material` (0 exterior, 1 fracture).

use std::io::Write as _;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

mod normals;
pub use normals::{move_normals, smooth_fans};

/// Names of the face kind codes, as in the MTL file and the PLY header comments.
pub const MATERIALS: [&str; 2] = ["exterior", "fracture"];

/// What can go wrong building or writing a sequence.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The arrays describing the fragments do not fit together.
    #[error("{0}")]
    Shape(String),
    /// A file could not be written.
    #[error("{path}: could not write the frame ({source})")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Evaluating a frame's positions failed.
    #[error("{0}")]
    Frame(String),
}

/// Sequence file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Wavefront OBJ text, a group per fragment.
    Obj,
    /// Binary little-endian PLY with per-face `fragment` and `material`.
    Ply,
}

/// The fragments of one object, as the static parts of its sequence files.
#[derive(Debug, Clone)]
pub struct SequenceMesh {
    format: Format,
    /// Vertex runs: fragment `i` owns positions `offsets[i]..offsets[i + 1]`.
    offsets: Vec<usize>,
    /// OBJ: per fragment, the text after its `v` lines. PLY: one block of face records.
    statics: Vec<Vec<u8>>,
    faces: usize,
}

/// The fragments' topology, in the layout the constructors take.
#[derive(Debug, Clone, Copy)]
pub struct Topology<'a> {
    /// `P + 1` rising vertex offsets (fragment `i` owns vertices `offsets[i]..offsets[i + 1]`).
    pub offsets: &'a [usize],
    /// `P + 1` rising face offsets into `faces`.
    pub face_offsets: &'a [usize],
    /// Triangles, vertex ids local to their fragment.
    pub faces: &'a [[u32; 3]],
    /// Per face: 0 exterior, 1 fracture.
    pub face_kind: &'a [u8],
}

impl Topology<'_> {
    fn check(&self) -> Result<(), ExportError> {
        let shape = |m: String| Err(ExportError::Shape(m));
        if self.offsets.len() != self.face_offsets.len() || self.offsets.is_empty() {
            return shape(format!(
                "{} vertex offsets but {} face offsets; give P + 1 of each",
                self.offsets.len(),
                self.face_offsets.len()
            ));
        }
        for o in [self.offsets, self.face_offsets] {
            if o[0] != 0 || o.windows(2).any(|w| w[0] > w[1]) {
                return shape("offsets must rise from 0".into());
            }
        }
        if *self.face_offsets.last().unwrap() != self.faces.len()
            || self.face_kind.len() != self.faces.len()
        {
            return shape(format!(
                "{} faces, {} face kinds, face offsets ending at {}; they must agree",
                self.faces.len(),
                self.face_kind.len(),
                self.face_offsets.last().unwrap()
            ));
        }
        for p in 0..self.offsets.len() - 1 {
            let n = self.offsets[p + 1] - self.offsets[p];
            for (j, f) in self.faces[self.face_offsets[p]..self.face_offsets[p + 1]]
                .iter()
                .enumerate()
            {
                if f.iter().any(|&v| v as usize >= n) {
                    return shape(format!(
                        "fragment {p} face {j} {f:?} names a vertex outside 0..{n}"
                    ));
                }
            }
            if let Some(k) = self.face_kind[self.face_offsets[p]..self.face_offsets[p + 1]]
                .iter()
                .find(|&&k| k > 1)
            {
                return shape(format!(
                    "fragment {p} has face kind {k}; use 0 (exterior) or 1 (fracture)"
                ));
            }
        }
        Ok(())
    }

    fn fragments(&self) -> usize {
        self.offsets.len() - 1
    }
}

impl SequenceMesh {
    /// OBJ: `names[i]` is fragment `i`'s group; `corner_uv` one `[[u, v]; 3]` per face (the
    /// `vt` lines).
    pub fn obj(
        topo: Topology<'_>,
        corner_uv: &[[[f64; 2]; 3]],
        names: &[String],
    ) -> Result<Self, ExportError> {
        topo.check()?;
        if corner_uv.len() != topo.faces.len() || names.len() != topo.fragments() {
            return Err(ExportError::Shape(format!(
                "{} corner UV rows for {} faces and {} names for {} fragments; they must agree",
                corner_uv.len(),
                topo.faces.len(),
                names.len(),
                topo.fragments()
            )));
        }
        let statics = (0..topo.fragments())
            .into_par_iter()
            .map(|p| {
                let (v_base, t_base) = (topo.offsets[p] + 1, 3 * topo.face_offsets[p] + 1);
                let range = topo.face_offsets[p]..topo.face_offsets[p + 1];
                let mut out = Vec::with_capacity(range.len() * 80);
                for uv in &corner_uv[range.clone()] {
                    for c in uv {
                        out.extend_from_slice(b"vt ");
                        push_f32(&mut out, c[0] as f32);
                        out.push(b' ');
                        push_f32(&mut out, c[1] as f32);
                        out.push(b'\n');
                    }
                }
                out.extend_from_slice(b"g ");
                out.extend_from_slice(names[p].as_bytes());
                out.push(b'\n');
                for (code, mat) in MATERIALS.iter().enumerate() {
                    let mut first = true;
                    for j in range.clone() {
                        if topo.face_kind[j] as usize != code {
                            continue;
                        }
                        if first {
                            out.extend_from_slice(b"usemtl ");
                            out.extend_from_slice(mat.as_bytes());
                            out.push(b'\n');
                            first = false;
                        }
                        out.push(b'f');
                        for (c, &v) in topo.faces[j].iter().enumerate() {
                            out.push(b' ');
                            push_usize(&mut out, v as usize + v_base);
                            out.push(b'/');
                            push_usize(&mut out, 3 * j + c + t_base);
                        }
                        out.push(b'\n');
                    }
                }
                out
            })
            .collect();
        Ok(SequenceMesh {
            format: Format::Obj,
            offsets: topo.offsets.to_vec(),
            statics,
            faces: topo.faces.len(),
        })
    }

    /// PLY: the face records (global vertex ids, fragment, material) formatted once.
    pub fn ply(topo: Topology<'_>) -> Result<Self, ExportError> {
        topo.check()?;
        let mut rec = Vec::with_capacity(topo.faces.len() * 18);
        for p in 0..topo.fragments() {
            let base = topo.offsets[p] as u64;
            for j in topo.face_offsets[p]..topo.face_offsets[p + 1] {
                rec.push(3u8);
                for &v in &topo.faces[j] {
                    let id = i32::try_from(base + v as u64).map_err(|_| {
                        ExportError::Shape("more than 2^31 vertices do not fit a PLY int".into())
                    })?;
                    rec.extend_from_slice(&id.to_le_bytes());
                }
                rec.extend_from_slice(&(p as i32).to_le_bytes());
                rec.push(topo.face_kind[j]);
            }
        }
        Ok(SequenceMesh {
            format: Format::Ply,
            offsets: topo.offsets.to_vec(),
            statics: vec![rec],
            faces: topo.faces.len(),
        })
    }

    /// The format.
    pub fn format(&self) -> Format {
        self.format
    }

    /// Number of vertices a frame has.
    pub fn vertex_count(&self) -> usize {
        *self.offsets.last().unwrap_or(&0)
    }

    /// Append one frame's file to `out`: `header` goes in a comment, `positions` has
    /// [`SequenceMesh::vertex_count`] rows.
    pub fn frame(&self, out: &mut Vec<u8>, header: &str, positions: &[[f32; 3]]) {
        assert_eq!(
            positions.len(),
            self.vertex_count(),
            "one position per vertex"
        );
        match self.format {
            Format::Obj => {
                out.extend_from_slice(b"# ");
                out.extend_from_slice(header.as_bytes());
                out.extend_from_slice(b"\nmtllib fracref.mtl\n");
                for (p, block) in self.statics.iter().enumerate() {
                    for x in &positions[self.offsets[p]..self.offsets[p + 1]] {
                        out.extend_from_slice(b"v ");
                        push_f32(out, x[0]);
                        out.push(b' ');
                        push_f32(out, x[1]);
                        out.push(b' ');
                        push_f32(out, x[2]);
                        out.push(b'\n');
                    }
                    out.extend_from_slice(block);
                }
            }
            Format::Ply => {
                let _ = write!(
                    out,
                    "ply\nformat binary_little_endian 1.0\ncomment {header}\ncomment material 0 exterior\n\
                     comment material 1 fracture\nelement vertex {}\nproperty float x\nproperty float y\n\
                     property float z\nelement face {}\nproperty list uchar int vertex_indices\n\
                     property int fragment\nproperty uchar material\nend_header\n",
                    positions.len(),
                    self.faces
                );
                out.reserve(12 * positions.len() + self.statics[0].len());
                for x in positions {
                    for c in x {
                        out.extend_from_slice(&c.to_le_bytes());
                    }
                }
                out.extend_from_slice(&self.statics[0]);
            }
        }
    }

    /// A good first capacity for one frame's buffer.
    fn frame_capacity(&self) -> usize {
        let statics: usize = self.statics.iter().map(Vec::len).sum();
        statics + self.vertex_count() * if self.format == Format::Obj { 36 } else { 12 } + 1024
    }
}

/// One file of a sequence.
#[derive(Debug, Clone)]
pub struct FrameJob {
    /// File name inside the folder.
    pub file: String,
    /// The comment at the top of the file.
    pub header: String,
}

/// Write `jobs` into `folder`, in parallel over frames: for job `j`, `positions(j, buf)` fills
/// the frame's positions, which are formatted and written to `folder/jobs[j].file`. Returns
/// the bytes written per file, in job order. The output does not depend on the thread count.
pub fn write_frames<E: std::fmt::Display>(
    mesh: &SequenceMesh,
    folder: &Path,
    jobs: &[FrameJob],
    positions: impl Fn(usize, &mut [[f32; 3]]) -> Result<(), E> + Sync,
) -> Result<Vec<u64>, ExportError> {
    jobs.par_iter()
        .enumerate()
        .map(|(j, job)| {
            let mut pos = vec![[0.0f32; 3]; mesh.vertex_count()];
            positions(j, &mut pos).map_err(|e| ExportError::Frame(e.to_string()))?;
            let mut buf = Vec::with_capacity(mesh.frame_capacity());
            mesh.frame(&mut buf, &job.header, &pos);
            let path = folder.join(&job.file);
            std::fs::write(&path, &buf).map_err(|source| ExportError::Io { path, source })?;
            Ok(buf.len() as u64)
        })
        .collect()
}

/// Append the shortest decimal that reads back as `x` (`f32`), by Ryū; `nan`/`inf` never
/// occur in a valid frame but are spelled as OBJ readers expect (`nan`, `inf`, `-inf`).
pub fn push_f32(out: &mut Vec<u8>, x: f32) {
    if x == 0.0 {
        out.push(b'0');
    } else if x.is_nan() {
        out.extend_from_slice(b"nan");
    } else if x.is_infinite() {
        out.extend_from_slice(if x > 0.0 { b"inf" } else { b"-inf" });
    } else {
        let mut buf = ryu::Buffer::new();
        let text = buf.format_finite(x).as_bytes();
        // "2.0" → "2": shorter, and the same number.
        out.extend_from_slice(text.strip_suffix(b".0").unwrap_or(text));
    }
}

/// Append the decimal digits of `v`.
pub fn push_usize(out: &mut Vec<u8>, mut v: usize) {
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    loop {
        i -= 1;
        digits[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    out.extend_from_slice(&digits[i..]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_read_back_exactly() {
        for x in [
            1.0f32,
            -0.5,
            0.1,
            1.0 / 3.0,
            123456.78,
            1e-7,
            -3.5e12,
            f32::MIN_POSITIVE,
        ] {
            let mut s = Vec::new();
            push_f32(&mut s, x);
            let text = std::str::from_utf8(&s).unwrap();
            assert_eq!(text.parse::<f32>().unwrap(), x, "{text}");
        }
        let mut s = Vec::new();
        push_usize(&mut s, 0);
        push_usize(&mut s, 907);
        assert_eq!(s, b"0907");
    }
}
