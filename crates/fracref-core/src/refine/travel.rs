//! The long-range part of the flow: nonlinear Gauss–Seidel descent of E(S) = ∫_S ψ ds by
//! per-vertex line searches over independent sets of vertices.
//!
//! Why: the explicit gradient flow ([`super::flow`]) is stable only for steps of a fraction of
//! the shortest edge (the area term is a ψ-weighted mean-curvature flow), so on a fine mesh
//! the crack cannot travel the half element that the separation field invites it to (measured:
//! 0.03 ℓ of departure at 30k vertices on a rock smash, with ψ three times lower 0.6 ℓ away).
//! Here each vertex searches the discrete energy of its own fan along the one line it may move
//! on (its normal for a sheet vertex; on a curve, its projected descent direction and the line
//! across it), as far as
//! its mean edge on each side, and jumps to the lowest point it finds. On the coarse mesh of
//! the first rounds that moves whole regions by an element; each later round searches within
//! its own, finer edges. Travel is therefore limited by ψ (and the guard), not by a step rule;
//! the schedule of rounds is a multigrid of the same energy.
//!
//! Guarantees, as for the flow: two vertices of one independent set share no face, so the
//! energy change of a set's move is the sum of its vertices' fan decreases. A sweep is first
//! made optimistically (each set decided on the state the sets before it left, one collision
//! guard for the whole sweep) and kept only when the energy, with what the guard sent back,
//! still fell; otherwise it is made again set by set, each set through the guard before the next
//! decides (a vertex the guard refuses there tries half its move, then gives up). So the energy
//! decreases at every accepted sweep and the network stays intersection-free. In a move no face
//! turns by more than `max_turn` or falls below `min_quality`, no edge below `min_edge`, no vertex
//! comes within `clearance` of a face it is not on; fixed vertices stay, cage vertices stay on
//! the cage and cage curves outside E. Vertices are visited in a fixed order and each set is
//! decided in parallel from one state, so the result does not depend on the thread count.

use std::time::Instant;

use rayon::prelude::*;

use super::constraints::{keep_cage_curves_outside, Constraint, Surface};
use super::flow::{corner_gradient, energy, Samples, Slide};
use super::guard::Guard;
use super::network::{Network, NetworkInvariant};
use crate::field::SeparationField;
use crate::mesh::bvh::{Aabb, Bvh};
use crate::mesh::tri::closest_point_triangle;
use crate::mesh::vec3::{add, distance, dot, norm, scale, sub, triangle_normal2, Vec3};

/// Options of [`travel`].
#[derive(Debug, Clone, Copy)]
pub struct TravelOptions {
    /// Sweeps over all vertices at most. Default 4.
    pub sweeps: usize,
    /// A vertex searches this many times its mean edge length on each side. Default 1.
    pub reach: f64,
    /// Points searched on each side (evenly spaced), before one refinement around the best.
    /// Default 6.
    pub samples: usize,
    /// No move makes an edge shorter than this (unless it was already). Default 0.
    pub min_edge: f64,
    /// No face's normal turns by more than the angle of this cosine in one move. Default
    /// cos 50°.
    pub max_turn: f64,
    /// No face's quality 4√3·A / Σ l² (1 for an equilateral triangle) falls below this in a
    /// move (unless it improves). Default 0.2.
    pub min_quality: f64,
    /// No move brings a vertex closer than this to a face it is not a corner of, or a face
    /// of its fan closer than this to another vertex (0: no clearance). Near-contacts that the
    /// exact guard allows (two sheets drawn into one weak vein) leave cut points that coincide
    /// after rounding in assembly. Default 0.
    pub clearance: f64,
    /// Stop when a sweep lowers the energy by less than this fraction. Default 1e-4.
    pub tolerance: f64,
    /// Validate the network after every sweep (expensive; tests turn it on).
    pub checks: bool,
}

impl Default for TravelOptions {
    fn default() -> Self {
        TravelOptions {
            sweeps: 4,
            reach: 1.0,
            samples: 6,
            min_edge: 0.0,
            max_turn: 50f64.to_radians().cos(),
            min_quality: 0.2,
            clearance: 0.0,
            tolerance: 1e-4,
            checks: false,
        }
    }
}

