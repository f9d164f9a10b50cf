//! How each crack vertex may move (`DESIGN.md` §4, constraints): free in a sheet or on a
//! junction curve (with the gradient summed over all its sheets, which is what the full
//! gradient is there), sliding on the cage surface at a sheet boundary (closest-point
//! projection after the step), fixed on a partial-crack tip. The cage curves (sheet
//! boundaries, and edges on the cage where several faces meet) stay on the cage and outside
//! the exterior surface E edge by edge, not only vertex by vertex
//! ([`keep_cage_curves_outside`]): the pieces on either side of them are separated only by
//! what lies beyond the cage.
//!
//! The cage is the boundary of the low-res tet mesh at rest, taken as it is (not inflated): the
//! lattice meshes fracref builds enclose the exterior surface by construction (`DESIGN.md`
//! §2.3).

use rayon::prelude::*;

use crate::lowres::LowresAnimation;
use crate::mesh::bvh::{Aabb, TriangleBvh};
use crate::mesh::predicates::segment_meets_triangle;
use crate::mesh::tet::RestFaces;
use crate::mesh::vec3::{add, dot, scale, sub, Vec3};

/// How a vertex moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Constraint {
    /// With the flow (sheet interior, junction curves inside the material).
    Free,
    /// With the flow, then projected back onto the cage (sheet boundaries, junction curves
    /// where they reach the cage).
    Cage,
    /// Not at all (partial-crack tips, and where a tip meets the cage or a junction).
    Fixed,
}

pub use crate::mesh::tri::closest_point_triangle;

/// A closed triangle surface in the shared [`TriangleBvh`]: the cage (closest-point
/// projection) or the exterior surface E (segment and inside tests).
#[derive(Debug, Clone)]
pub struct Surface {
    tree: TriangleBvh,
}

impl Surface {
    /// From vertices (#V × 3) and faces (#F × 3, counter-clockwise seen from outside). Indices
    /// must be in range.
    pub fn new(vertices: &[Vec3], faces: &[[u32; 3]]) -> Surface {
        Surface {
            tree: TriangleBvh::build(vertices, faces),
        }
    }

    /// The cage: the boundary faces of the low-res tet mesh at rest (faces of one tet only,
    /// matched through twins). The animation must be valid.
    pub fn cage(anim: &LowresAnimation) -> Surface {
        let of_node = match anim.rest_vertices() {
            Ok(r) => r.of_node,
            Err(_) => (0..anim.node_count() as u32).collect(),
        };
        let faces = RestFaces::build(&anim.tets, &of_node);
        let tris: Vec<[u32; 3]> = faces.boundary.iter().map(|f| f.nodes(&anim.tets)).collect();
        Surface::new(&anim.rest_positions, &tris)
    }

    /// The cage pushed outward by `margin` (DESIGN.md §2.3): every cage vertex moves `margin`
    /// along its area-weighted normal. For an exterior surface E that *is* the tet boundary (or
    /// conforms to it), this keeps the crack's boundary strictly outside E, so assembly cuts E
    /// transversally instead of along a curve lying in E. `margin = 0` is [`Surface::cage`].
    pub fn cage_inflated(anim: &LowresAnimation, margin: f64) -> Surface {
        if margin == 0.0 {
            return Surface::cage(anim);
        }
        let of_node = match anim.rest_vertices() {
            Ok(r) => r.of_node,
            Err(_) => (0..anim.node_count() as u32).collect(),
        };
        let faces = RestFaces::build(&anim.tets, &of_node);
        let tris: Vec<[u32; 3]> = faces
            .boundary
            .iter()
            .map(|f| f.nodes(&anim.tets).map(|n| of_node[n as usize]))
            .collect();
        let mut normal = vec![[0.0; 3]; anim.node_count()];
        for t in &tris {
            let [a, b, c] = t.map(|v| anim.rest_positions[v as usize]);
            let n = crate::mesh::vec3::triangle_normal2(a, b, c);
            for &v in t {
                normal[v as usize] = add(normal[v as usize], n);
            }
        }
        let moved: Vec<Vec3> = anim
            .rest_positions
            .iter()
            .zip(&normal)
            .map(|(&p, &n)| {
                let l = dot(n, n).sqrt();
                if l > 0.0 {
                    add(p, scale(n, margin / l))
                } else {
                    p
                }
            })
            .collect();
        Surface::new(&moved, &tris)
    }

