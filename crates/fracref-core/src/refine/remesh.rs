//! Adaptive remeshing interleaved with the flow (Chen et al. 2014, §4): split edges longer than
//! the maximum, insert seeded random candidate points where the mesh resolves ψ worst, flip
//! edges for quality or energy. Fine inside the exterior surface E and near it, coarse outside.
//!
//! Splits and insertions leave the geometry unchanged (new vertices lie on the old triangles),
//! so they cannot create intersections; the one exception, a boundary vertex projected onto
//! the cage, passes the collision guard, and every flip is tested exactly against the faces
//! near it. Creases are never flipped, splits bisect longest edges and insertions keep off the
//! face's edges, so no operation makes needles.

use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use super::constraints::{Constraint, Surface};
use super::flow::Samples;
use super::guard::{edge_corners, guard_step, nearly_folded};
use super::network::{Network, NetworkInvariant};
use crate::field::SeparationField;
use crate::mesh::bvh::{Aabb, Bvh};
use crate::mesh::predicates::triangles_intersect;
use crate::mesh::vec3::{add, distance, dot, norm, scale, sub, triangle_normal2, Vec3};

/// Where the mesh must be fine: inside E or within `near` of its surface (everywhere without E).
#[derive(Debug, Clone, Copy)]
pub struct Sizing<'a> {
    /// The exterior surface E, if given.
    pub exterior: Option<&'a Surface>,
    /// Distance to E's surface within which the mesh is fine even outside E.
    pub near: f64,
    /// Outside the fine region, edge lengths are this many times the fine ones.
    pub coarse_factor: f64,
}

impl Sizing<'_> {
    /// Per face: whether it lies in the fine region (by its centroid).
    pub fn fine_faces(&self, net: &Network) -> Vec<bool> {
        if self.exterior.is_none() {
            return vec![true; net.face_count()];
        }
        (0..net.face_count() as u32)
            .into_par_iter()
            .map(|k| self.fine_face(net, k))
            .collect()
    }

    /// Whether face `k` lies in the fine region (by its centroid).
    pub fn fine_face(&self, net: &Network, k: u32) -> bool {
        let Some(e) = self.exterior else {
            return true;
        };
        let p = net.faces[k as usize].map(|v| net.positions[v as usize]);
        let c = scale(add(add(p[0], p[1]), p[2]), 1.0 / 3.0);
        e.contains(c)
            || e.closest(c)
                .is_some_and(|(_, d2)| d2 <= self.near * self.near)
    }
}

/// Lengths that drive remeshing.
#[derive(Debug, Clone, Copy)]
pub struct Lengths {
    /// No remeshing operation creates an edge shorter than this (fine region).
    pub min_edge: f64,
    /// Edges longer than this are split (fine region).
    pub max_edge: f64,
}

fn check(net: &Network, on: bool) -> Result<(), NetworkInvariant> {
    if on {
        net.validate()
    } else {
        Ok(())
    }
}

