//! Stages ⑤ and ⑥: bind every output vertex to the low-res tets, then evaluate frames
//! (`DESIGN.md` §2.4; Chen et al. 2014, §6: "the closest point that belongs to the same
//! partition").
//!
//! A vertex `v` of piece `p` at material position `x` is bound twice:
//! - **before** its switch time, to the tet *containing* `x` whatever its piece (for `x` outside
//!   every tet, the closest tet, extrapolated), so the object deforms as one embedded body;
//! - **after** it, to the closest tet of piece `p` (extrapolated when `x` is outside it).
//!
//! Its **switch time** is
//! - `+∞` (never) when the before tet already belongs to `p` (then `after == before`);
//! - for any other vertex whose before tet belongs to another piece `q`, the time `p` and `q`
//!   part near `x`: the separation time of the `p`–`q` crack face nearest to `x` when no crack
//!   face bounding `p` or `q` is nearer; otherwise (`p` and `q` touch only along an edge or a
//!   corner there, as around a junction) the earliest separation time of the faces bounding `p`
//!   or `q` nearest to `x` (within 1e-9 × the mesh diagonal); `−∞` (always after) when no crack
//!   face bounds `p` or `q` (a disconnected tet mesh);
//! - for a crack vertex (it lies on a refined-crack face), the separation time of the low-res
//!   crack face that refined face descends from; when that face does not lie between `p` and
//!   `q` (near a junction), the earlier of it and the `p`–`q` parting time above, so the vertex
//!   never follows a third piece after it parted from `p`.
//!
//! "Containing" and "closest" are one query: the tet with the smallest `(distance, index)`,
//! where the distance is 0 for a point inside (barycentric coordinates ≥ −1e-10) and the exact
//! Euclidean distance to the tet otherwise. It depends only on `x`, so the two copies of a crack
//! vertex (same position, one in each fragment) get the same before tet and coincide exactly
//! until their face separates.

mod geometry;

pub use geometry::{barycentric, tet_distance, triangle_distance, INSIDE_TOLERANCE};

use rayon::prelude::*;
use thiserror::Error;

use crate::check::length_mismatch;
use crate::lowres::LowresAnimation;
use crate::mesh::bvh::{Aabb, Bvh, CLOSEST_LEAF};
use crate::mesh::Vec3;

/// Why binding, evaluating or rebuilding a rig failed; each message says how to fix the input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RigError {
    /// The low-res mesh has no tets.
    #[error("the low-res mesh has no tets; bind to an animation with at least one tet")]
    NoTets,
    /// A tet refers to a node that does not exist.
    #[error("tets[{tet}] refers to node {node} but there are {nodes} nodes; fix the tet mesh")]
    TetNode {
        /// The tet.
        tet: usize,
        /// The node it names.
        node: u32,
        /// Number of nodes.
        nodes: usize,
    },
    /// A tet has zero (or non-finite) volume, so barycentric coordinates do not exist.
    #[error("tets[{tet}] is degenerate (zero volume); validate the low-res animation")]
    DegenerateTet {
        /// The tet.
        tet: usize,
    },
    /// Two per-element arrays disagree in length.
    #[error("{what} has {got} entries, expected {expected}")]
    Length {
        /// Which array.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length it must have.
        expected: usize,
    },
    /// A vertex position is NaN or infinite.
    #[error("vertex {vertex} has a non-finite position; fix the fragments")]
    NonFinite {
        /// The vertex.
        vertex: usize,
    },
    /// A vertex names a piece that has no tet.
    #[error("vertex {vertex} belongs to piece {piece}, which has no low-res tet (there are {pieces} pieces); the fragments and the crack disagree")]
    EmptyPiece {
        /// The vertex.
        vertex: usize,
        /// Its piece.
        piece: u32,
        /// Number of pieces.
        pieces: usize,
    },
    /// A vertex names a low-res crack face that does not exist.
    #[error("vertex {vertex} corresponds to low-res crack face {face} but the crack has {faces} faces; the fragments, the refined crack and the crack disagree")]
    CrackFace {
        /// The vertex.
        vertex: usize,
        /// The face it names.
        face: u32,
        /// Number of low-res crack faces.
        faces: usize,
    },
    /// A weight row names a node that does not exist (a rig rebuilt from arrays).
    #[error("rig row {row} refers to node {node} but the animation has {nodes} nodes; re-bind for this animation")]
    WeightNode {
        /// The row (output vertex).
        row: usize,
        /// The node it names.
        node: u32,
        /// Number of nodes.
        nodes: usize,
    },
}