/// What [`travel`] did.
#[derive(Debug, Clone, Default)]
pub struct TravelReport {
    /// The energy before the first sweep and after each sweep (decreasing).
    pub energies: Vec<f64>,
    /// Vertex moves made.
    pub moved: usize,
    /// Of those, moves the guard shortened to half.
    pub shortened: usize,
    /// Moves the guard (or the cage-curve rule) refused outright.
    pub refused: usize,
    /// Of the refused: moves of cage vertices held back by the cage-curve rule.
    pub held: usize,
    /// Sum of the distances moved.
    pub distance: f64,
    /// Seconds in the collision guard.
    pub guard_seconds: f64,
}

/// Independent sets covering every vertex: greedy colouring in vertex order (each vertex takes
/// the smallest colour none of its smaller neighbours has). Deterministic; two vertices of one
/// set are never joined by an edge, so they share no face.
pub fn independent_sets(net: &Network) -> Vec<Vec<u32>> {
    let n = net.vertex_count();
    let mut colour = vec![u32::MAX; n];
    let mut sets: Vec<Vec<u32>> = Vec::new();
    let mut used: Vec<bool> = Vec::new();
    for v in 0..n as u32 {
        used.iter_mut().for_each(|u| *u = false);
        for &f in net.vertex_faces(v) {
            for u in net.faces[f as usize] {
                let c = colour[u as usize];
                if u != v && c != u32::MAX {
                    used[c as usize] = true;
                }
            }
        }
        let c = used.iter().position(|&u| !u).unwrap_or(used.len());
        if c == used.len() {
            used.push(false);
            sets.push(Vec::new());
        }
        colour[v as usize] = c as u32;
        sets[c].push(v);
    }
    sets
}

/// 4√3·A / Σ l²: 1 for an equilateral triangle, 0 for a degenerate one.
#[inline]
fn quality(p: [Vec3; 3]) -> f64 {
    let a2 = norm(triangle_normal2(p[0], p[1], p[2]));
    let l2 = (0..3)
        .map(|i| {
            let e = sub(p[(i + 1) % 3], p[i]);
            dot(e, e)
        })
        .sum::<f64>();
    if l2 > 0.0 {
        2.0 * 3f64.sqrt() * a2 / l2
    } else {
        0.0
    }
}

/// The fan of one vertex with everything but its own position fixed.
struct Fan {
    /// Per face: the corner positions, with the vertex's slot marked.
    corners: Vec<([Vec3; 3], usize)>,
    /// Per face: ψ at the two other corners, summed.
    psi_others: Vec<f64>,
    /// Per face: the normal (×2 area) and quality at the current position.
    normals: Vec<Vec3>,
    qualities: Vec<f64>,
    /// The neighbours' positions and current edge lengths to them.
    neighbours: Vec<(Vec3, f64)>,
}

impl Fan {
    fn of(net: &Network, v: u32, psi: &[f64]) -> Fan {
        let faces = net.vertex_faces(v);
        let mut fan = Fan {
            corners: Vec::with_capacity(faces.len()),
            psi_others: Vec::with_capacity(faces.len()),
            normals: Vec::with_capacity(faces.len()),
            qualities: Vec::with_capacity(faces.len()),
            neighbours: Vec::new(),
        };
        let x = net.positions[v as usize];
        for &f in faces {
            let face = net.faces[f as usize];
            let c = face.iter().position(|&u| u == v).expect("v is a corner");
            let p = face.map(|u| net.positions[u as usize]);
            fan.corners.push((p, c));
            fan.psi_others
                .push(psi[face[(c + 1) % 3] as usize] + psi[face[(c + 2) % 3] as usize]);
            fan.normals.push(triangle_normal2(p[0], p[1], p[2]));
            fan.qualities.push(quality(p));
        }
        for u in net.neighbours(v) {
            let q = net.positions[u as usize];
            fan.neighbours.push((q, distance(x, q)));
        }
        fan
    }

