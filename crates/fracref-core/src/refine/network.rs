//! The mutable crack network: a non-manifold triangle mesh with per-face sides and time and
//! per-vertex kind, constraint and correspondence to the low-res crack.
//!
//! Connectivity is a face list plus, per vertex, the ascending list of faces around it; the
//! faces around an edge are the faces common to its two vertices, so any number of sheets may
//! meet at an edge. Edges with one face are partial-crack tips when listed in the tip set,
//! boundary edges on the cage otherwise; edges with three or more faces are junctions. Edges
//! of two or more faces that lie on the cage (two sheets ending on one cage edge, a junction
//! running along the cage) are kept in a cage set: their vertices slide on the cage and they
//! are never flipped ([`Network::is_cage_edge`]).

// Index loops over the three coordinates or corners read closest to the formulas.
#![allow(clippy::needless_range_loop)]

use std::collections::HashSet;

use rayon::prelude::*;
use thiserror::Error;

use super::constraints::{closest_point_triangle, Constraint};
use super::{RefinedCrack, VertexKind};
use crate::check::length_mismatch;
use crate::lowres::{Crack, CrackEdgeKind};
use crate::mesh::vec3::{add, norm, scale, sub, triangle_normal2, Vec3};

/// A broken invariant of a [`Network`], found by [`Network::validate`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum NetworkInvariant {
    /// Per-element arrays of different lengths.
    #[error("{what} has {actual} entries, expected {expected}")]
    Length {
        /// The array.
        what: &'static str,
        /// Found.
        actual: usize,
        /// Expected.
        expected: usize,
    },
    /// A face with an out-of-range or repeated vertex, or zero area.
    #[error("face {face} {vertices:?} is not a non-degenerate triangle of distinct vertices")]
    BadFace {
        /// The face.
        face: usize,
        /// Its vertices.
        vertices: [u32; 3],
    },
    /// Two faces on the same three vertices.
    #[error("faces {a} and {b} use the same three vertices")]
    DuplicateFace {
        /// First.
        a: usize,
        /// Second.
        b: usize,
    },
    /// The per-vertex face lists disagree with the faces, or a vertex has no face.
    #[error("vertex {vertex}: its face list is stale or empty")]
    Adjacency {
        /// The vertex.
        vertex: usize,
    },
    /// Two faces of one sheet (same sides) traverse their shared edge the same way.
    #[error("faces {a} and {b} are oriented inconsistently across edge {edge:?}")]
    Orientation {
        /// First face.
        a: usize,
        /// Second face.
        b: usize,
        /// The edge.
        edge: [u32; 2],
    },
    /// A vertex kind or constraint that does not follow from the edges around it.
    #[error("vertex {vertex} is {stored}, but its edges make it {expected}")]
    Kind {
        /// The vertex.
        vertex: usize,
        /// Stored kind/constraint.
        stored: String,
        /// Derived kind/constraint.
        expected: String,
    },
    /// A tip edge that is not an edge of exactly one face.
    #[error("tip edge {edge:?} has {count} faces, expected 1")]
    TipEdge {
        /// The edge.
        edge: [u32; 2],
        /// Its face count.
        count: usize,
    },
    /// A cage edge (an edge of several faces on the cage) that lost its faces.
    #[error("cage edge {edge:?} has {count} faces, expected 2 or more")]
    CageEdge {
        /// The edge.
        edge: [u32; 2],
        /// Its face count.
        count: usize,
    },
    /// A correspondence or face attribute out of range.
    #[error("{what} {index}: {detail}")]
    Attribute {
        /// Vertex or face.
        what: &'static str,
        /// Its index.
        index: usize,
        /// What is wrong.
        detail: String,
    },
}

