//! Stage ③: crack refinement by a constrained gradient flow of ∫ψ ds with adaptive remeshing
//! (`DESIGN.md` §4; Chen et al. 2014, after Delaunoy & Prados 2011).
//!
//! [`RefinedCrack`] is the contract between this stage and the next ones (assembly, binding);
//! [`refine_crack`] produces it. The pieces:
//!
//! - [`network`]: the mutable non-manifold crack mesh and its invariants;
//! - [`flow`]: the energy, its gradient and the stable explicit flow;
//! - [`constraints`]: how each vertex may move, and the cage surface;
//! - [`guard`]: exact intersection tests and the collision guard;
//! - [`remesh`]: edge splits, candidate insertion, flips;
//! - [`travel`]: per-vertex line searches that let the crack travel as far as ψ pulls it.
//!
//! They share the core's bounding-volume hierarchy, [`crate::mesh::bvh`].

use std::time::Instant;

use thiserror::Error;

use crate::field::SeparationField;
use crate::lowres::{Crack, LowresAnimation};
use crate::mesh::Vec3;

pub mod constraints;
pub mod flow;
pub mod guard;
pub mod network;
pub mod remesh;
pub mod travel;

pub use constraints::{Constraint, Surface};
pub use network::{Network, NetworkInvariant};

/// The line searches ([`travel`]) run on the rounds whose split length is at least this many
/// mean low-res crack edges ℓ. On finer rounds a vertex reaches less than a tenth of ℓ, so they
/// add little departure (bunny drop at 30,000 vertices: RMS 0.186 → 0.185 ℓ, mean strength ratio
/// 0.713 → 0.715) and most of the cost (100,000 vertices: refinement took 1.8 × as long as
/// the flow alone, now 1.3 ×, each measured against it in the same run).
pub const TRAVEL_ROUNDS: f64 = 0.2;

/// The last this many rounds (the finest) take a quarter of the flow steps (at least one): there
/// a step costs the most (the collision guard tests every moved face) and moves a vertex least.
/// Bunny drop to 100,000 vertices (bench/refine.py, one run each, in one sitting): 8 steps there
/// 9.6 s (guard 4.4 s), 2 steps 7.6 s (guard 2.0 s); departure and mean strength at 30,000
/// vertices on the bunny and the rock smash within 0.005 of each other.
pub const FINE_ROUNDS: usize = 2;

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

/// Options of [`refine_crack`]. Lengths are in material-space units; a length of 0 means
/// "derive from the low-res crack" as documented per field.
#[derive(Debug, Clone, Copy)]
pub struct RefineOptions {
    /// Minimum edge length: no insertion, split or flip creates a shorter edge. Default 0:
    /// 1/8 of the mean low-res crack edge.
    pub target_edge: f64,
    /// Edges longer than this are split. Default 0: 3 × `target_edge`. Must be at least
    /// 2 × `target_edge`.
    pub max_edge: f64,
    /// Outside the exterior surface E (and farther than `max_edge` × 2 from it) lengths are this
    /// many times coarser. Default 4.
    pub coarse_factor: f64,
    /// The refined crack has at most this many vertices (more only if the low-res crack
    /// already has more). Default 100 000.
    pub vertex_budget: usize,
    /// Rounds of remeshing, each followed by flow steps, coarse to fine: round r splits edges
    /// down to `max_edge` × 2^(iterations − 1 − r). Default 6.
    pub iterations: usize,
    /// Flow steps per round (a quarter of them on the last [`FINE_ROUNDS`]). Default 8.
    pub flow_steps: usize,
    /// Sweeps of per-vertex line searches per round, before the flow steps (see
    /// [`travel`]; on the rounds of [`TRAVEL_ROUNDS`]): how far the crack may travel toward weak
    /// material. Default 4.
    pub travel_sweeps: usize,
    /// Random candidate points per face per round. Default 4.
    pub candidates: usize,
    /// A candidate is inserted only if |ψ(c) − ψ interpolated| × area / target_edge² exceeds
    /// this. Default 1e-3.
    pub resolve_tolerance: f64,
    /// Push the cage outward by this distance before sliding boundary vertices on it (see
    /// [`Surface::cage_inflated`]); boundary vertices start projected onto the pushed cage.
    /// Use it when the exterior surface E is the tet boundary itself. Default 0.
    pub cage_margin: f64,
    /// Seed of the candidate points. Default 0.
    pub seed: u64,
    /// Validate the network after every mutation and check it is intersection-free after every
    /// phase (expensive; tests turn it on). Default false.
    pub check_invariants: bool,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions {
            target_edge: 0.0,
            max_edge: 0.0,
            coarse_factor: 4.0,
            vertex_budget: 100_000,
            iterations: 6,
            flow_steps: 8,
            travel_sweeps: 4,
            candidates: 4,
            resolve_tolerance: 1e-3,
            cage_margin: 0.0,
            seed: 0,
            check_invariants: false,
        }
    }
}

