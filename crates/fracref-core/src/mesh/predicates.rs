//! The exact predicates every stage shares: Shewchuk's adaptive `orient3d`/`orient2d` (the
//! `robust` crate) behind one wrapper, and on them the one exact triangle–triangle test, with
//! the floating-point filters the collision guard runs first.
//!
//! Two triangles intersect when their closed point sets meet anywhere other than in the
//! vertices and edges they share (by vertex id): touching counts. Triangles sharing an edge
//! intersect only when they are coplanar and fold onto each other; triangles sharing a vertex
//! intersect when the edge of one opposite that vertex meets the other. Everything else is the
//! general closed test: two triangles meet iff an edge of one meets the other. Triangles with
//! no shared id are the plain closed test, so the same entry point serves a surface's
//! self-intersection check and the crack network's guard.

// Index loops over the three coordinates or corners read closest to the formulas.
#![allow(clippy::needless_range_loop)]

use super::vec3::{triangle_normal2, Vec3};

/// Shewchuk's adaptive `orient3d`: a value whose sign is exact, positive when `d` lies below
/// the plane of `(a, b, c)` ("below": `a, b, c` counter-clockwise seen from above, so opposite
/// the normal `(b − a) × (c − a)`), zero when the four points are coplanar. Its magnitude
/// approximates six times the signed volume (corefinement interpolates with it).
#[inline]
pub fn orient3d(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> f64 {
    let k = |p: Vec3| robust::Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    };
    robust::orient3d(k(a), k(b), k(c), k(d))
}

/// The exact sign of [`orient3d`]: 1, −1 or 0.
#[inline]
pub fn orient3d_sign(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> i8 {
    let v = orient3d(a, b, c, d);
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
    let (op, oq) = (orient3d_sign(a, b, c, p), orient3d_sign(a, b, c, q));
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
        orient3d_sign(p, q, a, b),
        orient3d_sign(p, q, b, c),
        orient3d_sign(p, q, c, a),
    ];
    !(s.iter().any(|&x| x > 0) && s.iter().any(|&x| x < 0))
}

/// Whether triangles `t` and `u` (vertex ids `ti`, `ui`, positions `pt`, `pu`) intersect other
/// than in the vertices and edges they share. Both must be non-degenerate.
///
/// Floating-point filters with wide margins answer the clear cases (separated by a plane,
/// fanned apart around a shared vertex, on opposite sides of a shared edge), and around a
/// shared vertex first two exact plane signs; only what they cannot decide goes to the exact
/// predicates, so the answer is always the exact one (`filtered_test_is_the_exact_test`).
pub fn triangles_intersect(ti: [u32; 3], pt: [Vec3; 3], ui: [u32; 3], pu: [Vec3; 3]) -> bool {
    intersect(ti, pt, ui, pu, true)
}

/// [`triangles_intersect`] without the floating-point filters (exact predicates only): the
/// reference the filters are tested against.
pub fn triangles_intersect_exact(ti: [u32; 3], pt: [Vec3; 3], ui: [u32; 3], pu: [Vec3; 3]) -> bool {
    intersect(ti, pt, ui, pu, false)
}

/// The corners the two faces share, as `(corner of t, corner of u)` pairs in increasing corner
/// order of `t`, and how many there are.
#[inline]
pub(crate) fn shared_corners(ti: [u32; 3], ui: [u32; 3]) -> ([(usize, usize); 3], usize) {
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
    (shared, ns)
}

/// Whether triangles `(a, b, c)` and `(a, b, d)`, sharing the edge `(a, b)`, overlap: coplanar
/// and folded onto the same side of it. Also the exact side `orient3d_sign(a, b, c, d)` when it
/// was computed (not when the filter saw `c` and `d` clearly on opposite sides), which the
/// guard reuses.
#[inline]
pub(crate) fn shared_edge_overlap(
    a: Vec3,
    b: Vec3,
    c: Vec3,
    d: Vec3,
    filters: bool,
) -> (bool, Option<i8>) {
    if filters && filter::opposite_sides(a, b, c, d) {
        return (false, None);
    }
    let s = orient3d_sign(a, b, c, d);
    if s != 0 {
        return (false, Some(s));
    }
    let k = drop_axis(a, b, c);
    let (a2, b2) = (proj(a, k), proj(b, k));
    (
        orient2d(a2, b2, proj(c, k)) == orient2d(a2, b2, proj(d, k)),
        Some(s),
    )
}

