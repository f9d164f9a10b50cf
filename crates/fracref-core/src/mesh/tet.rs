//! Tetrahedral mesh connectivity: local face numbering, orientation, and the rest-face table
//! that pairs the faces two tets shared in the rest configuration.
//!
//! A fractured tet mesh duplicates nodes, so two tets that shared a face at rest may no longer
//! share its nodes. Faces are therefore matched by **rest vertex** (the id every twin of a node
//! maps to), never by node id.

use super::union_find::UnionFind;
use super::vec3::{cross, distance, dot, sub, Vec3};

/// The four faces of tet `(v0, v1, v2, v3)`, given as local corner indices, each
/// counter-clockwise seen from outside when the tet is positively oriented. Face `k` is the
/// one opposite corner `k`.
pub const TET_FACES: [[usize; 3]; 4] = [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];

/// Signed volume of tet `(a, b, c, d)`: `(b - a) · ((c - a) × (d - a)) / 6`, positive for a
/// positively oriented tet, whose faces in [`TET_FACES`] order are then counter-clockwise seen
/// from outside.
#[inline]
pub fn signed_volume(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> f64 {
    dot(sub(b, a), cross(sub(c, a), sub(d, a))) / 6.0
}

/// Longest edge of tet `(a, b, c, d)`.
pub fn longest_edge(p: [Vec3; 4]) -> f64 {
    let mut l: f64 = 0.0;
    for i in 0..4 {
        for j in i + 1..4 {
            l = l.max(distance(p[i], p[j]));
        }
    }
    l
}

/// Relative volume below which a tet counts as degenerate: `6 |vol| <= DEGENERATE * l_max³`.
/// A regular tet has `6 vol / l³ ≈ 0.118`; this only flags tets that are flat to rounding.
pub const DEGENERATE: f64 = 1e-9;

/// The shape class of one tet at rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TetShape {
    /// Positive volume, not degenerate.
    Valid,
    /// Negative volume: corners given clockwise. Swap two corners to fix.
    Inverted,
    /// Zero volume to rounding, or two corners on the same rest vertex.
    Degenerate,
}

/// Classify one tet from its corner positions and corner rest vertices.
pub fn tet_shape(p: [Vec3; 4], rest_vertex: [u32; 4]) -> TetShape {
    for i in 0..4 {
        for j in i + 1..4 {
            if rest_vertex[i] == rest_vertex[j] {
                return TetShape::Degenerate;
            }
        }
    }
    let v6 = 6.0 * signed_volume(p[0], p[1], p[2], p[3]);
    let l = longest_edge(p);
    if !(v6.abs() > DEGENERATE * l * l * l) {
        TetShape::Degenerate
    } else if v6 < 0.0 {
        TetShape::Inverted
    } else {
        TetShape::Valid
    }
}

/// One face, named by its tet and its local face index (see [`TET_FACES`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct TetFace {
    /// The tet.
    pub tet: u32,
    /// Local face index in `0..4`, the face opposite that corner.
    pub local: u8,
}

impl TetFace {
    /// The face's three nodes, counter-clockwise seen from outside the tet.
    #[inline]
    pub fn nodes(self, tets: &[[u32; 4]]) -> [u32; 3] {
        let t = tets[self.tet as usize];
        let f = TET_FACES[self.local as usize];
        [t[f[0]], t[f[1]], t[f[2]]]
    }
}

/// The faces of a tet mesh matched through their rest vertices.
///
/// Built once; valid as long as `tets` and the rest-vertex map it was built from are unchanged.
/// Every list is sorted by rest-vertex key, so the table is deterministic.
#[derive(Debug, Clone, Default)]
pub struct RestFaces {
    /// Faces two tets shared at rest, `[a, b]` with `a.tet < b.tet`.
    pub interior: Vec<[TetFace; 2]>,
    /// Faces of a single tet: the boundary surface of the tet mesh (the cage).
    pub boundary: Vec<TetFace>,
    /// Rest faces claimed by three or more tets: the tet mesh is not a manifold volume there.
    pub overfull: Vec<Vec<TetFace>>,
}

