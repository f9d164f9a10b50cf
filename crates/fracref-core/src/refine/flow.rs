//! The gradient flow of E(S) = ∫_S ψ ds (Delaunoy & Prados 2011, as used by Chen et al. 2014).
//!
//! With ψ linear on each triangle, E = Σ_j A_j (ψ_a + ψ_b + ψ_c)/3 and, for vertex i of
//! triangle j = (x_i, x_a, x_b) counter-clockwise with unit normal n_j and e = x_b − x_a,
//!
//!   ∂E/∂x_i = Σ_j [ (A_j/3) ∇ψ(x_i) + (1/6)(ψ_i + ψ_a + ψ_b) (n_j × e) ],
//!
//! and the flow moves x_i by −τ ∂E/∂x_i / A_i, with A_i one third of the area around i,
//! projected onto the directions that move the surface (`Slide`: a sheet interior vertex
//! along its normal, a curve vertex across its curve) so that no vertex slides over the sheet.
//!
//! Stability: the area term is a ψ-weighted mean-curvature flow, whose explicit step must
//! shrink with the square of the edge length. Instead of a fixed step, every step here is
//! explicit with (1) each vertex's displacement clamped to a fraction of its shortest edge,
//! (2) the collision guard, and (3) backtracking on τ (by quadratic interpolation of the energy
//! along the step): a step is accepted only when the energy decreases, so the energy is monotone
//! at every resolution.

use std::time::Instant;

use rayon::prelude::*;

use super::constraints::{keep_cage_curves_outside, Constraint, Surface};
use super::guard::Guard;
use super::network::{Network, NetworkInvariant};
use crate::field::SeparationField;
use crate::mesh::vec3::{add, cross, distance, dot, norm, scale, sub, triangle_normal2, Vec3};

/// ψ and ∇ψ at every point (#P), in parallel, in input order.
pub fn sample(field: &dyn SeparationField, points: &[Vec3]) -> (Vec<f64>, Vec<Vec3>) {
    points.par_iter().map(|&p| field.sample(p)).unzip()
}

/// The energy Σ_j A_j (ψ_a + ψ_b + ψ_c)/3 of `faces` (#F × 3) over `positions` (#V × 3) with ψ
/// given per vertex (#V). Summed in face order, so the value does not depend on threads.
pub fn energy(positions: &[Vec3], faces: &[[u32; 3]], psi: &[f64]) -> f64 {
    let per_face: Vec<f64> = faces
        .par_iter()
        .map(|f| {
            let p = f.map(|v| positions[v as usize]);
            let area = 0.5 * norm(triangle_normal2(p[0], p[1], p[2]));
            area * (psi[f[0] as usize] + psi[f[1] as usize] + psi[f[2] as usize]) / 3.0
        })
        .collect();
    per_face.iter().sum()
}

/// The contribution of face `f` to ∂E/∂x of its corner `c` (see the module docs).
#[inline]
pub(crate) fn corner_gradient(
    positions: &[Vec3],
    f: [u32; 3],
    c: usize,
    psi: &[f64],
    grad: &[Vec3],
) -> Vec3 {
    let p = f.map(|v| positions[v as usize]);
    let n2 = triangle_normal2(p[0], p[1], p[2]);
    let len = norm(n2);
    let area = 0.5 * len;
    let s = psi[f[0] as usize] + psi[f[1] as usize] + psi[f[2] as usize];
    let e = sub(p[(c + 2) % 3], p[(c + 1) % 3]);
    let ne = if len > 0.0 {
        cross(scale(n2, 1.0 / len), e)
    } else {
        [0.0; 3]
    };
    add(scale(grad[f[c] as usize], area / 3.0), scale(ne, s / 6.0))
}

