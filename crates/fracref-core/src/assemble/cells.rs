//! From the corefined meshes to closed fragments: the sides of every face are glued into
//! shells (the boundaries of the cells the crack cuts E's interior into), each shell gets its
//! piece, and every shell becomes part of its piece's fragment.
//!
//! Around an edge, the incident faces are sorted by angle; each wedge between two consecutive
//! faces joins the side of one facing the wedge with the side of the other facing it (the
//! radial gluing of mesh arrangements, Zhou et al. 2016). An edge with one face (a slit's tip)
//! joins that face's two sides, so a slit contributes both sides joined at its tip. The same
//! gluing, applied to the face *corners* at the edge's ends, splits every vertex into one copy
//! per fan, which is what makes each fragment vertex-manifold (a slit's interior vertices get
//! one copy per side; its tip vertices stay shared).

use rayon::prelude::*;

use super::corefine::{Corefined, Origin};
use super::{AssembleError, FaceKind, Fragment, IdMap, PieceLookup};
use crate::mesh::inside::inside;
use crate::mesh::tet::signed_volume as tet_volume;
use crate::mesh::vec3::{cross, dot, norm, scale, sub, triangle_normal2, Vec3};
use crate::mesh::UnionFind;
use crate::refine::RefinedCrack;

fn normalize(v: Vec3) -> Vec3 {
    let l = norm(v);
    if l > 0.0 {
        scale(v, 1.0 / l)
    } else {
        v
    }
}

/// Side `2f + 1` is face `f`'s front (where its normal points), `2f` its back.
fn front(f: u32) -> u32 {
    2 * f + 1
}
fn back(f: u32) -> u32 {
    2 * f
}

/// The corner of side `s` at vertex `v`: `3 s + k` where `v` is corner k of the face.
fn corner(faces: &[[u32; 3]], s: u32, v: u32) -> u32 {
    let f = faces[(s / 2) as usize];
    let k = f.iter().position(|&x| x == v).expect("vertex of face") as u32;
    3 * s + k
}

/// Every (undirected edge key `a << 32 | b` with a < b, face) pair, sorted.
pub(super) fn edge_faces(faces: &[[u32; 3]]) -> Vec<(u64, u32)> {
    let mut half: Vec<(u64, u32)> = faces
        .par_iter()
        .enumerate()
        .flat_map_iter(|(f, t)| {
            (0..3).map(move |k| {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                (edge_key(a, b), f as u32)
            })
        })
        .collect();
    half.par_sort_unstable();
    half
}

fn edge_key(a: u32, b: u32) -> u64 {
    (u64::from(a.min(b)) << 32) | u64::from(a.max(b))
}

/// Call `visit(a, b, faces)` for each edge `a < b` of the sorted `half` list.
pub(super) fn for_each_edge(half: &[(u64, u32)], mut visit: impl FnMut(u32, u32, &[(u64, u32)])) {
    let mut start = 0;
    while start < half.len() {
        let key = half[start].0;
        let mut end = start + 1;
        while end < half.len() && half[end].0 == key {
            end += 1;
        }
        visit((key >> 32) as u32, key as u32, &half[start..end]);
        start = end;
    }
}