/// Why [`refine_crack`] failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RefineError {
    /// An option out of range.
    #[error("option {name} = {value}: {hint}")]
    Option {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        hint: &'static str,
    },
    /// The crack does not belong to the animation (a face refers to a tet it does not have).
    #[error("the crack refers to tet {tet}, but the animation has {tets} tets: extract the crack from this animation")]
    Mismatch {
        /// The tet.
        tet: u32,
        /// Tets in the animation.
        tets: usize,
    },
    /// The exterior surface is not usable.
    #[error(
        "exterior surface: face {face} refers to vertex {vertex}, but there are {count} vertices"
    )]
    Exterior {
        /// The face.
        face: usize,
        /// The vertex.
        vertex: u32,
        /// Vertex count.
        count: usize,
    },
    /// An internal invariant broke (a bug: please report it with the input).
    #[error("internal error, please report: {0}")]
    Invariant(#[from] NetworkInvariant),
    /// The checks found an intersection (a bug: please report it with the input).
    #[error("internal error, please report: faces {0} and {1} intersect after {2}")]
    Intersection(u32, u32, &'static str),
    /// Cancellation was requested ([`crate::cancel::request`]).
    #[error("cancelled")]
    Cancelled(#[from] crate::cancel::Cancelled),
}

/// What [`refine_crack`] did and how long each phase took.
#[derive(Debug, Clone, Default)]
pub struct RefineStats {
    /// Seconds in the flow (without the guard).
    pub flow_seconds: f64,
    /// Seconds in remeshing (without the guard).
    pub remesh_seconds: f64,
    /// Seconds in the collision guard.
    pub guard_seconds: f64,
    /// Seconds travelling (line searches, without the guard; see [`travel`]).
    pub travel_seconds: f64,
    /// Vertex moves made by the line searches.
    pub travel_moves: usize,
    /// Total distance the line searches moved vertices, over the mean low-res edge (so the
    /// mean travel per vertex of the low-res crack is this over `vertices_in`).
    pub travel_distance: f64,
    /// Of `remesh_seconds`: in splitting long edges (with the guard of the cage projections).
    pub split_seconds: f64,
    /// Of `remesh_seconds`: in scoring and inserting candidates.
    pub insert_seconds: f64,
    /// Of `remesh_seconds`: in flipping edges.
    pub flip_seconds: f64,
    /// Seconds in total.
    pub total_seconds: f64,
    /// Vertices of the low-res crack.
    pub vertices_in: usize,
    /// Vertices of the refined crack.
    pub vertices_out: usize,
    /// Faces of the refined crack.
    pub faces_out: usize,
    /// Edge splits.
    pub splits: usize,
    /// Candidate insertions.
    pub insertions: usize,
    /// Edge flips.
    pub flips: usize,
    /// Vertex moves refused by the guard.
    pub refused: usize,
    /// Flow steps tried and rejected (the energy did not decrease; τ shrunk).
    pub rejected: usize,
    /// Per flow phase: the energy before and after each accepted step (strictly decreasing).
    pub energies: Vec<Vec<f64>>,
    /// The options actually used (lengths resolved).
    pub target_edge: f64,
    /// See `target_edge`.
    pub max_edge: f64,
}

/// The refined crack and the statistics of the run.
#[derive(Debug, Clone)]
pub struct Refinement {
    /// The refined crack (stage ③ output).
    pub crack: RefinedCrack,
    /// What was done.
    pub stats: RefineStats,
}

/// Mean length of the edges of the low-res crack faces.
fn mean_crack_edge(crack: &Crack) -> f64 {
    let mut sum = 0.0;
    for f in &crack.faces {
        let p = f.map(|v| crack.vertices[v as usize]);
        for i in 0..3 {
            sum += crate::mesh::vec3::distance(p[i], p[(i + 1) % 3]);
        }
    }
    sum / (3 * crack.faces.len().max(1)) as f64
}

fn check_intersections(net: &Network, after: &'static str) -> Result<(), RefineError> {
    match crate::mesh::tri::self_intersections(&net.positions, &net.faces).first() {
        Some(&[a, b]) => Err(RefineError::Intersection(a, b, after)),
        None => Ok(()),
    }
}

/// Stage ③: refine the crack of `anim` (extracted as `crack`) toward low ψ.
///
/// Rounds of adaptive remeshing (split long edges, insert candidates where ψ is resolved worst,
/// flip edges) alternate with the constrained, intersection-free gradient flow of ∫ψ ds
/// (`DESIGN.md` §4). `exterior` is E (the render mesh, closed): the mesh is fine inside and
/// near it and `coarse_factor` coarser outside; without it, fine everywhere. Deterministic for
/// a seed, whatever the number of threads.
pub fn refine_crack(
    crack: &Crack,
    anim: &LowresAnimation,
    field: &dyn SeparationField,
    exterior: Option<&Surface>,
    options: &RefineOptions,
) -> Result<Refinement, RefineError> {
    let start = Instant::now();
    if let Some(&t) = crack
        .face_tets
        .iter()
        .flatten()
        .find(|&&t| t as usize >= anim.tets.len())
    {
        return Err(RefineError::Mismatch {
            tet: t,
            tets: anim.tets.len(),
        });
    }
    let ell = mean_crack_edge(crack);
    let target = if options.target_edge == 0.0 {
        ell / 8.0
    } else {
        options.target_edge
    };
    let max_edge = if options.max_edge == 0.0 {
        3.0 * target
    } else {
        options.max_edge
    };
    let positive = [
        ("target_edge", target),
        ("coarse_factor", options.coarse_factor),
    ];
    for (name, value) in positive {
        if !(value > 0.0 && value.is_finite()) {
            return Err(RefineError::Option {
                name,
                value,
                hint: "must be a positive finite number",
            });
        }
    }
    if !(max_edge >= 2.0 * target && max_edge.is_finite()) {
        return Err(RefineError::Option {
            name: "max_edge",
            value: max_edge,
            hint: "must be at least 2 × target_edge (a split halves an edge)",
        });
    }
    if !(options.coarse_factor >= 1.0) {
        return Err(RefineError::Option {
            name: "coarse_factor",
            value: options.coarse_factor,
            hint: "must be at least 1",
        });
    }
    if !(options.resolve_tolerance >= 0.0) {
        return Err(RefineError::Option {
            name: "resolve_tolerance",
            value: options.resolve_tolerance,
            hint: "must be zero or positive",
        });
    }
    if !(options.cage_margin >= 0.0 && options.cage_margin.is_finite()) {
        return Err(RefineError::Option {
            name: "cage_margin",
            value: options.cage_margin,
            hint: "must be zero or a positive distance",
        });
    }
    let cage = Surface::cage_inflated(anim, options.cage_margin);
    let mut net = Network::from_crack(crack);
    if options.cage_margin > 0.0 {
        for v in 0..net.vertex_count() {
            if net.constraint[v] == Constraint::Cage {
                net.positions[v] = cage.project(net.positions[v]);
            }
        }
    }
    let checks = options.check_invariants;
    let mut stats = RefineStats {
        vertices_in: net.vertex_count(),
        target_edge: target,
        max_edge,
        ..Default::default()
    };
    if checks {
        net.validate()?;
        check_intersections(&net, "extraction")?;
    }
    let sizing = remesh::Sizing {
        exterior,
        near: 2.0 * max_edge,
        coarse_factor: options.coarse_factor,
    };
    let lengths = remesh::Lengths {
        min_edge: target,
        max_edge,
    };
    let flow_options = flow::FlowOptions {
        steps: options.flow_steps,
        checks: options.check_invariants,
        // Flow never squeezes an edge below a quarter of the remeshing's minimum.
        min_edge: 0.25 * target,
        ..Default::default()
    };
    let budget = options.vertex_budget.max(net.vertex_count());
    let mut tau = 0.0;
    // ψ at the vertices, resampled only where remeshing or the flow changed something.
    let mut samples = flow::Samples::default();
    for round in 0..options.iterations {
        crate::cancel::check()?;
        // Coarse to fine: round r splits edges down to max_edge × 2^(rounds left − 1), so only
        // the last round flows on the finest mesh.
        let level = (options.iterations - 1 - round).min(30) as i32;
        let round_lengths = remesh::Lengths {
            min_edge: target,
            max_edge: max_edge * 2f64.powi(level),
        };
        let t = Instant::now();
        stats.splits +=
            remesh::split_long_edges(&mut net, &cage, &sizing, &round_lengths, budget, checks)?;
        let split = t.elapsed().as_secs_f64();
        if checks {
            check_intersections(&net, "splitting")?;
        }
        let quota = (budget - net.vertex_count()) / (options.iterations - round);
        stats.insertions += remesh::insert_candidates(
            &mut net,
            field,
            &mut samples,
            &sizing,
            &lengths,
            &remesh::Insertion {
                candidates: options.candidates,
                tolerance: options.resolve_tolerance,
                seed: options.seed,
                round: round as u64,
                quota,
            },
            checks,
        )?;
        let insert = t.elapsed().as_secs_f64();
        if checks {
            check_intersections(&net, "inserting candidates")?;
        }
        crate::cancel::check()?;
        stats.flips += remesh::flip_edges(&mut net, field, &mut samples, &lengths, checks)?;
        let remesh = t.elapsed().as_secs_f64();
        stats.split_seconds += split;
        stats.insert_seconds += insert - split;
        stats.flip_seconds += remesh - insert;
        stats.remesh_seconds += remesh;
        if checks {
            check_intersections(&net, "flipping")?;
        }
        let t = Instant::now();
        let travelled = travel::travel(
            &mut net,
            field,
            &mut samples,
            &cage,
            exterior,
            &travel::TravelOptions {
                sweeps: if round_lengths.max_edge >= TRAVEL_ROUNDS * ell {
                    options.travel_sweeps
                } else {
                    0
                },
                min_edge: 0.5 * target,
                clearance: 0.25 * target,
                checks,
                ..Default::default()
            },
        )?;
        stats.guard_seconds += travelled.guard_seconds;
        stats.travel_seconds += t.elapsed().as_secs_f64() - travelled.guard_seconds;
        stats.travel_moves += travelled.moved;
        stats.refused += travelled.refused;
        stats.travel_distance += travelled.distance / ell;
        if checks {
            check_intersections(&net, "travelling")?;
        }
        // Keep τ on the scale of the new, finer edges.
        tau *= 0.25;
        let t = Instant::now();
        let steps = if round + FINE_ROUNDS >= options.iterations {
            options.flow_steps.div_ceil(4)
        } else {
            options.flow_steps
        };
        let report = flow::flow(
            &mut net,
            field,
            &mut samples,
            &cage,
            exterior,
            &flow::FlowOptions {
                steps,
                ..flow_options
            },
            tau,
        )?;
        tau = report.tau;
        stats.guard_seconds += report.guard_seconds;
        stats.flow_seconds += t.elapsed().as_secs_f64() - report.guard_seconds;
        stats.refused += report.refused;
        stats.rejected += report.rejected;
        stats.energies.push(report.energies);
        if checks {
            net.validate()?;
            check_intersections(&net, "a flow phase")?;
        }
    }
    stats.vertices_out = net.vertex_count();
    stats.faces_out = net.face_count();
    stats.total_seconds = start.elapsed().as_secs_f64();
    Ok(Refinement {
        crack: net.to_refined(),
        stats,
    })
}

impl Surface {
    /// [`Surface::new`] with the face indices checked: the exterior surface E given by a user.
    pub fn checked(vertices: &[Vec3], faces: &[[u32; 3]]) -> Result<Surface, RefineError> {
        for (face, f) in faces.iter().enumerate() {
            if let Some(&vertex) = f.iter().find(|&&v| v as usize >= vertices.len()) {
                return Err(RefineError::Exterior {
                    face,
                    vertex,
                    count: vertices.len(),
                });
            }
        }
        Ok(Surface::new(vertices, faces))
    }
}
