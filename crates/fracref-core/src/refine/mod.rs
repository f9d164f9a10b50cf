//! Stage ③: crack refinement by a constrained gradient flow of ∫ψ ds with adaptive remeshing
//! (`DESIGN.md` §4; Chen et al. 2014, after Delaunoy & Prados 2011).
//!
//! [`RefinedCrack`] is the contract between this stage and the next ones (assembly, binding).

use crate::lowres::Crack;
use crate::mesh::Vec3;

/// The role of a refined crack vertex, which decides how it may move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum VertexKind {
    /// Inside a sheet: moves freely with the flow.
    Interior = 0,
    /// On a junction curve (an edge of three or more faces): moves with the summed gradient.
    Junction = 1,
    /// On a sheet boundary on the cage surface: slides on the cage.
    Boundary = 2,
    /// On a partial-crack tip inside the material: stays on the tip curve or is fixed.
    Tip = 3,
}

/// The refined crack network (stage ③ output), in material space.
///
/// A non-manifold triangle mesh like [`Crack`]: face `k` separates pieces
/// `face_pieces[k] = [p, q]`, its normal pointing from the side of `p` (low-res tet
/// `face_tets[k][0]`) into the side of `q` (`face_tets[k][1]`).
#[derive(Debug, Clone, Default)]
pub struct RefinedCrack {
    /// #V × 3 material-space positions.
    pub vertices: Vec<Vec3>,
    /// #F × 3 triangles into `vertices`.
    pub faces: Vec<[u32; 3]>,
    /// #F × 2 pieces on the two sides (equal for a slit).
    pub face_pieces: Vec<[u32; 2]>,
    /// #F × 2 low-res tets on the two sides (those of the low-res face it came from).
    pub face_tets: Vec<[u32; 2]>,
    /// #F separation time, that of the low-res face it came from.
    pub face_times: Vec<f64>,
    /// #F the low-res crack face each refined face descends from.
    pub face_source: Vec<u32>,
    /// #V the low-res crack face each vertex corresponds to.
    pub vertex_source_face: Vec<u32>,
    /// #V barycentric coordinates of that correspondence in its low-res face.
    pub vertex_source_bary: Vec<[f64; 3]>,
    /// #V the role of each vertex.
    pub vertex_kind: Vec<VertexKind>,
}

impl RefinedCrack {
    /// The low-res crack as it is (no refinement): every face its own source, every vertex at
    /// a corner of one of its faces. Vertex kinds follow the low-res edge kinds (a vertex on a
    /// junction edge is a junction vertex, before boundary and tip edges).
    pub fn from_crack(crack: &Crack) -> Self {
        use crate::lowres::CrackEdgeKind as E;
        let nv = crack.vertices.len();
        let mut source_face = vec![u32::MAX; nv];
        let mut source_bary = vec![[0.0; 3]; nv];
        for (k, f) in crack.faces.iter().enumerate() {
            for (c, &v) in f.iter().enumerate() {
                if source_face[v as usize] == u32::MAX {
                    source_face[v as usize] = k as u32;
                    source_bary[v as usize][c] = 1.0;
                }
            }
        }
        let mut kind = vec![VertexKind::Interior; nv];
        let rank = |k: VertexKind| match k {
            VertexKind::Interior => 0,
            VertexKind::Tip => 1,
            VertexKind::Boundary => 2,
            VertexKind::Junction => 3,
        };
        for e in &crack.edges {
            let k = match e.kind {
                E::Sheet => continue,
                E::Junction => VertexKind::Junction,
                E::Boundary => VertexKind::Boundary,
                E::Tip => VertexKind::Tip,
            };
            for v in e.vertices {
                if rank(k) > rank(kind[v as usize]) {
                    kind[v as usize] = k;
                }
            }
        }
        RefinedCrack {
            vertices: crack.vertices.clone(),
            faces: crack.faces.clone(),
            face_pieces: crack.face_pieces.clone(),
            face_tets: crack.face_tets.clone(),
            face_times: crack.face_times.clone(),
            face_source: (0..crack.faces.len() as u32).collect(),
            vertex_source_face: source_face,
            vertex_source_bary: source_bary,
            vertex_kind: kind,
        }
    }
}
