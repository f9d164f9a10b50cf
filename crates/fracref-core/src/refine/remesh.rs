//! Adaptive remeshing interleaved with the flow (Chen et al. 2014, §4): split edges longer than
//! the maximum, insert seeded random candidate points where the mesh resolves ψ worst, flip
//! edges for quality or energy. Fine inside the exterior surface E and near it, coarse outside.
//!
//! Splits and insertions leave the geometry unchanged (new vertices lie on the old triangles),
//! so they cannot create intersections; the one exception, a boundary vertex projected onto
//! the cage, and every flip that bends the surface, pass the collision guard.

use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;

use super::constraints::{Constraint, Surface};
use super::guard::{guard_step, triangles_intersect};
use super::network::{Network, NetworkInvariant};
use crate::field::SeparationField;
use crate::mesh::bvh::{Aabb, Bvh};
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
        let Some(e) = self.exterior else {
            return vec![true; net.face_count()];
        };
        net.faces
            .par_iter()
            .map(|f| {
                let p = f.map(|v| net.positions[v as usize]);
                let c = scale(add(add(p[0], p[1]), p[2]), 1.0 / 3.0);
                e.contains(c)
                    || e.closest(c)
                        .is_some_and(|(_, d2)| d2 <= self.near * self.near)
            })
            .collect()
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
    for _pass in 0..16 {
        let fine = sizing.fine_faces(net);
        // An edge is long when it is longer than the limit of any face around it.
        let mut long: Vec<(f64, [u32; 2])> = (0..net.face_count())
            .into_par_iter()
            .flat_map_iter(|k| {
                let f = net.faces[k];
                let factor = if fine[k] { 1.0 } else { sizing.coarse_factor };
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
    }
    if !moved.is_empty() {
        // The midpoints lie on the old surface (intersection-free); the projections may bend
        // it, so they go through the guard like a flow step.
        let old = net.positions.clone();
        let mut new = old.clone();
        for &(m, q) in &moved {
            new[m as usize] = q;
        }
        super::constraints::keep_cage_curves_outside(
            &net.cage_curve_edges(),
            cage,
            sizing.exterior,
            &old,
            &mut new,
        );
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

/// Insert up to `quota` vertices where the mesh resolves ψ worst: `candidates` seeded random
/// points per face, scored by |ψ(c) − ψ interpolated at c| × A / min_edge²; the best point of
/// each face is kept when its score exceeds `tolerance`, it is at least the minimum edge length
/// from the face's corners, and [`MIN_BARY`] of the face's heights and a quarter of the minimum
/// from its edges; the best faces are split there. Returns the insertions.
#[allow(clippy::too_many_arguments)]
pub fn insert_candidates(
    net: &mut Network,
    field: &dyn SeparationField,
    sizing: &Sizing,
    lengths: &Lengths,
    candidates: usize,
    tolerance: f64,
    seed: u64,
    round: u64,
    quota: usize,
    checks: bool,
) -> Result<usize, NetworkInvariant> {
    if quota == 0 || candidates == 0 {
        return Ok(0);
    }
    let fine = sizing.fine_faces(net);
    let psi: Vec<f64> = net
        .positions
        .par_iter()
        .map(|&p| field.sample(p).0)
        .collect();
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

/// The smallest angle of triangle `(a, b, c)`, in radians.
fn min_angle(p: [Vec3; 3]) -> f64 {
    (0..3)
        .map(|i| {
            let (u, v) = (sub(p[(i + 1) % 3], p[i]), sub(p[(i + 2) % 3], p[i]));
            (dot(u, v) / (norm(u) * norm(v))).clamp(-1.0, 1.0).acos()
        })
        .fold(f64::INFINITY, f64::min)
}

fn angle_at(p: Vec3, a: Vec3, b: Vec3) -> f64 {
    let (u, v) = (sub(a, p), sub(b, p));
    (dot(u, v) / (norm(u) * norm(v))).clamp(-1.0, 1.0).acos()
}

/// Triangles with a smaller angle (radians, 5°) are needles: a Delaunay flip that at least
/// doubles their smallest angle is taken whatever it does to the energy.
const NEEDLE: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// One pass of edge flips over every sheet edge in ascending order. An edge is flipped when
/// the flip lowers the energy without worsening the smallest angle, or when it restores the
/// Delaunay condition (opposite angles summing to more than π) at almost no energy cost, and in
/// both cases only if the new diagonal is at least the minimum edge length, the two new
/// triangles keep the sheet's orientation, and they intersect nothing (exact test against the
/// faces a refitted BVH finds). Junction, boundary and tip edges are never flipped. Returns the
/// number of flips.
pub fn flip_edges(
    net: &mut Network,
    field: &dyn SeparationField,
    lengths: &Lengths,
    checks: bool,
) -> Result<usize, NetworkInvariant> {
    let psi: Vec<f64> = net
        .positions
        .par_iter()
        .map(|&p| field.sample(p).0)
        .collect();
    let boxes: Vec<Aabb> = net
        .faces
        .par_iter()
        .map(|f| Aabb::of(&f.map(|v| net.positions[v as usize])))
        .collect();
    let mut bvh = Bvh::build(&boxes);
    let mut flips = 0;
    let mut cand = Vec::new();
    // Every edge once, from the smaller of its two faces, in face then corner order (no sort).
    for k in 0..net.face_count() as u32 {
        for corner in 0..3 {
            let face = net.faces[k as usize];
            let (a, b) = (face[corner], face[(corner + 1) % 3]);
            let Some(([f, g], [c, d])) = net.flippable(a, b) else {
                continue;
            };
            if f.min(g) != k {
                continue;
            }
            let pos = |v: u32| net.positions[v as usize];
            let (pa, pb, pc, pd) = (pos(a), pos(b), pos(c), pos(d));
            if distance(pc, pd) < lengths.min_edge {
                continue;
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
            let n_old = add(
                triangle_normal2(tri_f[0], tri_f[1], tri_f[2]),
                triangle_normal2(tri_g[0], tri_g[1], tri_g[2]),
            );
            let (n1, n2) = (
                triangle_normal2(new1[0], new1[1], new1[2]),
                triangle_normal2(new2[0], new2[1], new2[2]),
            );
            if !(dot(n1, n_old) > 0.0 && dot(n2, n_old) > 0.0) {
                continue;
            }
            let ids1 = if forward { [c, a, d] } else { [c, b, d] };
            let ids2 = if forward { [d, b, c] } else { [d, a, c] };
            let tri_energy = |ids: [u32; 3], t: [Vec3; 3]| {
                let sum: f64 = ids.iter().map(|&v| psi[v as usize]).sum();
                0.5 * norm(triangle_normal2(t[0], t[1], t[2])) * sum / 3.0
            };
            let e_old = tri_energy([a, b, c], tri_f) + tri_energy([a, b, d], tri_g);
            let e_new = tri_energy(ids1, new1) + tri_energy(ids2, new2);
            let q_old = min_angle(tri_f).min(min_angle(tri_g));
            let q_new = min_angle(new1).min(min_angle(new2));
            let delaunay =
                angle_at(pc, pa, pb) + angle_at(pd, pa, pb) > std::f64::consts::PI + 1e-9;
            let want = (e_new < e_old && q_new >= q_old)
                || (delaunay && q_new > q_old && e_new <= e_old * (1.0 + 1e-4))
                || (delaunay && q_old < NEEDLE && q_new > 2.0 * q_old);
            if !want {
                continue;
            }
            let region = Aabb::of(&tri_f).union(&Aabb::of(&tri_g));
            cand.clear();
            bvh.query(&region, &mut cand);
            let hit = cand.iter().any(|&h| {
                if h == f || h == g {
                    return false;
                }
                let hf = net.faces[h as usize];
                let hp = hf.map(|v| net.positions[v as usize]);
                triangles_intersect(ids1, new1, hf, hp) || triangles_intersect(ids2, new2, hf, hp)
            });
            if hit {
                continue;
            }
            if net.flip_edge(a, b) {
                bvh.grow_item(f, &region);
                bvh.grow_item(g, &region);
                flips += 1;
                check(net, checks)?;
            }
        }
    }
    Ok(flips)
}
