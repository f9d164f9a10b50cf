//! Stage ①: pieces, separated faces, separation times, and the crack surface in material space.

use std::collections::{HashMap, HashSet};

use thiserror::Error;

use super::animation::LowresAnimation;
use super::problem::LowresProblem;
use crate::check::length_mismatch;
use crate::mesh::tet::{RestFaces, TetFace};
use crate::mesh::vec3::{distance, norm, triangle_normal2, Vec3};
use crate::mesh::UnionFind;

/// Options of [`extract_crack`].
#[derive(Debug, Clone, Copy)]
pub struct ExtractOptions {
    /// Where separation times are derived from the frames, a face separates at the first frame
    /// where one of its twin node pairs is farther apart than this fraction of the mean rest
    /// edge length. Default `1e-3`.
    pub separation_tolerance: f64,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        Self {
            separation_tolerance: 1e-3,
        }
    }
}

/// One separated rest face.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Separation {
    /// The face as seen from tet a and from tet b.
    pub faces: [TetFace; 2],
    /// Its row in `crack_tets`, when given.
    pub row: Option<usize>,
}

/// Whether the two sides of an interior rest face no longer share the same three nodes.
fn is_split(pair: &[TetFace; 2], tets: &[[u32; 4]]) -> bool {
    let mut a = pair[0].nodes(tets);
    let mut b = pair[1].nodes(tets);
    a.sort_unstable();
    b.sort_unstable();
    a != b
}

/// The separated faces: the `crack_tets` rows checked against the topology when given (in row
/// order, oriented as given), else every interior face whose two tets no longer share its
/// nodes (in rest-face order, orientation still to be chosen).
pub(crate) fn separated_faces(
    anim: &LowresAnimation,
    faces: &RestFaces,
) -> Result<Vec<Separation>, Vec<LowresProblem>> {
    let tets = &anim.tets;
    let Some(pairs) = &anim.crack_tets else {
        return Ok(faces
            .interior
            .iter()
            .filter(|p| is_split(p, tets))
            .map(|p| Separation {
                faces: *p,
                row: None,
            })
            .collect());
    };
    let by_tets: HashMap<(u32, u32), usize> = faces
        .interior
        .iter()
        .enumerate()
        .map(|(i, p)| ((p[0].tet, p[1].tet), i))
        .collect();
    let mut problems = Vec::new();
    let mut listed: HashMap<usize, usize> = HashMap::with_capacity(pairs.len());
    let mut out = Vec::with_capacity(pairs.len());
    for (row, &[a, b]) in pairs.iter().enumerate() {
        let Some(&face) = by_tets.get(&(a.min(b), a.max(b))) else {
            problems.push(LowresProblem::CrackPairNotNeighbours { row, a, b });
            continue;
        };
        if let Some(&first) = listed.get(&face) {
            problems.push(LowresProblem::CrackPairDuplicate { first, row, a, b });
            continue;
        }
        listed.insert(face, row);
        let pair = faces.interior[face];
        if !is_split(&pair, tets) {
            problems.push(LowresProblem::CrackPairNotSplit { row, a, b });
            continue;
        }
        let oriented = if pair[0].tet == a {
            pair
        } else {
            [pair[1], pair[0]]
        };
        out.push(Separation {
            faces: oriented,
            row: Some(row),
        });
    }
    let mut missing = faces
        .interior
        .iter()
        .enumerate()
        .filter(|(i, p)| !listed.contains_key(i) && is_split(p, tets));
    if let Some((_, p)) = missing.next() {
        problems.push(LowresProblem::CrackPairsMissing {
            count: 1 + missing.count(),
            a: p[0].tet,
            b: p[1].tet,
        });
    }
    if problems.is_empty() {
        Ok(out)
    } else {
        Err(problems)
    }
}

/// The kind of a crack edge, from the number of crack faces around it and where it lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CrackEdgeKind {
    /// Two faces: inside a sheet.
    Sheet,
    /// Three or more faces: a junction curve where sheets meet.
    Junction,
    /// One face, on the cage (the tet mesh boundary): where a sheet reaches the surface.
    Boundary,
    /// One face, inside the material: the tip of a partial crack.
    Tip,
}

impl CrackEdgeKind {
    /// A small integer code, stable across releases: sheet 0, junction 1, boundary 2, tip 3.
    pub fn code(self) -> u8 {
        match self {
            CrackEdgeKind::Sheet => 0,
            CrackEdgeKind::Junction => 1,
            CrackEdgeKind::Boundary => 2,
            CrackEdgeKind::Tip => 3,
        }
    }
}

/// One edge of the crack network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CrackEdge {
    /// Its two crack vertices, smaller first.
    pub vertices: [u32; 2],
    /// What it is.
    pub kind: CrackEdgeKind,
    /// Whether it lies on the cage surface (both rest vertices joined by a cage edge).
    pub on_cage: bool,
}