/// ∂E/∂x (#V × 3) for ψ, ∇ψ given per vertex; `vertex_faces(v)` lists the faces around `v`.
/// Each vertex sums its faces in list order, so the result does not depend on threads.
pub fn gradient_with<'a>(
    positions: &[Vec3],
    faces: &[[u32; 3]],
    psi: &[f64],
    grad: &[Vec3],
    vertex_faces: impl Fn(usize) -> &'a [u32] + Sync,
) -> Vec<Vec3> {
    (0..positions.len())
        .into_par_iter()
        .map(|v| {
            let mut g = [0.0; 3];
            for &f in vertex_faces(v) {
                let face = faces[f as usize];
                let c = face.iter().position(|&x| x as usize == v).unwrap();
                g = add(g, corner_gradient(positions, face, c, psi, grad));
            }
            g
        })
        .collect()
}

/// E of a mesh under `field` (ψ sampled at the vertices).
pub fn energy_of(field: &dyn SeparationField, positions: &[Vec3], faces: &[[u32; 3]]) -> f64 {
    let (psi, _) = sample(field, positions);
    energy(positions, faces, &psi)
}

/// ∂E/∂x (#V × 3) of a mesh under `field`.
pub fn gradient_of(
    field: &dyn SeparationField,
    positions: &[Vec3],
    faces: &[[u32; 3]],
) -> Vec<Vec3> {
    let (psi, grad) = sample(field, positions);
    let mut vf = vec![Vec::new(); positions.len()];
    for (k, f) in faces.iter().enumerate() {
        for &v in f {
            vf[v as usize].push(k as u32);
        }
    }
    gradient_with(positions, faces, &psi, &grad, |v| &vf[v])
}

/// A_i: one third of the area of the faces around each vertex (#V).
pub fn vertex_areas(net: &Network) -> Vec<f64> {
    (0..net.vertex_count() as u32)
        .into_par_iter()
        .map(|v| {
            net.vertex_faces(v)
                .iter()
                .map(|&f| {
                    let p = net.faces[f as usize].map(|x| net.positions[x as usize]);
                    0.5 * norm(triangle_normal2(p[0], p[1], p[2])) / 3.0
                })
                .sum()
        })
        .collect()
}

/// Options of [`flow`].
#[derive(Debug, Clone, Copy)]
pub struct FlowOptions {
    /// Accepted steps to take at most.
    pub steps: usize,
    /// A vertex moves at most this fraction of its shortest edge per step. Default 0.25.
    pub max_move: f64,
    /// Stop when a step lowers the energy by less than this fraction, or when even its
    /// first-order (predicted) decrease does (then without sampling the field). Default 1e-7.
    pub tolerance: f64,
    /// Shrinkings of τ tried (each by the quadratic backtracking factor, between 0.1 and 0.5)
    /// before the flow stops. Default 8.
    pub backtracks: usize,
    /// Validate the network after every accepted step (expensive; tests turn it on).
    pub checks: bool,
    /// No step shortens an edge below this length: both ends of such an edge keep their
    /// positions for that step. Without it the area term can shrink edges to nothing (there is
    /// no edge collapse), leaving coincident vertices that assembly cannot cut. Default 0 (off).
    pub min_edge: f64,
}

impl Default for FlowOptions {
    fn default() -> Self {
        FlowOptions {
            steps: 10,
            max_move: 0.25,
            tolerance: 1e-7,
            backtracks: 8,
            checks: false,
            min_edge: 0.0,
        }
    }
}

/// What [`flow`] did.
#[derive(Debug, Clone, Default)]
pub struct FlowReport {
    /// The energy before the first step and after each accepted step.
    pub energies: Vec<f64>,
    /// Steps tried and rejected (energy did not decrease).
    pub rejected: usize,
    /// Vertex moves refused by the collision guard.
    pub refused: usize,
    /// Seconds in the collision guard.
    pub guard_seconds: f64,
    /// The step τ to start from next time.
    pub tau: f64,
    /// Whether the phase stopped because the first-order decrease of the next step fell
    /// short of the tolerance (rather than after its steps or its backtracks).
    pub stopped_early: bool,
}