    /// The fan's energy with the vertex at `x` where ψ is `psi`.
    fn energy(&self, x: Vec3, psi: f64) -> f64 {
        self.corners
            .iter()
            .zip(&self.psi_others)
            .map(|(&(mut p, c), &others)| {
                p[c] = x;
                0.5 * norm(triangle_normal2(p[0], p[1], p[2])) * (psi + others) / 3.0
            })
            .sum()
    }

    /// Whether the vertex may be at `x` (no face turned or spoiled, no edge too short).
    fn allows(&self, x: Vec3, options: &TravelOptions) -> bool {
        for ((&(mut p, c), &n0), &q0) in self.corners.iter().zip(&self.normals).zip(&self.qualities)
        {
            p[c] = x;
            let n1 = triangle_normal2(p[0], p[1], p[2]);
            if !(dot(n0, n1) >= options.max_turn * norm(n0) * norm(n1)) || norm(n1) == 0.0 {
                return false;
            }
            let q1 = quality(p);
            if q1 < options.min_quality && q1 < q0 {
                return false;
            }
        }
        self.neighbours.iter().all(|&(q, l0)| {
            let l1 = distance(x, q);
            l1 >= options.min_edge || l1 >= l0
        })
    }

    fn mean_edge(&self) -> f64 {
        let n = self.neighbours.len().max(1) as f64;
        self.neighbours.iter().map(|&(_, l)| l).sum::<f64>() / n
    }
}

/// The best position found for one vertex.
struct Move {
    vertex: u32,
    to: Vec3,
    from: Vec3,
}

/// Search the line of vertex `v` for the lowest fan energy (see the module docs).
#[allow(clippy::too_many_arguments)]
fn search(
    net: &Network,
    slide: &Slide,
    field: &dyn SeparationField,
    samples: &Samples,
    cage: &Surface,
    near: &Bvh,
    v: u32,
    options: &TravelOptions,
) -> Option<Move> {
    let constraint = net.constraint[v as usize];
    if constraint == Constraint::Fixed || net.vertex_faces(v).is_empty() {
        return None;
    }
    let x = net.positions[v as usize];
    // The line: the descent direction restricted to the vertex's allowed motion (for a sheet
    // vertex that is its normal, whichever sign), searched both ways.
    let mut g = [0.0; 3];
    for &f in net.vertex_faces(v) {
        let face = net.faces[f as usize];
        let c = face.iter().position(|&u| u == v).expect("v is a corner");
        g = add(
            g,
            corner_gradient(&net.positions, face, c, &samples.psi, &samples.grad),
        );
    }
    let d = slide.restrict(net, v as usize, scale(g, -1.0));
    let len = norm(d);
    if !(len > 0.0 && len.is_finite()) {
        return None;
    }
    let d = scale(d, 1.0 / len);
    let fan = Fan::of(net, v, &samples.psi);
    let e0 = fan.energy(x, samples.psi[v as usize]);
    let reach = options.reach * fan.mean_edge();
    let k = options.samples.max(1);
    let h = reach / k as f64;
    // A curve vertex may move in a plane (or anywhere): search a second line across the first.
    let lines: Vec<Vec3> = std::iter::once(d)
        .chain(slide.across(net, v as usize, d))
        .collect();
    let place = |line: Vec3, t: f64| {
        let p = add(x, scale(line, t));
        match constraint {
            Constraint::Cage => cage.project(p),
            _ => p,
        }
    };
    let mut found: Vec<(f64, (usize, f64), Vec3)> = Vec::new();
    let consider = |l: usize, t: f64, found: &mut Vec<(f64, (usize, f64), Vec3)>| {
        let p = place(lines[l], t);
        if !fan.allows(p, options) {
            return;
        }
        let e = fan.energy(p, field.sample(p).0);
        if e.is_finite() && e < e0 {
            found.push((e, (l, t), p));
        }
    };
    for l in 0..lines.len() {
        for i in 1..=k {
            let t = h * i as f64;
            consider(l, t, &mut found);
            consider(l, -t, &mut found);
        }
    }
    let lowest = |found: &[(f64, (usize, f64), Vec3)]| {
        found
            .iter()
            .copied()
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1 .1.total_cmp(&b.1 .1)))
    };
    let (_, (l, t_best), _) = lowest(&found)?;
    consider(l, t_best - 0.5 * h, &mut found);
    consider(l, t_best + 0.5 * h, &mut found);
    // The lowest of the positions that keep clear of the rest of the network (a few tried).
    found.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1 .1.total_cmp(&b.1 .1)));
    let (e1, _, p) =
        found.iter().take(4).copied().find(|&(_, _, p)| {
            options.clearance <= 0.0 || clear(net, near, v, p, options.clearance)
        })?;
    (e0 - e1 > 1e-12 * e0.abs() && p != x).then_some(Move {
        vertex: v,
        to: p,
        from: x,
    })
}

