//! A bounding-volume hierarchy over triangles for exact closest-point queries.
//!
//! Small and specialised (binary, median split on the widest centroid axis, leaves of up to 4
//! triangles, f64 throughout): the stress proxy and the voxelizer only need exact distances,
//! and this avoids a heavy dependency for ~100 lines. Queries are read-only and thread-safe.

use super::FieldError;
use crate::mesh::tri::closest_point_triangle;
use crate::mesh::vec3::{add, dot, scale, sub, Vec3};

const LEAF: usize = 4;

#[derive(Debug, Clone, Copy)]
struct Node {
    lo: Vec3,
    hi: Vec3,
    /// Leaf: first triangle in `order`; inner: index of the left child (right = left + 1).
    start: u32,
    /// Leaf: number of triangles; inner: 0.
    count: u32,
}

/// A BVH over the triangles of a mesh (their positions copied in, so it stands alone).
#[derive(Debug, Clone)]
pub struct TriangleBvh {
    nodes: Vec<Node>,
    /// Triangle corners in leaf order.
    tris: Vec<[Vec3; 3]>,
    /// The input face of each entry of `tris`.
    face: Vec<u32>,
}

/// Check a triangle mesh: finite vertices, face ids in range, at least one face.
///
/// `vertices`: #V × 3; `faces`: #F × 3. `what` names the mesh in the error.
pub fn check_mesh(
    what: &'static str,
    vertices: &[Vec3],
    faces: &[[u32; 3]],
    fix_empty: &'static str,
) -> Result<(), FieldError> {
    if faces.is_empty() {
        return Err(FieldError::Empty {
            what,
            fix: fix_empty,
        });
    }
    if let Some(i) = vertices
        .iter()
        .position(|v| v.iter().any(|x| !x.is_finite()))
    {
        return Err(FieldError::NotFinite {
            what: if what == "crack" {
                "crack vertices"
            } else {
                "mesh vertices"
            },
            index: i,
        });
    }
    for (k, f) in faces.iter().enumerate() {
        if let Some(&v) = f.iter().find(|&&v| v as usize >= vertices.len()) {
            return Err(FieldError::FaceIndex {
                what,
                face: k,
                vertex: v,
                count: vertices.len(),
            });
        }
    }
    Ok(())
}

impl TriangleBvh {
    /// Build over `faces` (#F × 3 into `vertices` #V × 3); ids must be in range (see
    /// [`check_mesh`]).
    pub fn build(vertices: &[Vec3], faces: &[[u32; 3]]) -> Self {
        let mut items: Vec<(u32, Vec3)> = faces
            .iter()
            .enumerate()
            .map(|(k, f)| {
                let p = f.map(|v| vertices[v as usize]);
                (k as u32, scale(add(add(p[0], p[1]), p[2]), 1.0 / 3.0))
            })
            .collect();
        let mut bvh = TriangleBvh {
            nodes: Vec::with_capacity(2 * faces.len() / LEAF + 1),
            tris: Vec::with_capacity(faces.len()),
            face: Vec::with_capacity(faces.len()),
        };
        let corners = |k: u32| faces[k as usize].map(|v| vertices[v as usize]);
        bvh.nodes.push(Node {
            lo: [0.0; 3],
            hi: [0.0; 3],
            start: 0,
            count: 0,
        });
        bvh.split(0, &mut items, &corners);
        bvh
    }

    fn split(
        &mut self,
        node: usize,
        items: &mut [(u32, Vec3)],
        corners: &impl Fn(u32) -> [Vec3; 3],
    ) {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        let (mut clo, mut chi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for (k, c) in items.iter() {
            for p in corners(*k) {
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
            for a in 0..3 {
                clo[a] = clo[a].min(c[a]);
                chi[a] = chi[a].max(c[a]);
            }
        }
        self.nodes[node].lo = lo;
        self.nodes[node].hi = hi;
        if items.len() <= LEAF {
            self.nodes[node].start = self.tris.len() as u32;
            self.nodes[node].count = items.len() as u32;
            for (k, _) in items.iter() {
                self.tris.push(corners(*k));
                self.face.push(*k);
            }
            return;
        }
        let axis = (0..3)
            .max_by(|&a, &b| (chi[a] - clo[a]).total_cmp(&(chi[b] - clo[b])))
            .unwrap_or(0);
        let mid = items.len() / 2;
        items.select_nth_unstable_by(mid, |a, b| {
            a.1[axis].total_cmp(&b.1[axis]).then(a.0.cmp(&b.0))
        });
        let left = self.nodes.len();
        let empty = Node {
            lo: [0.0; 3],
            hi: [0.0; 3],
            start: 0,
            count: 0,
        };
        self.nodes.push(empty);
        self.nodes.push(empty);
        self.nodes[node].start = left as u32;
        let (a, b) = items.split_at_mut(mid);
        self.split(left, a, corners);
        self.split(left + 1, b, corners);
    }

    /// The closest point of the mesh to `x`: `(squared distance, closest point, face)`. A
    /// non-finite `x` gives `(NaN, x, u32::MAX)`.
    pub fn closest(&self, x: Vec3) -> (f64, Vec3, u32) {
        self.closest_within(x, f64::INFINITY)
            .unwrap_or((f64::NAN, x, u32::MAX))
    }

    /// Like [`closest`](Self::closest), but only looking within squared distance `max_d2`;
    /// `None` when nothing is that close.
    pub fn closest_within(&self, x: Vec3, max_d2: f64) -> Option<(f64, Vec3, u32)> {
        let mut best: Option<(f64, Vec3, u32)> = None;
        let mut bound = max_d2;
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let n = self.nodes[stack[top] as usize];
            if box_distance2(x, n.lo, n.hi) > bound {
                continue;
            }
            if n.count > 0 {
                for t in n.start..n.start + n.count {
                    let tri = &self.tris[t as usize];
                    let c = closest_point_triangle(x, tri[0], tri[1], tri[2]).0;
                    let r = sub(x, c);
                    let d2 = dot(r, r);
                    if d2 <= bound && best.map_or(true, |b| d2 < b.0) {
                        bound = d2;
                        best = Some((d2, c, self.face[t as usize]));
                    }
                }
            } else {
                // Visit the nearer child first: push it last.
                let (l, r) = (n.start as usize, n.start as usize + 1);
                let dl = box_distance2(x, self.nodes[l].lo, self.nodes[l].hi);
                let dr = box_distance2(x, self.nodes[r].lo, self.nodes[r].hi);
                let (first, second) = if dl <= dr { (l, r) } else { (r, l) };
                stack[top] = second as u32;
                stack[top + 1] = first as u32;
                top += 2;
            }
        }
        best
    }

    /// Whether some triangle's bounding box is within squared distance `max_d2` of the box
    /// `[lo, hi]` (true whenever a triangle is within that distance).
    pub fn any_near_box(&self, lo: Vec3, hi: Vec3, max_d2: f64) -> bool {
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let n = self.nodes[n as usize];
            if box_box_distance2(lo, hi, n.lo, n.hi) > max_d2 {
                continue;
            }
            if n.count > 0 {
                for tri in &self.tris[n.start as usize..(n.start + n.count) as usize] {
                    let tlo = [0, 1, 2].map(|a| tri[0][a].min(tri[1][a]).min(tri[2][a]));
                    let thi = [0, 1, 2].map(|a| tri[0][a].max(tri[1][a]).max(tri[2][a]));
                    if box_box_distance2(lo, hi, tlo, thi) <= max_d2 {
                        return true;
                    }
                }
            } else {
                stack.push(n.start + 1);
                stack.push(n.start);
            }
        }
        false
    }

