//! Stage ② benchmark: narrow-band build time and memory, and ψ + ∇ψ samples per second.
//!
//! The crack is that of a procedural block (12 × 12 × 12 Kuhn cubes of side 1/6, 10 368 tets,
//! about the size of a bunny drop's low-res mesh) broken into four pieces by two wavy
//! surfaces: the built-in simulator is not available to this stage yet. Run with
//! `cargo bench -p fracref-core --bench field`; it prints a table and writes
//! `target/bench-field.json`. Then the size ladders `field_composed` (a composition of two
//! presets, sampled directly) and `field_band` (the narrow band of the rock preset): 10k, 100k
//! and 1M points, in random and in sorted order (`... -- '^field_'` runs them alone, after the
//! table).

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, BenchmarkId, Criterion, SamplingMode, Throughput};
use fracref_core::field::{
    preset, sample_many, BandOptions, Compose, ComposeOp, NarrowBand, PresetParams,
    SeparationField, StrengthOnly, StressField, StressOptions,
};
use fracref_core::lowres::{extract_crack, Crack, ExtractOptions};
use fracref_core::mesh::Vec3;

fn crack() -> Crack {
    let (rest, tets) = common::kuhn_block([12, 12, 12], 1.0 / 6.0);
    let region = |c: Vec3| {
        let a = c[0] > 1.0 + 0.15 * (3.0 * c[1]).sin();
        let b = c[2] > 1.0 + 0.15 * (2.0 * c[0]).cos();
        a as u32 + 2 * b as u32
    };
    let (rest, tets, origin) = common::fracture(&rest, &tets, |a, b, _| region(a) != region(b));
    let anim = common::animate(rest, tets, Some(origin), 2, |_, _| [0.0; 3]);
    extract_crack(&anim, &ExtractOptions::default()).expect("valid block")
}

/// Points spread over the band: crack vertices jittered by up to ±w/2.
fn band_points(crack: &Crack, w: f64, n: usize) -> Vec<Vec3> {
    let mut state = 0x2545F4914F6CDD1Du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    (0..n)
        .map(|i| {
            let v = crack.vertices[i % crack.vertices.len()];
            [v[0] + w * next(), v[1] + w * next(), v[2] + w * next()]
        })
        .collect()
}

