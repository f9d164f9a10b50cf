//! Stage ③ benchmark: refine the crack of a ~3,000-tet low-res animation (a Kuhn block of
//! 8 × 8 × 8 cubes, 3,072 tets, broken into three pieces meeting at a junction) to about
//! 100,000 crack vertices under a rock-like field. Prints the time per phase and the counts,
//! and writes them to `target/refine-bench.json`.
//!
//! Then the size ladders of refinement's kernels (`flow_step`, `remesh_split`, `remesh_insert`,
//! `remesh_flip`, `guard_step`, `guard_refit`, `intersecting_pairs`): each on the same crack
//! refined to three edge lengths (about 3k, 12k and 49k vertices) under the narrow band of a rock
//! preset, so a regression shows at the kernel and the size where it happens.
//!
//! `cargo bench -p fracref-core --bench refine` (one kernel's ladder alone: `... -- '^flow_step/'`;
//! the one-off refinement above still runs first; `python bench/kernels.py --run` tabulates).

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{
    criterion_group, criterion_main, BatchSize, BenchmarkGroup, BenchmarkId, Criterion,
    SamplingMode, Throughput,
};
use fracref_core::field::{
    preset, BandOptions, NarrowBand, PresetParams, SeparationField, StressField, StressOptions,
};
use fracref_core::lowres::{extract_crack, ExtractOptions, LowresAnimation};
use fracref_core::mesh::tri::self_intersections;
use fracref_core::mesh::vec3::{add, dot, norm, scale, sub, triangle_normal2, Vec3};
use fracref_core::refine::flow::{flow, gradient_of, vertex_areas, FlowOptions, Samples};
use fracref_core::refine::guard::{guard_step, Guard};
use fracref_core::refine::remesh::{
    flip_edges, insert_candidates, split_long_edges, Insertion, Lengths, Sizing,
};
use fracref_core::refine::{refine_crack, Constraint, Network, RefineOptions, Surface};

/// Three pieces of an 8³ block of side-0.5 cubes: x ≥ 2, else y ≥ 2, else the rest.
fn block() -> LowresAnimation {
    let region = |c: Vec3| {
        if c[0] >= 2.0 {
            2
        } else if c[1] >= 2.0 {
            1
        } else {
            0
        }
    };
    let (rest, tets) = common::kuhn_block([8, 8, 8], 0.5);
    let (rest, tets, origin) = common::fracture(&rest, &tets, |a, b, _| region(a) != region(b));
    common::animate(rest, tets, Some(origin), 5, move |c, t| match region(c) {
        1 => common::apart([0.0, 1.0, 0.0], 0.25, t),
        2 => common::apart([1.0, 0.0, 0.0], 0.5, t),
        _ => [0.0; 3],
    })
}

/// Rock-like strength (weak cellular sine layers) times the stress proxy (1 + (d/w)²), with d
/// the distance to the low-res crack through a BVH.
struct Rock {
    w: f64,
    crack: Surface,
}

impl Rock {
    fn s(&self, x: Vec3) -> (f64, Vec3) {
        let k = 3.0;
        let (a, b, c) = ((k * x[0]).sin(), (k * x[1]).sin(), (k * x[2]).sin());
        let (da, db, dc) = (
            k * (k * x[0]).cos(),
            k * (k * x[1]).cos(),
            k * (k * x[2]).cos(),
        );
        let s = 0.6 + 0.35 * a * b * c;
        (s, [0.35 * da * b * c, 0.35 * a * db * c, 0.35 * a * b * dc])
    }
}

impl SeparationField for Rock {
    fn sample(&self, x: Vec3) -> (f64, Vec3) {
        let (s, ds) = self.s(x);
        let (q, _) = self.crack.closest(x).unwrap();
        let r = sub(x, q);
        let w2 = self.w * self.w;
        let p = 1.0 + dot(r, r) / w2;
        (s * p, add(scale(ds, p), scale(r, 2.0 * s / w2)))
    }
    fn strength(&self, x: Vec3) -> f64 {
        self.s(x).0
    }
}

/// Σ A_f strength(centroid_f) / Σ A_f over `faces` (#F × 3) of `vertices` (#V × 3).
fn area_weighted_strength(vertices: &[Vec3], faces: &[[u32; 3]], field: &Rock) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for f in faces {
        let p = f.map(|v| vertices[v as usize]);
        let a = 0.5 * norm(triangle_normal2(p[0], p[1], p[2]));
        num += a * field.strength(scale(add(add(p[0], p[1]), p[2]), 1.0 / 3.0));
        den += a;
    }
    num / den
}

