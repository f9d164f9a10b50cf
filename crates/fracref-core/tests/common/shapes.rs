//! Procedural closed surfaces (icosphere, torus, box) and crack networks (planes, spheres,
//! wavy sheets, junctions of three or four pieces, slits) for the assembly tests and benches.
#![allow(dead_code)]

use std::collections::HashMap;

use fracref_core::mesh::vec3::{add, cross, dot, norm, scale, sub, Vec3};
use fracref_core::refine::{RefinedCrack, VertexKind};

/// A triangle mesh: #V × 3 positions, #F × 3 faces.
pub type Mesh = (Vec<Vec3>, Vec<[u32; 3]>);

fn unit(v: Vec3) -> Vec3 {
    scale(v, 1.0 / norm(v))
}

/// An icosphere of radius `r` around `c`, `level` times subdivided (20·4^level faces),
/// outward.
pub fn icosphere(level: u32, r: f64, c: Vec3) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|&p| unit(p))
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut next = Vec::with_capacity(f.len() * 4);
        for t in &f {
            let m = [0, 1, 2].map(|k| {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    v.push(unit(add(v[a as usize], v[b as usize])));
                    (v.len() - 1) as u32
                })
            });
            next.push([t[0], m[0], m[2]]);
            next.push([t[1], m[1], m[0]]);
            next.push([t[2], m[2], m[1]]);
            next.push([m[0], m[1], m[2]]);
        }
        f = next;
    }
    (v.iter().map(|&p| add(scale(p, r), c)).collect(), f)
}