/// The low-res tet mesh binding works in: rest positions, tets and the piece of every tet.
#[derive(Debug, Clone, Copy)]
pub struct Embedding<'a> {
    /// #N × 3 material-space node positions.
    pub rest_positions: &'a [Vec3],
    /// #M × 4 tets, positively oriented.
    pub tets: &'a [[u32; 4]],
    /// #M piece of each tet.
    pub tet_piece: &'a [u32],
}

/// The low-res crack faces binding needs (rows of [`crate::lowres::Crack`]).
#[derive(Debug, Clone, Copy)]
pub struct CrackFaces<'a> {
    /// #V × 3 crack vertex positions.
    pub vertices: &'a [Vec3],
    /// #K × 3 triangles.
    pub faces: &'a [[u32; 3]],
    /// #K × 2 pieces on the two sides.
    pub face_pieces: &'a [[u32; 2]],
    /// #K separation times.
    pub face_times: &'a [f64],
}

impl<'a> CrackFaces<'a> {
    /// The faces of an extracted crack.
    pub fn of(crack: &'a crate::lowres::Crack) -> Self {
        CrackFaces {
            vertices: &crack.vertices,
            faces: &crack.faces,
            face_pieces: &crack.face_pieces,
            face_times: &crack.face_times,
        }
    }
}

/// The output vertices to bind: positions, pieces and crack correspondence.
#[derive(Debug, Clone, Copy)]
pub struct BindPoints<'a> {
    /// #n × 3 material-space positions (all fragments, concatenated).
    pub positions: &'a [Vec3],
    /// #n piece of the fragment each vertex belongs to.
    pub piece: &'a [u32],
    /// #n the low-res crack face a crack vertex corresponds to, `None` for exterior vertices.
    pub crack_face: &'a [Option<u32>],
}

/// One side of a rig: per output vertex, a tet and its 4 nodes and barycentric weights
/// (an ELL sparse matrix #n × #N with 4 entries per row).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Weights {
    /// #n the tet each vertex follows.
    pub tet: Vec<u32>,
    /// #n × 4 the nodes of that tet.
    pub nodes: Vec<[u32; 4]>,
    /// #n × 4 barycentric weights (summing to 1; negative when extrapolating).
    pub weights: Vec<[f64; 4]>,
}

impl Weights {
    #[inline]
    fn apply(&self, i: usize, frame: &[Vec3]) -> Vec3 {
        let n = self.nodes[i];
        let w = self.weights[i];
        let mut out = [0.0; 3];
        for k in 0..4 {
            let x = frame[n[k] as usize];
            out[0] += w[k] * x[0];
            out[1] += w[k] * x[1];
            out[2] += w[k] * x[2];
        }
        out
    }
}

/// The binding of every output vertex: position at time `t` in a frame is
/// `before · frame` when `t < switch_time`, else `after · frame`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rig {
    /// Number of low-res nodes the weights refer to (`N`).
    pub node_count: usize,
    /// Weights before the switch (the containing tet, whatever its piece).
    pub before: Weights,
    /// Weights after the switch (the closest tet of the vertex's own piece).
    pub after: Weights,
    /// #n switch time per vertex in seconds; `+∞` never, `−∞` always after.
    pub switch_time: Vec<f64>,
}

/// Rows evaluated per rayon task: large enough to amortise scheduling, small enough to balance.
const CHUNK: usize = 4096;

impl Rig {
    /// Number of output vertices.
    pub fn len(&self) -> usize {
        self.switch_time.len()
    }

    /// Whether the rig binds no vertex.
    pub fn is_empty(&self) -> bool {
        self.switch_time.is_empty()
    }

    /// Check that every array has one row per vertex and every node exists.
    pub fn validate(&self) -> Result<(), RigError> {
        let n = self.switch_time.len();
        for (what, got) in [
            ("before.tet", self.before.tet.len()),
            ("before.nodes", self.before.nodes.len()),
            ("before.weights", self.before.weights.len()),
            ("after.tet", self.after.tet.len()),
            ("after.nodes", self.after.nodes.len()),
            ("after.weights", self.after.weights.len()),
        ] {
            if got != n {
                return Err(RigError::Length {
                    what,
                    got,
                    expected: n,
                });
            }
        }
        for side in [&self.before, &self.after] {
            for (row, nodes) in side.nodes.iter().enumerate() {
                if let Some(&node) = nodes.iter().find(|&&x| x as usize >= self.node_count) {
                    return Err(RigError::WeightNode {
                        row,
                        node,
                        nodes: self.node_count,
                    });
                }
            }
        }
        Ok(())
    }