fn bench(c: &mut Criterion) {
    let anim = block();
    let crack = extract_crack(&anim, &ExtractOptions::default()).unwrap();
    let field = Rock {
        w: 0.75,
        crack: Surface::new(&crack.vertices, &crack.faces),
    };
    let options = RefineOptions {
        target_edge: 0.01,
        max_edge: 0.02,
        vertex_budget: 100_000,
        ..Default::default()
    };
    let t = Instant::now();
    let r = refine_crack(&crack, &anim, &field, None, &options).unwrap();
    let wall = t.elapsed().as_secs_f64();
    let s = &r.stats;
    println!(
        "refine bench (2-core machine, release): {} tets, crack {} -> {} vertices, {} faces",
        anim.tets.len(),
        s.vertices_in,
        s.vertices_out,
        s.faces_out
    );
    println!("| phase  | seconds |");
    println!("| flow   | {:.3} |", s.flow_seconds);
    println!("| remesh | {:.3} |", s.remesh_seconds);
    println!("|  split |  {:.3} |", s.split_seconds);
    println!("| insert |  {:.3} |", s.insert_seconds);
    println!("|   flip |  {:.3} |", s.flip_seconds);
    println!("| guard  | {:.3} |", s.guard_seconds);
    println!("| total  | {:.3} |", wall);
    let energy = s
        .energies
        .last()
        .and_then(|e| e.last())
        .copied()
        .unwrap_or(f64::NAN);
    let strength = area_weighted_strength(&r.crack.vertices, &r.crack.faces, &field);
    let strength_in = area_weighted_strength(&crack.vertices, &crack.faces, &field);
    println!(
        "final energy {energy:.6}, area-weighted mean strength {strength:.6} (low-res {strength_in:.6})"
    );
    println!(
        "splits {}, insertions {}, flips {}, refused {}, flow steps {} ({} rejected)",
        s.splits,
        s.insertions,
        s.flips,
        s.refused,
        s.energies.iter().map(|e| e.len() - 1).sum::<usize>(),
        s.rejected
    );
    // The bench field's own cost (a BVH distance query per sample), to tell it apart from
    // refinement's: a sampled narrow-band field is cheaper.
    let t = Instant::now();
    let probe: f64 = r.crack.vertices.iter().map(|&p| field.sample(p).0).sum();
    let per_sample = t.elapsed().as_secs_f64() / r.crack.vertices.len() as f64;
    println!(
        "field: {:.2} µs per sample, single thread (checksum {probe:.3})",
        per_sample * 1e6
    );
    let json = format!(
        "{{\"machine\": \"2-core\", \"profile\": \"release\", \"tets\": {}, \"vertices_in\": {}, \"vertices_out\": {}, \"faces_out\": {}, \"flow_s\": {}, \"remesh_s\": {}, \"guard_s\": {}, \"split_s\": {}, \"insert_s\": {}, \"flip_s\": {}, \"total_s\": {}, \"energy\": {}, \"strength\": {}}}\n",
        anim.tets.len(),
        s.vertices_in,
        s.vertices_out,
        s.faces_out,
        s.flow_seconds,
        s.remesh_seconds,
        s.guard_seconds,
        s.split_seconds,
        s.insert_seconds,
        s.flip_seconds,
        wall,
        energy,
        strength
    );
    let out =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/refine-bench.json");
    std::fs::write(out, json).ok();
    let mut group = c.benchmark_group("refine");
    group.sample_size(10);
    group.bench_function("kuhn_block_3072_tets_to_100k_vertices", |b| {
        b.iter(|| refine_crack(&crack, &anim, &field, None, &options).unwrap())
    });
    group.finish();
}

/// Maximum edge lengths of the ladder's rungs, coarse to fine: the block's crack (24 units²)
/// has about 3k, 12k and 49k vertices at these.
const LADDER: [f64; 3] = [0.16, 0.08, 0.04];

/// One rung: the crack refined to `edge` (split, then flowed), and the same at twice the edge.
struct Rung {
    edge: f64,
    coarser: Network,
    net: Network,
    /// The flow's step size after the refining flow, to start the benchmarked step from.
    tau: f64,
    /// ψ and ∇ψ at `net`'s vertices, as a refinement carries them from phase to phase.
    samples: Samples,
}

/// Fine everywhere (no E), as the block has no render mesh.
fn sizing(edge: f64) -> Sizing<'static> {
    Sizing {
        exterior: None,
        near: 2.0 * edge,
        coarse_factor: 4.0,
    }
}

