//! The collision guard: the crack network never intersects itself, decided with the exact
//! triangle–triangle test of [`crate::mesh::predicates`] (filtered), plus, for faces sharing
//! an edge, the checks that a move did not swing one through the other nor fold one further
//! onto the other ([`FOLD_COS`]).

// Index loops over the three coordinates or corners read closest to the formulas.
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;

use crate::mesh::bvh::{Aabb, Bvh};
use crate::mesh::predicates::{
    orient3d_sign as orient3d, shared_corners, shared_edge_overlap, triangles_intersect,
};
use crate::mesh::vec3::{dot, scale, sub, triangle_normal2, Vec3};

fn face_points(positions: &[Vec3], f: [u32; 3]) -> [Vec3; 3] {
    f.map(|v| positions[v as usize])
}

/// For faces `ti` and `ui` sharing exactly an edge: the corners `i < j` of `ti` on it, the third
/// corner `c` of `ti` and the third corner `d` of `ui`.
pub(crate) fn edge_corners(ti: [u32; 3], ui: [u32; 3]) -> Option<(usize, usize, usize, usize)> {
    let (shared, ns) = shared_corners(ti, ui);
    (ns == 2).then(|| {
        let (i, j) = (shared[0].0, shared[1].0);
        (i, j, 3 - i - j, 3 - shared[0].1 - shared[1].1)
    })
}

/// Whether two faces sharing an edge passed through each other around it in a move from
/// (`ot`, `ou`) to (`nt`, `nu`) (positions of faces `ti`, `ui`); false for other pairs.
///
/// Faces that share an edge never intersect in a static test, so a move is also checked for
/// the face swinging through its neighbour: the fourth vertex crosses the other face's plane
/// (the exact `orient3d` sign changes) on the side where the two faces lie together (their
/// dihedral angle small, not near π). Left unchecked, a slit or a sheet turns past another
/// sheet around a junction curve, which changes the cyclic order of the faces there: the wedge
/// between two faces then holds the wrong piece, and the pieces no longer close in assembly.
fn swung_through(
    ti: [u32; 3],
    ot: [Vec3; 3],
    nt: [Vec3; 3],
    ui: [u32; 3],
    ou: [Vec3; 3],
    nu: [Vec3; 3],
) -> bool {
    let Some((i, j, c, d)) = edge_corners(ti, ui) else {
        return false;
    };
    let side = |t: [Vec3; 3], u: [Vec3; 3]| orient3d(t[i], t[j], t[c], u[d]);
    let (s0, s1) = (side(ot, ou), side(nt, nu));
    if s0 == s1 && s0 != 0 {
        return false;
    }
    together(ot, ou, i, j, c, d) || together(nt, nu, i, j, c, d)
}

/// Whether faces `t` and `u` sharing the edge (`t[i]`, `t[j]`), with third corners `t[c]` and
/// `u[d]`, lie in the same half-plane around it (a small dihedral angle, not near π).
#[inline]
fn together(t: [Vec3; 3], u: [Vec3; 3], i: usize, j: usize, c: usize, d: usize) -> bool {
    let e = sub(t[j], t[i]);
    let ee = dot(e, e);
    let perp = |x: Vec3| {
        let w = sub(x, t[i]);
        sub(w, scale(e, dot(w, e) / ee))
    };
    dot(perp(t[c]), perp(u[d])) > 0.0
}