fn intersect(ti: [u32; 3], pt: [Vec3; 3], ui: [u32; 3], pu: [Vec3; 3], filters: bool) -> bool {
    let (shared, ns) = shared_corners(ti, ui);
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
            shared_edge_overlap(a, b, c, d, filters).0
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
            let sa = super::orient3d_sign(p[0], p[1], p[2], a);
            sa != 0 && sa == super::orient3d_sign(p[0], p[1], p[2], b)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::vec3::{add, scale, sub};
    use proptest::prelude::*;

    fn nondegenerate(p: [Vec3; 3]) -> bool {
        let n = triangle_normal2(p[0], p[1], p[2]);
        n.iter().any(|&x| x != 0.0)
    }

    /// Both entry points agree on `(t, u)`; returns their answer.
    fn agree(ti: [u32; 3], t: [Vec3; 3], ui: [u32; 3], u: [Vec3; 3]) -> bool {
        let exact = triangles_intersect_exact(ti, t, ui, u);
        assert_eq!(
            triangles_intersect(ti, t, ui, u),
            exact,
            "filtered ≠ exact for {ti:?} {t:?} / {ui:?} {u:?}"
        );
        // The test is symmetric.
        assert_eq!(
            triangles_intersect_exact(ui, u, ti, t),
            exact,
            "{t:?} / {u:?}"
        );
        exact
    }

    /// Coordinates on a coarse grid, so coplanar, collinear and touching cases are common.
    fn point() -> impl Strategy<Value = Vec3> {
        (-3i32..=3, -3i32..=3, -2i32..=2)
            .prop_map(|(x, y, z)| [x as f64 * 0.5, y as f64 * 0.5, z as f64 * 0.25])
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4000))]
        #[test]
        fn filtered_test_is_the_exact_test(
            t in proptest::array::uniform3(point()),
            u in proptest::array::uniform3(point()),
            share in 0usize..3,
        ) {
            let mut u = u;
            let ti = [0, 1, 2];
            let mut ui = [3, 4, 5];
            u[..share].copy_from_slice(&t[..share]);
            ui[..share].copy_from_slice(&ti[..share]);
            prop_assume!(nondegenerate(t) && nondegenerate(u));
            prop_assert_eq!(triangles_intersect(ti, t, ui, u), triangles_intersect_exact(ti, t, ui, u));
        }
    }

    /// A fixed-seed generator (no dependency): uniform in [0, 1).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn point(&mut self) -> Vec3 {
            [self.next(), self.next(), self.next()]
        }
        /// A small integer in `-n..=n`.
        fn int(&mut self, n: i32) -> f64 {
            ((self.next() * (2 * n + 1) as f64).floor() - n as f64).clamp(-n as f64, n as f64)
        }
        /// A point of the plane `o + a e1 + b e2` with dyadic `a`, `b`: for integer `o`, `e1`,
        /// `e2` every coordinate is exact, so the points are exactly coplanar.
        fn in_plane(&mut self, o: Vec3, e1: Vec3, e2: Vec3) -> Vec3 {
            let (a, b) = (self.int(16) / 16.0, self.int(16) / 16.0);
            add(o, add(scale(e1, a), scale(e2, b)))
        }
    }

    #[test]
    fn filtered_test_is_the_exact_test_on_random_and_degenerate_pairs() {
        let mut r = Lcg(20240518);
        // Per family: how many pairs intersect and how many do not (both must occur).
        let mut seen = std::collections::BTreeMap::<&str, [usize; 2]>::new();
        let mut tally = |family: &'static str, hit: bool| {
            seen.entry(family).or_default()[usize::from(hit)] += 1;
        };
        let (ti, ui) = ([0, 1, 2], [3, 4, 5]);
        for _ in 0..20_000 {
            // General position, near each other, sharing 0, 1 or 2 corners by id.
            let t = [r.point(), r.point(), r.point()];
            let c = r.point();
            let mut u = [0, 1, 2].map(|_| add(scale(r.point(), 0.8), scale(c, 0.2)));
            for share in 0..3 {
                let mut uid = ui;
                u[..share].copy_from_slice(&t[..share]);
                uid[..share].copy_from_slice(&ti[..share]);
                if nondegenerate(t) && nondegenerate(u) {
                    let family = ["random", "random, shared vertex", "random, shared edge"];
                    tally(family[share], agree(ti, t, uid, u));
                }
            }
            // Coplanar: both in one tilted plane, disjoint ids or a shared vertex or edge.
            let ivec = |r: &mut Lcg| [r.int(3), r.int(3), r.int(3)];
            let (o, e1, e2) = (ivec(&mut r), ivec(&mut r), ivec(&mut r));
            let t = [0, 1, 2].map(|_| r.in_plane(o, e1, e2));
            let mut u = [0, 1, 2].map(|_| r.in_plane(o, e1, e2));
            for share in 0..3 {
                let mut uid = ui;
                u[..share].copy_from_slice(&t[..share]);
                uid[..share].copy_from_slice(&ti[..share]);
                if nondegenerate(t) && nondegenerate(u) {
                    let family = [
                        "coplanar",
                        "coplanar, shared vertex",
                        "coplanar, shared edge",
                    ];
                    tally(family[share], agree(ti, t, uid, u));
                }
            }
            // In the z = 0 plane exactly (exactly coplanar whatever the rounding).
            let flat = |r: &mut Lcg| [r.next(), r.next(), 0.0];
            let t = [flat(&mut r), flat(&mut r), flat(&mut r)];
            let u = [flat(&mut r), flat(&mut r), flat(&mut r)];
            if nondegenerate(t) && nondegenerate(u) {
                tally("flat", agree(ti, t, ui, u));
                // Folded about a shared edge onto the same side, or across it.
                tally(
                    "flat, shared edge",
                    agree(ti, t, [0, 1, 5], [t[0], t[1], u[2]]),
                );
            }
            // Touching: a corner of u on an edge of t, or at t's corner, or u's edge through
            // t's corner, with u's other corners off t's plane or in it.
            let t = [r.point(), r.point(), r.point()];
            if !nondegenerate(t) {
                continue;
            }
            let on_edge = add(t[0], scale(sub(t[1], t[0]), 0.5));
            let mid = scale(add(add(t[0], t[1]), t[2]), 1.0 / 3.0);
            let (p, q) = (r.point(), r.point());
            for (family, u) in [
                ("touching at an edge point", [on_edge, p, q]),
                ("touching at a corner", [t[2], p, q]),
                ("touching inside", [mid, p, q]),
                ("edge through a corner", [sub(scale(t[1], 2.0), p), p, q]),
                (
                    "touching, coplanar",
                    [on_edge, add(on_edge, sub(t[0], t[2])), t[0]],
                ),
            ] {
                if nondegenerate(u) {
                    tally(family, agree(ti, t, ui, u));
                }
            }
            // Nearly coplanar: a shared-edge neighbour tilted by a rounding-sized amount.
            let n = triangle_normal2(t[0], t[1], t[2]);
            let d = add(
                add(t[0], scale(sub(t[2], t[0]), 0.5 + r.next())),
                scale(n, 1e-15 * (r.next() - 0.5)),
            );
            let u = [t[0], t[1], d];
            if nondegenerate(u) {
                tally("tilted, shared edge", agree(ti, t, [0, 1, 5], u));
            }
        }
        for (family, [misses, hits]) in &seen {
            // Sharing a corner position (not its id) is touching, which counts.
            if ["touching at a corner", "touching, coplanar"].contains(family) {
                assert!(
                    *misses == 0 && *hits > 0,
                    "{family}: {hits} hits, {misses} misses"
                );
                continue;
            }
            // Faces sharing an edge meet only when exactly coplanar, which random corners and
            // a tilt far below any filter margin never are.
            let can_hit = !family.ends_with("shared edge") || family.contains("coplanar,");
            assert!(
                (*hits > 0 || !can_hit) && *misses > 0,
                "{family}: {hits} hits, {misses} misses"
            );
        }
        assert!(seen.len() >= 12, "{seen:?}");
    }

    #[test]
    fn exact_triangle_tests_know_shared_elements() {
        let t = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        // Sharing an edge, bent: fine. Folded flat onto itself: an intersection.
        let bent = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(!agree([0, 1, 2], t, [0, 1, 3], bent));
        let folded = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.2, 0.5, 0.0]];
        assert!(agree([0, 1, 2], t, [0, 1, 3], folded));
        let across = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.2, -0.5, 0.0]];
        assert!(!agree([0, 1, 2], t, [0, 1, 3], across));
        // The same positions without shared ids touch along the edge: an intersection.
        assert!(agree([0, 1, 2], t, [6, 7, 8], across));
        // Sharing a vertex, piercing: an intersection; apart: fine.
        let pierce = [[0.0, 0.0, 0.0], [0.3, 0.3, 1.0], [0.3, 0.3, -1.0]];
        assert!(agree([0, 1, 2], t, [0, 4, 5], pierce));
        let apart = [[0.0, 0.0, 0.0], [-1.0, 0.0, 1.0], [-1.0, 0.0, -1.0]];
        assert!(!agree([0, 1, 2], t, [0, 4, 5], apart));
        // Disjoint ids but touching at a point: an intersection.
        let touch = [[0.25, 0.25, 0.0], [0.25, 0.25, 1.0], [1.0, 1.0, 1.0]];
        assert!(agree([0, 1, 2], t, [6, 7, 8], touch));
        // The same face twice.
        assert!(agree([0, 1, 2], t, [0, 1, 2], t));
    }

    #[test]
    fn the_sign_is_that_of_the_value() {
        let (a, b, c) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        // Below the counter-clockwise triangle (against its normal +z): positive.
        assert!(orient3d(a, b, c, [0.2, 0.2, -1.0]) > 0.0);
        assert_eq!(orient3d_sign(a, b, c, [0.2, 0.2, -1.0]), 1);
        assert_eq!(orient3d_sign(a, b, c, [0.2, 0.2, 1.0]), -1);
        assert_eq!(orient3d_sign(a, b, c, [5.0, -3.0, 0.0]), 0);
        // Exact where the naive determinant is not: a point a rounding error off the plane.
        let e = 2f64.powi(-60);
        assert_eq!(orient3d_sign(a, b, [1e10, 1e10, 0.0], [0.3, 0.7, e]), -1);
    }
}
