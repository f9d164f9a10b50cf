//! The embedding mesh: a body-centred-cubic (BCC) lattice tetrahedralisation clipped to a
//! closed surface (the usual embedding mesh of fracture simulators; Molino, Bridson, Teran,
//! Fedkiw 2003 use the same lattice).
//!
//! The lattice has a node at every cube corner and every cube centre. Each pair of face-adjacent
//! cubes spans four tets, one per edge of the square they share: (centre, centre', edge). All
//! tets are congruent, with dihedral angles of 60° and 90°, so the mesh has no slivers.
//!
//! A tet is kept when it overlaps the solid: its centroid is inside, or a surface triangle
//! intersects it (separating-axis test, touching counts). The kept tets therefore cover the
//! whole solid, and their boundary (the cage, `DESIGN.md` §2.3) encloses the surface.

// Index loops over 3 × 3 matrices and parallel arrays read as the math they implement.
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;

use super::SimError;
use crate::mesh::inside::{inside, vertical_crossing};
use crate::mesh::tet::{signed_volume, RestFaces, TET_FACES};
use crate::mesh::vec3::{bounding_box, cross, dot, sub, Vec3};
use crate::mesh::UnionFind;

/// How to size the lattice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LatticeSize {
    /// About this many tets (within roughly 15 %): the cell size is searched for.
    Tets(usize),
    /// This cube edge length, in surface units.
    Cell(f64),
}

/// Fewest tets [`LatticeSize::Tets`] accepts: fewer cannot resolve a crack.
pub const MIN_TETS: usize = 24;
/// Most tets the lattice builds (about 1 GB of simulation state beyond this).
pub const MAX_TETS: usize = 2_000_000;

/// A lattice tet mesh clipped to a surface.
#[derive(Debug, Clone)]
pub struct Lattice {
    /// #V × 3 node positions.
    pub vertices: Vec<Vec3>,
    /// #T × 4 tets, positively oriented.
    pub tets: Vec<[u32; 4]>,
    /// #T fraction of each tet's volume inside the surface, in `[0, 1]` (sampled at
    /// [`SAMPLES`] points per tet the surface crosses; exactly 1 for tets it does not cross).
    pub inside_fraction: Vec<f64>,
    /// The cube edge length used.
    pub cell: f64,
}

/// Barycentric sample points per tet for the inside fraction: the order-5 barycentric grid
/// shifted inward, `((a + ¼) / 6, (b + ¼) / 6, (c + ¼) / 6, (d + ¼) / 6)` with a+b+c+d = 5.
pub const SAMPLES: usize = 56;

fn sample_weights() -> Vec<[f64; 4]> {
    let n = 5;
    let mut out = Vec::with_capacity(SAMPLES);
    for a in 0..=n {
        for b in 0..=n - a {
            for c in 0..=n - a - b {
                let d = n - a - b - c;
                out.push([a, b, c, d].map(|x| (x as f64 + 0.25) / (n as f64 + 1.0)));
            }
        }
    }
    out
}