    /// Stage ⑥: the world position of every vertex at `time` given the node positions `frame`
    /// (#N × 3), written into `out` (#n × 3). Two sparse products and a select, computed row by
    /// row (only the selected product is evaluated), in parallel; each row is independent, so the
    /// result does not depend on the thread count.
    pub fn evaluate_into(
        &self,
        frame: &[Vec3],
        time: f64,
        out: &mut [Vec3],
    ) -> Result<(), RigError> {
        self.evaluate_with(frame, time, out, |x| x)
    }

    /// [`Rig::evaluate_into`] storing each position through `store` (e.g. rounding to `f32`
    /// for export) instead of as `f64`.
    pub fn evaluate_with<T: Send>(
        &self,
        frame: &[Vec3],
        time: f64,
        out: &mut [T],
        store: impl Fn(Vec3) -> T + Sync,
    ) -> Result<(), RigError> {
        if frame.len() != self.node_count {
            return Err(RigError::Length {
                what: "frame",
                got: frame.len(),
                expected: self.node_count,
            });
        }
        if out.len() != self.len() {
            return Err(RigError::Length {
                what: "out",
                got: out.len(),
                expected: self.len(),
            });
        }
        out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, rows)| {
            let start = c * CHUNK;
            for (k, x) in rows.iter_mut().enumerate() {
                let i = start + k;
                *x = store(if time < self.switch_time[i] {
                    self.before.apply(i, frame)
                } else {
                    self.after.apply(i, frame)
                });
            }
        });
        Ok(())
    }

    /// [`Rig::evaluate_into`] into a new vector.
    pub fn evaluate(&self, frame: &[Vec3], time: f64) -> Result<Vec<Vec3>, RigError> {
        let mut out = vec![[0.0; 3]; self.len()];
        self.evaluate_into(frame, time, &mut out)?;
        Ok(out)
    }

    /// Evaluate every frame of `anim` in order, streaming: `f(frame index, time, positions)`
    /// sees one frame at a time in a buffer reused across frames.
    pub fn for_each_frame(
        &self,
        anim: &LowresAnimation,
        mut f: impl FnMut(usize, f64, &[Vec3]),
    ) -> Result<(), RigError> {
        let n = anim.rest_positions.len();
        let mut out = vec![[0.0; 3]; self.len()];
        for (k, &t) in anim.times.iter().enumerate() {
            let frame = anim
                .frames
                .get(k * n..(k + 1) * n)
                .ok_or(RigError::Length {
                    what: "frames",
                    got: anim.frames.len(),
                    expected: anim.times.len() * n,
                })?;
            self.evaluate_into(frame, t, &mut out)?;
            f(k, t, &out);
        }
        Ok(())
    }
}

/// The bounding box `[min, max]` of each run `points[offsets[i]..offsets[i + 1]]` (the
/// `extent` of each exported fragment); `[0, 0]` for an empty run. Parallel over runs.
pub fn run_bounds(points: &[[f32; 3]], offsets: &[usize]) -> Vec<[[f32; 3]; 2]> {
    offsets
        .par_windows(2)
        .map(|w| {
            let run = &points[w[0]..w[1]];
            let Some(first) = run.first() else {
                return [[0.0; 3]; 2];
            };
            run.iter().fold([*first, *first], |[lo, hi], p| {
                [
                    [lo[0].min(p[0]), lo[1].min(p[1]), lo[2].min(p[2])],
                    [hi[0].max(p[0]), hi[1].max(p[1]), hi[2].max(p[2])],
                ]
            })
        })
        .collect()
}