/// As in `refine_crack`: the minimum edge is a third of the maximum.
fn lengths(edge: f64) -> Lengths {
    Lengths {
        min_edge: edge / 3.0,
        max_edge: edge,
    }
}

/// As in `refine_crack`: no step squeezes an edge below a quarter of the minimum.
fn flow_options(edge: f64, steps: usize) -> FlowOptions {
    FlowOptions {
        steps,
        min_edge: 0.25 * lengths(edge).min_edge,
        ..FlowOptions::default()
    }
}

/// `net` split down to `edge`, then three flow steps (so it is no longer flat): a refinement
/// round of `refine_crack` without candidate insertion. Returns the network and the last τ.
fn refined(
    mut net: Network,
    edge: f64,
    field: &dyn SeparationField,
    cage: &Surface,
) -> (Network, f64) {
    split_long_edges(
        &mut net,
        cage,
        &sizing(edge),
        &lengths(edge),
        usize::MAX,
        false,
    )
    .expect("split");
    let report = flow(
        &mut net,
        field,
        &mut Samples::default(),
        cage,
        None,
        &flow_options(edge, 3),
        0.0,
    )
    .expect("flow");
    (net, report.tau)
}

/// A proposed move for the guard, like a flow step's: every free vertex moves by −τ ∂E/∂x / A
/// (A its third of the area around it), at most a quarter of the minimum edge. Unlike the flow it
/// keeps the tangential part (more moves, a harder case for the guard).
fn proposal(net: &Network, field: &dyn SeparationField, edge: f64, tau: f64) -> Vec<Vec3> {
    let g = gradient_of(field, &net.positions, &net.faces);
    let areas = vertex_areas(net);
    let cap = 0.25 * lengths(edge).min_edge;
    (0..net.vertex_count())
        .map(|v| {
            let x = net.positions[v];
            let free = net.constraint[v] == Constraint::Free;
            let Some(inv_area) = (free && areas[v] > 0.0).then(|| 1.0 / areas[v]) else {
                return x;
            };
            let step = scale(g[v], -tau * inv_area);
            let len = norm(step);
            add(
                x,
                if len > cap {
                    scale(step, cap / len)
                } else {
                    step
                },
            )
        })
        .collect()
}

/// Few short samples: the ladders are many benchmarks on a shared 2-core machine.
fn quick<'a>(
    c: &'a mut Criterion,
    name: &str,
) -> BenchmarkGroup<'a, criterion::measurement::WallTime> {
    let mut g = c.benchmark_group(name);
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sampling_mode(SamplingMode::Flat);
    g
}