/// `triangles_intersect(ti, nt, ui, nu) || swung_through(ti, ot, nt, ui, ou, nu)`, the same
/// answer with less work: the shared corners are found once, and for faces sharing an edge the
/// exact side of the fourth vertex in the new configuration is computed once for both tests
/// (the static test's `orient3d(a, b, c, d)` is `swung_through`'s new side, same corners in the
/// same order) and only when needed (no clear opposite sides, or the faces lying together), the
/// old side only when the faces lie together and moved.
fn pair_bad(
    ti: [u32; 3],
    ot: [Vec3; 3],
    nt: [Vec3; 3],
    ui: [u32; 3],
    ou: [Vec3; 3],
    nu: [Vec3; 3],
) -> bool {
    let distinct = |f: [u32; 3]| f[0] != f[1] && f[1] != f[2] && f[0] != f[2];
    if !(distinct(ti) && distinct(ui)) {
        // Not a face of a valid network: the reference path, whatever it means there.
        return triangles_intersect(ti, nt, ui, nu)
            || swung_through(ti, ot, nt, ui, ou, nu)
            || edge_corners(ti, ui)
                .is_some_and(|(i, j, c, d)| folds_further(ot, nt, ou, nu, i, j, c, d));
    }
    // As in `triangles_intersect` and `swung_through`: shared corners i < j of t, third
    // corners c, d.
    let Some((i, j, c, d)) = edge_corners(ti, ui) else {
        // `swung_through` and `folds_further` are false unless exactly an edge is shared.
        return triangles_intersect(ti, nt, ui, nu);
    };
    // The static test's shared-edge case (its filter first: clear opposite sides need no exact
    // sign).
    let (overlap, s1) = shared_edge_overlap(nt[i], nt[j], nt[c], nu[d], true);
    if overlap {
        return true;
    }
    // `swung_through`: its two conditions in the other order (no side effects), the cheap
    // half-plane one first, which faces meeting at a wide angle (most of a sheet) fail.
    if !(together(ot, ou, i, j, c, d) || together(nt, nu, i, j, c, d)) {
        return false;
    }
    if folds_further(ot, nt, ou, nu, i, j, c, d) {
        return true;
    }
    let s1 = s1.unwrap_or_else(|| orient3d(nt[i], nt[j], nt[c], nu[d]));
    // Equal positions have the same exact side (signed zeros included: the sign of a zero
    // determinant is read as 0 either way).
    let s0 = if ot == nt && ou == nu {
        s1
    } else {
        orient3d(ot[i], ot[j], ot[c], ou[d])
    };
    !(s0 == s1 && s0 != 0)
}

/// Faces sharing an edge that open by less than this angle (cosine) about it are folded onto
/// each other: intersection-free exactly, but a fin of the fragment's surface, and two sheets a
/// rounding error apart that assembly cannot cut. 10°.
///
/// Moves may not fold a pair further (`folds_further`). Exact intersection-freedom alone let
/// the flow turn a face over its neighbour a little every step (each step within the
/// turn-over test), until the two lay at hundredths of a degree: on a Voronoi spot with rock,
/// 27–35 pairs folded under 1° after the flow, none in the low-res crack (whose faces open by
/// 60° at least), and where such a fold crossed E the cut segments of the two faces lay on
/// each other and assembly failed (a degenerate position against E). Only folding further is
/// refused, so a pair folded already never blocks a move that opens it or leaves it as it is.
///
/// Flips may not create a folded pair (`nearly_folded`; [`super::remesh::flip_edges`]):
/// before that rule, on a Voronoi armadillo with a 3 ℓ stress band, a flip laid a face of the
/// sheet of pieces 2|17 over two faces of the sheet 2|1 at their junction, and the next round's
/// splits gave 80 intersecting pairs.
pub const FOLD_COS: f64 = 0.984_807_753_012_208;

