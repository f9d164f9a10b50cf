//! The collision guard: the crack network never intersects itself, decided with exact
//! predicates (Shewchuk's adaptive `orient3d`/`orient2d`, the `robust` crate).
//!
//! Two triangles intersect when their closed point sets meet anywhere other than in the
//! vertices and edges they share. Triangles sharing an edge intersect only when they are
//! coplanar and fold onto each other; triangles sharing a vertex intersect when the edge of one
//! opposite that vertex meets the other. Everything else is the general closed test: two
//! triangles meet iff an edge of one meets the other.

// Index loops over the three coordinates or corners read closest to the formulas.
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;

use crate::mesh::bvh::{Aabb, Bvh};
use crate::mesh::vec3::{dot, scale, sub, triangle_normal2, Vec3};

#[inline]
fn c3(p: Vec3) -> robust::Coord3D<f64> {
    robust::Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// The exact sign of the orientation of `d` relative to the plane of `(a, b, c)`.
#[inline]
pub fn orient3d(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> i8 {
    let v = robust::orient3d(c3(a), c3(b), c3(c), c3(d));
    if v > 0.0 {
        1
    } else if v < 0.0 {
        -1
    } else {
        0
    }
}

#[inline]
fn orient2d(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> i8 {
    let v = robust::orient2d(
        robust::Coord { x: a[0], y: a[1] },
        robust::Coord { x: b[0], y: b[1] },
        robust::Coord { x: c[0], y: c[1] },
    );
    if v > 0.0 {
        1
    } else if v < 0.0 {
        -1
    } else {
        0
    }
}

/// The projection dropping the dominant axis of the normal of `(a, b, c)`: exact incidence is
/// preserved for points in that plane, since the projection is a bijection on it.
fn drop_axis(a: Vec3, b: Vec3, c: Vec3) -> usize {
    let n = triangle_normal2(a, b, c);
    let m = n.map(f64::abs);
    if m[0] >= m[1] && m[0] >= m[2] {
        0
    } else if m[1] >= m[2] {
        1
    } else {
        2
    }
}

#[inline]
fn proj(p: Vec3, axis: usize) -> [f64; 2] {
    match axis {
        0 => [p[1], p[2]],
        1 => [p[2], p[0]],
        _ => [p[0], p[1]],
    }
}

/// Closed 2-D segment–segment intersection.
fn segments_meet_2d(p: [f64; 2], q: [f64; 2], a: [f64; 2], b: [f64; 2]) -> bool {
    let (o1, o2) = (orient2d(p, q, a), orient2d(p, q, b));
    let (o3, o4) = (orient2d(a, b, p), orient2d(a, b, q));
    if o1 != 0 && o1 == o2 || o3 != 0 && o3 == o4 {
        return false;
    }
    if o1 == 0 && o2 == 0 {
        // Collinear: overlap of the 1-D extents along the dominant direction.
        let k = if (q[0] - p[0]).abs() + (b[0] - a[0]).abs()
            >= (q[1] - p[1]).abs() + (b[1] - a[1]).abs()
        {
            0
        } else {
            1
        };
        let (s0, s1) = (p[k].min(q[k]), p[k].max(q[k]));
        let (t0, t1) = (a[k].min(b[k]), a[k].max(b[k]));
        return s0 <= t1 && t0 <= s1;
    }
    true
}

/// Closed 2-D point-in-triangle.
fn point_in_triangle_2d(p: [f64; 2], a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> bool {
    let (o1, o2, o3) = (orient2d(a, b, p), orient2d(b, c, p), orient2d(c, a, p));
    !(o1 < 0 || o2 < 0 || o3 < 0) || !(o1 > 0 || o2 > 0 || o3 > 0)
}

/// Whether the closed segment `pq` meets the closed triangle `(a, b, c)` (non-degenerate).
pub fn segment_meets_triangle(p: Vec3, q: Vec3, a: Vec3, b: Vec3, c: Vec3) -> bool {
    let (op, oq) = (orient3d(a, b, c, p), orient3d(a, b, c, q));
    if op != 0 && op == oq {
        return false;
    }
    if op == 0 && oq == 0 {
        let k = drop_axis(a, b, c);
        let (p2, q2, a2, b2, c2) = (proj(p, k), proj(q, k), proj(a, k), proj(b, k), proj(c, k));
        return point_in_triangle_2d(p2, a2, b2, c2)
            || point_in_triangle_2d(q2, a2, b2, c2)
            || segments_meet_2d(p2, q2, a2, b2)
            || segments_meet_2d(p2, q2, b2, c2)
            || segments_meet_2d(p2, q2, c2, a2);
    }
    // The line pq crosses the plane once; the crossing is inside iff pq sees the three edges
    // turning the same way (zeros allowed: on an edge or a vertex).
    let s = [
        orient3d(p, q, a, b),
        orient3d(p, q, b, c),
        orient3d(p, q, c, a),
    ];
    !(s.iter().any(|&x| x > 0) && s.iter().any(|&x| x < 0))
}

/// Whether triangles `t` and `u` (vertex ids `ti`, `ui`, positions `pt`, `pu`) intersect other
/// than in the vertices and edges they share. Both must be non-degenerate.
///
/// Floating-point filters with wide margins answer the clear cases (separated by a plane,
/// fanned apart around a shared vertex, on opposite sides of a shared edge), and around a
/// shared vertex first two exact plane signs; only what they cannot decide goes to the exact
/// predicates, so the answer is always the exact one.
pub fn triangles_intersect(ti: [u32; 3], pt: [Vec3; 3], ui: [u32; 3], pu: [Vec3; 3]) -> bool {
    intersect(ti, pt, ui, pu, true)
}

/// [`triangles_intersect`] without the floating-point filters (exact predicates only): the
/// reference the filters are tested against.
pub fn triangles_intersect_exact(ti: [u32; 3], pt: [Vec3; 3], ui: [u32; 3], pu: [Vec3; 3]) -> bool {
    intersect(ti, pt, ui, pu, false)
}

fn intersect(ti: [u32; 3], pt: [Vec3; 3], ui: [u32; 3], pu: [Vec3; 3], filters: bool) -> bool {
    let mut shared = [(0usize, 0usize); 3];
    let mut ns = 0;
    for i in 0..3 {
        for j in 0..3 {
            if ti[i] == ui[j] {
                shared[ns] = (i, j);
                ns += 1;
            }
        }
    }
    match ns {
        0 => {
            if filters && filter::separated(pt, pu) {
                return false;
            }
            (0..3).any(|i| segment_meets_triangle(pt[i], pt[(i + 1) % 3], pu[0], pu[1], pu[2]))
                || (0..3)
                    .any(|j| segment_meets_triangle(pu[j], pu[(j + 1) % 3], pt[0], pt[1], pt[2]))
        }
        1 => {
            let (i, j) = shared[0];
            let (t1, t2) = (pt[(i + 1) % 3], pt[(i + 2) % 3]);
            let (u1, u2) = (pu[(j + 1) % 3], pu[(j + 2) % 3]);
            if filters && filter::one_side_of_the_other(pt, t1, t2, pu, u1, u2) {
                return false;
            }
            if filters && filter::fanned_apart(pt[i], t1, t2, u1, u2) {
                return false;
            }
            segment_meets_triangle(t1, t2, pu[0], pu[1], pu[2])
                || segment_meets_triangle(u1, u2, pt[0], pt[1], pt[2])
        }
        2 => {
            // Shared edge (a, b); third vertices c of t and d of u.
            let c = pt[3 - shared[0].0 - shared[1].0];
            let d = pu[3 - shared[0].1 - shared[1].1];
            let (a, b) = (pt[shared[0].0], pt[shared[1].0]);
            if filters && filter::opposite_sides(a, b, c, d) {
                return false;
            }
            if orient3d(a, b, c, d) != 0 {
                return false;
            }
            let k = drop_axis(a, b, c);
            let (a2, b2) = (proj(a, k), proj(b, k));
            orient2d(a2, b2, proj(c, k)) == orient2d(a2, b2, proj(d, k))
        }
        _ => true,
    }
}

/// Conservative floating-point filters: `true` only when the configuration is certainly
/// disjoint, by margins far above rounding error.
mod filter {
    use crate::mesh::vec3::{cross, dot, norm, sub, Vec3};

    /// Relative margin: rounding errors of these few-flop expressions are ~1e-15 relative.
    const EPS: f64 = 1e-9;

    fn plane_separates(p: [Vec3; 3], q: [Vec3; 3]) -> bool {
        let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
        let d = q.map(|x| dot(n, sub(x, p[0])));
        let scale = norm(n) * q.iter().map(|x| norm(sub(*x, p[0]))).fold(0.0f64, f64::max);
        let m = EPS * scale;
        d.iter().all(|&x| x > m) || d.iter().all(|&x| x < -m)
    }

    /// Whether a plane of one triangle has the other strictly on one side, or their boxes
    /// are apart.
    pub fn separated(t: [Vec3; 3], u: [Vec3; 3]) -> bool {
        for k in 0..3 {
            let (tl, th) = (
                t[0][k].min(t[1][k]).min(t[2][k]),
                t[0][k].max(t[1][k]).max(t[2][k]),
            );
            let (ul, uh) = (
                u[0][k].min(u[1][k]).min(u[2][k]),
                u[0][k].max(u[1][k]).max(u[2][k]),
            );
            if th < ul || uh < tl {
                return true;
            }
        }
        plane_separates(t, u) || plane_separates(u, t) || edge_axes_separate(t, u)
    }

    /// The separating-axis test on the in-plane edge normals of both triangles (n × e): decides
    /// the nearly coplanar neighbours of a flat sheet, where the plane tests cannot.
    fn edge_axes_separate(t: [Vec3; 3], u: [Vec3; 3]) -> bool {
        for (p, q) in [(t, u), (u, t)] {
            let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
            for i in 0..3 {
                let axis = cross(n, sub(p[(i + 1) % 3], p[i]));
                let (mut plo, mut phi) = (f64::INFINITY, f64::NEG_INFINITY);
                let (mut qlo, mut qhi) = (f64::INFINITY, f64::NEG_INFINITY);
                let mut reach: f64 = 0.0;
                for k in 0..3 {
                    let (dp, dq) = (sub(p[k], p[0]), sub(q[k], p[0]));
                    let (a, b) = (dot(axis, dp), dot(axis, dq));
                    plo = plo.min(a);
                    phi = phi.max(a);
                    qlo = qlo.min(b);
                    qhi = qhi.max(b);
                    reach = reach.max(norm(dp)).max(norm(dq));
                }
                let m = EPS * norm(axis) * reach;
                if phi + m < qlo || qhi + m < plo {
                    return true;
                }
            }
        }
        false
    }

    /// Triangles `(v, t1, t2)` and `(v, u1, u2)` sharing vertex `v` whose projections along
    /// the normal of the first lie in angular sectors around `v` that meet only at `v`: then
    /// the triangles meet only at `v` (the first projects onto itself, so only `v` maps to the
    /// apex).
    pub fn fanned_apart(v: Vec3, t1: Vec3, t2: Vec3, u1: Vec3, u2: Vec3) -> bool {
        let n = cross(sub(t1, v), sub(t2, v));
        let nn = norm(n);
        let nu = cross(sub(u1, v), sub(u2, v));
        // The second triangle must not be seen edge-on.
        if !(dot(n, nu).abs() > 0.2 * nn * norm(nu)) {
            return false;
        }
        let n = [n[0] / nn, n[1] / nn, n[2] / nn];
        let side = |a: Vec3, b: Vec3| dot(n, cross(a, b));
        let (mut a1, mut a2) = (sub(t1, v), sub(t2, v));
        let (mut b1, mut b2) = (sub(u1, v), sub(u2, v));
        let big = |a: Vec3, b: Vec3| EPS * norm(a) * norm(b);
        // Order both sectors counter-clockwise about n.
        if side(a1, a2) < 0.0 {
            std::mem::swap(&mut a1, &mut a2);
        }
        if side(b1, b2) < 0.0 {
            std::mem::swap(&mut b1, &mut b2);
        }
        // Both sectors strictly convex, u starting after t ends and t after u ends (the four
        // arcs then make exactly one turn).
        side(a1, a2) > big(a1, a2)
            && side(b1, b2) > big(b1, b2)
            && side(a2, b1) > big(a2, b1)
            && side(b2, a1) > big(b2, a1)
    }

    /// Triangles `t = (v, t1, t2)` and `u = (v, u1, u2)` sharing only vertex v (in any corner
    /// order) meet only at v, by exact signs: when u1, u2 lie strictly on one side of the plane
    /// of t (then t is not degenerate), u meets that plane only at v (a point of u off v has a
    /// positive weight on u1 or u2), so t1 t2, in that plane but not through v, misses u, and
    /// u1 u2 misses t. Likewise with t and u swapped. The other triangle must be certainly
    /// non-degenerate (or the exact far-edge tests, which assume it, might answer otherwise).
    /// Cheaper than [`fanned_apart`] (square roots) on the near-flat fans of a sheet, which are
    /// most candidate pairs there.
    pub fn one_side_of_the_other(
        t: [Vec3; 3],
        t1: Vec3,
        t2: Vec3,
        u: [Vec3; 3],
        u1: Vec3,
        u2: Vec3,
    ) -> bool {
        let strictly_one_side = |p: [Vec3; 3], a: Vec3, b: Vec3| {
            let sa = super::orient3d(p[0], p[1], p[2], a);
            sa != 0 && sa == super::orient3d(p[0], p[1], p[2], b)
        };
        strictly_one_side(t, u1, u2) && clearly_not_degenerate(u)
            || strictly_one_side(u, t1, t2) && clearly_not_degenerate(t)
    }

    /// Whether the corners of `p` are certainly not collinear: the floating-point cross product
    /// of its edges exceeds 1e-10 of the product of their lengths, while a collinear triple
    /// gives at most a few ulps of it (1e-15) from rounding (magnitudes in the normal range, or
    /// no answer).
    #[inline]
    fn clearly_not_degenerate(p: [Vec3; 3]) -> bool {
        let (e1, e2) = (sub(p[1], p[0]), sub(p[2], p[0]));
        let n = cross(e1, e2);
        let ee = dot(e1, e1) * dot(e2, e2);
        ee > 1e-200 && ee < 1e200 && dot(n, n) > 1e-20 * ee
    }

    /// Whether `c` and `d` lie clearly on opposite sides of edge `(a, b)` within the plane of
    /// `(a, b, c)` (then triangles `(a, b, c)` and `(a, b, d)` cannot overlap, coplanar or not).
    pub fn opposite_sides(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> bool {
        let e = sub(b, a);
        let n = cross(e, sub(c, a));
        let m = cross(n, e);
        let (sc, sd) = (dot(m, sub(c, a)), dot(m, sub(d, a)));
        let margin = EPS * norm(m) * norm(sub(c, a)).max(norm(sub(d, a)));
        sc > margin && sd < -margin
    }
}

fn face_points(positions: &[Vec3], f: [u32; 3]) -> [Vec3; 3] {
    f.map(|v| positions[v as usize])
}

/// Every intersecting face pair `(i, j)`, `i < j`, by testing all pairs exactly. O(F²): for
/// small cases and as the reference the BVH checker is tested against.
pub fn intersecting_pairs_all(positions: &[Vec3], faces: &[[u32; 3]]) -> Vec<(u32, u32)> {
    (0..faces.len())
        .into_par_iter()
        .flat_map_iter(|i| {
            let pi = face_points(positions, faces[i]);
            (i + 1..faces.len())
                .filter(move |&j| {
                    triangles_intersect(faces[i], pi, faces[j], face_points(positions, faces[j]))
                })
                .map(move |j| (i as u32, j as u32))
        })
        .collect()
}

/// Every intersecting face pair `(i, j)`, `i < j`, in ascending order: exact tests on the pairs
/// whose boxes overlap (a BVH). Same result as [`intersecting_pairs_all`].
pub fn intersecting_pairs(positions: &[Vec3], faces: &[[u32; 3]]) -> Vec<(u32, u32)> {
    let boxes: Vec<Aabb> = faces
        .par_iter()
        .map(|&f| Aabb::of(&face_points(positions, f)))
        .collect();
    // Boxes that certainly hold their triangle (no NaN, which `min`/`max` skip): those that
    // miss each other hold disjoint triangles, which no test can find meeting.
    let boxed: Vec<bool> = faces
        .par_iter()
        .map(|&f| {
            face_points(positions, f)
                .iter()
                .flatten()
                .all(|x| !x.is_nan())
        })
        .collect();
    let bvh = Bvh::build(&boxes);
    let (boxes, boxed) = (&boxes, &boxed);
    let mut pairs: Vec<(u32, u32)> = (0..faces.len())
        .into_par_iter()
        .flat_map_iter(|i| {
            let mut cand = Vec::new();
            bvh.query(&boxes[i], &mut cand);
            let pi = face_points(positions, faces[i]);
            cand.into_iter()
                .filter(move |&j| {
                    j as usize > i
                        && !(boxed[i]
                            && boxed[j as usize]
                            && !boxes[i].overlaps(&boxes[j as usize]))
                        && triangles_intersect(
                            faces[i],
                            pi,
                            faces[j as usize],
                            face_points(positions, faces[j as usize]),
                        )
                })
                .map(move |j| (i as u32, j))
        })
        .collect();
    pairs.sort_unstable();
    pairs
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
    let shared: Vec<usize> = (0..3).filter(|&k| ui.contains(&ti[k])).collect();
    if shared.len() != 2 {
        return false;
    }
    let c = (0..3).find(|k| !shared.contains(k)).expect("third corner");
    let d = (0..3)
        .find(|&k| !ti.contains(&ui[k]))
        .expect("third corner");
    let (i, j) = (shared[0], shared[1]);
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
        return triangles_intersect(ti, nt, ui, nu) || swung_through(ti, ot, nt, ui, ou, nu);
    }
    let mut shared = [(0usize, 0usize); 3];
    let mut ns = 0;
    for i in 0..3 {
        for j in 0..3 {
            if ti[i] == ui[j] {
                shared[ns] = (i, j);
                ns += 1;
            }
        }
    }
    if ns != 2 {
        // `swung_through` is false unless exactly an edge is shared.
        return intersect(ti, nt, ui, nu, true);
    }
    // As in `intersect` and `swung_through`: shared corners i < j of t, third corners c, d.
    let (i, j) = (shared[0].0, shared[1].0);
    let c = 3 - i - j;
    let d = 3 - shared[0].1 - shared[1].1;
    // `intersect`'s shared-edge case (its filter first: clear opposite sides need no exact sign).
    let mut s1 = None;
    if !filter::opposite_sides(nt[i], nt[j], nt[c], nu[d]) {
        let s = orient3d(nt[i], nt[j], nt[c], nu[d]);
        s1 = Some(s);
        if s == 0 {
            let k = drop_axis(nt[i], nt[j], nt[c]);
            let (a2, b2) = (proj(nt[i], k), proj(nt[j], k));
            if orient2d(a2, b2, proj(nt[c], k)) == orient2d(a2, b2, proj(nu[d], k)) {
                return true;
            }
        }
    }
    // `swung_through`: its two conditions in the other order (no side effects), the cheap
    // half-plane one first, which faces meeting at a wide angle (most of a sheet) fail.
    if !(together(ot, ou, i, j, c, d) || together(nt, nu, i, j, c, d)) {
        return false;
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
                    if triangles_intersect(fi, pi, fj, pj)
                        || swung_through(fi, face_points(old, fi), pi, fj, face_points(old, fj), pj)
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
