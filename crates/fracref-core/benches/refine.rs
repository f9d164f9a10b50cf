//! Stage ③ benchmark: refine the crack of a ~3,000-tet low-res animation (a Kuhn block of
//! 8 × 8 × 8 cubes, 3,072 tets, broken into three pieces meeting at a junction) to about
//! 100,000 crack vertices under a rock-like field. Prints the time per phase and the counts,
//! and writes them to `target/refine-bench.json`.
//!
//! `cargo bench -p fracref-core --bench refine`

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use fracref_core::field::SeparationField;
use fracref_core::lowres::{extract_crack, ExtractOptions, LowresAnimation};
use fracref_core::mesh::vec3::{add, dot, norm, scale, sub, triangle_normal2, Vec3};
use fracref_core::refine::{refine_crack, RefineOptions, Surface};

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
        max_edge: 0.028,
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

criterion_group!(benches, bench);
criterion_main!(benches);
