//! Closed triangle surfaces: the checks every surface fracref reads or writes must pass
//! (closed, edge- and vertex-manifold, consistently oriented, non-degenerate, outward).

use std::collections::HashMap;

use rayon::prelude::*;
use thiserror::Error;

use super::bvh::{Aabb, Bvh};
use super::predicates::triangles_intersect;
use super::vec3::{add, cross, dot, norm, scale, sub, triangle_normal2, Vec3};

/// How many offending element ids a problem lists.
const LIST: usize = 5;

/// A defect of a closed triangle surface. Messages name the elements and how to fix them.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SurfaceProblem {
    /// A face refers to a vertex that does not exist, or repeats one.
    #[error("{count} face(s) are not triangles of three distinct existing vertices (first: face {first})")]
    BadFace {
        /// How many.
        count: usize,
        /// First face.
        first: usize,
    },
    /// Faces of zero area.
    #[error(
        "{count} face(s) have zero area (first ids {first:?}); remove them or merge their vertices"
    )]
    Degenerate {
        /// How many.
        count: usize,
        /// First ids.
        first: Vec<usize>,
    },
    /// Edges with only one face: the surface has holes.
    #[error("{count} edge(s) have only one face, so the surface is open (first: vertices {first:?}); fill the holes (or repair the mesh)")]
    Open {
        /// How many.
        count: usize,
        /// First edge (vertex pair).
        first: [u32; 2],
    },
    /// Edges with three or more faces.
    #[error("{count} edge(s) have three or more faces (first: vertices {first:?}); the surface must be a 2-manifold")]
    NonManifoldEdge {
        /// How many.
        count: usize,
        /// First edge.
        first: [u32; 2],
    },
    /// Vertices whose faces form more than one fan (surfaces touching at a point).
    #[error("{count} vertex(es) join surface sheets at a single point (first ids {first:?}); split them")]
    NonManifoldVertex {
        /// How many.
        count: usize,
        /// First ids.
        first: Vec<usize>,
    },
    /// Edges traversed twice in the same direction: neighbouring faces disagree on orientation.
    #[error("{count} edge(s) are used twice in the same direction, so face orientations disagree (first: vertices {first:?}); fix the winding (or repair the mesh)")]
    Inconsistent {
        /// How many.
        count: usize,
        /// First edge.
        first: [u32; 2],
    },
    /// The enclosed volume is not positive: faces point inward.
    #[error("the enclosed volume is {volume:.6e} ≤ 0, so the faces point inward; flip every face (or repair the mesh)")]
    Inward {
        /// Signed volume.
        volume: f64,
    },
}

impl SurfaceProblem {
    /// The problem's kind as a stable code for programs (`"open"`, `"non_manifold_edge"`, ...):
    /// what callers test instead of the message's words.
    pub fn code(&self) -> &'static str {
        use SurfaceProblem::*;
        match self {
            BadFace { .. } => "bad_face",
            Degenerate { .. } => "degenerate",
            Open { .. } => "open",
            NonManifoldEdge { .. } => "non_manifold_edge",
            NonManifoldVertex { .. } => "non_manifold_vertex",
            Inconsistent { .. } => "inconsistent",
            Inward { .. } => "inward",
        }
    }
}

/// Signed volume enclosed by a closed, consistently oriented surface (positive when outward).
pub fn signed_volume(vertices: &[Vec3], faces: &[[u32; 3]]) -> f64 {
    faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|v| vertices[v as usize]);
            dot(a, cross(b, c))
        })
        .sum::<f64>()
        / 6.0
}

