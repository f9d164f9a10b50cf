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

    /// The unit cube's surface, two triangles per side, outward.
    fn cube() -> Vec<[Vec3; 3]> {
        let v = |i: usize| [(i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64];
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .map(|f: [usize; 3]| f.map(v))
            .collect()
    }

    #[test]
    fn lines_through_edges_and_vertices_count_once() {
        let c = cube();
        // Above the diagonals of the top and bottom squares, and above their corners.
        for p in [
            [0.5, 0.5, 0.5],
            [0.25, 0.25, 0.5],
            [0.0, 0.0, 0.5],
            [1.0, 0.3, 0.5],
        ] {
            let n = c
                .iter()
                .filter(|&&t| vertical_crossing(t, p).is_some())
                .count();
            assert_eq!(n % 2, 0, "{p:?}: {n} crossings of the whole line");
        }
        assert!(inside(c.clone(), [0.5, 0.5, 0.5]));
        assert!(inside(c.clone(), [0.25, 0.25, 0.1]));
        assert!(!inside(c.clone(), [0.5, 0.5, 1.5]));
        assert!(!inside(c.clone(), [0.5, 0.5, -0.5]));
        assert!(!inside(c.clone(), [1.5, 0.5, 0.5]));
    }
}
