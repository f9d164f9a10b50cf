//! Closing the slits that never opened, after the simulation.
//!
//! Crack fronts grow face by face and stop where the stress runs out, so a simulation leaves
//! partial cracks: separated faces with the same piece on both sides (slits). Most of them
//! never open by more than a small fraction of an element: in the animation they are
//! invisible, yet to refinement each is a sheet that meets the real cracks at junction curves
//! and pins them there (measured: on a bunny drop 74 % of the crack faces were slits, and
//! closing those that opened less than a quarter edge took the refined crack's departure from
//! the low-res faces from 0.08 ℓ to 0.19 ℓ). [`heal_slits`] closes such a slit again: the
//! copies of each of its nodes are merged back into one node that follows the oldest of them,
//! so the face is an intact face of the final topology and not a crack face. Slits
//! that opened further, and every face between two pieces, are kept.

use super::lattice::tet_components;
use crate::mesh::tet::{RestFaces, TET_FACES};
use crate::mesh::vec3::{distance, Vec3};
use crate::mesh::UnionFind;

/// The node topology and trajectories after [`heal_slits`].
pub(crate) struct Healed {
    /// #T × 4 tets on the merged nodes.
    pub tets: Vec<[u32; 4]>,
    /// Rest vertex of every merged node.
    pub rest_vertex: Vec<u32>,
    /// Frames × nodes positions, frame-major.
    pub frames: Vec<Vec3>,
    /// Number of slit faces closed.
    pub closed: usize,
}

/// Close the slits among the `flagged` interior `faces` (of the rest tets) that never opened
/// by more than `tolerance` (scene units) in any frame: unflag them and merge their node
/// copies. `tets`, `rest_vertex` and `parent` (the node each copy was split from) describe the
/// final topology; `frames[f]` holds the nodes that existed at frame `f` (a prefix, since
/// copies are appended; a copy sits on the node it was split from before it exists). In each
/// frame, the copies of a rest vertex that are merged or coincide form a class, and a merged
/// node follows the oldest copy of its class: what coincided still does, so no gap opens before a
/// crack's time. Deterministic: merged nodes are numbered by their smallest member.
pub(crate) fn heal_slits(
    tets: &[[u32; 4]],
    rest_vertex: &[u32],
    parent: &[u32],
    frames: &[Vec<Vec3>],
    faces: &RestFaces,
    flagged: &mut [bool],
    tolerance: f64,
) -> Healed {
    let n = rest_vertex.len();
    let position = |f: usize, mut j: usize| -> Vec3 {
        while j >= frames[f].len() {
            j = parent[j] as usize;
        }
        frames[f][j]
    };
    let (piece, _) = tet_components(tets, n);
    let mut link = UnionFind::new(n);
    let mut closed = 0;
    for (fi, pair) in faces.interior.iter().enumerate() {
        let [a, b] = *pair;
        // A tolerance of 0 keeps every slit (even one whose copies never moved apart).
        if !(tolerance > 0.0) || !flagged[fi] || piece[a.tet as usize] != piece[b.tet as usize] {
            continue;
        }
        let twins: Vec<(u32, u32)> = TET_FACES[a.local as usize]
            .iter()
            .map(|&i| {
                let na = tets[a.tet as usize][i];
                let nb = *tets[b.tet as usize]
                    .iter()
                    .find(|&&m| rest_vertex[m as usize] == rest_vertex[na as usize])
                    .expect("the two tets of a rest face share its rest vertices");
                (na, nb)
            })
            .collect();
        let opened = twins.iter().any(|&(p, q)| {
            p != q
                && (0..frames.len())
                    .any(|f| distance(position(f, p as usize), position(f, q as usize)) > tolerance)
        });
        if opened {
            continue;
        }
        flagged[fi] = false;
        closed += 1;
        for (p, q) in twins {
            link.union(p, q);
        }
    }
    // Merged nodes in order of their smallest member (each root is its group's smallest).
    let mut merged = vec![u32::MAX; n];
    let mut first_member = Vec::new();
    for j in 0..n as u32 {
        let r = link.find(j);
        if merged[r as usize] == u32::MAX {
            merged[r as usize] = first_member.len() as u32;
            first_member.push(j);
        }
        merged[j as usize] = merged[r as usize];
    }
    let m = first_member.len();
    // The copies of each rest vertex that has several. In every frame they fall into classes:
    // copies joined by the merge, and copies that coincide there (a copy before its split, or
    // twins across a face not separated yet). Every class follows its oldest member, so
    // what coincided still does and no gap opens before a crack's time.
    let mut copies: Vec<Vec<u32>> =
        vec![Vec::new(); rest_vertex.iter().max().map_or(0, |&r| r as usize + 1)];
    for j in 0..n as u32 {
        copies[rest_vertex[j as usize] as usize].push(j);
    }
    copies.retain(|c| c.len() > 1);
    let mut out = Vec::with_capacity(m * frames.len());
    for f in 0..frames.len() {
        let base = out.len();
        out.extend(first_member.iter().map(|&j| position(f, j as usize)));
        for group in &copies {
            let x: Vec<Vec3> = group.iter().map(|&j| position(f, j as usize)).collect();
            let mut class = UnionFind::new(group.len());
            for a in 0..group.len() {
                for b in 0..a {
                    if merged[group[a] as usize] == merged[group[b] as usize] || x[a] == x[b] {
                        class.union(a as u32, b as u32);
                    }
                }
            }
            for a in 0..group.len() {
                let r = class.find(a as u32) as usize;
                // The class follows its oldest copy (the smallest node): a simulated
                // trajectory, which contact kept out of the other pieces; an average of
                // copies could sit inside one.
                out[base + merged[group[a] as usize] as usize] = x[r];
            }
        }
    }
    Healed {
        tets: tets.iter().map(|t| t.map(|j| merged[j as usize])).collect(),
        rest_vertex: first_member
            .iter()
            .map(|&j| rest_vertex[j as usize])
            .collect(),
        frames: out,
        closed,
    }
}
