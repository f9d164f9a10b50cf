//! Point–tet and point–triangle queries for binding: barycentric coordinates (extrapolated
//! outside the tet) and exact Euclidean distances.

use crate::mesh::tri::closest_point_triangle;
use crate::mesh::vec3::{dot, sub, Vec3};

/// Barycentric coordinates at or above `-INSIDE_TOLERANCE` count as inside: a point on a face
/// shared by two tets is inside both, and the tie is broken by tet index.
pub const INSIDE_TOLERANCE: f64 = 1e-10;

pub use crate::mesh::tet::barycentric;

/// Distance from `p` to the triangle `(a, b, c)`.
pub fn triangle_distance(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f64 {
    let q = closest_point_triangle(p, a, b, c).0;
    dot(sub(p, q), sub(p, q)).sqrt()
}

/// Distance from `p` to the solid tet `t` with barycentric coordinates `lambda`: 0 when every
/// coordinate is at least `-INSIDE_TOLERANCE`, else the distance to the nearest face.
pub fn tet_distance(t: [Vec3; 4], lambda: [f64; 4], p: Vec3) -> f64 {
    if lambda.iter().all(|&l| l >= -INSIDE_TOLERANCE) {
        return 0.0;
    }
    crate::mesh::tet::TET_FACES
        .iter()
        .map(|f| triangle_distance(p, t[f[0]], t[f[1]], t[f[2]]))
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::tet::UNIT;
    use crate::mesh::vec3::{add, scale};

    #[test]
    fn barycentric_reproduces_the_point_inside_and_outside() {
        for p in [[0.1, 0.2, 0.3], [2.0, -1.0, 0.5], [0.25, 0.25, 0.25]] {
            let l = barycentric(UNIT, p).unwrap();
            let q = (0..4).fold([0.0; 3], |acc, i| add(acc, scale(UNIT[i], l[i])));
            assert!(sub(p, q).iter().all(|e| e.abs() < 1e-14));
            assert!((l.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        }
        assert!(barycentric([[0.0; 3]; 4], [0.0; 3]).is_none());
    }

    #[test]
    fn tet_distance_is_zero_inside_and_euclidean_outside() {
        let p = [0.1, 0.1, 0.1];
        assert_eq!(tet_distance(UNIT, barycentric(UNIT, p).unwrap(), p), 0.0);
        let q = [-2.0, 0.2, 0.2];
        assert!((tet_distance(UNIT, barycentric(UNIT, q).unwrap(), q) - 2.0).abs() < 1e-14);
        let r = [2.0, 2.0, 2.0]; // nearest the face x + y + z = 1
        let want = (6.0 - 1.0) / 3f64.sqrt();
        assert!((tet_distance(UNIT, barycentric(UNIT, r).unwrap(), r) - want).abs() < 1e-12);
    }
}