fn ladder(c: &mut Criterion) {
    let anim = block();
    let crack = extract_crack(&anim, &ExtractOptions::default()).unwrap();
    let strength = preset("rock", &PresetParams::default()).unwrap();
    let direct = StressField::from_crack(strength, &crack, &StressOptions::default()).unwrap();
    let options = BandOptions {
        eager: true,
        ..BandOptions::default()
    };
    let field = NarrowBand::build(Arc::new(direct), &options).unwrap();
    let cage = Surface::cage(&anim);
    let t = Instant::now();
    let mut rungs = Vec::new();
    let (mut coarser, _) = refined(Network::from_crack(&crack), 2.0 * LADDER[0], &field, &cage);
    for edge in LADDER {
        let (net, tau) = refined(coarser.clone(), edge, &field, &cage);
        let mut samples = Samples::default();
        samples.update(&field, &net.positions);
        rungs.push(Rung {
            edge,
            coarser,
            net: net.clone(),
            tau,
            samples,
        });
        coarser = net;
    }
    println!(
        "refine ladder: {} tets, narrow band of the rock preset (voxel {:.4}); rungs {} vertices, built in {:.1} s",
        anim.tets.len(),
        field.voxel(),
        rungs
            .iter()
            .map(|r| format!("{} (edge {})", r.net.vertex_count(), r.edge))
            .collect::<Vec<_>>()
            .join(", "),
        t.elapsed().as_secs_f64()
    );
    let vertices = |r: &Rung| r.net.vertex_count();
    let faces = |r: &Rung| r.net.face_count();

    for r in &rungs {
        let report = flow(
            &mut r.net.clone(),
            &field,
            &mut r.samples.clone(),
            &cage,
            None,
            &flow_options(r.edge, 1),
            r.tau,
        )
        .unwrap();
        println!(
            "flow step on {} vertices: {} accepted, {} tries rejected, {} moves refused, {:.3} s in the guard",
            r.net.vertex_count(),
            report.energies.len() - 1,
            report.rejected,
            report.refused,
            report.guard_seconds
        );
    }
    let mut g = quick(c, "flow_step");
    for r in &rungs {
        let one = flow_options(r.edge, 1);
        g.throughput(Throughput::Elements(vertices(r) as u64));
        g.bench_with_input(BenchmarkId::new("vertices", vertices(r)), r, |b, r| {
            b.iter_batched(
                || (r.net.clone(), r.samples.clone()),
                |(mut net, mut samples)| {
                    flow(&mut net, &field, &mut samples, &cage, None, &one, r.tau).unwrap()
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();

    // Splitting the rung below (twice the edge) down to this rung's edge.
    let mut g = quick(c, "remesh_split");
    for r in &rungs {
        g.throughput(Throughput::Elements(vertices(r) as u64));
        g.bench_with_input(BenchmarkId::new("vertices", vertices(r)), r, |b, r| {
            b.iter_batched(
                || r.coarser.clone(),
                |mut net| {
                    split_long_edges(
                        &mut net,
                        &cage,
                        &sizing(r.edge),
                        &lengths(r.edge),
                        usize::MAX,
                        false,
                    )
                    .unwrap()
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();

    // Four candidates per face (the default), up to an eighth of the vertices inserted.
    let mut g = quick(c, "remesh_insert");
    for r in &rungs {
        g.throughput(Throughput::Elements(vertices(r) as u64));
        g.bench_with_input(BenchmarkId::new("vertices", vertices(r)), r, |b, r| {
            b.iter_batched(
                || (r.net.clone(), r.samples.clone()),
                |(mut net, mut samples)| {
                    let quota = net.vertex_count() / 8;
                    insert_candidates(
                        &mut net,
                        &field,
                        &mut samples,
                        &sizing(r.edge),
                        &lengths(r.edge),
                        &Insertion {
                            candidates: 4,
                            tolerance: 1e-3,
                            seed: 0,
                            round: 0,
                            quota,
                        },
                        false,
                    )
                    .unwrap()
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();

    let mut g = quick(c, "remesh_flip");
    for r in &rungs {
        g.throughput(Throughput::Elements(vertices(r) as u64));
        g.bench_with_input(BenchmarkId::new("vertices", vertices(r)), r, |b, r| {
            b.iter_batched(
                || (r.net.clone(), r.samples.clone()),
                |(mut net, mut samples)| {
                    flip_edges(&mut net, &field, &mut samples, &lengths(r.edge), false).unwrap()
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();

    let proposals: Vec<Vec<Vec3>> = rungs
        .iter()
        .map(|r| proposal(&r.net, &field, r.edge, r.tau))
        .collect();
    for (r, p) in rungs.iter().zip(&proposals) {
        let mut q = p.clone();
        let report = guard_step(&r.net.positions, &mut q, &r.net.faces);
        println!(
            "guard on {} faces (a flow step's move): {} pairs tested, {} of {} moves refused",
            faces(r),
            report.pairs_tested,
            report.refused,
            (0..q.len()).filter(|&v| p[v] != r.net.positions[v]).count()
        );
    }
    // A fresh guard builds its BVH; the flow keeps one per phase and refits it (`guard_refit`).
    let mut g = quick(c, "guard_step");
    for (r, p) in rungs.iter().zip(&proposals) {
        g.throughput(Throughput::Elements(faces(r) as u64));
        g.bench_with_input(BenchmarkId::new("faces", faces(r)), r, |b, r| {
            b.iter_batched(
                || p.clone(),
                |mut new| guard_step(&r.net.positions, &mut new, &r.net.faces),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();

    let mut g = quick(c, "guard_refit");
    for (r, p) in rungs.iter().zip(&proposals) {
        let mut guard = Guard::default();
        guard.step(&r.net.positions, &mut p.clone(), &r.net.faces);
        g.throughput(Throughput::Elements(faces(r) as u64));
        g.bench_with_input(BenchmarkId::new("faces", faces(r)), r, |b, r| {
            b.iter_batched(
                || p.clone(),
                |mut new| guard.step(&r.net.positions, &mut new, &r.net.faces),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();

    let mut g = quick(c, "intersecting_pairs");
    for r in &rungs {
        g.throughput(Throughput::Elements(faces(r) as u64));
        g.bench_with_input(BenchmarkId::new("faces", faces(r)), r, |b, r| {
            b.iter(|| self_intersections(&r.net.positions, &r.net.faces))
        });
    }
    g.finish();
}

criterion_group!(benches, bench, ladder);
criterion_main!(benches);