/// The crack network being refined. See the module documentation.
///
/// Ids: vertices and faces are never removed, so a vertex or face id stays valid across every
/// mutation; what a face id *covers* may shrink (split) or change (flip), as each method says.
#[derive(Debug, Clone)]
pub struct Network {
    /// #V material-space positions.
    pub positions: Vec<Vec3>,
    /// #V kind of each vertex.
    pub kind: Vec<VertexKind>,
    /// #V how each vertex may move (derived from its edges; kept up to date by the mutations).
    pub constraint: Vec<Constraint>,
    /// #V low-res crack face each vertex corresponds to.
    pub source_face: Vec<u32>,
    /// #V barycentric coordinates in that face.
    pub source_bary: Vec<[f64; 3]>,
    /// #F triangles; face `k` is oriented from the side of `face_pieces[k][0]` into `[1]`.
    pub faces: Vec<[u32; 3]>,
    /// #F pieces on the two sides.
    pub face_pieces: Vec<[u32; 2]>,
    /// #F low-res tets on the two sides.
    pub face_tets: Vec<[u32; 2]>,
    /// #F separation time.
    pub face_times: Vec<f64>,
    /// #F the low-res face each face descends from.
    pub face_source: Vec<u32>,
    vertex_faces: Vec<Vec<u32>>,
    tip_edges: HashSet<[u32; 2]>,
    /// Edges lying on the cage with two or more faces (see [`Network::is_cage_edge`]).
    cage_edges: HashSet<[u32; 2]>,
    lowres_vertices: Vec<Vec3>,
    lowres_faces: Vec<[u32; 3]>,
    piece_count: usize,
}

#[inline]
fn key(a: u32, b: u32) -> [u32; 2] {
    [a.min(b), a.max(b)]
}

fn kind_rank(k: VertexKind) -> u8 {
    match k {
        VertexKind::Interior => 0,
        VertexKind::Tip => 1,
        VertexKind::Boundary => 2,
        VertexKind::Junction => 3,
    }
}

impl Network {
    /// The network of a low-res crack, unrefined (vertex kinds as [`RefinedCrack::from_crack`]
    /// gives them).
    pub fn from_crack(crack: &Crack) -> Network {
        let r = RefinedCrack::from_crack(crack);
        let tip_edges = crack
            .edges
            .iter()
            .filter(|e| e.kind == CrackEdgeKind::Tip)
            .map(|e| e.vertices)
            .collect();
        let cage_edges = crack
            .edges
            .iter()
            .filter(|e| {
                e.on_cage && matches!(e.kind, CrackEdgeKind::Sheet | CrackEdgeKind::Junction)
            })
            .map(|e| e.vertices)
            .collect();
        let mut vertex_faces = vec![Vec::new(); r.vertices.len()];
        for (k, f) in r.faces.iter().enumerate() {
            for &v in f {
                vertex_faces[v as usize].push(k as u32);
            }
        }
        let mut net = Network {
            constraint: vec![Constraint::Free; r.vertices.len()],
            positions: r.vertices,
            kind: r.vertex_kind,
            source_face: r.vertex_source_face,
            source_bary: r.vertex_source_bary,
            faces: r.faces,
            face_pieces: r.face_pieces,
            face_tets: r.face_tets,
            face_times: r.face_times,
            face_source: r.face_source,
            vertex_faces,
            tip_edges,
            cage_edges,
            lowres_vertices: crack.vertices.clone(),
            lowres_faces: crack.faces.clone(),
            piece_count: crack.piece_count,
        };
        net.constraint = (0..net.vertex_count() as u32)
            .map(|v| net.derived(v).1)
            .collect();
        net
    }