/// When piece `p` parts, near `x`, from the piece `q` of the tet `x` follows before its switch
/// (see the module documentation): the separation time of the nearest `p`–`q` crack face if no
/// face bounding `p` or `q` is nearer (by more than `tolerance`), else — `p` and `q` only touch
/// along an edge or a corner near `x`, as around a junction — the earliest separation time of
/// the faces bounding `p` or `q` at that nearest distance. `−∞` when no face bounds `p` or `q`.
#[allow(clippy::too_many_arguments)]
fn parting_time(
    tree: &Bvh,
    corners: &[[Vec3; 3]],
    crack: CrackFaces<'_>,
    x: Vec3,
    p: u32,
    q: u32,
    tolerance: f64,
) -> f64 {
    let dist = |k: u32, accept: &dyn Fn([u32; 2]) -> bool| {
        if accept(crack.face_pieces[k as usize]) {
            let c = corners[k as usize];
            triangle_distance(x, c[0], c[1], c[2])
        } else {
            f64::INFINITY
        }
    };
    // The face with the smallest (distance, index) and its distance. Squaring keeps the order
    // of distances (it is strictly increasing on them), and the winner's distance is recomputed.
    let closest = |accept: &dyn Fn([u32; 2]) -> bool| {
        tree.closest(x, |k| {
            let d = dist(k, accept);
            d * d
        })
        .map(|(k, _)| (k, dist(k, accept)))
        .filter(|&(_, d)| d.is_finite())
    };
    let between = |[a, b]: [u32; 2]| (a == p && b == q) || (a == q && b == p);
    let bounding = |[a, b]: [u32; 2]| a != b && (a == p || b == p || a == q || b == q);
    let Some((_, near)) = closest(&bounding) else {
        return f64::NEG_INFINITY;
    };
    if let Some((k, d)) = closest(&between) {
        if d <= near + tolerance {
            return crack.face_times[k as usize];
        }
    }
    let mut earliest = f64::INFINITY;
    let mut cand = Vec::new();
    tree.query_near(x, near + tolerance, &mut cand);
    for k in cand {
        if dist(k, &bounding) <= near + tolerance {
            earliest = earliest.min(crack.face_times[k as usize]);
        }
    }
    earliest
}

/// The closest tet of a tree (smallest `(distance, index)`), with its barycentric coordinates.
fn nearest_tet(
    bvh: &Bvh,
    ids: &[u32],
    corners: &[[Vec3; 4]],
    bary: impl Fn(u32, Vec3) -> [f64; 4],
    x: Vec3,
) -> (u32, [f64; 4]) {
    let (local, _) = bvh
        .closest(x, |i| {
            let t = ids[i as usize];
            let d = tet_distance(corners[t as usize], bary(t, x), x);
            d * d
        })
        .expect("a tree over a non-empty piece");
    let t = ids[local as usize];
    (t, bary(t, x))
}

/// The box of a tet, grown by 1e-8 of its diagonal: a point within `INSIDE_TOLERANCE` (in
/// barycentric terms) outside the tet counts as inside it (distance 0), so its box must
/// contain the point too, or the tree could prune it.
fn tet_box(c: &[Vec3; 4]) -> Aabb {
    let b = Aabb::of(c);
    b.inflated(1e-8 * crate::mesh::vec3::distance(b.lo, b.hi))
}