/// Every problem of `faces` (#F × 3 into `vertices`, #V × 3) as a closed, outward, manifold
/// surface; empty when it is one. Stops before geometry checks when indices are bad.
pub fn surface_problems(vertices: &[Vec3], faces: &[[u32; 3]]) -> Vec<SurfaceProblem> {
    let nv = vertices.len();
    let bad: Vec<usize> = faces
        .iter()
        .enumerate()
        .filter(|(_, f)| {
            f.iter().any(|&v| v as usize >= nv) || f[0] == f[1] || f[1] == f[2] || f[0] == f[2]
        })
        .map(|(i, _)| i)
        .collect();
    if let Some(&first) = bad.first() {
        return vec![SurfaceProblem::BadFace {
            count: bad.len(),
            first,
        }];
    }
    let mut problems = Vec::new();
    let degenerate: Vec<usize> = faces
        .iter()
        .enumerate()
        .filter(|(_, f)| {
            let [a, b, c] = f.map(|v| vertices[v as usize]);
            !(norm(triangle_normal2(a, b, c)) > 0.0)
        })
        .map(|(i, _)| i)
        .collect();
    if !degenerate.is_empty() {
        problems.push(SurfaceProblem::Degenerate {
            count: degenerate.len(),
            first: degenerate.iter().take(LIST).copied().collect(),
        });
    }
    // Directed half-edge counts per undirected edge: (forward a<b, backward).
    let mut edges: HashMap<[u32; 2], [u32; 2]> = HashMap::with_capacity(faces.len() * 2);
    for f in faces {
        for i in 0..3 {
            let (a, b) = (f[i], f[(i + 1) % 3]);
            let e = edges.entry([a.min(b), a.max(b)]).or_insert([0, 0]);
            e[usize::from(a > b)] += 1;
        }
    }
    let mut sorted: Vec<_> = edges.into_iter().collect();
    sorted.sort_unstable();
    let mut report = |pred: &dyn Fn(&[u32; 2]) -> bool,
                      make: &dyn Fn(usize, [u32; 2]) -> SurfaceProblem| {
        let hits: Vec<[u32; 2]> = sorted
            .iter()
            .filter(|(_, c)| pred(c))
            .map(|(e, _)| *e)
            .collect();
        if let Some(&first) = hits.first() {
            problems.push(make(hits.len(), first));
        }
    };
    report(&|c| c[0] + c[1] == 1, &|count, first| {
        SurfaceProblem::Open { count, first }
    });
    report(&|c| c[0] + c[1] > 2, &|count, first| {
        SurfaceProblem::NonManifoldEdge { count, first }
    });
    report(&|c| c[0] + c[1] == 2 && c[0] != 1, &|count, first| {
        SurfaceProblem::Inconsistent { count, first }
    });
    if !problems.is_empty() {
        return problems;
    }
    let pinched = pinched_vertices(nv, faces);
    if !pinched.is_empty() {
        problems.push(SurfaceProblem::NonManifoldVertex {
            count: pinched.len(),
            first: pinched.iter().take(LIST).copied().collect(),
        });
        return problems;
    }
    let volume = signed_volume(vertices, faces);
    if !(volume > 0.0) {
        problems.push(SurfaceProblem::Inward { volume });
    }
    problems
}

/// Vertices of an edge-manifold surface whose incident faces form more than one fan.
fn pinched_vertices(nv: usize, faces: &[[u32; 3]]) -> Vec<usize> {
    // Around vertex v, the faces are linked through their edges (v, w); count the fans.
    let mut corners: Vec<Vec<(u32, u32)>> = vec![Vec::new(); nv];
    for f in faces {
        for i in 0..3 {
            corners[f[i] as usize].push((f[(i + 1) % 3], f[(i + 2) % 3]));
        }
    }
    let mut out = Vec::new();
    for (v, ring) in corners.iter().enumerate() {
        if ring.is_empty() {
            continue;
        }
        // In one closed fan, following next → the face whose prev equals it visits every face.
        let next: HashMap<u32, u32> = ring.iter().copied().collect();
        let (start, _) = ring[0];
        let mut w = start;
        let mut steps = 0;
        while let Some(&n) = next.get(&w) {
            w = n;
            steps += 1;
            if w == start || steps > ring.len() {
                break;
            }
        }
        if steps != ring.len() {
            out.push(v);
        }
    }
    out
}

/// Unit normal of a triangle; zero for a degenerate one.
pub fn unit_normal(a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let n = triangle_normal2(a, b, c);
    let l = norm(n);
    if l > 0.0 {
        [n[0] / l, n[1] / l, n[2] / l]
    } else {
        [0.0; 3]
    }
}

/// Every pair of faces `[f, g]`, `f < g`, in ascending order, of `faces` (#F × 3 into
/// `vertices`, #V × 3) that intersect other than along the edge or vertex they share: the
/// surface (or crack network) intersects itself. Exact
/// ([`triangles_intersect`]: touching counts), on the pairs whose boxes overlap (a BVH); the
/// faces must be non-degenerate. Same result as [`self_intersections_all`].
pub fn self_intersections(vertices: &[Vec3], faces: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let points = |f: [u32; 3]| f.map(|v| vertices[v as usize]);
    let boxes: Vec<Aabb> = faces.par_iter().map(|&f| Aabb::of(&points(f))).collect();
    // Boxes that certainly hold their triangle (no NaN, which `min`/`max` skip): those that
    // miss each other hold disjoint triangles, which no test can find meeting.
    let boxed: Vec<bool> = faces
        .par_iter()
        .map(|&f| points(f).iter().flatten().all(|x| !x.is_nan()))
        .collect();
    let bvh = Bvh::build(&boxes);
    let (boxes, boxed) = (&boxes, &boxed);
    let mut pairs: Vec<[u32; 2]> = (0..faces.len())
        .into_par_iter()
        .flat_map_iter(|i| {
            let mut cand = Vec::new();
            bvh.query(&boxes[i], &mut cand);
            let pi = points(faces[i]);
            cand.into_iter()
                .filter(move |&j| {
                    let j = j as usize;
                    j > i
                        && !(boxed[i] && boxed[j] && !boxes[i].overlaps(&boxes[j]))
                        && triangles_intersect(faces[i], pi, faces[j], points(faces[j]))
                })
                .map(move |j| [i as u32, j])
        })
        .collect();
    pairs.sort_unstable();
    pairs
}

