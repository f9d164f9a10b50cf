//! A dense regular grid of node values with trilinear interpolation and the exact gradient of
//! the interpolant. Volumes, voxelized meshes and the exterior mask all sample one.

use crate::mesh::Vec3;

/// Values at the nodes `origin + (i, j, k) ⊙ spacing`, stored in the C order of a NumPy
/// `(nx, ny, nz)` array (`i` along x, `k` fastest).
#[derive(Debug, Clone)]
pub struct Grid {
    /// Position of node (0, 0, 0).
    pub origin: Vec3,
    /// Node spacing along x, y, z (all > 0).
    pub spacing: Vec3,
    /// Node counts along x, y, z (each ≥ 2).
    pub dims: [usize; 3],
    /// nx · ny · nz values, index `(i · ny + j) · nz + k`.
    pub values: Vec<f64>,
}

impl Grid {
    /// Flat index of node (i, j, k).
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (i * self.dims[1] + j) * self.dims[2] + k
    }

    /// Position of node (i, j, k).
    #[inline]
    pub fn node(&self, i: usize, j: usize, k: usize) -> Vec3 {
        [
            self.origin[0] + i as f64 * self.spacing[0],
            self.origin[1] + j as f64 * self.spacing[1],
            self.origin[2] + k as f64 * self.spacing[2],
        ]
    }

    /// The far corner of the grid (position of the last node).
    pub fn max_corner(&self) -> Vec3 {
        self.node(self.dims[0] - 1, self.dims[1] - 1, self.dims[2] - 1)
    }

    /// Whether `x` lies in the box spanned by the nodes (boundary included).
    #[inline]
    pub fn contains(&self, x: Vec3) -> bool {
        (0..3).all(|a| {
            let t = (x[a] - self.origin[a]) / self.spacing[a];
            t >= 0.0 && t <= (self.dims[a] - 1) as f64
        })
    }

    /// The trilinear interpolant at `x` and its exact gradient, with `x` clamped into the grid
    /// box first (so outside the box the value is that of the nearest boundary point and the
    /// gradient's clamped components are zero).
    pub fn trilinear_clamped(&self, x: Vec3) -> (f64, Vec3) {
        let mut cell = [0usize; 3];
        let mut u = [0.0; 3];
        let mut clamped = [false; 3];
        for a in 0..3 {
            let n = self.dims[a] - 1;
            let t = (x[a] - self.origin[a]) / self.spacing[a];
            let t = if t.is_nan() { 0.0 } else { t };
            let tc = t.clamp(0.0, n as f64);
            clamped[a] = tc != t;
            let i = (tc.floor() as usize).min(n - 1);
            cell[a] = i;
            u[a] = tc - i as f64;
        }
        let (v, mut g) = trilinear(
            |di, dj, dk| self.values[self.index(cell[0] + di, cell[1] + dj, cell[2] + dk)],
            u,
        );
        for a in 0..3 {
            g[a] = if clamped[a] {
                0.0
            } else {
                g[a] / self.spacing[a]
            };
        }
        (v, g)
    }
}

/// Trilinear interpolation in a unit cell with corner values `c(di, dj, dk)` at local
/// coordinates `u` ∈ [0, 1]³; returns the value and its gradient with respect to `u`.
#[inline]
pub fn trilinear(c: impl Fn(usize, usize, usize) -> f64, u: Vec3) -> (f64, Vec3) {
    let c000 = c(0, 0, 0);
    let c100 = c(1, 0, 0);
    let c010 = c(0, 1, 0);
    let c110 = c(1, 1, 0);
    let c001 = c(0, 0, 1);
    let c101 = c(1, 0, 1);
    let c011 = c(0, 1, 1);
    let c111 = c(1, 1, 1);
    let [x, y, z] = u;
    // Interpolate along x, then y, then z, keeping the x and y differences for the gradient.
    let c00 = c000 + x * (c100 - c000);
    let c10 = c010 + x * (c110 - c010);
    let c01 = c001 + x * (c101 - c001);
    let c11 = c011 + x * (c111 - c011);
    let c0 = c00 + y * (c10 - c00);
    let c1 = c01 + y * (c11 - c01);
    let v = c0 + z * (c1 - c0);
    let dx0 = (c100 - c000) + y * ((c110 - c010) - (c100 - c000));
    let dx1 = (c101 - c001) + y * ((c111 - c011) - (c101 - c001));
    let dx = dx0 + z * (dx1 - dx0);
    let dy = (c10 - c00) + z * ((c11 - c01) - (c10 - c00));
    let dz = c1 - c0;
    (v, [dx, dy, dz])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trilinear_reproduces_linear_functions() {
        let f = |p: Vec3| 1.0 + 2.0 * p[0] - 3.0 * p[1] + 0.5 * p[2];
        let mut g = Grid {
            origin: [-1.0, 0.0, 2.0],
            spacing: [0.5, 0.25, 1.0],
            dims: [4, 5, 3],
            values: vec![],
        };
        let mut values = Vec::new();
        for i in 0..4 {
            for j in 0..5 {
                for k in 0..3 {
                    values.push(f(g.node(i, j, k)));
                }
            }
        }
        g.values = values;
        let x = [-0.3, 0.61, 3.2];
        let (v, d) = g.trilinear_clamped(x);
        assert!((v - f(x)).abs() < 1e-12);
        for (a, b) in d.iter().zip([2.0, -3.0, 0.5]) {
            assert!((a - b).abs() < 1e-12);
        }
    }
}
