//! Stage ④: fragment assembly (`DESIGN.md` §5) — cut the exterior surface E with the refined
//! crack network and close every piece.
//!
//! 1. **Corefinement** ([`corefine`]): every E triangle × crack triangle intersection becomes
//!    a segment shared by both meshes; exact `orient3d` signs decide, each intersection point
//!    is keyed by its `(edge, triangle)` pair, each cut triangle is re-triangulated by a
//!    constrained Delaunay triangulation in its plane.
//! 2. **Shells** ([`cells`]): the two sides of every face are glued around each edge by
//!    angle; the classes are the boundaries of the cells the crack cuts E's inside into. The
//!    shell holding E's outer side is the outside (crack parts there are dropped); a crack
//!    component that never reaches E is inside or outside by `mesh::inside` (ray parity).
//! 3. **Labels**: a shell takes the piece of the crack sides it holds (front side of crack
//!    face k: `face_pieces[k][1]`, back: `[0]`); disagreeing sides are a
//!    [`AssembleError::PieceConflict`]; a shell with no crack side takes the piece of the
//!    low-res tet containing it.
//! 4. Fragment p = every shell of piece p, each face oriented away from its cell.
//!
//! **Cracks ending on E.** The open boundary of every sheet between two different pieces lies
//! on the cage, and so do the edges where a sheet meets a slit or another sheet there (around
//! them one wedge lies outside the material: the sides facing it carry different pieces).
//! Where E lies on the cage too (E is the cage itself; a flat side of E on a lattice plane of
//! the tet mesh) such edges touch E instead of crossing it. They are first pushed outward, into
//! their outer wedge, by `options.boundary_extension` × E's diagonal.
//!
//! **Degeneracies.** A crack vertex exactly on an E plane, an E vertex on a crack plane, or
//! edges through edges make the signs zero. Then the whole crack is translated by a tiny
//! deterministic vector (`options.perturbation` × the diagonal of E's box, along fixed generic
//! directions, growing with each attempt) and the cut starts again, up to
//! `options.max_attempts` times; the translation used is returned in
//! [`Fragments::crack_offset`] (and is the crack position the fragments use). Input in
//! general position is cut as it is (zero offset). Only the new points' positions are
//! rounded; when rounding makes a cut triangle inconsistent (two points coinciding, cut
//! segments crossing in its plane) that is detected and handled the same way.

mod cells;
mod corefine;

use thiserror::Error;

use crate::check::length_mismatch;
use crate::mesh::tri::{signed_volume, surface_problems, SurfaceProblem};
use crate::mesh::vec3::{bounding_box, distance, Vec3};
use crate::refine::RefinedCrack;

/// A fast, deterministic hasher for the integer keys of this module (a multiply–rotate mix in
/// the style of FxHash). SipHash's flood resistance buys nothing for mesh ids and costs a
/// third of the run time on large inputs.
#[derive(Default, Clone, Copy)]
pub(crate) struct IdHasher(u64);

impl std::hash::Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut b = [0u8; 8];
            b[..chunk.len()].copy_from_slice(chunk);
            self.write_u64(u64::from_le_bytes(b));
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_u32(&mut self, x: u32) {
        self.write_u64(u64::from(x));
    }
    fn write_usize(&mut self, x: usize) {
        self.write_u64(x as u64);
    }
}

/// A `HashMap` with [`IdHasher`].
pub(crate) type IdMap<K, V> =
    std::collections::HashMap<K, V, std::hash::BuildHasherDefault<IdHasher>>;

/// What an output face is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum FaceKind {
    /// A piece of an E face.
    #[default]
    Exterior = 0,
    /// A piece of a refined-crack face.
    Fracture = 1,
}