/// The crack network of a low-res animation, in material space (stage ① output).
///
/// A non-manifold triangle mesh: sheets meet at junction edges, end on the cage at boundary
/// edges, and partial cracks end inside the material at tip edges. Face `k` is the rest face
/// tets `face_tets[k] = [a, b]` shared, oriented so its normal points from `a` into `b`.
#[derive(Debug, Clone, Default)]
pub struct Crack {
    /// #V × 3 material-space positions.
    pub vertices: Vec<Vec3>,
    /// #V: the rest vertex of each crack vertex, named by its smallest (twin) node id.
    pub vertex_node: Vec<u32>,
    /// #K × 3 triangles into `vertices`, oriented from `face_tets[k][0]` toward `[1]`.
    pub faces: Vec<[u32; 3]>,
    /// #K × 2 the tets on the two sides.
    pub face_tets: Vec<[u32; 2]>,
    /// #K × 2 the pieces on the two sides; equal for a partial crack (a slit).
    pub face_pieces: Vec<[u32; 2]>,
    /// #K separation time of each face, in seconds.
    pub face_times: Vec<f64>,
    /// #K the `crack_tets` row each face came from (its own index when crack_tets was derived).
    pub face_row: Vec<u32>,
    /// #M the piece of each low-res tet.
    pub tet_piece: Vec<u32>,
    /// Number of pieces.
    pub piece_count: usize,
    /// #E edges, sorted by vertex pair.
    pub edges: Vec<CrackEdge>,
    /// #E+1 offsets into `edge_face_ids`: the faces of edge `e` are
    /// `edge_face_ids[edge_face_offsets[e]..edge_face_offsets[e + 1]]`, ascending.
    pub edge_face_offsets: Vec<u32>,
    /// Face ids around each edge (see `edge_face_offsets`).
    pub edge_face_ids: Vec<u32>,
}

/// A broken invariant of a [`Crack`], found by [`Crack::validate`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CrackInvariant {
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
    /// A face refers to a vertex out of range or repeats one.
    #[error("face {face} {vertices:?} is not a triangle of distinct vertices in 0..{count}")]
    BadFace {
        /// The face.
        face: usize,
        /// Its vertices.
        vertices: [u32; 3],
        /// Vertex count.
        count: usize,
    },
    /// Two faces on the same three vertices.
    #[error("faces {a} and {b} use the same three vertices")]
    DuplicateFace {
        /// First.
        a: usize,
        /// Second.
        b: usize,
    },
    /// A face of zero area.
    #[error("face {face} has zero area")]
    ZeroArea {
        /// The face.
        face: usize,
    },
    /// A vertex no face uses.
    #[error("vertex {vertex} is used by no face")]
    UnusedVertex {
        /// The vertex.
        vertex: usize,
    },
    /// Side pieces disagree with the tet pieces.
    #[error("face {face}: pieces {pieces:?} differ from the pieces {expected:?} of its tets")]
    Pieces {
        /// The face.
        face: usize,
        /// Stored.
        pieces: [u32; 2],
        /// From `tet_piece`.
        expected: [u32; 2],
    },
    /// A non-finite separation time.
    #[error("face {face} has a non-finite separation time")]
    Time {
        /// The face.
        face: usize,
    },
    /// The edge table disagrees with the faces.
    #[error("the edge table is stale: {0}")]
    Edges(String),
}

impl Crack {
    /// Whether face `k` is a partial crack (both sides in the same piece).
    pub fn is_partial(&self, k: usize) -> bool {
        let [a, b] = self.face_pieces[k];
        a == b
    }

    /// The faces around edge `e`.
    pub fn edge_faces(&self, e: usize) -> &[u32] {
        let (lo, hi) = (self.edge_face_offsets[e], self.edge_face_offsets[e + 1]);
        &self.edge_face_ids[lo as usize..hi as usize]
    }