/// A torus around the z axis (major radius `big`, minor `small`), `n × m` quads, outward.
pub fn torus(n: usize, m: usize, big: f64, small: f64) -> Mesh {
    let mut v = Vec::new();
    for i in 0..n {
        let u = i as f64 / n as f64 * std::f64::consts::TAU;
        for j in 0..m {
            let w = j as f64 / m as f64 * std::f64::consts::TAU;
            let rr = big + small * w.cos();
            v.push([rr * u.cos(), rr * u.sin(), small * w.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((i % n) * m + (j % m)) as u32;
    let mut f = Vec::new();
    for i in 0..n {
        for j in 0..m {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            f.push([a, b, c]);
            f.push([a, c, d]);
        }
    }
    (v, f)
}

/// The box `[lo, hi]` with every side split into `n × n` squares (two triangles each), outward.
pub fn boxed(lo: Vec3, hi: Vec3, n: usize) -> Mesh {
    let mut v: Vec<Vec3> = Vec::new();
    let mut ids: HashMap<[i64; 3], u32> = HashMap::new();
    let mut f = Vec::new();
    let mut vid = |g: [usize; 3], v: &mut Vec<Vec3>| -> u32 {
        let key = g.map(|x| x as i64);
        *ids.entry(key).or_insert_with(|| {
            v.push(std::array::from_fn(|k| {
                lo[k] + (hi[k] - lo[k]) * g[k] as f64 / n as f64
            }));
            (v.len() - 1) as u32
        })
    };
    // For each axis and each side, a grid in the two other axes, wound outward.
    for axis in 0..3 {
        let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in [0, n] {
            for i in 0..n {
                for j in 0..n {
                    let at = |di: usize, dj: usize| {
                        let mut g = [0; 3];
                        g[axis] = side;
                        g[a] = i + di;
                        g[b] = j + dj;
                        g
                    };
                    let q = [at(0, 0), at(1, 0), at(1, 1), at(0, 1)];
                    let q = q.map(|g| vid(g, &mut v));
                    // (a, b, axis) is right-handed: a×b = +axis, so CCW in (a, b) faces +axis.
                    if side == n {
                        f.push([q[0], q[1], q[2]]);
                        f.push([q[0], q[2], q[3]]);
                    } else {
                        f.push([q[0], q[2], q[1]]);
                        f.push([q[0], q[3], q[2]]);
                    }
                }
            }
        }
    }
    (v, f)
}

/// A crack network under construction: faces with their pieces.
#[derive(Default)]
pub struct CrackBuilder {
    pub vertices: Vec<Vec3>,
    pub faces: Vec<[u32; 3]>,
    pub pieces: Vec<[u32; 2]>,
    shared: HashMap<[i64; 3], u32>,
}

impl CrackBuilder {
    /// A vertex; with `share`, one at the same position (to 1e-12) is reused (junction lines).
    pub fn vertex(&mut self, p: Vec3, share: bool) -> u32 {
        if share {
            let key = p.map(|x| (x * 1e12).round() as i64);
            if let Some(&i) = self.shared.get(&key) {
                return i;
            }
            self.vertices.push(p);
            let i = (self.vertices.len() - 1) as u32;
            self.shared.insert(key, i);
            return i;
        }
        self.vertices.push(p);
        (self.vertices.len() - 1) as u32
    }

    /// A sheet `x(s, t) = map(s, t)` for `s, t ∈ [0, 1]`, `n × m` quads, normal along
    /// ∂x/∂s × ∂x/∂t, separating `pieces = [back, front]`. Vertices where `share(s, t)` are
    /// shared with other sheets.
    pub fn sheet(
        &mut self,
        n: usize,
        m: usize,
        map: impl Fn(f64, f64) -> Vec3,
        pieces: [u32; 2],
        share: impl Fn(usize, usize) -> bool,
    ) {
        let mut id = vec![0u32; (n + 1) * (m + 1)];
        for i in 0..=n {
            for j in 0..=m {
                let p = map(i as f64 / n as f64, j as f64 / m as f64);
                id[i * (m + 1) + j] = self.vertex(p, share(i, j));
            }
        }
        for i in 0..n {
            for j in 0..m {
                let q = |a: usize, b: usize| id[(i + a) * (m + 1) + (j + b)];
                let (a, b, c, d) = (q(0, 0), q(1, 0), q(1, 1), q(0, 1));
                // Alternate diagonals so no direction is preferred.
                if (i + j) % 2 == 0 {
                    self.faces.extend([[a, b, c], [a, c, d]]);
                } else {
                    self.faces.extend([[a, b, d], [b, c, d]]);
                }
                self.pieces.extend([pieces, pieces]);
            }
        }
    }

    /// A square sheet of half-size `half` centred at `c` in the plane with normal `normal`
    /// (back piece 0, front piece 1 unless given).
    pub fn plane(&mut self, c: Vec3, normal: Vec3, half: f64, n: usize, pieces: [u32; 2]) {
        let nz = unit(normal);
        let helper = if nz[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let u = unit(cross(helper, nz));
        let w = cross(nz, u);
        self.sheet(
            n,
            n,
            |s, t| {
                add(
                    c,
                    add(
                        scale(u, (2.0 * s - 1.0) * half),
                        scale(w, (2.0 * t - 1.0) * half),
                    ),
                )
            },
            pieces,
            |_, _| false,
        );
    }

    /// `k` half-planes around the z axis at angles `2πi/k + phase`, radius `r`, height
    /// `[-h, h]`: sector i (between sheet i and i + 1) is piece `i`. The axis is a junction.
    pub fn junction(&mut self, k: usize, r: f64, h: f64, phase: f64, n: usize) {
        for i in 0..k {
            let a = std::f64::consts::TAU * i as f64 / k as f64 + phase;
            let dir = [a.cos(), a.sin(), 0.0];
            // x(s, t) = s r dir + t-height: ∂s × ∂t = dir × z, the direction of decreasing
            // angle, i.e. into sector i − 1; the back faces sector i.
            let prev = ((i + k - 1) % k) as u32;
            self.sheet(
                n,
                n,
                |s, t| [s * r * dir[0], s * r * dir[1], (2.0 * t - 1.0) * h],
                [i as u32, prev],
                |s, _| s == 0,
            );
        }
    }

    /// A closed sphere crack (radius `r` around `c`), outward: inside `pieces[0]`, outside
    /// `pieces[1]`.
    pub fn sphere(&mut self, level: u32, r: f64, c: Vec3, pieces: [u32; 2]) {
        let (v, f) = icosphere(level, r, c);
        let base = self.vertices.len() as u32;
        self.vertices.extend(v);
        for t in f {
            self.faces.push(t.map(|x| x + base));
            self.pieces.push(pieces);
        }
    }

    /// The network as a `RefinedCrack` (every face its own source, tets 0).
    pub fn build(self) -> RefinedCrack {
        let nv = self.vertices.len();
        let nf = self.faces.len();
        RefinedCrack {
            vertex_source_face: vec![0; nv],
            vertex_source_bary: vec![[1.0, 0.0, 0.0]; nv],
            vertex_kind: vec![VertexKind::Interior; nv],
            vertices: self.vertices,
            faces: self.faces,
            face_pieces: self.pieces,
            face_tets: vec![[0, 0]; nf],
            face_times: vec![0.0; nf],
            face_source: (0..nf as u32).collect(),
        }
    }
}

/// A wavy sheet `z = z0 + amp sin(fx) cos(fy)` over `[-half, half]²`: back (below) piece
/// `pieces[0]`, front (above) `pieces[1]`.
pub fn wavy(
    b: &mut CrackBuilder,
    z0: f64,
    amp: f64,
    freq: f64,
    half: f64,
    n: usize,
    pieces: [u32; 2],
) {
    b.sheet(
        n,
        n,
        |s, t| {
            let (x, y) = ((2.0 * s - 1.0) * half, (2.0 * t - 1.0) * half);
            [x, y, z0 + amp * (freq * x).sin() * (freq * y).cos()]
        },
        pieces,
        |_, _| false,
    );
}

/// One big tet around everything, of the given piece: the lookup for tests where far parts
/// of E all belong to one piece.
pub fn big_tet(piece: u32) -> (Vec<Vec3>, Vec<[u32; 4]>, Vec<u32>) {
    let s = 100.0;
    (
        vec![
            [-s, -s, -s],
            [3.0 * s, -s, -s],
            [-s, 3.0 * s, -s],
            [-s, -s, 3.0 * s],
        ],
        vec![[0, 1, 2, 3]],
        vec![piece],
    )
}

/// The signed distance of `p` from the plane through `c` with normal `n`.
pub fn plane_side(p: Vec3, c: Vec3, n: Vec3) -> f64 {
    dot(sub(p, c), n)
}