/// The side pairs glued across edge `a < b` (whose faces are `group`): one per wedge between
/// faces consecutive around the edge. `normals`: per face, its source face's unit normal.
fn edge_pairings(
    core: &Corefined,
    normals: &[Vec3],
    a: u32,
    b: u32,
    group: &[(u64, u32)],
    out: &mut Vec<(u32, u32)>,
) {
    let faces = &core.faces;
    // The side of face f that faces increasing angle around a → b: its front when f runs
    // a → b (its normal is then d × w, the direction of rotation).
    let runs_ab = |f: u32| {
        let t = faces[f as usize];
        (0..3).any(|k| t[k] == a && t[(k + 1) % 3] == b)
    };
    let inc = |f: u32| if runs_ab(f) { front(f) } else { back(f) };
    let dec = |f: u32| if runs_ab(f) { back(f) } else { front(f) };
    match group.len() {
        1 => {
            let f = group[0].1;
            out.push((inc(f), dec(f)));
        }
        2 => {
            let (f, g) = (group[0].1, group[1].1);
            out.push((inc(f), dec(g)));
            out.push((inc(g), dec(f)));
        }
        _ => {
            let (pa, pb) = (core.positions[a as usize], core.positions[b as usize]);
            // Along an intersection edge, the exact direction is that of the two planes'
            // intersection line; elsewhere the (unrounded) edge itself.
            let mut d = sub(pb, pa);
            let ext = group
                .iter()
                .find(|h| matches!(core.origin[h.1 as usize], Origin::Exterior(_)));
            let crk = group
                .iter()
                .find(|h| matches!(core.origin[h.1 as usize], Origin::Crack(_)));
            if let (Some(e), Some(c)) = (ext, crk) {
                let line = cross(normals[e.1 as usize], normals[c.1 as usize]);
                d = if dot(line, d) < 0.0 {
                    scale(line, -1.0)
                } else {
                    line
                };
            }
            let d = normalize(d);
            let mut ring: Vec<(f64, u32)> = Vec::with_capacity(group.len());
            let mut basis: Option<(Vec3, Vec3)> = None;
            for h in group {
                let f = h.1;
                // A sub-face is counter-clockwise about its source normal n (the cut keeps
                // orientations exactly), so it lies on the left of its own direction along
                // the edge: towards n × d when it runs a → b. This needs no rounded third
                // vertex, which may sit within rounding of the edge line.
                let mut w = cross(normals[f as usize], d);
                if !runs_ab(f) {
                    w = scale(w, -1.0);
                }
                let (u, v) = *basis.get_or_insert_with(|| {
                    let u = normalize(w);
                    (u, cross(d, u))
                });
                ring.push((dot(w, v).atan2(dot(w, u)), f));
            }
            ring.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            for k in 0..ring.len() {
                let (f, g) = (ring[k].1, ring[(k + 1) % ring.len()].1);
                out.push((inc(f), dec(g)));
            }
        }
    }
}

/// The fragments of the corefined meshes. `ev`/`ef`: E (#VE × 3, #FE × 3); `cv`: the crack
/// positions used for the cut (#VC × 3); `crack`: its faces and pieces.
pub(crate) fn fragments(
    core: &Corefined,
    ev: &[Vec3],
    ef: &[[u32; 3]],
    cv: &[Vec3],
    crack: &RefinedCrack,
    lookup: &PieceLookup<'_>,
) -> Result<Vec<Fragment>, AssembleError> {
    let faces = &core.faces;
    let nf = faces.len();
    // Normals of the source faces: exact planes, unlike the rounded sub-faces.
    let source_normal = |o: Origin| -> Vec3 {
        match o {
            Origin::Exterior(t) => {
                let [a, b, c] = ef[t as usize].map(|i| ev[i as usize]);
                normalize(triangle_normal2(a, b, c))
            }
            Origin::Crack(c) => {
                let [a, b, d] = crack.faces[c as usize].map(|i| cv[i as usize]);
                normalize(triangle_normal2(a, b, d))
            }
        }
    };
    let normals: Vec<Vec3> = core.origin.par_iter().map(|&o| source_normal(o)).collect();
    let half = edge_faces(faces);

    let mut sides = UnionFind::new(2 * nf);
    let mut corners = UnionFind::new(6 * nf);
    let mut pairs = Vec::new();
    for_each_edge(&half, |a, b, group| {
        pairs.clear();
        edge_pairings(core, &normals, a, b, group, &mut pairs);
        for &(s1, s2) in &pairs {
            sides.union(s1, s2);
            corners.union(corner(faces, s1, a), corner(faces, s2, a));
            corners.union(corner(faces, s1, b), corner(faces, s2, b));
        }
    });

    // Shells: classes of sides, numbered in order of their smallest side.
    let mut shell_of_root: Vec<u32> = vec![u32::MAX; 2 * nf];
    let mut shells: Vec<Vec<u32>> = Vec::new();
    for s in 0..(2 * nf) as u32 {
        let r = sides.find(s) as usize;
        if shell_of_root[r] == u32::MAX {
            shell_of_root[r] = shells.len() as u32;
            shells.push(Vec::new());
        }
        shells[shell_of_root[r] as usize].push(s);
    }

    // Each shell: outside E (drop), or a piece.
    let labels: Vec<Result<Option<u32>, AssembleError>> = shells
        .par_iter()
        .map(|shell| shell_piece(shell, core, ev, ef, crack, lookup))
        .collect();
    let mut by_piece: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
    for (i, l) in labels.into_iter().enumerate() {
        if let Some(p) = l? {
            by_piece.entry(p).or_default().push(i);
        }
    }

    // Vertex copies: classes of corners.
    let mut corner_root: Vec<u32> = (0..6 * nf as u32).collect();
    for (c, r) in corner_root.iter_mut().enumerate() {
        *r = corners.find(c as u32);
    }
    let out = by_piece
        .into_par_iter()
        .map(|(piece, ids)| {
            let mut building = build_fragment(piece, &ids, &shells, core, ev, ef, &corner_root);
            split_pinched_edges(&mut building, core, &normals, &half)
        })
        .collect();
    Ok(out)
}