impl RestFaces {
    /// Match the faces of `tets` (#T × 4 node ids) through `rest_vertex` (#N: node → rest
    /// vertex; twins share one). Node ids must be in range (checked by the caller).
    pub fn build(tets: &[[u32; 4]], rest_vertex: &[u32]) -> Self {
        let mut keyed: Vec<([u32; 3], TetFace)> = Vec::with_capacity(tets.len() * 4);
        for (t, tet) in tets.iter().enumerate() {
            for (k, f) in TET_FACES.iter().enumerate() {
                let mut key = [
                    rest_vertex[tet[f[0]] as usize],
                    rest_vertex[tet[f[1]] as usize],
                    rest_vertex[tet[f[2]] as usize],
                ];
                key.sort_unstable();
                keyed.push((
                    key,
                    TetFace {
                        tet: t as u32,
                        local: k as u8,
                    },
                ));
            }
        }
        keyed.sort_unstable();
        let mut out = RestFaces::default();
        let mut i = 0;
        while i < keyed.len() {
            let mut j = i + 1;
            while j < keyed.len() && keyed[j].0 == keyed[i].0 {
                j += 1;
            }
            match j - i {
                1 => out.boundary.push(keyed[i].1),
                2 => out.interior.push([keyed[i].1, keyed[i + 1].1]),
                _ => out.overfull.push(keyed[i..j].iter().map(|e| e.1).collect()),
            }
            i = j;
        }
        out
    }
}

/// Duplicate nodes along separated faces (the fracture topology change).
///
/// Around each node, its tet corners are grouped by connectivity through interior faces that
/// are not separated; each group gets its own copy of the node. Nodes on no separated face keep
/// all their corners together, so a mesh pinched at a vertex is not split there.
///
/// - `tets`: #T × 4 nodes (possibly already duplicated), `rest_vertex`: #N node → rest vertex.
/// - `faces`: the [`RestFaces`] of `tets`; `separated`: one flag per `faces.interior` entry.
///
/// Returns the new #T × 4 tets and the #N' ≥ #N rest vertex of every node. Existing node ids are
/// kept for the group holding the node's first corner (in tet, corner order); new copies are
/// appended in that order, so the result is deterministic.
pub fn duplicate_nodes(
    tets: &[[u32; 4]],
    rest_vertex: &[u32],
    faces: &RestFaces,
    separated: &[bool],
) -> (Vec<[u32; 4]>, Vec<u32>) {
    assert_eq!(
        separated.len(),
        faces.interior.len(),
        "one flag per interior face"
    );
    let slot = |f: TetFace, corner: usize| f.tet * 4 + corner as u32;
    let mut corners = UnionFind::new(tets.len() * 4);
    let mut on_separated = vec![false; rest_vertex.len()];
    for (pair, &sep) in faces.interior.iter().zip(separated) {
        let [a, b] = *pair;
        let ca = TET_FACES[a.local as usize];
        let cb = TET_FACES[b.local as usize];
        for &i in &ca {
            let node_a = tets[a.tet as usize][i];
            if sep {
                on_separated[node_a as usize] = true;
                continue;
            }
            let rv = rest_vertex[node_a as usize];
            let j = *cb
                .iter()
                .find(|&&j| rest_vertex[tets[b.tet as usize][j] as usize] == rv)
                .expect("matched faces share their rest vertices");
            corners.union(slot(a, i), slot(b, j));
        }
        if sep {
            for &j in &cb {
                on_separated[tets[b.tet as usize][j] as usize] = true;
            }
        }
    }
    // Keep the corners of nodes untouched by any separated face together.
    let mut first_slot: Vec<u32> = vec![u32::MAX; rest_vertex.len()];
    for (t, tet) in tets.iter().enumerate() {
        for (c, &n) in tet.iter().enumerate() {
            let s = (t * 4 + c) as u32;
            if first_slot[n as usize] == u32::MAX {
                first_slot[n as usize] = s;
            } else if !on_separated[n as usize] {
                corners.union(first_slot[n as usize], s);
            }
        }
    }
    let mut origin: Vec<u32> = rest_vertex.to_vec();
    let mut node_of_root: Vec<u32> = vec![u32::MAX; tets.len() * 4];
    let mut claimed = vec![false; rest_vertex.len()];
    let mut out = tets.to_vec();
    for (t, tet) in tets.iter().enumerate() {
        for (c, &n) in tet.iter().enumerate() {
            let root = corners.find((t * 4 + c) as u32) as usize;
            if node_of_root[root] == u32::MAX {
                node_of_root[root] = if !claimed[n as usize] {
                    claimed[n as usize] = true;
                    n
                } else {
                    origin.push(rest_vertex[n as usize]);
                    (origin.len() - 1) as u32
                };
            }
            out[t][c] = node_of_root[root];
        }
    }
    (out, origin)
}