/// Split every edge longer than the maximum (longest first, repeatedly) that is the longest edge
/// of the faces around it, unless a new edge would be shorter than the minimum or the vertex
/// budget is reached. New boundary vertices are
/// projected onto the cage (through the collision guard). Returns the number of splits.
pub fn split_long_edges(
    net: &mut Network,
    cage: &Surface,
    sizing: &Sizing,
    lengths: &Lengths,
    budget: usize,
    checks: bool,
) -> Result<usize, NetworkInvariant> {
    let mut splits = 0;
    let mut moved: Vec<(u32, Vec3)> = Vec::new();
    // Positions do not change between passes, so after the first pass only the faces a split
    // touched and their neighbours can hold a long edge worth trying again: an edge skipped
    // because a face around it had a longer one, or long only by the limit of an untouched fine
    // face beside a split coarse one (the others were tried and skipped for reasons that still
    // hold).
    let mut dirty: Vec<u32> = (0..net.face_count() as u32).collect();
    for _pass in 0..16 {
        if crate::cancel::is_requested() {
            break; // every pass leaves a valid network; refine_crack reports the cancel
        }
        // An edge is long when it is longer than the limit of any face around it.
        let mut long: Vec<(f64, [u32; 2])> = dirty
            .par_iter()
            .flat_map_iter(|&k| {
                let f = net.faces[k as usize];
                let factor = if sizing.fine_face(net, k) {
                    1.0
                } else {
                    sizing.coarse_factor
                };
                let limit = lengths.max_edge * factor;
                let pos = &net.positions;
                (0..3).filter_map(move |i| {
                    let (a, b) = (f[i], f[(i + 1) % 3]);
                    let len = distance(pos[a as usize], pos[b as usize]);
                    (len > limit).then_some((len, [a.min(b), a.max(b)]))
                })
            })
            .collect();
        long.sort_unstable_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
        long.dedup_by(|x, y| x.1 == y.1);
        let first_new = net.face_count() as u32;
        dirty.clear();
        let mut done = 0;
        for (_, [a, b]) in long {
            if net.vertex_count() >= budget {
                break;
            }
            let around = net.edge_faces(a, b);
            if around.is_empty() {
                continue;
            }
            let (pa, pb) = (net.positions[a as usize], net.positions[b as usize]);
            let mid = add(pa, scale(sub(pb, pa), 0.5));
            let min = lengths.min_edge;
            let len = distance(pa, pb);
            let short = around.iter().any(|&f| {
                net.faces[f as usize]
                    .iter()
                    .any(|&c| c != a && c != b && distance(net.positions[c as usize], mid) < min)
            });
            // Longest-edge bisection: an edge is split only where it is the longest edge of
            // every face around it, which bounds the angles from below. Splitting a shorter
            // side instead moves the face's apex halfway to its longest edge, and repeated
            // while that edge cannot be split, flattens the face into a needle.
            let not_longest = around.iter().any(|&f| {
                let p = net.faces[f as usize].map(|v| net.positions[v as usize]);
                (0..3).any(|i| distance(p[i], p[(i + 1) % 3]) > len * (1.0 + 1e-9))
            });
            if short || not_longest || len < 2.0 * min {
                continue;
            }
            let m = net.split_edge(a, b);
            dirty.extend_from_slice(&around);
            if net.constraint[m as usize] == Constraint::Cage {
                let q = cage.project(mid);
                if q != mid {
                    moved.push((m, q));
                }
            }
            check(net, checks)?;
            done += 1;
        }
        splits += done;
        if done == 0 {
            break;
        }
        dirty.extend(first_new..net.face_count() as u32);
        let touched = std::mem::take(&mut dirty);
        dirty = touched
            .iter()
            .flat_map(|&k| net.faces[k as usize])
            .flat_map(|v| net.vertex_faces(v).iter().copied())
            .collect();
        dirty.sort_unstable();
        dirty.dedup();
    }
    if !moved.is_empty() {
        // The midpoints lie on the old surface (intersection-free); the projections may bend
        // it, so they go through the guard like a flow step.
        let old = net.positions.clone();
        let mut new = old.clone();
        for &(m, q) in &moved {
            new[m as usize] = q;
        }
        let cce = net.cage_curve_edges();
        super::constraints::keep_cage_curves_outside(&cce, cage, sizing.exterior, &old, &mut new);
        guard_step(&old, &mut new, &net.faces);
        net.positions = new;
        check(net, checks)?;
    }
    Ok(splits)
}

/// A per-face random generator: the same seed, round and face give the same stream whatever
/// the thread that draws it.
fn face_rng(seed: u64, round: u64, face: u64) -> Pcg64 {
    let mut h = seed ^ 0x9e37_79b9_7f4a_7c15;
    for x in [round, face] {
        h = (h ^ x).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        h ^= h >> 31;
    }
    Pcg64::seed_from_u64(h)
}