/// Whether vertex `v` at `p` keeps `c` away from every face it is not a corner of, and its
/// fan (with it at `p`) `c` away from every vertex not on the face. `near` holds the faces'
/// boxes at the current positions.
fn clear(net: &Network, near: &Bvh, v: u32, p: Vec3, c: f64) -> bool {
    let mut hits = Vec::new();
    near.query_near(p, c, &mut hits);
    let pos = |u: u32| if u == v { p } else { net.positions[u as usize] };
    for &f in &hits {
        let face = net.faces[f as usize];
        if face.contains(&v) {
            continue;
        }
        let t = face.map(|u| net.positions[u as usize]);
        if distance(closest_point_triangle(p, t[0], t[1], t[2]).0, p) < c {
            return false;
        }
    }
    for &f in net.vertex_faces(v) {
        let face = net.faces[f as usize];
        let t = face.map(pos);
        hits.clear();
        near.query(&Aabb::of(&t).inflated(c), &mut hits);
        for &g in &hits {
            for u in net.faces[g as usize] {
                if face.contains(&u) {
                    continue;
                }
                let q = net.positions[u as usize];
                if distance(closest_point_triangle(q, t[0], t[1], t[2]).0, q) < c {
                    return false;
                }
            }
        }
    }
    true
}

/// The faces' boxes at the current positions.
fn face_boxes(net: &Network) -> Vec<Aabb> {
    net.faces
        .par_iter()
        .map(|f| Aabb::of(&f.map(|u| net.positions[u as usize])))
        .collect()
}

/// Every vertex of `set` decided from the same state, in parallel (`near` is brought up to
/// the current positions first when a clearance is kept).
#[allow(clippy::too_many_arguments)]
fn decide(
    net: &Network,
    slide: &Slide,
    field: &dyn SeparationField,
    samples: &Samples,
    cage: &Surface,
    near: &mut Bvh,
    set: &[u32],
    options: &TravelOptions,
) -> Vec<Move> {
    if options.clearance > 0.0 {
        near.refit(&face_boxes(net));
    }
    let near = &*near;
    set.par_iter()
        .filter_map(|&v| search(net, slide, field, samples, cage, near, v, options))
        .collect()
}