/// Build the clipped lattice of a closed, outward surface (`vertices` #V × 3, `faces` #F × 3,
/// checked by the caller with [`crate::mesh::tri::surface_problems`]).
///
/// Tets follow the order of the cube pairs (z-layer, then y, x, axis, edge) and nodes the order
/// in which those tets first use them, so the result is deterministic whatever the thread
/// count (layers are built in parallel and merged in order).
pub fn lattice(
    vertices: &[Vec3],
    faces: &[[u32; 3]],
    size: LatticeSize,
) -> Result<Lattice, SimError> {
    let (lo, hi) = bounding_box(vertices).ok_or(SimError::EmptySurface)?;
    let extent = sub(hi, lo);
    let diag = dot(extent, extent).sqrt();
    let volume = crate::mesh::tri::signed_volume(vertices, faces);
    if !(volume > 0.0) || !(diag > 0.0) {
        return Err(SimError::EmptySurface);
    }
    match size {
        LatticeSize::Cell(h) => {
            if !(h > 0.0) || !h.is_finite() {
                return Err(SimError::BadParameter {
                    name: "cell",
                    value: h,
                    why: "must be a positive length",
                });
            }
            // Rough count before building anything: 12 tets per cube inside the solid.
            let estimate = 12.0 * volume / (h * h * h);
            if estimate > MAX_TETS as f64 {
                return Err(SimError::TooManyTets {
                    requested: estimate as usize,
                });
            }
            build(vertices, faces, lo, hi, h, Mode::Full)
        }
        LatticeSize::Tets(n) => {
            if n < MIN_TETS {
                return Err(SimError::TooFewTets { requested: n });
            }
            if n > MAX_TETS {
                return Err(SimError::TooManyTets { requested: n });
            }
            // The count is near 12 V / h³ plus the overhang: search h on the cheap upper bound,
            // then correct it with the exact count until within 10 % (or the best of four).
            let mut h = (12.0 * volume / n as f64).cbrt();
            let target = |mode| -> Result<f64, SimError> {
                let mut h = h;
                let mut best = (f64::INFINITY, h);
                for _ in 0..8 {
                    let count = build(vertices, faces, lo, hi, h, mode)?.tets.len().max(1) as f64;
                    let ratio = count / n as f64;
                    if ratio.ln().abs() < best.0 {
                        best = (ratio.ln().abs(), h);
                    }
                    if (ratio - 1.0).abs() < 0.05 {
                        break;
                    }
                    h *= ratio.cbrt();
                }
                Ok(best.1)
            };
            h = target(Mode::Estimate)?;
            let mut best = (f64::INFINITY, h);
            for _ in 0..4 {
                let exact = build(vertices, faces, lo, hi, h, Mode::Count)?
                    .tets
                    .len()
                    .max(1);
                let ratio = exact as f64 / n as f64;
                if ratio.ln().abs() < best.0 {
                    best = (ratio.ln().abs(), h);
                }
                if (ratio - 1.0).abs() < 0.1 {
                    break;
                }
                h *= ratio.cbrt();
            }
            h = best.1;
            let l = build(vertices, faces, lo, hi, h, Mode::Full)?;
            if l.tets.len() < MIN_TETS {
                return Err(SimError::TooFewTets {
                    requested: l.tets.len(),
                });
            }
            Ok(l)
        }
    }
}

/// Triangles binned on a regular grid of cubes (a cube lists every triangle whose bounding box
/// overlaps it), plus columns along z for the inside test.
struct Bins {
    lo: Vec3,
    h: f64,
    n: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
    col_start: Vec<u32>,
    col_items: Vec<u32>,
    /// Columns are [`COLUMN_SPLIT`] times finer than the cubes, so inside tests scan few
    /// triangles.
    col_n: [usize; 2],
}

/// Inclusive index ranges of cubes along x, y, z, and of columns along x, y.
type CellRange = [[usize; 2]; 3];
type ColumnRange = [[usize; 2]; 2];
/// A kept tet before node numbering: lattice node ids, corner positions, inside fraction.
type RawTet = ([usize; 4], [Vec3; 4], f64);

/// Columns of the inside test per cube edge.
const COLUMN_SPLIT: usize = 4;

impl Bins {
    fn col_range(&self, a: Vec3, b: Vec3) -> [[usize; 2]; 2] {
        let ch = self.h / COLUMN_SPLIT as f64;
        let eps = 1e-9 * self.h;
        let mut r = [[0; 2]; 2];
        for k in 0..2 {
            let i0 = ((a[k] - eps - self.lo[k]) / ch).floor().max(0.0) as usize;
            let i1 = ((b[k] + eps - self.lo[k]) / ch).floor().max(0.0) as usize;
            r[k] = [i0.min(self.col_n[k] - 1), i1.min(self.col_n[k] - 1)];
        }
        r
    }

    fn cell_range(&self, a: Vec3, b: Vec3) -> [[usize; 2]; 3] {
        let mut r = [[0; 2]; 3];
        let eps = 1e-9 * self.h;
        for k in 0..3 {
            let i0 = ((a[k] - eps - self.lo[k]) / self.h).floor().max(0.0) as usize;
            let i1 = ((b[k] + eps - self.lo[k]) / self.h).floor().max(0.0) as usize;
            r[k] = [i0.min(self.n[k] - 1), i1.min(self.n[k] - 1)];
        }
        r
    }