/// The piece a shell belongs to, or `None` when it lies outside E.
fn shell_piece(
    shell: &[u32],
    core: &Corefined,
    ev: &[Vec3],
    ef: &[[u32; 3]],
    crack: &RefinedCrack,
    lookup: &PieceLookup<'_>,
) -> Result<Option<u32>, AssembleError> {
    let mut e_front = None;
    let mut e_back = None;
    let mut piece: Option<(u32, u32)> = None;
    let mut conflict: Option<(u32, u32, usize)> = None;
    for &s in shell {
        let f = (s / 2) as usize;
        let is_front = s % 2 == 1;
        match core.origin[f] {
            Origin::Exterior(t) => {
                if is_front {
                    e_front.get_or_insert(t);
                } else {
                    e_back.get_or_insert(t);
                }
            }
            Origin::Crack(c) => {
                let p = crack.face_pieces[c as usize][usize::from(is_front)];
                match piece {
                    None => piece = Some((p, c)),
                    Some((q, _)) if q != p && conflict.is_none() => conflict = Some((p, c, f)),
                    Some(_) => {}
                }
            }
        }
    }
    // Only a cell inside E must have one piece; outside, the two sides of a sheet meet.
    let inside = match (e_front, e_back) {
        (Some(out), Some(inn)) => {
            return Err(AssembleError::Inconsistent {
                outside_face: out,
                inside_face: inn,
            })
        }
        (Some(_), None) => false,
        (None, Some(_)) => true,
        (None, None) => inside(
            ef.iter().map(|f| f.map(|v| ev[v as usize])),
            centroid(core, (shell[0] / 2) as usize),
        ),
    };
    if !inside {
        return Ok(None);
    }
    if let (Some((q, other)), Some((p, c, f))) = (piece, conflict) {
        return Err(AssembleError::PieceConflict {
            first_face: other,
            first_piece: q,
            second_face: c,
            second_piece: p,
            point: centroid(core, f),
        });
    }
    match (piece, e_back) {
        (Some((p, _)), _) => Ok(Some(p)),
        (None, Some(t)) => {
            let [a, b, c] = ef[t as usize].map(|i| ev[i as usize]);
            let x = scale(
                [a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2]],
                1.0 / 3.0,
            );
            lookup.piece_at(x).map(Some)
        }
        (None, None) => Ok(None),
    }
}

fn centroid(core: &Corefined, f: usize) -> Vec3 {
    let [a, b, c] = core.faces[f].map(|i| core.positions[i as usize]);
    scale(
        [a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2]],
        1.0 / 3.0,
    )
}

/// Barycentric coordinates of `x` in triangle `p` (projected on its plane).
fn barycentric(p: [Vec3; 3], x: Vec3) -> [f64; 3] {
    let n = triangle_normal2(p[0], p[1], p[2]);
    let nn = dot(n, n);
    let l = |i: usize| {
        let (b, c) = (p[(i + 1) % 3], p[(i + 2) % 3]);
        dot(n, cross(sub(b, x), sub(c, x))) / nn
    };
    [l(0), l(1), l(2)]
}

/// A fragment under construction: the mesh, plus the side each face is and the corefined
/// vertex each vertex copies.
struct Building {
    frag: Fragment,
    side: Vec<u32>,
    global: Vec<u32>,
}