/// Stage ⑤: bind `points` to the low-res `mesh` (see the module documentation for the rules).
///
/// Deterministic and independent of the thread count: every vertex is bound by a pure function
/// of its position, piece and crack face.
pub fn bind(
    mesh: Embedding<'_>,
    crack: CrackFaces<'_>,
    points: BindPoints<'_>,
) -> Result<Rig, RigError> {
    let m = mesh.tets.len();
    let n = points.positions.len();
    if m == 0 {
        return Err(RigError::NoTets);
    }
    if let Some((what, got, expected)) = length_mismatch([
        ("tet_piece", mesh.tet_piece.len(), m),
        ("piece", points.piece.len(), n),
        ("crack_face", points.crack_face.len(), n),
        (
            "crack face_pieces",
            crack.face_pieces.len(),
            crack.faces.len(),
        ),
        (
            "crack face_times",
            crack.face_times.len(),
            crack.faces.len(),
        ),
    ]) {
        return Err(RigError::Length {
            what,
            got,
            expected,
        });
    }
    let nodes = mesh.rest_positions.len();
    let mut corners = Vec::with_capacity(m);
    for (tet, t) in mesh.tets.iter().enumerate() {
        if let Some(&node) = t.iter().find(|&&v| v as usize >= nodes) {
            return Err(RigError::TetNode { tet, node, nodes });
        }
        let c = t.map(|v| mesh.rest_positions[v as usize]);
        if barycentric(c, c[0]).is_none() {
            return Err(RigError::DegenerateTet { tet });
        }
        corners.push(c);
    }
    if let Some(&v) = crack
        .faces
        .iter()
        .flatten()
        .find(|&&v| v as usize >= crack.vertices.len())
    {
        return Err(RigError::Length {
            what: "crack vertices (a face refers beyond them)",
            got: crack.vertices.len(),
            expected: v as usize + 1,
        });
    }
    let pieces = mesh
        .tet_piece
        .iter()
        .map(|&p| p as usize + 1)
        .max()
        .unwrap_or(0);
    let mut piece_tets: Vec<Vec<u32>> = vec![Vec::new(); pieces];
    for (t, &p) in mesh.tet_piece.iter().enumerate() {
        piece_tets[p as usize].push(t as u32);
    }
    for i in 0..n {
        if points.positions[i].iter().any(|c| !c.is_finite()) {
            return Err(RigError::NonFinite { vertex: i });
        }
        let p = points.piece[i];
        if !matches!(piece_tets.get(p as usize), Some(t) if !t.is_empty()) {
            return Err(RigError::EmptyPiece {
                vertex: i,
                piece: p,
                pieces,
            });
        }
        if let Some(f) = points.crack_face[i] {
            if f as usize >= crack.faces.len() {
                return Err(RigError::CrackFace {
                    vertex: i,
                    face: f,
                    faces: crack.faces.len(),
                });
            }
        }
    }

    let all_ids: Vec<u32> = (0..m as u32).collect();
    let all_boxes: Vec<_> = corners.iter().map(tet_box).collect();
    let all_tree = Bvh::build_with_leaf(&all_boxes, CLOSEST_LEAF);
    let piece_trees: Vec<Bvh> = piece_tets
        .iter()
        .map(|ids| {
            Bvh::build_with_leaf(
                &ids.iter()
                    .map(|&t| all_boxes[t as usize])
                    .collect::<Vec<_>>(),
                CLOSEST_LEAF,
            )
        })
        .collect();
    let face_corners: Vec<[Vec3; 3]> = crack
        .faces
        .iter()
        .map(|f| f.map(|v| crack.vertices[v as usize]))
        .collect();
    let face_tree = Bvh::build_with_leaf(
        &face_corners.iter().map(|c| Aabb::of(c)).collect::<Vec<_>>(),
        CLOSEST_LEAF,
    );
    let bary =
        |t: u32, x: Vec3| barycentric(corners[t as usize], x).expect("checked non-degenerate");
    // Faces this much farther than the nearest still count as nearest (a junction).
    let tolerance = crate::mesh::vec3::bounding_box(mesh.rest_positions)
        .map_or(0.0, |(lo, hi)| 1e-9 * crate::mesh::vec3::distance(lo, hi));

    let rows: Vec<_> = (0..n)
        .into_par_iter()
        .map(|i| {
            let x = points.positions[i];
            let p = points.piece[i];
            let (tb, wb) = nearest_tet(&all_tree, &all_ids, &corners, bary, x);
            let q = mesh.tet_piece[tb as usize];
            if q == p {
                return (tb, wb, tb, wb, f64::INFINITY);
            }
            let ids = &piece_tets[p as usize];
            let (ta, wa) = nearest_tet(&piece_trees[p as usize], ids, &corners, bary, x);
            let between = |[a, b]: [u32; 2]| (a == p && b == q) || (a == q && b == p);
            let parting = || parting_time(&face_tree, &face_corners, crack, x, p, q, tolerance);
            let switch = match points.crack_face[i] {
                Some(f) if between(crack.face_pieces[f as usize]) => crack.face_times[f as usize],
                // A crack vertex near a junction whose before tet is of a third piece: it must
                // also leave that tet when the third piece parts from its own.
                Some(f) => crack.face_times[f as usize].min(parting()),
                None => parting(),
            };
            (tb, wb, ta, wa, switch)
        })
        .collect();

    let mut rig = Rig {
        node_count: nodes,
        ..Default::default()
    };
    for (tb, wb, ta, wa, s) in rows {
        rig.before.tet.push(tb);
        rig.before.nodes.push(mesh.tets[tb as usize]);
        rig.before.weights.push(wb);
        rig.after.tet.push(ta);
        rig.after.nodes.push(mesh.tets[ta as usize]);
        rig.after.weights.push(wa);
        rig.switch_time.push(s);
    }
    Ok(rig)
}