/// ψ and ∇ψ at the vertices of a [`Network`] (#V each), kept across remeshing and flow
/// phases: [`Samples::update`] resamples only the vertices that are new or moved since (their
/// positions compared bit for bit), so splits, insertions and flips do not pay for a full
/// resampling. A sample is a pure function of the position, so the cache changes no result.
#[derive(Debug, Clone, Default)]
pub struct Samples {
    /// #V the position each sample was taken at.
    at: Vec<Vec3>,
    /// #V ψ at the vertices.
    pub psi: Vec<f64>,
    /// #V ∇ψ at the vertices.
    pub grad: Vec<Vec3>,
}

#[inline]
fn same_bits(p: Vec3, q: Vec3) -> bool {
    p.iter().zip(&q).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl Samples {
    /// Bring the samples up to date with `positions` (#V × 3): sample the vertices added since
    /// the last update and those whose position changed, in parallel.
    pub fn update(&mut self, field: &dyn SeparationField, positions: &[Vec3]) {
        let n = positions.len();
        self.at.truncate(n);
        self.psi.truncate(n);
        self.grad.truncate(n);
        let known = self.at.len();
        let stale: Vec<usize> = (0..known)
            .into_par_iter()
            .filter(|&v| !same_bits(self.at[v], positions[v]))
            .collect();
        let fresh: Vec<(f64, Vec3)> = stale
            .par_iter()
            .copied()
            .chain((known..n).into_par_iter())
            .map(|v| field.sample(positions[v]))
            .collect();
        let (old, new) = fresh.split_at(stale.len());
        for (&v, &(p, g)) in stale.iter().zip(old) {
            self.at[v] = positions[v];
            self.psi[v] = p;
            self.grad[v] = g;
        }
        self.at.extend_from_slice(&positions[known..]);
        self.psi.extend(new.iter().map(|s| s.0));
        self.grad.extend(new.iter().map(|s| s.1));
    }
}

/// Per vertex, in one pass over its faces: ∂E/∂x (see the module docs), A_i (one third of the
/// area around it) and its shortest edge. Faces are summed in list order, so the result does
/// not depend on threads.
fn vertex_terms(net: &Network, psi: &[f64], grad: &[Vec3]) -> Vec<(Vec3, f64, f64)> {
    (0..net.vertex_count())
        .into_par_iter()
        .map(|v| {
            let (mut g, mut area, mut shortest) = ([0.0; 3], 0.0, f64::INFINITY);
            for &f in net.vertex_faces(v as u32) {
                let face = net.faces[f as usize];
                let c = face.iter().position(|&x| x as usize == v).unwrap();
                g = add(g, corner_gradient(&net.positions, face, c, psi, grad));
                let p = face.map(|x| net.positions[x as usize]);
                area += 0.5 * norm(triangle_normal2(p[0], p[1], p[2])) / 3.0;
                shortest = shortest
                    .min(distance(p[0], p[1]))
                    .min(distance(p[1], p[2]))
                    .min(distance(p[2], p[0]));
            }
            (g, area, shortest)
        })
        .collect()
}

/// Run the constrained flow on `net` (see the module docs). Fixed vertices stay; cage vertices
/// are projected onto `cage` after each move. Every accepted step lowers the energy and leaves
/// the network intersection-free (given it was) with no face turned over. `tau` is the step to
/// start from (≤ 0: chosen from the mesh). `samples` is brought up to date with the network and
/// left up to date with its final positions. Fails only when `options.checks` finds a broken
/// invariant (a bug).
pub fn flow(
    net: &mut Network,
    field: &dyn SeparationField,
    samples: &mut Samples,
    cage: &Surface,
    exterior: Option<&Surface>,
    options: &FlowOptions,
    tau: f64,
) -> Result<FlowReport, NetworkInvariant> {
    let mut report = FlowReport::default();
    samples.update(field, &net.positions);
    let mut e0 = energy(&net.positions, &net.faces, &samples.psi);
    report.energies.push(e0);
    let mut tau = tau;
    let mut guard = Guard::default();
    // The topology does not change during the flow.
    let cage_curves = net.cage_curve_edges();
    let slide = Slide::of(net);
    let edges = if options.min_edge > 0.0 {
        net.edges()
    } else {
        Vec::new()
    };
    for _ in 0..options.steps {
        if crate::cancel::is_requested() {
            break; // every step leaves a valid network; refine_crack reports the cancel
        }
        let terms = vertex_terms(net, &samples.psi, &samples.grad);
        let dir: Vec<Vec3> = (0..net.vertex_count())
            .map(|v| {
                let (g, area, _) = terms[v];
                match net.constraint[v] {
                    Constraint::Fixed => [0.0; 3],
                    _ if area > 0.0 => slide.restrict(net, v, scale(g, -1.0 / area)),
                    _ => [0.0; 3],
                }
            })
            .collect();
        // The τ at which the median vertex moves its full allowance: where a flow starts, and
        // (times two) the most τ may grow to. Past it the moves are capped, so a larger τ only
        // takes more backtracking to come back from when a step fails. Nor does τ start a step
        // below 1/64 of it: τ is carried from phase to phase (a quarter of it each round), and
        // a phase that backtracked far left the next ones a τ whose predicted decrease fell
        // short of the tolerance, so they took no step at all (seen on a bunny drop at 30,000
        // vertices with the cage curves let off the cage: the last five rounds took none).
        let mut ratios: Vec<f64> = (0..dir.len())
            .filter(|&v| norm(dir[v]) > 0.0)
            .map(|v| options.max_move * terms[v].2 / norm(dir[v]))
            .collect();
        if ratios.is_empty() {
            break;
        }
        let mid = ratios.len() / 2;
        let full = *ratios.select_nth_unstable_by(mid, f64::total_cmp).1;
        tau = if tau > 0.0 {
            tau.clamp(full / 64.0, 2.0 * full)
        } else {
            full
        };
        let mut go_on = false;
        for _ in 0..=options.backtracks {
            let mut proposed: Vec<Vec3> = (0..net.vertex_count())
                .into_par_iter()
                .map(|v| {
                    let x = net.positions[v];
                    let mut step = scale(dir[v], tau);
                    let len = norm(step);
                    let cap = options.max_move * terms[v].2;
                    if len > cap {
                        step = scale(step, cap / len);
                    }
                    let to = match net.constraint[v] {
                        Constraint::Fixed => x,
                        Constraint::Free => add(x, step),
                        Constraint::Cage => cage.project(add(x, step)),
                    };
                    // A projection onto the cage can turn a step uphill (at a crease of the
                    // cage the closest point jumps): such a vertex stays for this step.
                    if dot(terms[v].0, sub(to, x)) > 0.0 {
                        x
                    } else {
                        to
                    }
                })
                .collect();
            let held =
                keep_cage_curves_outside(
                    &cage_curves,
                    cage,
                    exterior,
                    &net.positions,
                    &mut proposed,
                ) + hold_short_edges(&edges, options.min_edge, &net.positions, &mut proposed);
            // The first-order decrease of this step: when even that falls short of the
            // tolerance, an accepted step would end the phase anyway, and a rejected one would
            // only halve τ for less; stop without sampling the field.
            let predicted: f64 = {
                let per_vertex: Vec<f64> = (0..net.vertex_count())
                    .into_par_iter()
                    .map(|v| dot(terms[v].0, sub(net.positions[v], proposed[v])))
                    .collect();
                per_vertex.iter().sum()
            };
            if !(predicted >= options.tolerance * e0.abs()) {
                report.stopped_early = true;
                break;
            }
            // Energy first: a step that does not lower it is rejected without the guard.
            let mut next = samples.clone();
            next.update(field, &proposed);
            let mut e1 = energy(&proposed, &net.faces, &next.psi);
            if !(e1 < e0) {
                report.rejected += 1;
                tau *= backtrack(e0, e1, predicted);
                continue;
            }
            let t = Instant::now();
            let checked = guard.step(&net.positions, &mut proposed, &net.faces);
            report.guard_seconds += t.elapsed().as_secs_f64();
            if checked.refused > 0 {
                // Only the refused vertices changed: they are resampled alone.
                next.update(field, &proposed);
                e1 = energy(&proposed, &net.faces, &next.psi);
            }
            if e1 < e0 {
                let gain = (e0 - e1) / e0.abs().max(f64::MIN_POSITIVE);
                net.positions = proposed;
                *samples = next;
                e0 = e1;
                report.energies.push(e1);
                report.refused += checked.refused + held;
                go_on = gain >= options.tolerance;
                if options.checks {
                    net.validate()?;
                }
                tau *= 1.5;
                break;
            }
            report.rejected += 1;
            tau *= 0.5;
        }
        if !go_on {
            break;
        }
    }
    report.tau = tau;
    Ok(report)
}

/// How a vertex may move, from the topology around it (fixed during a flow phase).
enum Axis {
    /// A sheet interior vertex: along its normal only. The faces around it, each with the sign
    /// that orients it like the first (slit sheets are oriented either way face by face).
    Normal(Vec<(u32, f64)>),
    /// A vertex of a curve (junction, sheet boundary, cage curve) between its two neighbours
    /// on that curve: anything but along the chord through them.
    NotAlong(u32, u32),
    /// Unrestricted: where curves of different kinds meet or end.
    Free,
}

/// Which way each vertex may move: the descent direction without its tangential part.
///
/// The area term of the gradient has an in-plane component wherever ψ differs between the
/// faces around a vertex: sliding the vertex over the sheet shrinks the faces where ψ is high.
/// That lowers the energy without moving the surface, and the faces it shrinks become needles
/// (edges kept long by `min_edge`, area going to zero) whose vertices nearly coincide with
/// others across them. The surface itself moves only normally, so the flow keeps only that:
/// a sheet interior vertex moves along its normal, a vertex of a curve across the curve but not
/// along it. Still a descent direction: each vertex's step is its gradient projected onto a
/// subspace. The normals and chords are taken from the positions of each step.
pub(crate) struct Slide(Vec<Axis>);

impl Slide {
    pub(crate) fn of(net: &Network) -> Slide {
        let axes = (0..net.vertex_count() as u32)
            .into_par_iter()
            .map(|v| {
                // Curve edges by kind: the number of faces (1 boundary, 3+ junction), or cage.
                let curve: Vec<(u32, usize)> = net
                    .neighbours(v)
                    .into_iter()
                    .filter_map(|u| {
                        let n = net.edge_face_count(v, u);
                        let kind = if net.is_cage_edge(v, u) { 0 } else { n };
                        (kind != 2).then_some((u, kind))
                    })
                    .collect();
                match curve.as_slice() {
                    [] => Axis::Normal(fan_orientation(net, v)),
                    [(a, ka), (b, kb)] if ka == kb => Axis::NotAlong(*a, *b),
                    _ => Axis::Free,
                }
            })
            .collect();
        Slide(axes)
    }

    /// For a vertex that may move in more than one direction, a unit direction it may move in
    /// across `d` (a unit direction it may move in): across both `d` and the curve of a curve
    /// vertex, across `d` for an unrestricted one. None for a sheet vertex (its normal only).
    pub(crate) fn across(&self, net: &Network, v: usize, d: Vec3) -> Option<Vec3> {
        match &self.0[v] {
            Axis::Normal(_) => None,
            Axis::NotAlong(a, b) => {
                let t = sub(net.positions[*b as usize], net.positions[*a as usize]);
                normalized(cross(t, d))
            }
            Axis::Free => {
                let e = (0..3)
                    .min_by(|&i, &j| d[i].abs().total_cmp(&d[j].abs()))
                    .map(|i| {
                        let mut e = [0.0; 3];
                        e[i] = 1.0;
                        e
                    })?;
                normalized(cross(d, e))
            }
        }
    }

    /// `d` restricted for vertex `v` at the current positions.
    pub(crate) fn restrict(&self, net: &Network, v: usize, d: Vec3) -> Vec3 {
        match &self.0[v] {
            Axis::Normal(fan) => {
                let n = fan.iter().fold([0.0; 3], |acc, &(f, sign)| {
                    let p = net.faces[f as usize].map(|u| net.positions[u as usize]);
                    add(acc, scale(triangle_normal2(p[0], p[1], p[2]), sign))
                });
                normalized(n).map_or(d, |n| scale(n, dot(d, n)))
            }
            Axis::NotAlong(a, b) => {
                let t = sub(net.positions[*b as usize], net.positions[*a as usize]);
                normalized(t).map_or(d, |t| sub(d, scale(t, dot(d, t))))
            }
            Axis::Free => d,
        }
    }
}

/// The faces around sheet interior vertex `v` with signs (±1) that orient them alike: walking
/// around the fan, a face that traverses the edge it shares with the previous one in the same
/// direction is oriented the other way.
fn fan_orientation(net: &Network, v: u32) -> Vec<(u32, f64)> {
    let faces = net.vertex_faces(v);
    let mut sign = vec![0.0; faces.len()];
    let mut stack = Vec::new();
    if !faces.is_empty() {
        sign[0] = 1.0;
        stack.push(0);
    }
    // The corner after v in face f (the edge v → next is traversed forward in f).
    let next = |f: u32| {
        let face = net.faces[f as usize];
        let i = face.iter().position(|&x| x == v).expect("v is a corner");
        (face[(i + 1) % 3], face[(i + 2) % 3])
    };
    while let Some(i) = stack.pop() {
        let (fwd, back) = next(faces[i]);
        for (j, &g) in faces.iter().enumerate() {
            if sign[j] != 0.0 {
                continue;
            }
            let (gf, gb) = next(g);
            // Shared edge (v, u): consistent when one face has it forward, the other backward.
            let flip = if gf == fwd || gb == back {
                -1.0
            } else if gb == fwd || gf == back {
                1.0
            } else {
                continue;
            };
            sign[j] = sign[i] * flip;
            stack.push(j);
        }
    }
    faces
        .iter()
        .zip(sign)
        .map(|(&f, s)| (f, if s == 0.0 { 1.0 } else { s }))
        .collect()
}

fn normalized(v: Vec3) -> Option<Vec3> {
    let n = norm(v);
    (n > 0.0 && n.is_finite()).then(|| scale(v, 1.0 / n))
}

/// The factor to shrink τ by after a step of first-order decrease `predicted` took the energy
/// from `e0` to `e1 ≥ e0`: the minimiser of the quadratic through e0 with slope −`predicted`
/// and through e1 (quadratic-interpolation backtracking), kept within [0.1, 0.5] so that a poor
/// model costs at most one halving.
fn backtrack(e0: f64, e1: f64, predicted: f64) -> f64 {
    let curvature = e1 - e0 + predicted;
    let t = 0.5 * predicted / curvature;
    if t.is_finite() {
        t.clamp(0.1, 0.5)
    } else {
        0.5
    }
}

/// Put back both ends of every edge that the proposed step would make shorter than `min_edge`
/// (and shorter than it was), until no edge does; returns how many vertices were held. Edges are
/// visited in their sorted order, so the result does not depend on the thread count.
pub(crate) fn hold_short_edges(
    edges: &[[u32; 2]],
    min_edge: f64,
    old: &[Vec3],
    proposed: &mut [Vec3],
) -> usize {
    if min_edge <= 0.0 {
        return 0;
    }
    let mut held = 0;
    loop {
        let mut changed = false;
        for &[a, b] in edges {
            let (a, b) = (a as usize, b as usize);
            let now = distance(proposed[a], proposed[b]);
            if now < min_edge && now < distance(old[a], old[b]) {
                for v in [a, b] {
                    if proposed[v] != old[v] {
                        proposed[v] = old[v];
                        held += 1;
                        changed = true;
                    }
                }
            }
        }
        if !changed {
            return held;
        }
    }
}