/// Run sweeps of per-vertex line searches on `net` (see the module docs). `samples` is brought
/// up to date with the network and left up to date with its final positions. Fails only when
/// `options.checks` finds a broken invariant (a bug).
pub fn travel(
    net: &mut Network,
    field: &dyn SeparationField,
    samples: &mut Samples,
    cage: &Surface,
    exterior: Option<&Surface>,
    options: &TravelOptions,
) -> Result<TravelReport, NetworkInvariant> {
    let mut report = TravelReport::default();
    samples.update(field, &net.positions);
    if net.face_count() == 0 {
        report.energies.push(0.0);
        return Ok(report);
    }
    let mut e = energy(&net.positions, &net.faces, &samples.psi);
    report.energies.push(e);
    let sets = independent_sets(net);
    let cage_curves = net.cage_curve_edges();
    let mut guard = Guard::default();
    // The topology does not change while travelling.
    let slide = Slide::of(net);
    let mut near = Bvh::build(&face_boxes(net));
    for _ in 0..options.sweeps {
        // First optimistically: every set decided on the state the sets before it left, and
        // one guard for the whole sweep. Accepted when the sweep, with what the guard sent
        // back, still lowers the energy; otherwise the sweep is done again set by set, each set
        // through the guard before the next one decides (the careful path below).
        let start = net.positions.clone();
        let start_samples = samples.clone();
        let mut wanted = 0;
        for set in &sets {
            let moves = decide(net, &slide, field, samples, cage, &mut near, set, options);
            wanted += moves.len();
            for m in &moves {
                net.positions[m.vertex as usize] = m.to;
            }
            samples.update(field, &net.positions);
        }
        if wanted == 0 {
            break;
        }
        let mut proposed = net.positions.clone();
        let held = keep_cage_curves_outside(&cage_curves, cage, exterior, &start, &mut proposed);
        let t = Instant::now();
        guard.step(&start, &mut proposed, &net.faces);
        report.guard_seconds += t.elapsed().as_secs_f64();
        let sent_back = (0..proposed.len())
            .filter(|&v| proposed[v] != net.positions[v])
            .count();
        samples.update(field, &proposed);
        let e1 = energy(&proposed, &net.faces, &samples.psi);
        let optimistic = e1 < e;
        if optimistic {
            report.held += held;
            report.refused += sent_back;
            for v in 0..proposed.len() {
                if proposed[v] != start[v] {
                    report.moved += 1;
                    report.distance += distance(start[v], proposed[v]);
                }
            }
            net.positions = proposed;
        } else {
            net.positions = start;
            *samples = start_samples;
        }
        for set in sets.iter().filter(|_| !optimistic) {
            let moves = decide(net, &slide, field, samples, cage, &mut near, set, options);
            if moves.is_empty() {
                continue;
            }
            let old = net.positions.clone();
            let mut proposed = old.clone();
            for m in &moves {
                proposed[m.vertex as usize] = m.to;
            }
            let held = keep_cage_curves_outside(&cage_curves, cage, exterior, &old, &mut proposed);
            report.held += held;
            let t = Instant::now();
            guard.step(&old, &mut proposed, &net.faces);
            // A refused vertex tries half its move once (in contact: a shorter step, not none).
            let mut retry: Vec<(usize, Vec3)> = Vec::new();
            for m in &moves {
                let v = m.vertex as usize;
                if proposed[v] == old[v] {
                    let half = scale(add(m.from, m.to), 0.5);
                    let half = match net.constraint[v] {
                        Constraint::Cage => cage.project(half),
                        _ => half,
                    };
                    retry.push((v, half));
                }
            }
            if !retry.is_empty() {
                let fans: Vec<Option<Vec3>> = retry
                    .par_iter()
                    .map(|&(v, p)| {
                        let fan = Fan::of(net, v as u32, &samples.psi);
                        let e0 = fan.energy(old[v], samples.psi[v]);
                        (fan.allows(p, options) && fan.energy(p, field.sample(p).0) < e0)
                            .then_some(p)
                    })
                    .collect();
                let before = proposed.clone();
                for (&(v, _), p) in retry.iter().zip(&fans) {
                    if let Some(p) = p {
                        proposed[v] = *p;
                    }
                }
                if proposed != before {
                    keep_cage_curves_outside(&cage_curves, cage, exterior, &old, &mut proposed);
                    guard.step(&old, &mut proposed, &net.faces);
                }
            }
            report.guard_seconds += t.elapsed().as_secs_f64();
            for m in &moves {
                let v = m.vertex as usize;
                if proposed[v] == old[v] {
                    report.refused += 1;
                } else {
                    report.moved += 1;
                    if proposed[v] != m.to {
                        report.shortened += 1;
                    }
                    report.distance += distance(old[v], proposed[v]);
                }
            }
            net.positions = proposed;
            samples.update(field, &net.positions);
        }
        let e1 = energy(&net.positions, &net.faces, &samples.psi);
        report.energies.push(e1);
        if options.checks {
            net.validate()?;
        }
        let gain = (e - e1) / e.abs().max(f64::MIN_POSITIVE);
        e = e1;
        if gain < options.tolerance {
            break;
        }
    }
    Ok(report)
}