fn unit(rng: &mut Pcg64) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// The smallest barycentric coordinate of an inserted point.
const MIN_BARY: f64 = 0.15;

/// What one round of [`insert_candidates`] samples and inserts.
#[derive(Debug, Clone, Copy)]
pub struct Insertion {
    /// Random candidate points per face.
    pub candidates: usize,
    /// A face is split only where its score exceeds this.
    pub tolerance: f64,
    /// Seed of the candidates; with `round`, the same seed gives the same points.
    pub seed: u64,
    /// The refinement round (a second seed component).
    pub round: u64,
    /// Most insertions this round.
    pub quota: usize,
}

/// Insert up to `quota` vertices where the mesh resolves ψ worst: `candidates` seeded random
/// points per face, scored by |ψ(c) − ψ interpolated at c| × A / min_edge²; the best point of
/// each face is kept when its score exceeds `tolerance`, it is at least the minimum edge length
/// from the face's corners, and [`MIN_BARY`] of the face's heights and a quarter of the minimum
/// from its edges; the best faces are split there. Returns the insertions.
pub fn insert_candidates(
    net: &mut Network,
    field: &dyn SeparationField,
    samples: &mut Samples,
    sizing: &Sizing,
    lengths: &Lengths,
    how: &Insertion,
    checks: bool,
) -> Result<usize, NetworkInvariant> {
    let Insertion {
        candidates,
        tolerance,
        seed,
        round,
        quota,
    } = *how;
    if quota == 0 || candidates == 0 {
        return Ok(0);
    }
    let fine = sizing.fine_faces(net);
    samples.update(field, &net.positions);
    let psi = &samples.psi;
    let h2 = lengths.min_edge * lengths.min_edge;
    let mut best: Vec<(f64, u32, [f64; 3])> = (0..net.face_count())
        .into_par_iter()
        .filter_map(|k| {
            let f = net.faces[k];
            let p = f.map(|v| net.positions[v as usize]);
            let area = 0.5 * norm(triangle_normal2(p[0], p[1], p[2]));
            // Length of the edge opposite each corner (the distance to it is w × 2A / length).
            let edge = [
                distance(p[1], p[2]),
                distance(p[2], p[0]),
                distance(p[0], p[1]),
            ];
            let min = if fine[k] {
                lengths.min_edge
            } else {
                lengths.min_edge * sizing.coarse_factor
            };
            let mut rng = face_rng(seed, round, k as u64);
            let mut top: Option<(f64, [f64; 3])> = None;
            for _ in 0..candidates {
                let (mut u, mut v) = (unit(&mut rng), unit(&mut rng));
                if u + v > 1.0 {
                    (u, v) = (1.0 - u, 1.0 - v);
                }
                let w = [1.0 - u - v, u, v];
                let c = add(
                    p[0],
                    add(scale(sub(p[1], p[0]), u), scale(sub(p[2], p[0]), v)),
                );
                // Far from the corners and from the edges: a point near an edge makes needles
                // (the flips cannot always mend them), and the face across that edge may insert
                // one at the same place, leaving two vertices that nearly coincide on either
                // side of the edge. Both relative to the face (each child keeps at least
                // `MIN_BARY` of its parent's height) and absolute (a quarter of `min`).
                let near_edge =
                    (0..3).any(|i| w[i] < MIN_BARY || w[i] * 2.0 * area < 0.25 * min * edge[i]);
                if near_edge || p.iter().any(|&q| distance(q, c) < min) {
                    continue;
                }
                let interp = w[0] * psi[f[0] as usize]
                    + w[1] * psi[f[1] as usize]
                    + w[2] * psi[f[2] as usize];
                let score = (field.sample(c).0 - interp).abs() * area / h2;
                if score > tolerance && top.map_or(true, |t| score > t.0) {
                    top = Some((score, w));
                }
            }
            top.map(|(s, w)| (s, k as u32, w))
        })
        .collect();
    best.sort_unstable_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    best.truncate(quota);
    let n = best.len();
    for (_, f, w) in best {
        net.split_face(f, w);
        check(net, checks)?;
    }
    Ok(n)
}

