//! Seeded solid noise with analytic gradients: Perlin gradient noise, fBm, and Worley cellular
//! distances.
//!
//! Written here rather than taken from the `noise` crate because the refinement flow needs the
//! exact gradient of every strength field, which `noise` does not provide. Every function is a
//! pure function of the point and the seed (integer hashing, no tables, no state), so it is
//! deterministic across threads and platforms.

use crate::mesh::vec3::{scale, sub, Vec3};

/// The splitmix64 finaliser: a good 64-bit mix.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A hash of an integer lattice point and a seed.
#[inline]
pub fn hash3(i: i64, j: i64, k: i64, seed: u64) -> u64 {
    mix(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ mix((i as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ (j as u64).wrapping_mul(0x1656_67B1_9E37_79F9)
            ^ (k as u64).wrapping_mul(0x27D4_EB2F_1656_67C5)))
}

/// A uniform number in [0, 1) from 53 bits of a hash.
#[inline]
fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A per-seed offset in [0, 256)³ so different seeds see unrelated parts of the lattice.
pub fn seed_offset(seed: u64) -> Vec3 {
    let h = |k: i64| 256.0 * unit(hash3(k, -7, 13, seed));
    [h(1), h(2), h(3)]
}

/// The 12 edge directions of the cube: Perlin's improved-noise gradients.
const GRADIENTS: [Vec3; 12] = [
    [1.0, 1.0, 0.0],
    [-1.0, 1.0, 0.0],
    [1.0, -1.0, 0.0],
    [-1.0, -1.0, 0.0],
    [1.0, 0.0, 1.0],
    [-1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0],
    [-1.0, 0.0, -1.0],
    [0.0, 1.0, 1.0],
    [0.0, -1.0, 1.0],
    [0.0, 1.0, -1.0],
    [0.0, -1.0, -1.0],
];

/// Perlin gradient noise (Perlin 2002, quintic fade) at `p` and its gradient; values in about
/// [−1, 1], zero at lattice points, lattice period 1.
pub fn perlin(p: Vec3, seed: u64) -> (f64, Vec3) {
    let cell = [p[0].floor(), p[1].floor(), p[2].floor()];
    let f = sub(p, cell);
    let ci = cell.map(|c| c as i64);
    let fade = |t: f64| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let dfade = |t: f64| 30.0 * t * t * (t - 1.0) * (t - 1.0);
    let u = f.map(fade);
    let du = f.map(dfade);
    let mut value = 0.0;
    let mut grad = [0.0; 3];
    for corner in 0..8 {
        let d = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
        let h = hash3(
            ci[0] + d[0] as i64,
            ci[1] + d[1] as i64,
            ci[2] + d[2] as i64,
            seed,
        );
        let g = GRADIENTS[(h % 12) as usize];
        let r = [f[0] - d[0] as f64, f[1] - d[1] as f64, f[2] - d[2] as f64];
        let n = g[0] * r[0] + g[1] * r[1] + g[2] * r[2];
        // Weight of this corner and its derivative along each axis.
        let w1 = |a: usize| if d[a] == 1 { u[a] } else { 1.0 - u[a] };
        let dw1 = |a: usize| if d[a] == 1 { du[a] } else { -du[a] };
        let (wx, wy, wz) = (w1(0), w1(1), w1(2));
        let w = wx * wy * wz;
        value += w * n;
        grad[0] += w * g[0] + n * dw1(0) * wy * wz;
        grad[1] += w * g[1] + n * wx * dw1(1) * wz;
        grad[2] += w * g[2] + n * wx * wy * dw1(2);
    }
    (value, grad)
}

/// Fractional Brownian motion: `octaves` octaves of [`perlin`], frequency ×2 and amplitude ×½
/// per octave, normalised so the amplitudes sum to 1. Returns the value and its gradient.
pub fn fbm(p: Vec3, octaves: u32, seed: u64) -> (f64, Vec3) {
    let mut value = 0.0;
    let mut grad = [0.0; 3];
    let (mut freq, mut amp, mut total) = (1.0, 1.0, 0.0);
    for o in 0..octaves {
        let (v, g) = perlin(scale(p, freq), seed.wrapping_add(o as u64 * 0x51ED));
        value += amp * v;
        for k in 0..3 {
            grad[k] += amp * freq * g[k];
        }
        total += amp;
        freq *= 2.0;
        amp *= 0.5;
    }
    (value / total, scale(grad, 1.0 / total))
}

/// The 27 cells around a point's cell, nearest first (the cell, its faces, edges, corners).
const NEIGHBOURS: [[i64; 3]; 27] = {
    let mut out = [[0i64; 3]; 27];
    let mut n = 0;
    let mut level = 0;
    while level <= 3 {
        let mut i = 0;
        while i < 27 {
            let o = [
                (i % 3) as i64 - 1,
                ((i / 3) % 3) as i64 - 1,
                (i / 9) as i64 - 1,
            ];
            if o[0].abs() + o[1].abs() + o[2].abs() == level {
                out[n] = o;
                n += 1;
            }
            i += 1;
        }
        level += 1;
    }
    out
};

/// The two nearest feature points of Worley's cellular noise (one jittered point per unit
/// cell): `(F1, F2, ∇F1, ∇F2)`, the distances to the nearest and second-nearest points and
/// their gradients. F2 − F1 is zero on the boundaries between cells ("grains").
pub fn worley(p: Vec3, seed: u64) -> (f64, f64, Vec3, Vec3) {
    let cell = [
        p[0].floor() as i64,
        p[1].floor() as i64,
        p[2].floor() as i64,
    ];
    // Squared distance from p to the near and far faces of its cell, per axis.
    let below = [0, 1, 2].map(|a| (p[a] - cell[a] as f64).powi(2));
    let above = [0, 1, 2].map(|a| (1.0 - (p[a] - cell[a] as f64)).powi(2));
    let (mut d1, mut d2) = (f64::INFINITY, f64::INFINITY);
    let (mut q1, mut q2) = ([0.0; 3], [0.0; 3]);
    for off in NEIGHBOURS {
        // A neighbour cell farther than the second-nearest point so far cannot hold a nearer
        // feature point: skip hashing it.
        let gap: f64 = (0..3)
            .map(|a| match off[a] {
                -1 => below[a],
                1 => above[a],
                _ => 0.0,
            })
            .sum();
        if gap >= d2 {
            continue;
        }
        let c = [cell[0] + off[0], cell[1] + off[1], cell[2] + off[2]];
        let h = hash3(c[0], c[1], c[2], seed);
        let q = [
            c[0] as f64 + unit(h),
            c[1] as f64 + unit(mix(h ^ 0xA5A5)),
            c[2] as f64 + unit(mix(h ^ 0x5A5A)),
        ];
        let r = sub(p, q);
        // Squared distances: the square root (monotone) is taken of the two winners only.
        let d = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
        if d < d1 {
            (d2, q2) = (d1, q1);
            (d1, q1) = (d, q);
        } else if d < d2 {
            (d2, q2) = (d, q);
        }
    }
    let (d1, d2) = (d1.sqrt(), d2.sqrt());
    let unit_dir = |q: Vec3, d: f64| {
        if d > 0.0 {
            scale(sub(p, q), 1.0 / d)
        } else {
            [0.0; 3]
        }
    };
    (d1, d2, unit_dir(q1, d1), unit_dir(q2, d2))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fd(f: impl Fn(Vec3) -> f64, p: Vec3) -> Vec3 {
        let h = 1e-6;
        let mut g = [0.0; 3];
        for k in 0..3 {
            let (mut a, mut b) = (p, p);
            a[k] += h;
            b[k] -= h;
            g[k] = (f(a) - f(b)) / (2.0 * h);
        }
        g
    }

    #[test]
    fn perlin_gradient_matches_finite_differences() {
        for i in 0..50 {
            let p = [
                0.37 * i as f64,
                1.1 - 0.13 * i as f64,
                0.71 * (i as f64).sin(),
            ];
            let (_, g) = perlin(p, 3);
            let n = fd(|x| perlin(x, 3).0, p);
            for k in 0..3 {
                assert!((g[k] - n[k]).abs() < 1e-6, "{p:?}: {g:?} vs {n:?}");
            }
        }
    }

    #[test]
    fn pruned_worley_equals_the_full_27_cell_search() {
        for i in 0..2000 {
            let s = i as f64;
            let p = [
                (s * 0.731).sin() * 7.0,
                (s * 0.193).cos() * 5.0,
                s * 0.0137 - 9.0,
            ];
            let cell = p.map(|c| c.floor() as i64);
            let mut d: Vec<f64> = (0..27)
                .map(|n| {
                    let c = [
                        cell[0] + n % 3 - 1,
                        cell[1] + (n / 3) % 3 - 1,
                        cell[2] + n / 9 - 1,
                    ];
                    let h = hash3(c[0], c[1], c[2], 4);
                    let q = [
                        c[0] as f64 + unit(h),
                        c[1] as f64 + unit(mix(h ^ 0xA5A5)),
                        c[2] as f64 + unit(mix(h ^ 0x5A5A)),
                    ];
                    let r = sub(p, q);
                    (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt()
                })
                .collect();
            d.sort_by(f64::total_cmp);
            let (f1, f2, _, _) = worley(p, 4);
            assert_eq!((f1, f2), (d[0], d[1]), "at {p:?}");
        }
    }

    #[test]
    fn worley_orders_its_distances() {
        for i in 0..50 {
            let p = [0.3 * i as f64, -0.2 * i as f64, 0.05 * i as f64];
            let (f1, f2, _, _) = worley(p, 9);
            assert!(f1 <= f2 && f1 < 1.8);
        }
    }
}