    /// Check every invariant; `Ok` means the crack is usable by later stages.
    pub fn validate(&self) -> Result<(), CrackInvariant> {
        let (nv, nf) = (self.vertices.len(), self.faces.len());
        if let Some((what, actual, expected)) = length_mismatch([
            ("vertex_node", self.vertex_node.len(), nv),
            ("face_tets", self.face_tets.len(), nf),
            ("face_pieces", self.face_pieces.len(), nf),
            ("face_times", self.face_times.len(), nf),
            ("face_row", self.face_row.len(), nf),
        ]) {
            return Err(CrackInvariant::Length {
                what,
                actual,
                expected,
            });
        }
        let mut used = vec![false; nv];
        let mut seen: HashMap<[u32; 3], usize> = HashMap::with_capacity(nf);
        for (k, f) in self.faces.iter().enumerate() {
            if f.iter().any(|&v| v as usize >= nv) || f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                return Err(CrackInvariant::BadFace {
                    face: k,
                    vertices: *f,
                    count: nv,
                });
            }
            let mut key = *f;
            key.sort_unstable();
            if let Some(&a) = seen.get(&key) {
                return Err(CrackInvariant::DuplicateFace { a, b: k });
            }
            seen.insert(key, k);
            let p = f.map(|v| self.vertices[v as usize]);
            if !(norm(triangle_normal2(p[0], p[1], p[2])) > 0.0) {
                return Err(CrackInvariant::ZeroArea { face: k });
            }
            for &v in f {
                used[v as usize] = true;
            }
            let [a, b] = self.face_tets[k];
            let expected = [
                *self.tet_piece.get(a as usize).unwrap_or(&u32::MAX),
                *self.tet_piece.get(b as usize).unwrap_or(&u32::MAX),
            ];
            if expected != self.face_pieces[k]
                || expected.iter().any(|&p| p as usize >= self.piece_count)
            {
                return Err(CrackInvariant::Pieces {
                    face: k,
                    pieces: self.face_pieces[k],
                    expected,
                });
            }
            if !self.face_times[k].is_finite() {
                return Err(CrackInvariant::Time { face: k });
            }
        }
        if let Some(vertex) = used.iter().position(|u| !u) {
            return Err(CrackInvariant::UnusedVertex { vertex });
        }
        let (edges, offsets, ids) = edge_table(&self.faces);
        if edges.len() != self.edges.len()
            || offsets != self.edge_face_offsets
            || ids != self.edge_face_ids
        {
            return Err(CrackInvariant::Edges(format!(
                "{} edges from the faces, {} stored",
                edges.len(),
                self.edges.len()
            )));
        }
        for (e, (stored, vertices)) in self.edges.iter().zip(&edges).enumerate() {
            let count = self.edge_faces(e).len();
            let kind_ok = match stored.kind {
                CrackEdgeKind::Sheet => count == 2,
                CrackEdgeKind::Junction => count >= 3,
                CrackEdgeKind::Boundary | CrackEdgeKind::Tip => count == 1,
            };
            if stored.vertices != *vertices || !kind_ok {
                return Err(CrackInvariant::Edges(format!(
                    "edge {e} {:?} is {:?} with {count} faces",
                    stored.vertices, stored.kind
                )));
            }
        }
        Ok(())
    }
}

/// The edges of `faces` (sorted vertex pairs, ascending) and the faces around each, as CSR.
fn edge_table(faces: &[[u32; 3]]) -> (Vec<[u32; 2]>, Vec<u32>, Vec<u32>) {
    let mut half: Vec<([u32; 2], u32)> = Vec::with_capacity(faces.len() * 3);
    for (k, f) in faces.iter().enumerate() {
        for i in 0..3 {
            let (a, b) = (f[i], f[(i + 1) % 3]);
            half.push(([a.min(b), a.max(b)], k as u32));
        }
    }
    half.sort_unstable();
    let mut edges = Vec::new();
    let mut offsets = vec![0u32];
    let mut ids = Vec::with_capacity(half.len());
    for (i, (e, k)) in half.iter().enumerate() {
        if i > 0 && half[i - 1].0 != *e {
            offsets.push(ids.len() as u32);
        }
        if i == 0 || half[i - 1].0 != *e {
            edges.push(*e);
        }
        ids.push(*k);
    }
    if !half.is_empty() {
        offsets.push(ids.len() as u32);
    }
    (edges, offsets, ids)
}