/// The largest cosine of the angles of triangle `p`: the smallest angle is its `acos` (acos
/// decreases), so qualities compare without one `acos` per angle.
fn max_cos(p: [Vec3; 3]) -> f64 {
    (0..3)
        .map(|i| {
            let (u, v) = (sub(p[(i + 1) % 3], p[i]), sub(p[(i + 2) % 3], p[i]));
            (dot(u, v) / (norm(u) * norm(v))).clamp(-1.0, 1.0)
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

fn angle_at(p: Vec3, a: Vec3, b: Vec3) -> f64 {
    let (u, v) = (sub(a, p), sub(b, p));
    (dot(u, v) / (norm(u) * norm(v))).clamp(-1.0, 1.0).acos()
}

/// A flip worth making (see [`flip_edges`]): the edge `(a, b)`, its two faces `[f, g]`, the new
/// diagonal `(c, d)`, the new triangles (ids and corners), the box around the old ones, and
/// whether the new triangles meet another face.
struct Flip {
    edge: [u32; 2],
    faces: [u32; 2],
    diagonal: [u32; 2],
    ids: [[u32; 3]; 2],
    tris: [[Vec3; 3]; 2],
    region: Aabb,
    hit: bool,
}

/// Edges whose faces' normals are more than 30° apart are creases, never flipped.
const CREASE_COS: f64 = 0.866_025_403_784_438_6;

/// The flip of sheet edge `(a, b)` if it is wanted on the mesh as it is (see [`flip_edges`]),
/// with `hit` not yet decided. Cheap geometric tests come first, the topological test of the
/// new diagonal last.
fn wanted_flip(net: &Network, psi: &[f64], lengths: &Lengths, a: u32, b: u32) -> Option<Flip> {
    let ([f, g], [c, d]) = net.sheet_edge(a, b)?;
    let pos = |v: u32| net.positions[v as usize];
    let (pa, pb, pc, pd) = (pos(a), pos(b), pos(c), pos(d));
    if c == d || distance(pc, pd) < lengths.min_edge {
        return None;
    }
    // Old faces as (a, b, c) and (b, a, d) in their orientation; new (c, a, d), (d, b, c).
    let forward = {
        let face = net.faces[f as usize];
        let i = face.iter().position(|&x| x == a).unwrap();
        face[(i + 1) % 3] == b
    };
    let (tri_f, tri_g) = if forward {
        ([pa, pb, pc], [pb, pa, pd])
    } else {
        ([pb, pa, pc], [pa, pb, pd])
    };
    let (new1, new2) = if forward {
        ([pc, pa, pd], [pd, pb, pc])
    } else {
        ([pc, pb, pd], [pd, pa, pc])
    };
    let (nf, ng) = (
        triangle_normal2(tri_f[0], tri_f[1], tri_f[2]),
        triangle_normal2(tri_g[0], tri_g[1], tri_g[2]),
    );
    // A crease is not flipped: the new diagonal would cut across the bend, and the new faces
    // can fold onto the faces beyond it (a dihedral angle of zero, not an intersection for the
    // exact test, until a later split puts a vertex on both).
    if !(dot(nf, ng) > CREASE_COS * norm(nf) * norm(ng)) {
        return None;
    }
    let n_old = add(nf, ng);
    let (n1, n2) = (
        triangle_normal2(new1[0], new1[1], new1[2]),
        triangle_normal2(new2[0], new2[1], new2[2]),
    );
    if !(dot(n1, n_old) > 0.0 && dot(n2, n_old) > 0.0) {
        return None;
    }
    let ids1 = if forward { [c, a, d] } else { [c, b, d] };
    let ids2 = if forward { [d, b, c] } else { [d, a, c] };
    let tri_energy = |ids: [u32; 3], t: [Vec3; 3]| {
        let sum: f64 = ids.iter().map(|&v| psi[v as usize]).sum();
        0.5 * norm(triangle_normal2(t[0], t[1], t[2])) * sum / 3.0
    };
    let e_old = tri_energy([a, b, c], tri_f) + tri_energy([a, b, d], tri_g);
    let e_new = tri_energy(ids1, new1) + tri_energy(ids2, new2);
    // Smallest angles before and after.
    let q_old = max_cos(tri_f).max(max_cos(tri_g)).acos();
    let q_new = max_cos(new1).max(max_cos(new2)).acos();
    let want = (e_new < e_old && q_new >= q_old)
        || (q_new > q_old
            && e_new <= e_old * (1.0 + 1e-4)
            && angle_at(pc, pa, pb) + angle_at(pd, pa, pb) > std::f64::consts::PI + 1e-9);
    if !want || net.is_edge(c, d) {
        return None;
    }
    Some(Flip {
        edge: [a, b],
        faces: [f, g],
        diagonal: [c, d],
        ids: [ids1, ids2],
        tris: [new1, new2],
        region: Aabb::of(&tri_f).union(&Aabb::of(&tri_g)),
        hit: false,
    })
}

/// Whether the new triangles of `flip` meet a face (other than the two they replace) among
/// `cand` (exact test). `boxes` (#F) holds a box around every face as it is now: a face whose
/// box misses a new triangle's box cannot meet it, so most candidates (a BVH leaf's items) are
/// dismissed before their corners are read.
fn flip_hits(net: &Network, flip: &Flip, cand: &[u32], boxes: &[Aabb]) -> bool {
    let [f, g] = flip.faces;
    let tri_boxes = flip.tris.map(|t| Aabb::of(&t));
    cand.iter().any(|&h| {
        if h == f || h == g {
            return false;
        }
        let near = tri_boxes.map(|b| boxes[h as usize].overlaps(&b));
        if !(near[0] || near[1]) {
            return false;
        }
        let hf = net.faces[h as usize];
        let hp = hf.map(|v| net.positions[v as usize]);
        (0..2).any(|k| {
            near[k]
                && (triangles_intersect(flip.ids[k], flip.tris[k], hf, hp)
                    || edge_corners(flip.ids[k], hf).is_some_and(|(i, j, c, d)| {
                        let t = flip.tris[k];
                        nearly_folded(t[i], t[j], t[c], hp[d])
                    }))
        })
    })
}

/// Passes of [`flip_edges`]: the first over every edge, the others over the edges of the faces
/// the previous one flipped.
const FLIP_PASSES: usize = 2;

/// Edge flips over every sheet edge. An edge is flipped when the flip lowers the energy without
/// worsening the smallest angle, or when it restores the Delaunay condition (opposite angles
/// summing to more than π) at almost no energy cost, and in both cases only if the new diagonal
/// is at least the minimum edge length, the two new triangles keep the sheet's orientation, and
/// they intersect nothing (exact test against the faces a BVH finds) nor fold nearly onto a face
/// they share an edge with (another sheet's, at a junction: [`super::guard::FOLD_COS`]).
/// Junction, boundary and tip edges and creases are never flipped. Returns the number of flips.
///
/// A pass finds the flips worth making on the mesh as it is, and whether they would intersect
/// it, in parallel: the first pass over each edge once (from the face that traverses it from
/// its smaller to its larger vertex, faces in the leaf order of a BVH over them), the later
/// passes over the edges of the faces the previous pass flipped, ascending. It then makes them
/// one by one in that order, each on the mesh as the earlier flips left it: tested again from
/// scratch when one of its two faces was flipped already, and otherwise for its new diagonal and
/// against the faces flipped since (positions do not change during the pass, so the other faces
/// are as they were tested). The result does not depend on the thread count.
pub fn flip_edges(
    net: &mut Network,
    field: &dyn SeparationField,
    samples: &mut Samples,
    lengths: &Lengths,
    checks: bool,
) -> Result<usize, NetworkInvariant> {
    samples.update(field, &net.positions);
    let psi = &samples.psi;
    let mut boxes: Vec<Aabb> = net
        .faces
        .par_iter()
        .map(|f| Aabb::of(&f.map(|v| net.positions[v as usize])))
        .collect();
    let mut bvh = Bvh::build(&boxes);
    // Each edge once: a sheet edge that can flip is traversed a → b by one face and b → a by
    // the other, so a < b picks one of them without looking at the other. In the tree's leaf
    // order, so neighbouring faces are tested together (cache).
    let mut edges: Vec<[u32; 2]> = bvh
        .items_in_order()
        .par_iter()
        .flat_map_iter(|&k| {
            let face = net.faces[k as usize];
            (0..3)
                .map(move |i| [face[i], face[(i + 1) % 3]])
                .filter(|&[a, b]| a < b)
        })
        .collect();
    let mut flips = 0;
    let mut flipped = vec![false; net.face_count()];
    let mut cand = Vec::new();
    for _pass in 0..FLIP_PASSES {
        let wanted: Vec<Flip> = {
            let (net, bvh, boxes) = (&*net, &bvh, &boxes[..]);
            edges
                .par_iter()
                .filter_map(|&[a, b]| {
                    let mut flip = wanted_flip(net, psi, lengths, a, b)?;
                    let mut cand = Vec::new();
                    bvh.query(&flip.region, &mut cand);
                    flip.hit = flip_hits(net, &flip, &cand, boxes);
                    Some(flip)
                })
                .collect()
        };
        // Faces changed since `wanted` was found.
        flipped.iter_mut().for_each(|x| *x = false);
        let mut changed = Vec::new();
        for mut flip in wanted {
            let [a, b] = flip.edge;
            let [f, g] = flip.faces;
            if flipped[f as usize] || flipped[g as usize] {
                let Some(again) = wanted_flip(net, psi, lengths, a, b) else {
                    continue;
                };
                flip = again;
                cand.clear();
                bvh.query(&flip.region, &mut cand);
                flip.hit = flip_hits(net, &flip, &cand, &boxes);
            } else {
                // Same faces, same corners: only the diagonal may have become an edge, and
                // only the faces flipped since need testing again (the others are as they
                // were tested), unless a face that may have changed since was hit.
                let [c, d] = flip.diagonal;
                if net.is_edge(c, d) {
                    continue;
                }
                cand.clear();
                bvh.query(&flip.region, &mut cand);
                if flip.hit {
                    flip.hit = flip_hits(net, &flip, &cand, &boxes);
                } else {
                    cand.retain(|&h| flipped[h as usize]);
                    flip.hit = flip_hits(net, &flip, &cand, &boxes);
                }
            }
            if flip.hit {
                continue;
            }
            if net.flip_edge(a, b) {
                bvh.grow_item(f, &flip.region);
                bvh.grow_item(g, &flip.region);
                for h in [f, g] {
                    boxes[h as usize] = boxes[h as usize].union(&flip.region);
                    flipped[h as usize] = true;
                }
                changed.extend([f, g]);
                flips += 1;
                check(net, checks)?;
            }
        }
        // The next pass looks again at the edges of the faces this one changed.
        edges = changed
            .iter()
            .flat_map(|&k| {
                let face = net.faces[k as usize];
                (0..3).map(move |i| {
                    let (a, b) = (face[i], face[(i + 1) % 3]);
                    [a.min(b), a.max(b)]
                })
            })
            .collect();
        edges.par_sort_unstable();
        edges.dedup();
    }
    Ok(flips)
}