/// One closed, oriented, manifold triangle mesh of one piece, in material space.
#[derive(Debug, Clone, Default)]
pub struct Fragment {
    /// The low-res piece.
    pub piece: u32,
    /// #V × 3 positions.
    pub vertices: Vec<Vec3>,
    /// #F × 3 triangles, counter-clockwise seen from outside.
    pub faces: Vec<[u32; 3]>,
    /// #F exterior or fracture.
    pub face_kind: Vec<FaceKind>,
    /// #F the E face (exterior) or refined-crack face (fracture) each face is part of.
    pub face_source: Vec<u32>,
    /// #V a refined-crack face the vertex lies on (one of this fragment's fracture faces
    /// around it), `None` off the crack.
    pub vertex_crack_face: Vec<Option<u32>>,
    /// #F × 3 × 3 barycentric coordinates of each corner in its source E face (NaN on
    /// fracture faces); interpolate E's per-corner UVs and normals with them.
    pub corner_bary: Vec<[[f64; 3]; 3]>,
}

impl Fragment {
    /// Signed enclosed volume.
    pub fn volume(&self) -> f64 {
        signed_volume(&self.vertices, &self.faces)
    }
}

/// Every fragment of one object, by increasing piece.
#[derive(Debug, Clone, Default)]
pub struct Fragments {
    /// One per piece that E reaches.
    pub fragments: Vec<Fragment>,
    /// Volume enclosed by E.
    pub exterior_volume: f64,
    /// The translation applied to the crack to put it in general position (zero when none
    /// was needed).
    pub crack_offset: Vec3,
    /// Intersection points created by the corefinement.
    pub intersection_points: usize,
}

/// The low-res tets and their pieces, to label parts of E far from any crack.
#[derive(Debug, Clone, Copy)]
pub struct PieceLookup<'a> {
    /// #N × 3 rest positions of the low-res nodes.
    pub positions: &'a [Vec3],
    /// #T × 4 tets into `positions`.
    pub tets: &'a [[u32; 4]],
    /// #T the piece of each tet (`Crack::tet_piece`).
    pub tet_piece: &'a [u32],
}

/// Options of [`assemble`].
#[derive(Debug, Clone, Copy)]
pub struct AssembleOptions {
    /// Size of the translation that puts a degenerate crack in general position, relative to
    /// the diagonal of E's bounding box. Default `1e-9`.
    pub perturbation: f64,
    /// Attempts (the first without translation) before giving up. Default `6`.
    pub max_attempts: usize,
    /// How far the open boundary of every sheet between two different pieces is pushed
    /// outward in its plane, relative to E's diagonal, so that a crack ending exactly on E
    /// (E given as the cage itself) still crosses it. Default `1e-7`; `0` turns it off.
    pub boundary_extension: f64,
    /// Validate every fragment (and the volume sum) before returning. Default `true`.
    pub validate: bool,
}

impl Default for AssembleOptions {
    fn default() -> Self {
        Self {
            perturbation: 1e-9,
            max_attempts: 6,
            boundary_extension: 1e-7,
            validate: true,
        }
    }
}