    fn new(vertices: &[Vec3], faces: &[[u32; 3]], lo: Vec3, h: f64, n: [usize; 3]) -> Self {
        let mut bins = Bins {
            lo,
            h,
            n,
            start: vec![],
            items: vec![],
            col_start: vec![],
            col_items: vec![],
            col_n: [n[0] * COLUMN_SPLIT, n[1] * COLUMN_SPLIT],
        };
        let cells = n[0] * n[1] * n[2];
        let cn = bins.col_n;
        let cols = cn[0] * cn[1];
        let mut count = vec![0u32; cells + 1];
        let mut col_count = vec![0u32; cols + 1];
        let (ranges, col_ranges): (Vec<CellRange>, Vec<ColumnRange>) = faces
            .iter()
            .map(|f| {
                let p = f.map(|v| vertices[v as usize]);
                let (a, b) = bounding_box(&p).expect("three points");
                (bins.cell_range(a, b), bins.col_range(a, b))
            })
            .unzip();
        let cell_id = |i: usize, j: usize, k: usize| i + n[0] * (j + n[1] * k);
        for (r, cr) in ranges.iter().zip(&col_ranges) {
            for k in r[2][0]..=r[2][1] {
                for j in r[1][0]..=r[1][1] {
                    for i in r[0][0]..=r[0][1] {
                        count[cell_id(i, j, k) + 1] += 1;
                    }
                }
            }
            for j in cr[1][0]..=cr[1][1] {
                for i in cr[0][0]..=cr[0][1] {
                    col_count[i + cn[0] * j + 1] += 1;
                }
            }
        }
        for c in 0..cells {
            count[c + 1] += count[c];
        }
        for c in 0..cols {
            col_count[c + 1] += col_count[c];
        }
        let mut items = vec![0u32; count[cells] as usize];
        let mut col_items = vec![0u32; col_count[cols] as usize];
        let mut fill = count.clone();
        let mut col_fill = col_count.clone();
        for (t, (r, cr)) in ranges.iter().zip(&col_ranges).enumerate() {
            for k in r[2][0]..=r[2][1] {
                for j in r[1][0]..=r[1][1] {
                    for i in r[0][0]..=r[0][1] {
                        let c = cell_id(i, j, k);
                        items[fill[c] as usize] = t as u32;
                        fill[c] += 1;
                    }
                }
            }
            for j in cr[1][0]..=cr[1][1] {
                for i in cr[0][0]..=cr[0][1] {
                    let c = i + cn[0] * j;
                    col_items[col_fill[c] as usize] = t as u32;
                    col_fill[c] += 1;
                }
            }
        }
        bins.start = count;
        bins.items = items;
        bins.col_start = col_count;
        bins.col_items = col_items;
        bins
    }

    fn cell(&self, c: usize) -> &[u32] {
        &self.items[self.start[c] as usize..self.start[c + 1] as usize]
    }

    fn column(&self, p: Vec3) -> &[u32] {
        let ch = self.h / COLUMN_SPLIT as f64;
        let i = (((p[0] - self.lo[0]) / ch).floor().max(0.0) as usize).min(self.col_n[0] - 1);
        let j = (((p[1] - self.lo[1]) / ch).floor().max(0.0) as usize).min(self.col_n[1] - 1);
        let c = i + self.col_n[0] * j;
        &self.col_items[self.col_start[c] as usize..self.col_start[c + 1] as usize]
    }
}

/// Separating-axis test: do tet `t` and triangle `f` intersect (touching counts)?
fn tet_meets_triangle(t: [Vec3; 4], f: [Vec3; 3]) -> bool {
    let tet_edges = [
        sub(t[1], t[0]),
        sub(t[2], t[0]),
        sub(t[3], t[0]),
        sub(t[2], t[1]),
        sub(t[3], t[1]),
        sub(t[3], t[2]),
    ];
    let tri_edges = [sub(f[1], f[0]), sub(f[2], f[1]), sub(f[0], f[2])];
    let separates = |axis: Vec3| -> bool {
        let len2 = dot(axis, axis);
        if len2 < 1e-30 {
            return false;
        }
        let (mut a0, mut a1) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in t {
            let d = dot(p, axis);
            a0 = a0.min(d);
            a1 = a1.max(d);
        }
        let (mut b0, mut b1) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in f {
            let d = dot(p, axis);
            b0 = b0.min(d);
            b1 = b1.max(d);
        }
        let slack = 1e-12 * (a1 - a0).abs().max(b1 - b0).max(len2.sqrt()) * len2.sqrt();
        a1 + slack < b0 || b1 + slack < a0
    };
    for k in TET_FACES {
        if separates(cross(sub(t[k[1]], t[k[0]]), sub(t[k[2]], t[k[0]]))) {
            return false;
        }
    }
    if separates(cross(tri_edges[0], tri_edges[1])) {
        return false;
    }
    for e in tet_edges {
        for g in tri_edges {
            if separates(cross(e, g)) {
                return false;
            }
        }
    }
    true
}