fn build_fragment(
    piece: u32,
    shell_ids: &[usize],
    shells: &[Vec<u32>],
    core: &Corefined,
    ev: &[Vec3],
    ef: &[[u32; 3]],
    corner_root: &[u32],
) -> Building {
    let mut local: IdMap<u32, u32> = Default::default();
    let mut frag = Fragment {
        piece,
        ..Default::default()
    };
    let mut side = Vec::new();
    let mut global = Vec::new();
    for &i in shell_ids {
        for &s in &shells[i] {
            let f = (s / 2) as usize;
            let is_front = s % 2 == 1;
            let t = core.faces[f];
            let mut tri = [0u32; 3];
            for k in 0..3 {
                let root = corner_root[(3 * s) as usize + k];
                let next = frag.vertices.len() as u32;
                tri[k] = *local.entry(root).or_insert_with(|| {
                    frag.vertices.push(core.positions[t[k] as usize]);
                    frag.vertex_crack_face.push(None);
                    global.push(t[k]);
                    next
                });
                if let Origin::Crack(c) = core.origin[f] {
                    let slot = &mut frag.vertex_crack_face[tri[k] as usize];
                    if slot.is_none() {
                        *slot = Some(c);
                    }
                }
            }
            // The cell lies on the side `s`; its outward normal points away from it.
            let order: [usize; 3] = if is_front { [0, 2, 1] } else { [0, 1, 2] };
            frag.faces.push(order.map(|k| tri[k]));
            side.push(s);
            match core.origin[f] {
                Origin::Exterior(src) => {
                    let p = ef[src as usize].map(|i| ev[i as usize]);
                    let bary = order.map(|k| {
                        let g = t[k];
                        match ef[src as usize].iter().position(|&x| x == g) {
                            Some(j) => {
                                let mut one = [0.0; 3];
                                one[j] = 1.0;
                                one
                            }
                            None => barycentric(p, core.positions[g as usize]),
                        }
                    });
                    frag.face_kind.push(FaceKind::Exterior);
                    frag.face_source.push(src);
                    frag.corner_bary.push(bary);
                }
                Origin::Crack(src) => {
                    frag.face_kind.push(FaceKind::Fracture);
                    frag.face_source.push(src);
                    frag.corner_bary.push([[f64::NAN; 3]; 3]);
                }
            }
        }
    }
    Building { frag, side, global }
}