fn table(c: &mut Criterion) {
    let crack = crack();
    let strength = preset("rock", &PresetParams::default()).unwrap();
    let direct =
        Arc::new(StressField::from_crack(strength, &crack, &StressOptions::default()).unwrap());
    let threads = rayon::current_num_threads();
    let mut rows = Vec::new();
    let mut bands = Vec::new();
    for voxel in [None, Some(0.01)] {
        // Eager, so the build time is that of filling the whole cover (lazy bands fill only
        // the blocks the samples touch).
        let options = BandOptions {
            voxel,
            radius: None,
            eager: true,
        };
        let t = Instant::now();
        let band = NarrowBand::build(direct.clone(), &options).unwrap();
        let build = t.elapsed().as_secs_f64();
        rows.push((band.voxel(), band.block_count(), band.memory_bytes(), build));
        bands.push(band);
    }
    let pts = band_points(&crack, direct.width(), 4_000_000);
    let covered = pts.iter().filter(|&&x| bands[0].covers(x)).count() as f64 / pts.len() as f64;
    let sorted = coherent(&pts);
    let rate = |band: &NarrowBand, pts: &[Vec3]| {
        let _ = sample_many(band, &pts[..100_000]);
        let t = Instant::now();
        let (psi, _) = sample_many(band, pts);
        let secs = t.elapsed().as_secs_f64();
        assert!(psi.iter().all(|&v| v > 0.0));
        pts.len() as f64 / secs
    };
    let rates: Vec<(f64, f64)> = bands
        .iter()
        .map(|b| (rate(b, &pts), rate(b, &sorted)))
        .collect();
    let t = Instant::now();
    let n_direct = 200_000;
    let _ = sample_many(direct.as_ref(), &pts[..n_direct]);
    let direct_rate = n_direct as f64 / t.elapsed().as_secs_f64();

    println!(
        "\nfield bench: crack {} faces, area {:.3}, w = {:.4} (1.5 × mean edge), rock preset; {} rayon threads; release build",
        crack.faces.len(),
        direct.area(),
        direct.width(),
        threads
    );
    println!("| voxel | blocks | memory (MiB) | build (s) | ψ+∇ψ /s, random order | ψ+∇ψ /s, coherent order |");
    println!("|---|---|---|---|---|---|");
    for ((voxel, blocks, bytes, build), (random, coherent)) in rows.iter().zip(&rates) {
        println!(
            "| {voxel:.4} | {blocks} | {:.1} | {build:.3} | {:.1} M | {:.1} M |",
            *bytes as f64 / (1 << 20) as f64,
            random / 1e6,
            coherent / 1e6
        );
    }
    println!(
        "direct evaluation (no band): {:.2} M samples/s; {:.1} % of the sample points in the band",
        direct_rate / 1e6,
        100.0 * covered
    );
    let json = format!(
        "{{\"machine\": \"{threads} threads\", \"profile\": \"release\", \"crack_faces\": {}, \"width\": {}, \"bands\": [{}], \"direct_samples_per_s\": {direct_rate}}}\n",
        crack.faces.len(),
        direct.width(),
        rows.iter()
            .zip(&rates)
            .map(|((v, b, m, t), (r, c))| format!("{{\"voxel\": {v}, \"blocks\": {b}, \"bytes\": {m}, \"build_s\": {t}, \"samples_per_s_random\": {r}, \"samples_per_s_coherent\": {c}}}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = std::fs::write(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../target/bench-field.json"),
        json,
    );

    let mut group = c.benchmark_group("field");
    group.sample_size(10);
    group.throughput(Throughput::Elements(1_000_000));
    group.bench_function("band_sample_1M_random", |b| {
        b.iter(|| sample_many(&bands[0], &pts[..1_000_000]))
    });
    group.bench_function("band_sample_1M_coherent", |b| {
        b.iter(|| sample_many(&bands[0], &sorted[..1_000_000]))
    });
    group.finish();
}

/// The same points in a spatially coherent order (sorted by 0.1-unit cells), as a mesh's
/// vertices usually are: fewer cache misses than the random order.
fn coherent(pts: &[Vec3]) -> Vec<Vec3> {
    let mut sorted = pts.to_vec();
    sorted.sort_by_key(|p: &Vec3| p.map(|c| (c * 10.0).floor() as i64));
    sorted
}

/// Point counts of the sampling ladder.
const LADDER: [usize; 3] = [10_000, 100_000, 1_000_000];

fn ladder(c: &mut Criterion) {
    let crack = crack();
    let rock = preset("rock", &PresetParams::default()).unwrap();
    let wood = preset("wood", &PresetParams::default()).unwrap();
    let composed = StrengthOnly(Arc::new(
        Compose::new(vec![rock.clone(), wood], ComposeOp::Min).unwrap(),
    ));
    let direct = StressField::from_crack(rock, &crack, &StressOptions::default()).unwrap();
    let w = direct.width();
    let options = BandOptions {
        eager: true,
        ..BandOptions::default()
    };
    let band = NarrowBand::build(Arc::new(direct), &options).unwrap();
    let pts = band_points(&crack, w, LADDER[LADDER.len() - 1]);
    let fields: [(&str, &dyn SeparationField); 2] =
        [("field_composed", &composed), ("field_band", &band)];
    for (name, field) in fields {
        let mut g = c.benchmark_group(name);
        g.sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(2))
            .sampling_mode(SamplingMode::Flat);
        for n in LADDER {
            let random = &pts[..n];
            let sorted = coherent(random);
            g.throughput(Throughput::Elements(n as u64));
            g.bench_with_input(BenchmarkId::new("random", n), random, |b, p| {
                b.iter(|| sample_many(field, p))
            });
            g.bench_with_input(BenchmarkId::new("sorted", n), &sorted[..], |b, p| {
                b.iter(|| sample_many(field, p))
            });
        }
        g.finish();
    }
}

criterion_group!(benches, table, ladder);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