    /// Every triangle whose bounding box is within squared distance `max_d2` of the box
    /// `[lo, hi]` (a superset of the triangles within that distance): `(corners, triangle box
    /// min, triangle box max, position in leaf order)`, in leaf order.
    pub fn triangles_near_box(
        &self,
        lo: Vec3,
        hi: Vec3,
        max_d2: f64,
    ) -> Vec<([Vec3; 3], Vec3, Vec3, u32)> {
        let mut out = Vec::new();
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let n = self.nodes[n as usize];
            if box_box_distance2(lo, hi, n.lo, n.hi) > max_d2 {
                continue;
            }
            if n.count > 0 {
                for t in n.start..n.start + n.count {
                    let tri = self.tris[t as usize];
                    let tlo = [0, 1, 2].map(|a| tri[0][a].min(tri[1][a]).min(tri[2][a]));
                    let thi = [0, 1, 2].map(|a| tri[0][a].max(tri[1][a]).max(tri[2][a]));
                    if box_box_distance2(lo, hi, tlo, thi) <= max_d2 {
                        out.push((tri, tlo, thi, t));
                    }
                }
            } else {
                stack.push(n.start + 1);
                stack.push(n.start);
            }
        }
        out.sort_by_key(|t| t.3);
        out
    }

    /// The bounding box `(min, max)` of every triangle.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        (self.nodes[0].lo, self.nodes[0].hi)
    }
}

/// Squared distance from `x` to the box `[lo, hi]` (0 inside).
#[inline]
pub fn box_distance2(x: Vec3, lo: Vec3, hi: Vec3) -> f64 {
    let mut d = 0.0;
    for a in 0..3 {
        let e = (lo[a] - x[a]).max(0.0).max(x[a] - hi[a]);
        d += e * e;
    }
    d
}

/// Squared distance between the boxes `[alo, ahi]` and `[blo, bhi]` (0 when they overlap).
#[inline]
pub fn box_box_distance2(alo: Vec3, ahi: Vec3, blo: Vec3, bhi: Vec3) -> f64 {
    let mut d = 0.0;
    for a in 0..3 {
        let e = (alo[a] - bhi[a]).max(0.0).max(blo[a] - ahi[a]);
        d += e * e;
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_matches_brute_force() {
        // A small fan of triangles in different planes.
        let vertices: Vec<Vec3> = (0..30)
            .map(|i| {
                let t = i as f64 * 0.7;
                [
                    t.cos() * (1.0 + 0.1 * i as f64),
                    t.sin(),
                    0.3 * (t * 1.3).sin(),
                ]
            })
            .collect();
        let faces: Vec<[u32; 3]> = (0..28).map(|i| [i, i + 1, i + 2]).collect();
        let bvh = TriangleBvh::build(&vertices, &faces);
        for i in 0..200 {
            let s = i as f64;
            let p = [
                (s * 0.37).sin() * 3.0,
                (s * 0.91).cos() * 2.0,
                (s * 0.13).sin(),
            ];
            let brute = faces
                .iter()
                .map(|f| {
                    let c = closest_point_triangle(
                        p,
                        vertices[f[0] as usize],
                        vertices[f[1] as usize],
                        vertices[f[2] as usize],
                    )
                    .0;
                    dot(sub(p, c), sub(p, c))
                })
                .fold(f64::INFINITY, f64::min);
            let (d2, _, _) = bvh.closest(p);
            assert!(
                (d2 - brute).abs() <= 1e-12 * brute.max(1.0),
                "{d2} vs {brute}"
            );
        }
    }
}