/// Split the edges a fragment uses more than twice.
///
/// Vertex copies are made per fan, but an edge whose two ends both have a single copy while
/// the edge itself is glued twice (an interior edge of a slit joining two tip vertices; the
/// two sides of a slit crossing E in a single segment) would then appear as one edge of four
/// faces. Each gluing of such an edge gets its own midpoint, and the faces on it are split,
/// which keeps the fragment edge-manifold without moving anything.
fn split_pinched_edges(
    b: &mut Building,
    core: &Corefined,
    normals: &[Vec3],
    half: &[(u64, u32)],
) -> Fragment {
    let frag = &mut b.frag;
    let mut uses: IdMap<(u32, u32), u32> = Default::default();
    for f in &frag.faces {
        for k in 0..3 {
            let (u, v) = (f[k], f[(k + 1) % 3]);
            *uses.entry((u.min(v), u.max(v))).or_insert(0) += 1;
        }
    }
    let mut pinched: Vec<(u32, u32)> = uses
        .into_iter()
        .filter(|&(_, n)| n > 2)
        .map(|(e, _)| e)
        .collect();
    if pinched.is_empty() {
        return std::mem::take(frag);
    }
    pinched.sort_unstable();
    let face_of_side: IdMap<u32, usize> = b.side.iter().enumerate().map(|(i, &s)| (s, i)).collect();
    // (face index, local edge (u, v) sorted) → midpoint vertex.
    let mut mid: IdMap<(usize, (u32, u32)), u32> = Default::default();
    let mut pairs = Vec::new();
    for &(u, v) in &pinched {
        let (ga, gb) = (b.global[u as usize], b.global[v as usize]);
        let key = edge_key(ga, gb);
        let lo = half.partition_point(|h| h.0 < key);
        let hi = half.partition_point(|h| h.0 <= key);
        pairs.clear();
        edge_pairings(
            core,
            normals,
            ga.min(gb),
            ga.max(gb),
            &half[lo..hi],
            &mut pairs,
        );
        for &(s1, s2) in &pairs {
            let (Some(&f1), Some(&f2)) = (face_of_side.get(&s1), face_of_side.get(&s2)) else {
                continue;
            };
            let m = frag.vertices.len() as u32;
            let (pu, pv) = (frag.vertices[u as usize], frag.vertices[v as usize]);
            frag.vertices
                .push(scale([pu[0] + pv[0], pu[1] + pv[1], pu[2] + pv[2]], 0.5));
            let crack_face =
                frag.vertex_crack_face[u as usize].or(frag.vertex_crack_face[v as usize]);
            frag.vertex_crack_face.push(crack_face);
            mid.insert((f1, (u, v)), m);
            mid.insert((f2, (u, v)), m);
        }
    }
    let mut split_faces: Vec<usize> = mid.keys().map(|k| k.0).collect();
    split_faces.sort_unstable();
    split_faces.dedup();
    for f in split_faces {
        let tri = frag.faces[f];
        let bary = frag.corner_bary[f];
        // The polygon: corners with the midpoints of split edges between them.
        let mut poly: Vec<(u32, [f64; 3], bool)> = Vec::with_capacity(6);
        for k in 0..3 {
            let (u, v) = (tri[k], tri[(k + 1) % 3]);
            poly.push((u, bary[k], true));
            if let Some(&m) = mid.get(&(f, (u.min(v), u.max(v)))) {
                let (bu, bv) = (bary[k], bary[(k + 1) % 3]);
                poly.push((m, std::array::from_fn(|i| 0.5 * (bu[i] + bv[i])), false));
            }
        }
        // Cut off corners next to a midpoint until a triangle is left (never three
        // collinear points: a corner's neighbours lie on its two different edges).
        let mut pieces = Vec::new();
        while poly.len() > 3 {
            let n = poly.len();
            let k = (0..n)
                .find(|&k| poly[k].2 && (!poly[(k + n - 1) % n].2 || !poly[(k + 1) % n].2))
                .expect("a corner next to a midpoint");
            let (p, c, q) = (poly[(k + n - 1) % n], poly[k], poly[(k + 1) % n]);
            pieces.push(([p.0, c.0, q.0], [p.1, c.1, q.1]));
            poly.remove(k);
        }
        pieces.push((
            [poly[0].0, poly[1].0, poly[2].0],
            [poly[0].1, poly[1].1, poly[2].1],
        ));
        let (first, rest) = pieces.split_first().expect("one piece");
        frag.faces[f] = first.0;
        frag.corner_bary[f] = first.1;
        for piece in rest {
            frag.faces.push(piece.0);
            frag.corner_bary.push(piece.1);
            frag.face_kind.push(frag.face_kind[f]);
            frag.face_source.push(frag.face_source[f]);
        }
    }
    std::mem::take(frag)
}

impl PieceLookup<'_> {
    /// The piece of the low-res tet containing `x` (the one it is deepest in).
    pub fn piece_at(&self, x: Vec3) -> Result<u32, AssembleError> {
        let mut best = (f64::NEG_INFINITY, u32::MAX);
        for (i, t) in self.tets.iter().enumerate() {
            let p = t.map(|v| self.positions[v as usize]);
            let vol = tet_volume(p[0], p[1], p[2], p[3]);
            if !(vol.abs() > 0.0) {
                continue;
            }
            let b = [
                tet_volume(x, p[1], p[2], p[3]),
                tet_volume(p[0], x, p[2], p[3]),
                tet_volume(p[0], p[1], x, p[3]),
                tet_volume(p[0], p[1], p[2], x),
            ];
            let m = b.iter().map(|v| v / vol).fold(f64::INFINITY, f64::min);
            if m > best.0 {
                best = (m, i as u32);
            }
        }
        if best.0 >= -1e-6 {
            Ok(self.tet_piece[best.1 as usize])
        } else {
            Err(AssembleError::OutsideCage { point: x })
        }
    }
}