/// How much of the lattice to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Every tet of a cube pair the surface's bounding boxes touch, or inside: an upper bound
    /// of the count, cheap enough for the cell-size search.
    Estimate,
    /// The exact kept tets, fractions left at 1.
    Count,
    /// The exact kept tets with their sampled inside fractions.
    Full,
}

/// Build the lattice with cell `h` (see [`Mode`]).
fn build(
    vertices: &[Vec3],
    faces: &[[u32; 3]],
    lo: Vec3,
    hi: Vec3,
    h: f64,
    mode: Mode,
) -> Result<Lattice, SimError> {
    // One cell of padding on every side, so the cubes the surface touches all have neighbours.
    let origin = [lo[0] - h, lo[1] - h, lo[2] - h];
    let mut n = [0usize; 3];
    for k in 0..3 {
        n[k] = ((hi[k] - origin[k]) / h).ceil() as usize + 1;
    }
    let cells = n[0] as f64 * n[1] as f64 * n[2] as f64;
    if cells * 12.0 > 40.0 * MAX_TETS as f64 {
        return Err(SimError::TooManyTets {
            requested: (cells * 12.0) as usize,
        });
    }
    let bins = Bins::new(vertices, faces, origin, h, n);
    let triangle = |t: u32| faces[t as usize].map(|v| vertices[v as usize]);
    let cell_id = |i: usize, j: usize, k: usize| i + n[0] * (j + n[1] * k);
    let corners = (n[0] + 1) * (n[1] + 1) * (n[2] + 1);
    let corner_id = |i: usize, j: usize, k: usize| i + (n[0] + 1) * (j + (n[1] + 1) * k);
    let corner_pos = |i: usize, j: usize, k: usize| {
        [
            origin[0] + i as f64 * h,
            origin[1] + j as f64 * h,
            origin[2] + k as f64 * h,
        ]
    };
    let centre_pos = |c: [usize; 3]| {
        [
            origin[0] + (c[0] as f64 + 0.5) * h,
            origin[1] + (c[1] as f64 + 0.5) * h,
            origin[2] + (c[2] as f64 + 0.5) * h,
        ]
    };
    // Inside flags of the cube centres, one vertical ray per column of centres. A tet that no
    // triangle meets lies on one side of the surface, the side of its centre corners.
    let mut centre_inside = vec![false; n[0] * n[1] * n[2]];
    let mut zs: Vec<f64> = Vec::new();
    for j in 0..n[1] {
        for i in 0..n[0] {
            let p = centre_pos([i, j, 0]);
            zs.clear();
            zs.extend(
                bins.column(p)
                    .iter()
                    .filter_map(|&t| vertical_crossing(triangle(t), p)),
            );
            zs.sort_unstable_by(f64::total_cmp);
            for k in 0..n[2] {
                let z = centre_pos([i, j, k])[2];
                let above = zs.len() - zs.partition_point(|&x| x <= z);
                centre_inside[cell_id(i, j, k)] = above % 2 == 1;
            }
        }
    }
    let weights = sample_weights();
    // One z-layer of cubes (and their +x, +y, +z neighbours) at a time, in parallel; the layers
    // are merged in order, so the result does not depend on the thread count.
    let layer = |k: usize| -> Vec<RawTet> {
        let mut out = Vec::new();
        let mut candidates: Vec<u32> = Vec::new();
        for j in 0..n[1] {
            for i in 0..n[0] {
                let c = [i, j, k];
                for axis in 0..3 {
                    let mut d = c;
                    d[axis] += 1;
                    if d[axis] >= n[axis] {
                        continue;
                    }
                    let (ca, cb) = (cell_id(c[0], c[1], c[2]), cell_id(d[0], d[1], d[2]));
                    // The shared square: corners at index d[axis] along `axis`.
                    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                    let mut sq = [[0usize; 3]; 4];
                    for (q, (du, dv)) in [(0, 0), (1, 0), (1, 1), (0, 1)].into_iter().enumerate() {
                        let mut p = [0usize; 3];
                        p[axis] = d[axis];
                        p[u] = c[u] + du;
                        p[v] = c[v] + dv;
                        sq[q] = p;
                    }
                    candidates.clear();
                    candidates.extend_from_slice(bins.cell(ca));
                    candidates.extend_from_slice(bins.cell(cb));
                    candidates.sort_unstable();
                    candidates.dedup();
                    if candidates.is_empty() && !centre_inside[ca] {
                        continue;
                    }
                    for e in 0..4 {
                        let (p, q) = (sq[e], sq[(e + 1) % 4]);
                        let mut ids = [
                            corners + ca,
                            corners + cb,
                            corner_id(p[0], p[1], p[2]),
                            corner_id(q[0], q[1], q[2]),
                        ];
                        let mut pos = [
                            centre_pos(c),
                            centre_pos(d),
                            corner_pos(p[0], p[1], p[2]),
                            corner_pos(q[0], q[1], q[2]),
                        ];
                        if signed_volume(pos[0], pos[1], pos[2], pos[3]) < 0.0 {
                            ids.swap(2, 3);
                            pos.swap(2, 3);
                        }
                        if mode == Mode::Estimate {
                            // The count only: every tet of a cube pair the surface may touch.
                            out.push((ids, pos, 1.0));
                            continue;
                        }
                        let (tlo, thi) = bounding_box(&pos).expect("four points");
                        let crossed = candidates.iter().any(|&t| {
                            let f = faces[t as usize].map(|x| vertices[x as usize]);
                            let (flo, fhi) = bounding_box(&f).expect("three points");
                            (0..3).all(|x| flo[x] <= thi[x] && tlo[x] <= fhi[x])
                                && tet_meets_triangle(pos, f)
                        });
                        if !crossed && !centre_inside[ca] {
                            continue;
                        }
                        let frac = if !crossed || mode == Mode::Count {
                            1.0
                        } else {
                            let inside_count = weights
                                .iter()
                                .filter(|w| {
                                    let p = [0, 1, 2].map(|x| {
                                        w[0] * pos[0][x]
                                            + w[1] * pos[1][x]
                                            + w[2] * pos[2][x]
                                            + w[3] * pos[3][x]
                                    });
                                    inside(bins.column(p).iter().map(|&t| triangle(t)), p)
                                })
                                .count();
                            inside_count as f64 / weights.len() as f64
                        };
                        out.push((ids, pos, frac));
                    }
                }
            }
        }
        out
    };
    let layers: Vec<Vec<RawTet>> = (0..n[2]).into_par_iter().map(layer).collect();
    let mut node_of: Vec<u32> = vec![u32::MAX; corners + n[0] * n[1] * n[2]];
    let mut tets: Vec<[u32; 4]> = Vec::new();
    let mut fraction: Vec<f64> = Vec::new();
    let mut positions: Vec<Vec3> = Vec::new();
    for (ids, pos, frac) in layers.into_iter().flatten() {
        let mut tet = [0u32; 4];
        for (s, &id) in ids.iter().enumerate() {
            if node_of[id] == u32::MAX {
                node_of[id] = positions.len() as u32;
                positions.push(pos[s]);
            }
            tet[s] = node_of[id];
        }
        tets.push(tet);
        fraction.push(frac);
    }
    if tets.len() > MAX_TETS {
        return Err(SimError::TooManyTets {
            requested: tets.len(),
        });
    }
    Ok(Lattice {
        vertices: positions,
        tets,
        inside_fraction: fraction,
        cell: h,
    })
}

/// Connected components of a tet mesh through shared faces: #T component id per tet (numbered
/// in order of first tet) and the number of components.
pub fn tet_components(tets: &[[u32; 4]], node_count: usize) -> (Vec<u32>, usize) {
    let identity: Vec<u32> = (0..node_count as u32).collect();
    let faces = RestFaces::build(tets, &identity);
    let mut sets = UnionFind::new(tets.len());
    for [a, b] in &faces.interior {
        sets.union(a.tet, b.tet);
    }
    let mut id = vec![u32::MAX; tets.len()];
    let mut out = vec![0u32; tets.len()];
    let mut count = 0;
    for t in 0..tets.len() {
        let r = sets.find(t as u32) as usize;
        if id[r] == u32::MAX {
            id[r] = count;
            count += 1;
        }
        out[t] = id[r];
    }
    (out, count as usize)
}