/// [`self_intersections`] by testing all pairs. O(F²): for small cases and as the reference
/// the BVH version is tested against.
pub fn self_intersections_all(vertices: &[Vec3], faces: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let points = |f: [u32; 3]| f.map(|v| vertices[v as usize]);
    (0..faces.len())
        .into_par_iter()
        .flat_map_iter(|i| {
            let pi = points(faces[i]);
            (i + 1..faces.len())
                .filter(move |&j| triangles_intersect(faces[i], pi, faces[j], points(faces[j])))
                .map(move |j| [i as u32, j as u32])
        })
        .collect()
}

/// The closest point to `p` on triangle `(a, b, c)` and its barycentric coordinates
/// (Ericson, *Real-Time Collision Detection*, §5.1.5: the Voronoi regions of the vertices,
/// edges and face). Every stage that needs a closest point (the field's distance, the rig's
/// tet distances, refinement's cage projection) uses this one.
pub fn closest_point_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (Vec3, [f64; 3]) {
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [1.0, 0.0, 0.0]);
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (add(a, scale(ab, v)), [1.0 - v, v, 0.0]);
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (add(a, scale(ac, w)), [1.0 - w, 0.0, w]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (add(b, scale(sub(c, b), w)), [0.0, 1.0 - w, w]);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (add(a, add(scale(ab, v), scale(ac, w))), [1.0 - v - w, v, w])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let v = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let f = vec![[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];
        (v, f)
    }

    #[test]
    fn a_tetrahedron_is_a_valid_surface() {
        let (v, f) = tetra();
        assert!(surface_problems(&v, &f).is_empty());
        assert!((signed_volume(&v, &f) - 1.0 / 6.0).abs() < 1e-15);
    }

    #[test]
    fn defects_are_named() {
        let (v, mut f) = tetra();
        f.pop();
        assert!(matches!(
            surface_problems(&v, &f)[0],
            SurfaceProblem::Open { count: 3, .. }
        ));
        let (v, mut f) = tetra();
        f[0] = [1, 3, 2];
        let p = surface_problems(&v, &f);
        assert!(
            p.iter()
                .any(|x| matches!(x, SurfaceProblem::Inconsistent { .. })),
            "{p:?}"
        );
        let (v, f) = tetra();
        let flipped: Vec<[u32; 3]> = f.iter().map(|t| [t[0], t[2], t[1]]).collect();
        assert!(matches!(
            surface_problems(&v, &flipped)[0],
            SurfaceProblem::Inward { .. }
        ));
        let (v, mut f) = tetra();
        f[0] = [1, 2, 7];
        assert!(matches!(
            surface_problems(&v, &f)[0],
            SurfaceProblem::BadFace { first: 0, .. }
        ));
    }

    #[test]
    fn self_intersections_are_found_exactly() {
        let (v, f) = tetra();
        assert!(self_intersections(&v, &f).is_empty());
        // A second tetrahedron poking through the first one's slanted face.
        let (mut v2, mut f2) = tetra();
        v2.extend([
            [0.3, 0.3, 0.3],
            [1.0, 0.3, 0.3],
            [0.3, 1.0, 0.3],
            [0.3, 0.3, 1.0],
        ]);
        f2.extend([[5, 6, 7], [4, 7, 6], [4, 5, 7], [4, 6, 5]]);
        let hits = self_intersections(&v2, &f2);
        assert!(hits.iter().any(|p| p[0] == 0 && p[1] >= 4), "{hits:?}");
        // Touching at a vertex of the other's face interior counts (exact, closed tests).
        let (mut v3, mut f3) = tetra();
        v3.extend([[0.0, 0.0, -1.0], [0.2, 0.2, 0.0], [1.0, 1.0, -1.0]]);
        f3.push([4, 5, 6]);
        assert!(!self_intersections(&v3, &f3).is_empty());
    }

    #[test]
    fn two_tetrahedra_touching_at_a_vertex_are_pinched() {
        let (mut v, mut f) = tetra();
        v.extend([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]);
        // A mirrored tet sharing vertex 0.
        f.extend([[4, 6, 5], [0, 5, 6], [0, 6, 4], [0, 4, 5]]);
        let p = surface_problems(&v, &f);
        assert!(
            matches!(&p[0], SurfaceProblem::NonManifoldVertex { first, .. } if first == &vec![0]),
            "{p:?}"
        );
    }
}