/// The cosine of the opening angle of triangles `(a, b, c)` and `(a, b, d)` about their shared
/// edge `(a, b)`: 1 folded flat onto each other, −1 flat open. 1 for a degenerate face.
#[inline]
fn opening_cos(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> f64 {
    let e = sub(b, a);
    let ee = dot(e, e);
    if !(ee > 0.0) {
        return 1.0;
    }
    let perp = |p: Vec3| {
        let q = sub(p, a);
        sub(q, scale(e, dot(q, e) / ee))
    };
    let (pc, pd) = (perp(c), perp(d));
    let l = (dot(pc, pc) * dot(pd, pd)).sqrt();
    if !(l > 0.0) {
        return 1.0;
    }
    dot(pc, pd) / l
}

/// Whether triangles `(a, b, c)` and `(a, b, d)`, sharing the edge `(a, b)`, open by less than
/// the angle of [`FOLD_COS`] about it (the angle between the half-planes through `c` and
/// `d`; 0 when folded flat onto each other). Degenerate faces count as folded.
pub(crate) fn nearly_folded(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> bool {
    opening_cos(a, b, c, d) > FOLD_COS
}

/// Whether a move from (`ot`, `ou`) to (`nt`, `nu`) of faces sharing the edge (`t[i]`, `t[j]`)
/// (third corners `t[c]`, `u[d]`) leaves them folded ([`FOLD_COS`]) and more folded than
/// before.
#[inline]
#[allow(clippy::too_many_arguments)]
fn folds_further(
    ot: [Vec3; 3],
    nt: [Vec3; 3],
    ou: [Vec3; 3],
    nu: [Vec3; 3],
    i: usize,
    j: usize,
    c: usize,
    d: usize,
) -> bool {
    let now = opening_cos(nt[i], nt[j], nt[c], nu[d]);
    now > FOLD_COS && now > opening_cos(ot[i], ot[j], ot[c], ou[d])
}

/// What [`guard_step`] did.
#[derive(Debug, Clone, Copy, Default)]
pub struct GuardReport {
    /// Candidate face pairs tested.
    pub pairs_tested: usize,
    /// Vertices sent back to their old position.
    pub refused: usize,
}

/// Make a proposed move intersection-free: `new` (#V positions) is moved back to `old`
/// (#V, an intersection-free configuration of the same `faces`) vertex by vertex where it would
/// make two faces intersect or turn a face over (its normal against the old one, or zero
/// area). Only vertices with `new != old` are considered moved. On return the configuration
/// `new` is intersection-free and no face is inverted.
///
/// Candidates are the face pairs whose swept boxes (old ∪ new) overlap, so every intermediate
/// configuration of the refusal rounds is covered by one BVH build; after the first round only
/// the faces around reverted vertices are re-tested (the other pairs did not change).
pub fn guard_step(old: &[Vec3], new: &mut [Vec3], faces: &[[u32; 3]]) -> GuardReport {
    Guard::default().step(old, new, faces)
}

/// [`guard_step`] with its BVH kept between calls on the same faces (a flow phase): later
/// steps refit the tree instead of rebuilding it.
#[derive(Debug, Clone, Default)]
pub struct Guard {
    bvh: Option<Bvh>,
}

impl Guard {
    /// See [`guard_step`]. The faces must be the same in every call on one `Guard`.
    pub fn step(&mut self, old: &[Vec3], new: &mut [Vec3], faces: &[[u32; 3]]) -> GuardReport {
        guard_with(&mut self.bvh, old, new, faces)
    }
}

fn guard_with(
    tree: &mut Option<Bvh>,
    old: &[Vec3],
    new: &mut [Vec3],
    faces: &[[u32; 3]],
) -> GuardReport {
    // Per face: moved, its swept box, and whether that box certainly holds the face in every
    // configuration of the rounds (no NaN coordinate, which `min`/`max` would skip).
    let (face_moved, (boxes, boxed)): (Vec<bool>, (Vec<Aabb>, Vec<bool>)) = faces
        .par_iter()
        .map(|&f| {
            let (po, pn) = (face_points(old, f), face_points(new, f));
            let moved = po != pn;
            let a = Aabb::of(&po);
            let bb = if moved { a.union(&Aabb::of(&pn)) } else { a };
            let finite = po.iter().chain(&pn).flatten().all(|x| !x.is_nan());
            (moved, (bb, finite))
        })
        .unzip();
    match tree {
        Some(t) if t.len() == boxes.len() => t.refit(&boxes),
        _ => *tree = Some(Bvh::build(&boxes)),
    }
    let bvh = tree.as_ref().expect("built above");
    // The tree's leaves: their items and boxes (the union of the items' boxes, as the tree's
    // own leaf boxes: min and max are exact), and the leaf of every item. A face's query visits
    // exactly the leaves whose box overlaps its own (every ancestor box contains the leaf's),
    // so one traversal per leaf, with the union of its querying faces' boxes, finds a superset
    // of every such face's leaves; each face then keeps those overlapping its box: the same
    // candidates, in another order (which only orders the bad faces, a set).
    let mut leaf_items: Vec<u32> = Vec::with_capacity(faces.len());
    let mut leaf_start: Vec<usize> = vec![0];
    bvh.visit(
        |_| true,
        |items| {
            leaf_items.extend_from_slice(items);
            leaf_start.push(leaf_items.len());
        },
    );
    let leaves = leaf_start.len() - 1;
    let leaf = |k: usize| &leaf_items[leaf_start[k]..leaf_start[k + 1]];
    let mut leaf_of = vec![0u32; faces.len()];
    for k in 0..leaves {
        for &i in leaf(k) {
            leaf_of[i as usize] = k as u32;
        }
    }
    let leaf_box: Vec<Aabb> = (0..leaves)
        .into_par_iter()
        .map(|k| {
            leaf(k)
                .iter()
                .fold(Aabb::EMPTY, |b, &i| b.union(&boxes[i as usize]))
        })
        .collect();
    let mut report = GuardReport::default();
    let mut is_active = face_moved;
    let mut touched = vec![false; old.len()];
    loop {
        let current: &[Vec3] = new;
        let is_now = &is_active;
        let results: Vec<(usize, Vec<u32>)> = (0..leaves)
            .into_par_iter()
            .map_init(
                || (Vec::new(), Vec::new()),
                |(near, querying): &mut (Vec<u32>, Vec<u32>), k| {
                    let mut bad = Vec::new();
                    let mut tested = 0;
                    querying.clear();
                    let mut region = Aabb::EMPTY;
                    for &i in leaf(k).iter().filter(|&&i| is_now[i as usize]) {
                        let fi = faces[i as usize];
                        let (oi, pi) = (face_points(old, fi), face_points(current, fi));
                        let n0 = triangle_normal2(oi[0], oi[1], oi[2]);
                        let n1 = triangle_normal2(pi[0], pi[1], pi[2]);
                        if !(dot(n0, n1) > 1e-3 * dot(n0, n0)) {
                            bad.push(i);
                        } else {
                            querying.push(i);
                            region = region.union(&boxes[i as usize]);
                        }
                    }
                    if querying.is_empty() {
                        return (0, bad);
                    }
                    near.clear();
                    bvh.visit(
                        |n| n.overlaps(&region),
                        |items| near.push(leaf_of[items[0] as usize]),
                    );
                    for &i in querying.iter() {
                        let fi = faces[i as usize];
                        let (oi, pi) = (face_points(old, fi), face_points(current, fi));
                        let bi = &boxes[i as usize];
                        for &b in near.iter() {
                            if !leaf_box[b as usize].overlaps(bi) {
                                continue;
                            }
                            for &j in leaf(b as usize) {
                                // Each pair once: from its smaller face when both are active.
                                if j == i || is_now[j as usize] && j < i {
                                    continue;
                                }
                                tested += 1;
                                // A leaf-mate whose own box misses this one: the faces lie in
                                // disjoint closed boxes in every configuration of the rounds
                                // (each vertex is at its old or its new position, both in the
                                // swept box), so they share no point (no vertex either, hence
                                // no edge for `swung_through`): no test can say otherwise.
                                if boxed[i as usize]
                                    && boxed[j as usize]
                                    && !bi.overlaps(&boxes[j as usize])
                                {
                                    continue;
                                }
                                let fj = faces[j as usize];
                                let pj = face_points(current, fj);
                                if pair_bad(fi, oi, pi, fj, face_points(old, fj), pj) {
                                    bad.push(i);
                                    bad.push(j);
                                }
                            }
                        }
                    }
                    (tested, bad)
                },
            )
            .collect();
        let reverted = revert(results, faces, old, new, &mut report);
        if reverted.is_empty() {
            break;
        }
        // Re-test only the faces around what changed.
        for &v in &reverted {
            touched[v as usize] = true;
        }
        let seen = &touched;
        is_active
            .par_iter_mut()
            .zip(faces)
            .for_each(|(a, f)| *a = f.iter().any(|&v| seen[v as usize]));
        for &v in &reverted {
            touched[v as usize] = false;
        }
    }
    report
}

/// [`guard_step`] as first written (each candidate pair through [`triangles_intersect`] and
/// [`swung_through`] in full, every BVH candidate box-tested by the exact predicates): the
/// reference the fast guard is tested against, bit for bit. Same contract and report.
pub fn guard_step_reference(old: &[Vec3], new: &mut [Vec3], faces: &[[u32; 3]]) -> GuardReport {
    let mut tree: Option<Bvh> = None;
    let tree = &mut tree;
    let face_moved: Vec<bool> = faces
        .par_iter()
        .map(|f| f.iter().any(|&v| old[v as usize] != new[v as usize]))
        .collect();
    let boxes: Vec<Aabb> = faces
        .par_iter()
        .zip(&face_moved)
        .map(|(&f, &m)| {
            let a = Aabb::of(&face_points(old, f));
            if m {
                a.union(&Aabb::of(&face_points(new, f)))
            } else {
                a
            }
        })
        .collect();
    match tree {
        Some(t) if t.len() == boxes.len() => t.refit(&boxes),
        _ => *tree = Some(Bvh::build(&boxes)),
    }
    let bvh = tree.as_ref().expect("built above");
    let mut report = GuardReport::default();
    let mut active: Vec<u32> = bvh
        .items_in_order()
        .iter()
        .copied()
        .filter(|&i| face_moved[i as usize])
        .collect();
    let mut is_active = face_moved;
    while !active.is_empty() {
        let current: &[Vec3] = new;
        let results: Vec<(usize, Vec<u32>)> = active
            .par_iter()
            .map_init(Vec::new, |cand, &i| {
                let fi = faces[i as usize];
                let pi = face_points(current, fi);
                let mut bad = Vec::new();
                let n0 = triangle_normal2(
                    old[fi[0] as usize],
                    old[fi[1] as usize],
                    old[fi[2] as usize],
                );
                let n1 = triangle_normal2(pi[0], pi[1], pi[2]);
                if !(dot(n0, n1) > 1e-3 * dot(n0, n0)) {
                    bad.push(i);
                    return (0, bad);
                }
                cand.clear();
                bvh.query(&boxes[i as usize], cand);
                let mut tested = 0;
                for &j in cand.iter() {
                    // Each pair once: from its smaller face when both are active.
                    if j == i || is_active[j as usize] && j < i {
                        continue;
                    }
                    tested += 1;
                    let fj = faces[j as usize];
                    let pj = face_points(current, fj);
                    let (oi, oj) = (face_points(old, fi), face_points(old, fj));
                    if triangles_intersect(fi, pi, fj, pj)
                        || swung_through(fi, oi, pi, fj, oj, pj)
                        || edge_corners(fi, fj)
                            .is_some_and(|(a, b, c, d)| folds_further(oi, pi, oj, pj, a, b, c, d))
                    {
                        bad.push(i);
                        bad.push(j);
                    }
                }
                (tested, bad)
            })
            .collect();
        let reverted = revert(results, faces, old, new, &mut report);
        // Re-test only the faces around what changed.
        is_active.iter_mut().for_each(|a| *a = false);
        let mut next = Vec::new();
        let mut touched = vec![false; old.len()];
        for &v in &reverted {
            touched[v as usize] = true;
        }
        for (i, f) in faces.iter().enumerate() {
            if f.iter().any(|&v| touched[v as usize]) {
                is_active[i] = true;
                next.push(i as u32);
            }
        }
        if reverted.is_empty() {
            break;
        }
        active = next;
    }
    report
}

/// Send every vertex of the faces found bad back to `old` (one round of the guard): counts the
/// pairs tested and the refusals in `report`; returns the reverted vertices in order.
fn revert(
    results: Vec<(usize, Vec<u32>)>,
    faces: &[[u32; 3]],
    old: &[Vec3],
    new: &mut [Vec3],
    report: &mut GuardReport,
) -> Vec<u32> {
    let mut reverted = Vec::new();
    for (tested, bad) in results {
        report.pairs_tested += tested;
        for f in bad {
            for v in faces[f as usize] {
                let v = v as usize;
                if new[v] != old[v] {
                    new[v] = old[v];
                    reverted.push(v as u32);
                }
            }
        }
    }
    report.refused += reverted.len();
    reverted
}

#[cfg(test)]
mod tests {
    use super::nearly_folded;

    #[test]
    fn a_face_a_rounding_error_above_its_neighbour_is_folded_onto_it() {
        let deg = std::f64::consts::PI / 180.0;
        let (a, b) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
        let at = |t: f64| [0.3, t.cos(), t.sin()];
        // The armadillo's case: the other face's apex over this one, off its plane by far less
        // than the exact predicates need to call them disjoint (shared edge, not coplanar).
        assert!(nearly_folded(a, b, at(0.0), [0.7, 0.5, 1e-13]));
        assert!(nearly_folded(a, b, at(0.0), at(0.5 * deg)));
        assert!(nearly_folded(a, b, at(10.0 * deg), at(19.5 * deg)));
        assert!(nearly_folded(a, b, at(0.0), at(-9.5 * deg)));
        // Open by more than ten degrees, either way round, or on opposite sides of the edge.
        assert!(!nearly_folded(a, b, at(0.0), at(10.5 * deg)));
        assert!(!nearly_folded(a, b, at(0.0), at(-20.0 * deg)));
        assert!(!nearly_folded(a, b, at(0.0), at(180.0 * deg)));
        assert!(!nearly_folded(a, b, at(0.0), at(179.5 * deg)));
        // Degenerate faces (apex on the edge's line) count as folded.
        assert!(nearly_folded(a, b, [0.5, 0.0, 0.0], at(90.0 * deg)));
    }
}
