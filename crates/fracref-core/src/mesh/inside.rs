//! Whether a point is inside a closed triangle mesh: the parity of the crossings of the ray
//! from it towards +z. Every stage asks this one test (the simulator's lattice, refinement's
//! surfaces, assembly's cells, `surface_contains` from Python); the candidates come from
//! whatever index the caller holds ([`TriangleBvh::contains`](super::bvh::TriangleBvh::contains),
//! the lattice's columns, or every face).
//!
//! Which triangles a vertical line passes through is decided by 2-D edge functions with ties
//! broken by a symbolic perturbation, each evaluated on the canonically ordered edge, so the
//! two triangles sharing an edge always see opposite signs and a line through an edge or a
//! vertex is counted exactly once (the watertight rule of rasterizers): the parity is right for
//! a closed surface whatever the vertex positions, no general position needed. Only the
//! height of a crossing is rounded, so a point within rounding of the surface may go either
//! way.

use super::vec3::{cross, sub, Vec3};

/// 2-D edge function of the directed edge `a → b` at `p` (in the xy-plane), with ties broken by
/// the symbolic perturbation `p + (ε, ε²)`, and evaluated on the canonically ordered edge so
/// the two triangles sharing an edge always see opposite signs.
fn edge_side(a: Vec3, b: Vec3, p: Vec3) -> bool {
    let (u, v, flip) = if (a[0], a[1], a[2]) < (b[0], b[1], b[2]) {
        (a, b, false)
    } else {
        (b, a, true)
    };
    let e = (v[0] - u[0]) * (p[1] - u[1]) - (v[1] - u[1]) * (p[0] - u[0]);
    let positive = if e != 0.0 {
        e > 0.0
    } else if v[1] != u[1] {
        u[1] > v[1]
    } else {
        v[0] > u[0]
    };
    positive != flip
}

/// The height at which the vertical line through `p` crosses triangle `t`, if it does (a
/// triangle seen edge-on never does).
pub fn vertical_crossing(t: [Vec3; 3], p: Vec3) -> Option<f64> {
    let [a, b, c] = t;
    let s0 = edge_side(a, b, p);
    let s1 = edge_side(b, c, p);
    let s2 = edge_side(c, a, p);
    if s0 != s1 || s1 != s2 {
        return None;
    }
    let n = cross(sub(b, a), sub(c, a));
    if n[2] == 0.0 {
        return None;
    }
    Some(a[2] - (n[0] * (p[0] - a[0]) + n[1] * (p[1] - a[1])) / n[2])
}

/// Whether `p` is inside the closed surface made of `triangles`: every triangle whose xy-box
/// holds `p` (closed) must be among them (more are harmless).
pub fn inside(triangles: impl IntoIterator<Item = [Vec3; 3]>, p: Vec3) -> bool {
    let crossings = triangles
        .into_iter()
        .filter(|&t| vertical_crossing(t, p).is_some_and(|z| z > p[2]))
        .count();
    crossings % 2 == 1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The octahedron |x| + |y| + |z| = 1: vertical lines through its apexes, its edges and
    /// its equator meet several triangles at once.
    fn octahedron() -> Vec<[Vec3; 3]> {
        let mut out = Vec::new();
        for sx in [1.0, -1.0] {
            for sy in [1.0, -1.0] {
                for sz in [1.0f64, -1.0] {
                    let (a, b, c) = ([sx, 0.0, 0.0], [0.0, sy, 0.0], [0.0, 0.0, sz]);
                    out.push(if sx * sy * sz > 0.0 {
                        [a, b, c]
                    } else {
                        [a, c, b]
                    });
                }
            }
        }
        out
    }

    #[test]
    fn lines_through_edges_and_vertices_count_once() {
        let o = octahedron();
        // Through both apexes, through edges, through an equator vertex and edge.
        for p in [
            [0.0, 0.0, 0.0],
            [0.25, 0.0, 0.0],
            [0.0, -0.5, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 0.5, 0.0],
        ] {
            let n = o
                .iter()
                .filter(|&&t| vertical_crossing(t, p).is_some())
                .count();
            assert_eq!(n % 2, 0, "{p:?}: {n} crossings of the whole line");
        }
        for p in [
            [0.0, 0.0, 0.5],
            [0.0, 0.0, -0.9],
            [0.25, 0.0, 0.2],
            [0.2, 0.2, 0.0],
        ] {
            assert!(inside(o.clone(), p), "{p:?}");
        }
        for p in [
            [0.0, 0.0, 1.5],
            [0.0, 0.0, -1.5],
            [0.25, 0.0, 0.9],
            [0.6, 0.6, 0.0],
        ] {
            assert!(!inside(o.clone(), p), "{p:?}");
        }
    }
}