    /// The closest point on the surface to `p`, and its squared distance (ties to the smaller
    /// face). `None` when empty or `p` is not finite.
    pub fn closest(&self, p: Vec3) -> Option<(Vec3, f64)> {
        self.tree
            .closest_within(p, f64::INFINITY)
            .map(|(d2, q, _)| (q, d2))
    }

    /// `p` projected onto the surface (`p` itself when the surface is empty).
    pub fn project(&self, p: Vec3) -> Vec3 {
        self.closest(p).map_or(p, |(q, _)| q)
    }

    /// Whether `p` is inside the closed surface ([`TriangleBvh::contains`]).
    pub fn contains(&self, p: Vec3) -> bool {
        self.tree.contains(p)
    }

    /// Whether the closed segment `pq` meets the surface (exact predicates).
    pub fn meets_segment(&self, p: Vec3, q: Vec3) -> bool {
        let mut cand = Vec::new();
        self.tree.query(&Aabb::of(&[p, q]), &mut cand);
        cand.into_iter().any(|i| {
            let t = self.tree.triangle(i);
            segment_meets_triangle(p, q, t[0], t[1], t[2])
        })
    }

    /// The diagonal of the surface's bounding box.
    pub fn diagonal(&self) -> f64 {
        if self.tree.is_empty() {
            0.0
        } else {
            let b = self.tree.bounds();
            crate::mesh::vec3::distance(b.lo, b.hi)
        }
    }
}

/// Keep the cage curves ([`Network::cage_curve_edges`](super::network::Network::cage_curve_edges), `edges`) on the cage and outside the
/// exterior surface E: a move from `old` to `new` (#V × 3 each) after which such an edge leaves
/// the cage or meets E is undone for both of its vertices, until no edge that moved does.
/// Returns the vertices held back.
///
/// Cage vertices slide on the cage, but the edge between two of them is a chord: across a fold
/// of the cage (the staircase of a lattice) it cuts through the material, or dips outside the
/// cage. The pieces on the two sides of the sheets meeting at a cage curve are told apart only
/// by what lies beyond it (the outside of the cage); once the curve cuts through the material,
/// the wedge beyond it holds material, and with it E, where those pieces leak into one region.
/// An edge is on the cage when its points at 1/4, 1/2 and 3/4 are within 1e-9 × the cage's
/// diagonal of it. `old` must have every such edge on the cage and outside E (the low-res crack
/// does: its cage curves are cage edges, and the cage encloses E).
pub fn keep_cage_curves_outside(
    edges: &[[u32; 2]],
    cage: &Surface,
    exterior: Option<&Surface>,
    old: &[Vec3],
    new: &mut [Vec3],
) -> usize {
    let tol = 1e-9 * cage.diagonal();
    let on_cage = |p: Vec3, q: Vec3| {
        [0.25, 0.5, 0.75].iter().all(|&t| {
            let x = add(p, scale(sub(q, p), t));
            match cage.closest(x) {
                Some((_, d2)) => d2 <= tol * tol,
                None => true,
            }
        })
    };
    let mut held = 0;
    loop {
        let bad: Vec<[u32; 2]> = edges
            .par_iter()
            .filter(|&&[a, b]| {
                let (a, b) = (a as usize, b as usize);
                (new[a] != old[a] || new[b] != old[b])
                    && (!on_cage(new[a], new[b])
                        || exterior.is_some_and(|e| e.meets_segment(new[a], new[b])))
            })
            .copied()
            .collect();
        if bad.is_empty() {
            return held;
        }
        for [a, b] in bad {
            for v in [a as usize, b as usize] {
                if new[v] != old[v] {
                    new[v] = old[v];
                    held += 1;
                }
            }
        }
    }
}