/// Stage ①: extract the pieces and the crack network of a valid animation.
///
/// Pieces are the connected components of tets through the faces that have not separated at the
/// end, numbered in order of their smallest tet. Crack faces follow `crack_tets` rows when given
/// (oriented as given), else the rest-face order, oriented from the side of the smaller piece
/// (the smaller tet for a slit). Separation times are `crack_times` when given; otherwise the
/// first frame at which a twin pair of the face is farther apart than
/// `options.separation_tolerance` × the mean rest edge length, or the last frame when its twins
/// never moved apart.
///
/// Fails with every problem [`LowresAnimation::validate`] reports.
pub fn extract_crack(
    anim: &LowresAnimation,
    options: &ExtractOptions,
) -> Result<Crack, Vec<LowresProblem>> {
    let analysis = anim.analyse()?;
    let rest = &analysis.rest.of_node;
    let tets = &anim.tets;

    let separated: HashSet<(u32, u32)> = analysis
        .separations
        .iter()
        .map(|s| {
            let (a, b) = (s.faces[0].tet, s.faces[1].tet);
            (a.min(b), a.max(b))
        })
        .collect();
    let mut comps = UnionFind::new(tets.len());
    for pair in &analysis.faces.interior {
        if !separated.contains(&(pair[0].tet, pair[1].tet)) {
            comps.union(pair[0].tet, pair[1].tet);
        }
    }
    let mut piece_of_root: HashMap<u32, u32> = HashMap::new();
    let tet_piece: Vec<u32> = (0..tets.len() as u32)
        .map(|t| {
            let root = comps.find(t);
            let next = piece_of_root.len() as u32;
            *piece_of_root.entry(root).or_insert(next)
        })
        .collect();

    let mut oriented: Vec<Separation> = analysis.separations.clone();
    if anim.crack_tets.is_none() {
        for s in &mut oriented {
            let [a, b] = s.faces;
            let key = |f: TetFace| (tet_piece[f.tet as usize], f.tet);
            if key(b) < key(a) {
                s.faces = [b, a];
            }
        }
    }

    let face_times: Vec<f64> = match &anim.crack_times {
        Some(times) => oriented.iter().map(|s| times[s.row.unwrap()]).collect(),
        None => {
            let tol = options.separation_tolerance * anim.mean_edge_length();
            oriented
                .iter()
                .map(|s| derived_time(anim, rest, s, tol))
                .collect()
        }
    };

    let mut vertex_of_rest: HashMap<u32, u32> = HashMap::new();
    let mut vertices = Vec::new();
    let mut vertex_node = Vec::new();
    let mut faces = Vec::with_capacity(oriented.len());
    for s in &oriented {
        let nodes = s.faces[0].nodes(tets);
        faces.push(nodes.map(|n| {
            let r = rest[n as usize];
            *vertex_of_rest.entry(r).or_insert_with(|| {
                vertices.push(anim.rest_positions[r as usize]);
                vertex_node.push(r);
                (vertices.len() - 1) as u32
            })
        }));
    }

    let cage_edges: HashSet<[u32; 2]> = analysis
        .faces
        .boundary
        .iter()
        .flat_map(|f| {
            let n = f.nodes(tets).map(|v| rest[v as usize]);
            (0..3).map(move |i| {
                let (a, b) = (n[i], n[(i + 1) % 3]);
                [a.min(b), a.max(b)]
            })
        })
        .collect();
    let (edge_pairs, edge_face_offsets, edge_face_ids) = edge_table(&faces);
    let edges = edge_pairs
        .iter()
        .enumerate()
        .map(|(e, &[a, b])| {
            let (ra, rb) = (vertex_node[a as usize], vertex_node[b as usize]);
            let on_cage = cage_edges.contains(&[ra.min(rb), ra.max(rb)]);
            let count = edge_face_offsets[e + 1] - edge_face_offsets[e];
            let kind = match count {
                1 if on_cage => CrackEdgeKind::Boundary,
                1 => CrackEdgeKind::Tip,
                2 => CrackEdgeKind::Sheet,
                _ => CrackEdgeKind::Junction,
            };
            CrackEdge {
                vertices: [a, b],
                kind,
                on_cage,
            }
        })
        .collect();

    let face_tets: Vec<[u32; 2]> = oriented
        .iter()
        .map(|s| [s.faces[0].tet, s.faces[1].tet])
        .collect();
    let face_pieces = face_tets
        .iter()
        .map(|t| t.map(|x| tet_piece[x as usize]))
        .collect();
    let face_row = oriented
        .iter()
        .enumerate()
        .map(|(i, s)| s.row.unwrap_or(i) as u32)
        .collect();
    let crack = Crack {
        vertices,
        vertex_node,
        faces,
        face_tets,
        face_pieces,
        face_times,
        face_row,
        tet_piece,
        piece_count: piece_of_root.len(),
        edges,
        edge_face_offsets,
        edge_face_ids,
    };
    debug_assert_eq!(crack.validate(), Ok(()));
    Ok(crack)
}

/// The first frame time at which a twin pair of the face is farther apart than `tol`; the last
/// frame's time when none ever is.
fn derived_time(anim: &LowresAnimation, rest: &[u32], s: &Separation, tol: f64) -> f64 {
    let a = s.faces[0].nodes(&anim.tets);
    let b = s.faces[1].nodes(&anim.tets);
    let twins: Vec<(usize, usize)> = a
        .iter()
        .filter_map(|&na| {
            let nb = *b
                .iter()
                .find(|&&nb| rest[nb as usize] == rest[na as usize])?;
            (na != nb).then_some((na as usize, nb as usize))
        })
        .collect();
    (0..anim.frame_count())
        .find(|&k| {
            let frame = anim.frame(k);
            twins
                .iter()
                .any(|&(i, j)| distance(frame[i], frame[j]) > tol)
        })
        .map_or(*anim.times.last().unwrap(), |k| anim.times[k])
}