    /// The refined crack (stage ③ output) of the current state.
    pub fn to_refined(&self) -> RefinedCrack {
        RefinedCrack {
            vertices: self.positions.clone(),
            faces: self.faces.clone(),
            face_pieces: self.face_pieces.clone(),
            face_tets: self.face_tets.clone(),
            face_times: self.face_times.clone(),
            face_source: self.face_source.clone(),
            vertex_source_face: self.source_face.clone(),
            vertex_source_bary: self.source_bary.clone(),
            vertex_kind: self.kind.clone(),
        }
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces.
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// The faces around vertex `v`, ascending.
    pub fn vertex_faces(&self, v: u32) -> &[u32] {
        &self.vertex_faces[v as usize]
    }

    /// The faces around edge `(a, b)`, ascending (empty when it is not an edge).
    pub fn edge_faces(&self, a: u32, b: u32) -> Vec<u32> {
        self.vertex_faces[a as usize]
            .iter()
            .copied()
            .filter(|&f| self.faces[f as usize].contains(&b))
            .collect()
    }

    /// The vertices joined to `v` by an edge, ascending.
    pub fn neighbours(&self, v: u32) -> Vec<u32> {
        let mut n: Vec<u32> = self.vertex_faces[v as usize]
            .iter()
            .flat_map(|&f| self.faces[f as usize])
            .filter(|&u| u != v)
            .collect();
        n.sort_unstable();
        n.dedup();
        n
    }

    /// Whether `(a, b)` is a partial-crack tip edge.
    pub fn is_tip_edge(&self, a: u32, b: u32) -> bool {
        self.tip_edges.contains(&key(a, b))
    }

    /// Whether `(a, b)` is an edge of two or more faces lying on the cage surface (a low-res
    /// crack edge on the tet mesh boundary, or a half of one).
    ///
    /// Around such an edge the first and the last wedge between its faces touch the outside of
    /// the cage, and they usually hold different pieces (two sheets, each ending on the cage,
    /// meeting there; a junction curve running along the cage). The cage is what separates
    /// those pieces there, so the edge must stay on it: its vertices slide on the cage like
    /// those of a sheet boundary, and it is never flipped. Left free, the flow pulls it inside
    /// the exterior surface E and the two pieces leak into one region of E.
    pub fn is_cage_edge(&self, a: u32, b: u32) -> bool {
        self.cage_edges.contains(&key(a, b))
    }

    /// The edges of the curves where the crack leaves the material through the cage, `[a, b]`
    /// with `a < b`, ascending: boundary edges (one face, not a tip) and cage edges
    /// ([`Network::is_cage_edge`]). The pieces on either side of a sheet are told apart only
    /// beyond these curves, so they must stay outside the exterior surface E.
    pub fn cage_curve_edges(&self) -> Vec<[u32; 2]> {
        self.edges_where(|a, b| {
            self.is_cage_edge(a, b) || (!self.is_tip_edge(a, b) && self.edge_face_count(a, b) == 1)
        })
    }

    /// Every edge once, `[a, b]` with `a < b`, ascending.
    pub fn edges(&self) -> Vec<[u32; 2]> {
        self.edges_where(|_, _| true)
    }

    /// The edges `[a, b]` (`a < b`, ascending) for which `keep(a, b)` holds: each vertex lists
    /// its larger neighbours in parallel, so no global sort is needed and the order does not
    /// depend on the thread count.
    fn edges_where(&self, keep: impl Fn(u32, u32) -> bool + Sync) -> Vec<[u32; 2]> {
        (0..self.vertex_count() as u32)
            .into_par_iter()
            .flat_map_iter(|a| {
                let mut n: Vec<u32> = self.vertex_faces[a as usize]
                    .iter()
                    .flat_map(|&f| self.faces[f as usize])
                    .filter(|&b| b > a)
                    .collect();
                n.sort_unstable();
                n.dedup();
                n.retain(|&b| keep(a, b));
                n.into_iter().map(move |b| [a, b])
            })
            .collect()
    }

    /// The number of faces around edge `(a, b)` (0 when it is not an edge), without allocating.
    pub fn edge_face_count(&self, a: u32, b: u32) -> usize {
        self.vertex_faces[a as usize]
            .iter()
            .filter(|&&f| self.faces[f as usize].contains(&b))
            .count()
    }

    /// The kind and constraint that follow from the edges around `v`: a junction edge (three or
    /// more faces) makes a junction, a boundary edge (one face, not a tip) a boundary vertex
    /// sliding on the cage, a tip edge a tip vertex (fixed), in that order of precedence for the
    /// kind; any tip edge fixes the vertex, else any boundary edge or cage edge
    /// ([`Network::is_cage_edge`]) puts it on the cage.
    fn derived(&self, v: u32) -> (VertexKind, Constraint) {
        let mut kind = VertexKind::Interior;
        let (mut tip, mut boundary) = (false, false);
        for u in self.neighbours(v) {
            let count = self.edge_face_count(v, u);
            let k = match count {
                1 if self.is_tip_edge(v, u) => {
                    tip = true;
                    VertexKind::Tip
                }
                1 => {
                    boundary = true;
                    VertexKind::Boundary
                }
                2 => VertexKind::Interior,
                _ => VertexKind::Junction,
            };
            if count >= 2 && self.is_cage_edge(v, u) {
                boundary = true;
            }
            if kind_rank(k) > kind_rank(kind) {
                kind = k;
            }
        }
        let c = if tip {
            Constraint::Fixed
        } else if boundary {
            Constraint::Cage
        } else {
            Constraint::Free
        };
        (kind, c)
    }

    /// The low-res crack point vertex `v` corresponds to.
    fn lowres_point(&self, v: u32) -> Vec3 {
        let f = self.lowres_faces[self.source_face[v as usize] as usize];
        let w = self.source_bary[v as usize];
        let p = f.map(|i| self.lowres_vertices[i as usize]);
        add(
            p[0],
            add(scale(sub(p[1], p[0]), w[1]), scale(sub(p[2], p[0]), w[2])),
        )
    }

    /// The correspondence of a new vertex at weights `parts` of existing vertices: exact
    /// interpolation when they all correspond to one low-res face, else the closest point on
    /// their low-res faces (and `parents`' sources) to the interpolated low-res point.
    fn correspondence(&self, parts: &[(u32, f64)], parents: &[u32]) -> (u32, [f64; 3]) {
        let f0 = self.source_face[parts[0].0 as usize];
        if parts
            .iter()
            .all(|&(v, _)| self.source_face[v as usize] == f0)
        {
            let mut w = [0.0; 3];
            for &(v, t) in parts {
                for (k, wk) in w.iter_mut().enumerate() {
                    *wk += t * self.source_bary[v as usize][k];
                }
            }
            return (f0, w);
        }
        let mut target = [0.0; 3];
        for &(v, t) in parts {
            target = add(target, scale(self.lowres_point(v), t));
        }
        let mut cands: Vec<u32> = parts
            .iter()
            .map(|&(v, _)| self.source_face[v as usize])
            .chain(parents.iter().map(|&f| self.face_source[f as usize]))
            .collect();
        cands.sort_unstable();
        cands.dedup();
        let mut best = (f64::INFINITY, f0, [1.0, 0.0, 0.0]);
        for lf in cands {
            let p = self.lowres_faces[lf as usize].map(|i| self.lowres_vertices[i as usize]);
            let (q, w) = closest_point_triangle(target, p[0], p[1], p[2]);
            let d = norm(sub(q, target));
            if d < best.0 {
                best = (d, lf, w);
            }
        }
        (best.1, best.2)
    }

    fn push_vertex(
        &mut self,
        p: Vec3,
        kind: VertexKind,
        c: Constraint,
        corr: (u32, [f64; 3]),
    ) -> u32 {
        self.positions.push(p);
        self.kind.push(kind);
        self.constraint.push(c);
        self.source_face.push(corr.0);
        self.source_bary.push(corr.1);
        self.vertex_faces.push(Vec::new());
        (self.positions.len() - 1) as u32
    }

    fn push_face_like(&mut self, f: [u32; 3], like: usize) -> u32 {
        let id = self.faces.len() as u32;
        self.faces.push(f);
        self.face_pieces.push(self.face_pieces[like]);
        self.face_tets.push(self.face_tets[like]);
        self.face_times.push(self.face_times[like]);
        self.face_source.push(self.face_source[like]);
        for &v in &f {
            // New face ids are the largest, so the lists stay ascending.
            self.vertex_faces[v as usize].push(id);
        }
        id
    }

    fn unlink(&mut self, v: u32, f: u32) {
        let list = &mut self.vertex_faces[v as usize];
        if let Ok(i) = list.binary_search(&f) {
            list.remove(i);
        }
    }

    fn link(&mut self, v: u32, f: u32) {
        let list = &mut self.vertex_faces[v as usize];
        if let Err(i) = list.binary_search(&f) {
            list.insert(i, f);
        }
    }

    /// Insert a vertex inside face `f` at barycentric coordinates `w` (all positive), splitting
    /// it in three. Returns the new vertex (id = the old vertex count), an interior vertex.
    ///
    /// Face `f` keeps its id and attributes and becomes the sub-triangle on its first edge;
    /// the other two are appended (ids = the old face count and the next one) with the same
    /// attributes. Every other id and attribute is unchanged; the geometry is unchanged.
    pub fn split_face(&mut self, f: u32, w: [f64; 3]) -> u32 {
        let [a, b, c] = self.faces[f as usize];
        let (pa, pb, pc) = (
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        );
        let p = add(pa, add(scale(sub(pb, pa), w[1]), scale(sub(pc, pa), w[2])));
        let corr = self.correspondence(&[(a, w[0]), (b, w[1]), (c, w[2])], &[f]);
        let v = self.push_vertex(p, VertexKind::Interior, Constraint::Free, corr);
        self.faces[f as usize] = [a, b, v];
        self.unlink(c, f);
        self.link(v, f);
        self.push_face_like([b, c, v], f as usize);
        self.push_face_like([c, a, v], f as usize);
        v
    }

    /// Split edge `(a, b)` at its midpoint, splitting every face around it (any number: sheet,
    /// junction, boundary or tip edge). Returns the new vertex (id = the old vertex count), whose
    /// kind is that of the edge (interior for a sheet edge) and whose constraint follows.
    ///
    /// Each face around the edge keeps its id and attributes and becomes the half on `a`'s
    /// side; the halves on `b`'s side are appended in ascending order of the split faces. The
    /// geometry is unchanged (the caller may then move the new vertex, e.g. onto the cage).
    pub fn split_edge(&mut self, a: u32, b: u32) -> u32 {
        let around = self.edge_faces(a, b);
        let (pa, pb) = (self.positions[a as usize], self.positions[b as usize]);
        let p = add(pa, scale(sub(pb, pa), 0.5));
        let tip = self.is_tip_edge(a, b);
        let on_cage = self.is_cage_edge(a, b);
        let free = if on_cage {
            Constraint::Cage
        } else {
            Constraint::Free
        };
        let (kind, c) = match around.len() {
            1 if tip => (VertexKind::Tip, Constraint::Fixed),
            1 => (VertexKind::Boundary, Constraint::Cage),
            2 => (VertexKind::Interior, free),
            _ => (VertexKind::Junction, free),
        };
        let corr = self.correspondence(&[(a, 0.5), (b, 0.5)], &around);
        let m = self.push_vertex(p, kind, c, corr);
        if tip {
            self.tip_edges.remove(&key(a, b));
            self.tip_edges.insert(key(a, m));
            self.tip_edges.insert(key(m, b));
        }
        if on_cage {
            self.cage_edges.remove(&key(a, b));
            self.cage_edges.insert(key(a, m));
            self.cage_edges.insert(key(m, b));
        }
        for f in around {
            let face = self.faces[f as usize];
            let i = face.iter().position(|&x| x == a).unwrap();
            // Rotate so the face reads (a, b, c) or (b, a, c).
            let r = [face[i], face[(i + 1) % 3], face[(i + 2) % 3]];
            let (keep, new) = if r[1] == b {
                ([a, m, r[2]], [m, b, r[2]])
            } else {
                // r = (a, c, b): halves (a, c, m) and (m, c, b).
                ([a, r[1], m], [m, r[1], b])
            };
            self.faces[f as usize] = keep;
            self.unlink(b, f);
            self.link(m, f);
            self.push_face_like(new, f as usize);
        }
        m
    }

    /// The two faces and opposite vertices of edge `(a, b)` if it can be flipped
    /// topologically: exactly two faces, of the same sides, traversing the edge in opposite
    /// directions (one consistently oriented sheet), and the other diagonal not already an
    /// edge. Junction, boundary, tip and cage edges are never flippable.
    pub fn flippable(&self, a: u32, b: u32) -> Option<([u32; 2], [u32; 2])> {
        let ([f, g], [c, d]) = self.sheet_edge(a, b)?;
        if c == d || self.is_edge(c, d) {
            return None;
        }
        Some(([f, g], [c, d]))
    }

    /// [`Network::flippable`] without its last test (that the other diagonal `(c, d)` is not
    /// already an edge, see [`Network::is_edge`]): the two faces and opposite vertices of a
    /// sheet edge that is not a cage edge, its faces of the same sides traversing it in opposite
    /// directions.
    pub fn sheet_edge(&self, a: u32, b: u32) -> Option<([u32; 2], [u32; 2])> {
        let mut around = [u32::MAX; 2];
        let mut n = 0;
        for &f in &self.vertex_faces[a as usize] {
            if self.faces[f as usize].contains(&b) {
                if n == 2 {
                    return None;
                }
                around[n] = f;
                n += 1;
            }
        }
        if n != 2 {
            return None;
        }
        let (f, g) = (around[0], around[1]);
        let dir = |face: [u32; 3]| {
            let i = face.iter().position(|&x| x == a).unwrap();
            face[(i + 1) % 3] == b
        };
        let (ff, gg) = (self.faces[f as usize], self.faces[g as usize]);
        if dir(ff) == dir(gg)
            || self.face_pieces[f as usize] != self.face_pieces[g as usize]
            || self.is_cage_edge(a, b)
        {
            return None;
        }
        let opp = |face: [u32; 3]| *face.iter().find(|&&x| x != a && x != b).unwrap();
        Some(([f, g], [opp(ff), opp(gg)]))
    }

    /// Whether `(a, b)` is an edge (of at least one face).
    pub fn is_edge(&self, a: u32, b: u32) -> bool {
        self.vertex_faces[a as usize]
            .iter()
            .any(|&h| self.faces[h as usize].contains(&b))
    }

    /// Flip edge `(a, b)` (see [`Network::flippable`]; returns `false` and changes nothing when
    /// it is not flippable): its two faces keep their ids and attributes and become the two
    /// triangles on the other diagonal, oriented as before. Vertex ids are unchanged.
    pub fn flip_edge(&mut self, a: u32, b: u32) -> bool {
        let Some(([f, g], _)) = self.flippable(a, b) else {
            return false;
        };
        // Name the faces so that f reads (a, b, c) and g reads (b, a, d).
        let rot = |face: [u32; 3], first: u32| {
            let i = face.iter().position(|&x| x == first).unwrap();
            [face[i], face[(i + 1) % 3], face[(i + 2) % 3]]
        };
        let (mut f, mut g) = (f, g);
        if rot(self.faces[f as usize], a)[1] != b {
            std::mem::swap(&mut f, &mut g);
        }
        let c = rot(self.faces[f as usize], a)[2];
        let d = rot(self.faces[g as usize], b)[2];
        self.faces[f as usize] = [c, a, d];
        self.faces[g as usize] = [d, b, c];
        self.unlink(b, f);
        self.unlink(a, g);
        self.link(d, f);
        self.link(c, g);
        true
    }

    /// Check every invariant; `Ok` means the network is a valid refined crack.
    pub fn validate(&self) -> Result<(), NetworkInvariant> {
        let (nv, nf) = (self.vertex_count(), self.face_count());
        if let Some((what, actual, expected)) = length_mismatch([
            ("kind", self.kind.len(), nv),
            ("constraint", self.constraint.len(), nv),
            ("source_face", self.source_face.len(), nv),
            ("source_bary", self.source_bary.len(), nv),
            ("vertex_faces", self.vertex_faces.len(), nv),
            ("face_pieces", self.face_pieces.len(), nf),
            ("face_tets", self.face_tets.len(), nf),
            ("face_times", self.face_times.len(), nf),
            ("face_source", self.face_source.len(), nf),
        ]) {
            return Err(NetworkInvariant::Length {
                what,
                actual,
                expected,
            });
        }
        let mut seen = std::collections::HashMap::with_capacity(nf);
        let mut expected_lists = vec![Vec::new(); nv];
        for (k, f) in self.faces.iter().enumerate() {
            let bad =
                f.iter().any(|&v| v as usize >= nv) || f[0] == f[1] || f[1] == f[2] || f[0] == f[2];
            if bad || {
                let p = f.map(|v| self.positions[v as usize]);
                !(norm(triangle_normal2(p[0], p[1], p[2])) > 0.0)
            } {
                return Err(NetworkInvariant::BadFace {
                    face: k,
                    vertices: *f,
                });
            }
            let mut s = *f;
            s.sort_unstable();
            if let Some(a) = seen.insert(s, k) {
                return Err(NetworkInvariant::DuplicateFace { a, b: k });
            }
            for &v in f {
                expected_lists[v as usize].push(k as u32);
            }
            let pieces = self.face_pieces[k];
            let attr = |detail: String| NetworkInvariant::Attribute {
                what: "face",
                index: k,
                detail,
            };
            if pieces.iter().any(|&p| p as usize >= self.piece_count) {
                return Err(attr(format!(
                    "pieces {pieces:?} out of 0..{}",
                    self.piece_count
                )));
            }
            if self.face_source[k] as usize >= self.lowres_faces.len() {
                return Err(attr(format!("source {} out of range", self.face_source[k])));
            }
            if !self.face_times[k].is_finite() {
                return Err(attr("non-finite time".into()));
            }
        }
        for v in 0..nv {
            if expected_lists[v].is_empty() || expected_lists[v] != self.vertex_faces[v] {
                return Err(NetworkInvariant::Adjacency { vertex: v });
            }
            let w = self.source_bary[v];
            let sum: f64 = w.iter().sum();
            if self.source_face[v] as usize >= self.lowres_faces.len()
                || w.iter().any(|&x| !(x >= -1e-9))
                || !((sum - 1.0).abs() <= 1e-9)
            {
                return Err(NetworkInvariant::Attribute {
                    what: "vertex",
                    index: v,
                    detail: format!(
                        "correspondence ({}, {w:?}) is not a point of a low-res face",
                        self.source_face[v]
                    ),
                });
            }
        }
        for e in &self.tip_edges {
            let count = self.edge_faces(e[0], e[1]).len();
            if count != 1 {
                return Err(NetworkInvariant::TipEdge { edge: *e, count });
            }
        }
        for e in &self.cage_edges {
            let count = self.edge_faces(e[0], e[1]).len();
            if count < 2 {
                return Err(NetworkInvariant::CageEdge { edge: *e, count });
            }
        }
        for [a, b] in self.edges() {
            let around = self.edge_faces(a, b);
            if around.len() != 2 {
                continue;
            }
            let (f, g) = (around[0] as usize, around[1] as usize);
            let dir = |face: [u32; 3]| {
                let i = face.iter().position(|&x| x == a).unwrap();
                face[(i + 1) % 3] == b
            };
            let (pf, pg) = (self.face_pieces[f], self.face_pieces[g]);
            if pf[0] == pf[1] || pg[0] == pg[1] {
                continue;
            }
            let same_dir = dir(self.faces[f]) == dir(self.faces[g]);
            if pf == pg && same_dir || pf == [pg[1], pg[0]] && !same_dir {
                return Err(NetworkInvariant::Orientation {
                    a: f,
                    b: g,
                    edge: [a, b],
                });
            }
        }
        for v in 0..nv as u32 {
            let (kind, c) = self.derived(v);
            let (sk, sc) = (self.kind[v as usize], self.constraint[v as usize]);
            if kind != sk || c != sc {
                return Err(NetworkInvariant::Kind {
                    vertex: v as usize,
                    stored: format!("{sk:?}/{sc:?}"),
                    expected: format!("{kind:?}/{c:?}"),
                });
            }
        }
        Ok(())
    }
}