/// Why assembly failed. Messages say what to change.
#[derive(Debug, Clone, Error)]
pub enum AssembleError {
    /// E is not a closed, manifold, outward surface.
    #[error("the exterior surface is not a closed, outward, manifold triangle mesh: {}", join(.0))]
    Surface(Vec<SurfaceProblem>),
    /// The refined crack's arrays disagree.
    #[error("the refined crack is malformed: {0}")]
    Crack(String),
    /// The low-res lookup's arrays disagree.
    #[error("the low-res tets are malformed: {0}")]
    Lookup(String),
    /// Even translated, the crack kept touching E without crossing it.
    #[error("the crack stays in a degenerate position against the exterior surface after {attempts} attempts ({detail}); raise `perturbation` or move the crack")]
    Degenerate {
        /// Attempts made.
        attempts: usize,
        /// The last configuration that failed.
        detail: String,
    },
    /// Crack faces bounding the same cell disagree on its piece.
    #[error("crack face {first_face} says piece {first_piece} and crack face {second_face} says piece {second_piece} for the same region of E (near {point:?}); the crack does not separate its pieces there — check face_pieces / face orientation of the refined crack")]
    PieceConflict {
        /// One crack face.
        first_face: u32,
        /// Its piece on that side.
        first_piece: u32,
        /// Another.
        second_face: u32,
        /// Its piece.
        second_piece: u32,
        /// A point of the region.
        point: Vec3,
    },
    /// A part of E untouched by the crack lies in no low-res tet.
    #[error("the exterior surface near {point:?} lies outside every low-res tet; the low-res mesh (the cage) must enclose E")]
    OutsideCage {
        /// The point.
        point: Vec3,
    },
    /// Both sides of E ended up in one cell (E intersects itself or the cut went wrong).
    #[error("the inside of E face {inside_face} and the outside of E face {outside_face} are in the same cell; E must not intersect itself")]
    Inconsistent {
        /// An E face seen from outside.
        outside_face: u32,
        /// An E face seen from inside.
        inside_face: u32,
    },
    /// The result failed validation.
    #[error("the fragments are invalid: {}", join(.0))]
    Invalid(Vec<FragmentProblem>),
    /// Cancellation was requested ([`crate::cancel::request`]).
    #[error("cancelled")]
    Cancelled(#[from] crate::cancel::Cancelled),
}

fn join<T: std::fmt::Display>(items: &[T]) -> String {
    items
        .iter()
        .map(|p| p.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

/// A defect of one fragment or of the set.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FragmentProblem {
    /// A fragment is not a closed, manifold, outward, non-degenerate surface.
    #[error("fragment {index} (piece {piece}): {problem}")]
    Surface {
        /// Position in the list.
        index: usize,
        /// Its piece.
        piece: u32,
        /// What.
        problem: SurfaceProblem,
    },
    /// The fragment volumes do not add up to E's.
    #[error("the fragment volumes sum to {total:.9e}, E encloses {expected:.9e} (relative error {relative:.2e} > {tolerance:.0e})")]
    Volume {
        /// Sum of fragment volumes.
        total: f64,
        /// E's volume.
        expected: f64,
        /// |total − expected| / expected.
        relative: f64,
        /// Allowed relative error.
        tolerance: f64,
    },
}

/// Relative tolerance of the volume check.
pub const VOLUME_TOLERANCE: f64 = 1e-6;

/// Every defect of a fragment set: each fragment closed, edge- and vertex-manifold,
/// consistently oriented, non-degenerate, of positive volume; and, when `exterior_volume` is
/// given, their volumes summing to it within [`VOLUME_TOLERANCE`]. Empty when valid.
pub fn validate_fragments(
    fragments: &[Fragment],
    exterior_volume: Option<f64>,
) -> Vec<FragmentProblem> {
    use rayon::prelude::*;
    let per: Vec<Vec<FragmentProblem>> = fragments
        .par_iter()
        .enumerate()
        .map(|(index, f)| {
            surface_problems(&f.vertices, &f.faces)
                .into_iter()
                .map(|problem| FragmentProblem::Surface {
                    index,
                    piece: f.piece,
                    problem,
                })
                .collect()
        })
        .collect();
    let mut out: Vec<FragmentProblem> = per.into_iter().flatten().collect();
    if let Some(expected) = exterior_volume {
        let total: f64 = fragments.iter().map(Fragment::volume).sum();
        let relative = (total - expected).abs() / expected.abs();
        if !(relative <= VOLUME_TOLERANCE) {
            out.push(FragmentProblem::Volume {
                total,
                expected,
                relative,
                tolerance: VOLUME_TOLERANCE,
            });
        }
    }
    out
}

/// Fixed directions for the general-position translation (normalised in use).
const DIRECTIONS: [Vec3; 5] = [
    [0.577, 0.702, 0.419],
    [-0.313, 0.613, 0.723],
    [0.231, -0.547, 0.839],
    [0.683, 0.147, -0.739],
    [-0.443, -0.861, 0.271],
];

fn check_inputs(
    ev: &[Vec3],
    ef: &[[u32; 3]],
    crack: &RefinedCrack,
    lookup: &PieceLookup<'_>,
) -> Result<(), AssembleError> {
    let problems = surface_problems(ev, ef);
    if !problems.is_empty() {
        return Err(AssembleError::Surface(problems));
    }
    let nf = crack.faces.len();
    if let Some((name, len, nf)) = length_mismatch([
        ("face_pieces", crack.face_pieces.len(), nf),
        ("face_tets", crack.face_tets.len(), nf),
        ("face_times", crack.face_times.len(), nf),
        ("face_source", crack.face_source.len(), nf),
    ]) {
        return Err(AssembleError::Crack(format!(
            "{name} has {len} rows for {nf} faces"
        )));
    }
    let nv = crack.vertices.len();
    if let Some(i) = crack
        .vertices
        .iter()
        .position(|p| !p.iter().all(|x| x.is_finite()))
    {
        return Err(AssembleError::Crack(format!("vertex {i} is not finite")));
    }
    for (k, f) in crack.faces.iter().enumerate() {
        if f.iter().any(|&v| v as usize >= nv) || f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
            return Err(AssembleError::Crack(format!(
                "face {k} = {f:?} is not three distinct vertices of 0..{nv}"
            )));
        }
    }
    if lookup.tets.len() != lookup.tet_piece.len() {
        return Err(AssembleError::Lookup(format!(
            "{} tets but {} tet pieces",
            lookup.tets.len(),
            lookup.tet_piece.len()
        )));
    }
    if let Some(t) = lookup
        .tets
        .iter()
        .position(|t| t.iter().any(|&v| v as usize >= lookup.positions.len()))
    {
        return Err(AssembleError::Lookup(format!(
            "tet {t} refers to a node outside 0..{}",
            lookup.positions.len()
        )));
    }
    Ok(())
}

/// The crack positions with every edge that borders the outside of the material moved by
/// `distance` outward, away from the crack.
///
/// Around a crack edge the faces are taken in angular order; the wedge between two
/// consecutive faces lies in one piece, so the two sides facing it carry the same piece —
/// except in a wedge outside the material, beyond the cage. Such an *open* wedge is the
/// whole turn around a sheet's free boundary edge (a sheet between two pieces ending on the
/// cage), and the outer wedge of an edge where a sheet and a slit (or two sheets) meet on
/// the cage. Those edges lie on the cage, where E may lie too (E given as the cage itself; a
/// flat side of E on a lattice plane of the tet mesh): each of their vertices moves along
/// the mean of the bisectors of its open wedges, so the crack crosses E there instead of
/// touching it, and the general-position shift cannot bring such an edge inside E, where
/// the two pieces beside it would meet around it. A slit's tip (both sides one piece) and
/// every vertex inside the material stay.
fn extend_boundary(crack: &RefinedCrack, distance: f64) -> Vec<Vec3> {
    use crate::mesh::vec3::{add, cross, dot, norm, scale, sub};
    let mut out = crack.vertices.clone();
    if !(distance > 0.0) {
        return out;
    }
    let p = |i: u32| crack.vertices[i as usize];
    let half = cells::edge_faces(&crack.faces);
    let mut push = vec![[0.0; 3]; out.len()];
    let mut ring: Vec<(f64, u32)> = Vec::new();
    cells::for_each_edge(&half, |a, b, group| {
        let e = sub(p(b), p(a));
        let le = norm(e);
        if !(le > 0.0) {
            return;
        }
        let d = scale(e, 1.0 / le);
        // Each face's direction away from the edge, in its plane; angles about d from the
        // first one. A face running a → b has its normal d × w: its front faces increasing
        // angle.
        let mut basis: Option<(Vec3, Vec3)> = None;
        ring.clear();
        for &(_, f) in group {
            let t = crack.faces[f as usize];
            let c = t.iter().copied().find(|&x| x != a && x != b).unwrap_or(a);
            let r = sub(p(c), p(a));
            let w = sub(r, scale(d, dot(r, d)));
            if !(norm(w) > 0.0) {
                continue;
            }
            let (u, v) = *basis.get_or_insert_with(|| {
                let u = scale(w, 1.0 / norm(w));
                (u, cross(d, u))
            });
            ring.push((dot(w, v).atan2(dot(w, u)), f));
        }
        let Some((u, v)) = basis else { return };
        ring.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let runs_ab = |f: u32| {
            let t = crack.faces[f as usize];
            (0..3).any(|k| t[k] == a && t[(k + 1) % 3] == b)
        };
        // The piece on the side of face f facing increasing (`inc`) or decreasing angle.
        let piece = |f: u32, inc: bool| {
            let front = runs_ab(f) == inc;
            crack.face_pieces[f as usize][usize::from(front)]
        };
        let n = ring.len();
        let mut dir = [0.0; 3];
        for k in 0..n {
            let (t0, f) = ring[k];
            let (t1, g) = ring[(k + 1) % n];
            if piece(f, true) == piece(g, false) {
                continue;
            }
            let mut span = t1 - t0;
            if k + 1 == n {
                span += std::f64::consts::TAU;
            }
            let phi = t0 + 0.5 * span;
            dir = add(dir, add(scale(u, phi.cos()), scale(v, phi.sin())));
        }
        let l = norm(dir);
        if l > 0.0 {
            let dir = scale(dir, 1.0 / l);
            push[a as usize] = add(push[a as usize], dir);
            push[b as usize] = add(push[b as usize], dir);
        }
    });
    for (v, d) in push.iter().enumerate() {
        let l = norm(*d);
        if l > 0.0 {
            out[v] = add(out[v], scale(*d, distance / l));
        }
    }
    out
}

/// Cut E (`ev` #V × 3, `ef` #F × 3, closed, outward) with the refined crack and close every
/// piece (see the module docs for the method).
///
/// Each output face traces back to its source face (`face_source`), each exterior corner to
/// its point in its E face (`corner_bary`). Same input ⇒ same output bit for bit, whatever
/// the thread count.
pub fn assemble(
    ev: &[Vec3],
    ef: &[[u32; 3]],
    crack: &RefinedCrack,
    lookup: &PieceLookup<'_>,
    options: &AssembleOptions,
) -> Result<Fragments, AssembleError> {
    check_inputs(ev, ef, crack, lookup)?;
    let (lo, hi) = bounding_box(ev).unwrap_or(([0.0; 3], [0.0; 3]));
    let diagonal = distance(lo, hi);
    let base = extend_boundary(crack, options.boundary_extension * diagonal);
    let mut last = String::new();
    let attempts = options.max_attempts.max(1);
    for attempt in 0..attempts {
        crate::cancel::check()?;
        let offset: Vec3 = if attempt == 0 {
            [0.0; 3]
        } else {
            let d = DIRECTIONS[(attempt - 1) % DIRECTIONS.len()];
            let n = crate::mesh::vec3::norm(d);
            let s = options.perturbation * diagonal * attempt as f64 / n;
            d.map(|x| x * s)
        };
        let cv: Vec<Vec3> = base
            .iter()
            .map(|p| [p[0] + offset[0], p[1] + offset[1], p[2] + offset[2]])
            .collect();
        let core = match corefine::corefine(ev, ef, &cv, &crack.faces) {
            Ok(c) => c,
            Err(corefine::Degenerate(why)) => {
                last = why;
                continue;
            }
        };
        crate::cancel::check()?;
        let fragments = cells::fragments(&core, ev, ef, &cv, crack, lookup)?;
        let out = Fragments {
            fragments,
            exterior_volume: signed_volume(ev, ef),
            crack_offset: offset,
            intersection_points: core.intersection_points,
        };
        if options.validate {
            let problems = validate_fragments(&out.fragments, Some(out.exterior_volume));
            if !problems.is_empty() {
                return Err(AssembleError::Invalid(problems));
            }
        }
        return Ok(out);
    }
    Err(AssembleError::Degenerate {
        attempts,
        detail: last,
    })
}