/// Barycentric coordinates `λ` of `p` in the tet `t = [a, b, c, d]` (`p = Σ λ_i t_i`,
/// `Σ λ_i = 1`), extrapolated when `p` is outside. `None` for a degenerate tet.
///
/// Each `λ_i` is the signed volume of the tet with corner `i` replaced by `p`, over the tet's
/// volume (Cramer's rule); it depends only on `p` and `t`, so equal points get equal weights.
pub fn barycentric(t: [Vec3; 4], p: Vec3) -> Option<[f64; 4]> {
    let vol = |a: Vec3, b: Vec3, c: Vec3, d: Vec3| dot(sub(b, a), cross(sub(c, a), sub(d, a)));
    let v = vol(t[0], t[1], t[2], t[3]);
    if !(v.abs() > 0.0) || !v.is_finite() {
        return None;
    }
    let l1 = vol(t[0], p, t[2], t[3]) / v;
    let l2 = vol(t[0], t[1], p, t[3]) / v;
    let l3 = vol(t[0], t[1], t[2], p) / v;
    Some([1.0 - l1 - l2 - l3, l1, l2, l3])
}

/// The unit corner tet (positively oriented), for the tests of the modules that use tets.
#[cfg(test)]
pub(crate) const UNIT: [Vec3; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_faces_point_outward() {
        let c = [0.25, 0.25, 0.25];
        for f in TET_FACES {
            let (a, b, d) = (UNIT[f[0]], UNIT[f[1]], UNIT[f[2]]);
            let n = cross(sub(b, a), sub(d, a));
            assert!(dot(n, sub(a, c)) > 0.0, "face {f:?} points inward");
        }
    }

    #[test]
    fn shapes_are_classified() {
        assert_eq!(tet_shape(UNIT, [0, 1, 2, 3]), TetShape::Valid);
        let inv = [UNIT[1], UNIT[0], UNIT[2], UNIT[3]];
        assert_eq!(tet_shape(inv, [0, 1, 2, 3]), TetShape::Inverted);
        let flat = [UNIT[0], UNIT[1], UNIT[2], [0.3, 0.3, 0.0]];
        assert_eq!(tet_shape(flat, [0, 1, 2, 3]), TetShape::Degenerate);
        assert_eq!(tet_shape(UNIT, [0, 1, 2, 2]), TetShape::Degenerate);
    }

    #[test]
    fn separating_the_shared_face_duplicates_its_three_nodes() {
        let tets = [[0, 1, 2, 3], [4, 1, 3, 2]];
        let rest_vertex: Vec<u32> = (0..5).collect();
        let faces = RestFaces::build(&tets, &rest_vertex);
        let (same, origin) = duplicate_nodes(&tets, &rest_vertex, &faces, &[false]);
        assert_eq!(same, tets.to_vec());
        assert_eq!(origin, rest_vertex);
        let (split, origin) = duplicate_nodes(&tets, &rest_vertex, &faces, &[true]);
        assert_eq!(split[0], [0, 1, 2, 3]);
        assert_eq!(split[1], [4, 5, 6, 7]);
        assert_eq!(origin, vec![0, 1, 2, 3, 4, 1, 3, 2]);
    }

    #[test]
    fn two_tets_share_one_face_through_twins() {
        // Tets 0 and 1 share rest vertices {1, 2, 3}; tet 1 uses twin nodes 5, 6, 7.
        let tets = [[0, 1, 2, 3], [4, 5, 7, 6]];
        let rest_vertex = [0, 1, 2, 3, 4, 1, 2, 3];
        let faces = RestFaces::build(&tets, &rest_vertex);
        assert_eq!(faces.interior.len(), 1);
        assert_eq!(faces.boundary.len(), 6);
        assert!(faces.overfull.is_empty());
        let [a, b] = faces.interior[0];
        assert_eq!((a.tet, b.tet), (0, 1));
        assert_eq!(a.local, 0);
    }
}
