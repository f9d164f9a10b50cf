//! Stage ④ benchmark: the hole-filled bunny (`bunny_watertight_quartet.obj`, ~70k triangles)
//! cut by a dense procedural crack network of ~100,000 vertices: three wavy sheets meeting at
//! a junction (the refined crack of stage ③ is not available yet). Goal: ≤ 0.5 s on 2 cores.
//!
//! `cargo bench -p fracref-core --bench assemble`; the mesh folder is `FRACREF_MESHES` or
//! `../shared/data/meshes` from the workspace root. Skips (prints why) when the mesh is absent.
//!
//! Then the size ladder `assemble_ladder`: icospheres of 5k, 20k and 82k triangles cut by the
//! same junction network (~12k vertices), procedural, so it runs without the mesh folder.

#[path = "../tests/common/shapes.rs"]
mod shapes;

use std::time::{Duration, Instant};

use criterion::{
    criterion_group, criterion_main, BenchmarkId, Criterion, SamplingMode, Throughput,
};
use fracref_core::assemble::{assemble, validate_fragments, AssembleOptions, PieceLookup};
use fracref_core::mesh::vec3::{bounding_box, distance, Vec3};
use shapes::{big_tet, icosphere, CrackBuilder, Mesh};

fn load_obj(path: &std::path::Path) -> Option<Mesh> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut v = Vec::new();
    let mut f = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let p: Vec<f64> = it.take(3).filter_map(|x| x.parse().ok()).collect();
                v.push([p[0], p[1], p[2]]);
            }
            Some("f") => {
                let ids: Vec<u32> = it
                    .filter_map(|x| x.split('/').next()?.parse::<u32>().ok())
                    .map(|i| i - 1)
                    .collect();
                for k in 1..ids.len() - 1 {
                    f.push([ids[0], ids[k], ids[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Some((v, f))
}

/// Three wavy half-sheets around a vertical axis through `c`, `n × n` quads each (the axis
/// vertices shared): `3 (n + 1)² − 2 (n + 1)` vertices.
fn junction_network(c: Vec3, r: f64, n: usize) -> fracref_core::refine::RefinedCrack {
    let mut b = CrackBuilder::default();
    let k = 3;
    for i in 0..k {
        let a = std::f64::consts::TAU * i as f64 / k as f64 + 0.2;
        let dir = [a.cos(), a.sin(), 0.0];
        let perp = [-a.sin(), a.cos(), 0.0];
        let prev = ((i + k - 1) % k) as u32;
        b.sheet(
            n,
            n,
            |s, t| {
                let (x, z) = (s * r, (2.0 * t - 1.0) * r);
                // Waves vanish on the axis, so the three sheets share it exactly.
                let wave = 0.04 * r * s * (7.0 * s + 1.3 * i as f64).sin() * (5.0 * t).cos();
                [
                    c[0] + x * dir[0] + wave * perp[0],
                    c[1] + x * dir[1] + wave * perp[1],
                    c[2] + z,
                ]
            },
            [i as u32, prev],
            |s, _| s == 0,
        );
    }
    b.build()
}

fn bench(cr: &mut Criterion) {
    let root = std::env::var("FRACREF_MESHES")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/meshes")
        });
    let path = root.join("bunny_watertight_quartet.obj");
    let Some(e) = load_obj(&path) else {
        eprintln!("skipping: {} not found", path.display());
        return;
    };
    let (lo, hi) = bounding_box(&e.0).expect("vertices");
    let c: Vec3 = std::array::from_fn(|k| 0.5 * (lo[k] + hi[k]) + 0.013 * (hi[k] - lo[k]));
    let crack = junction_network(c, distance(lo, hi), 182);
    let (p, t, tp) = big_tet(0);
    let scale = distance(lo, hi);
    let p: Vec<Vec3> = p.iter().map(|q| q.map(|x| x * scale)).collect();
    let lookup = PieceLookup {
        positions: &p,
        tets: &t,
        tet_piece: &tp,
    };
    let options = AssembleOptions {
        validate: false,
        ..AssembleOptions::default()
    };
    let t0 = Instant::now();
    let out = assemble(&e.0, &e.1, &crack, &lookup, &options).expect("assemble");
    let first = t0.elapsed();
    let t1 = Instant::now();
    let problems = validate_fragments(&out.fragments, Some(out.exterior_volume));
    let validation = t1.elapsed();
    let t2 = Instant::now();
    let crossings = fracref_core::mesh::tri::self_intersections(&e.0, &e.1).len();
    let self_check = t2.elapsed();
    let total: f64 = out.fragments.iter().map(|f| f.volume()).sum();
    println!(
        "bunny: {} vertices {} faces; crack {} vertices {} faces; {} fragments, {} vertices, {} faces, {} intersection points; first run {:.3} s, validation {:.3} s ({} problems, volume rel. error {:.1e}); E self-intersection check {:.3} s ({} pairs)",
        e.0.len(),
        e.1.len(),
        crack.vertices.len(),
        crack.faces.len(),
        out.fragments.len(),
        out.fragments.iter().map(|f| f.vertices.len()).sum::<usize>(),
        out.fragments.iter().map(|f| f.faces.len()).sum::<usize>(),
        out.intersection_points,
        first.as_secs_f64(),
        validation.as_secs_f64(),
        problems.len(),
        (total - out.exterior_volume).abs() / out.exterior_volume,
        self_check.as_secs_f64(),
        crossings,
    );
    let mut group = cr.benchmark_group("assemble");
    group.sample_size(10);
    group.bench_function("bunny_70k_x_crack_100k", |bch| {
        bch.iter(|| assemble(&e.0, &e.1, &crack, &lookup, &options).expect("assemble"))
    });
    group.finish();
}

/// Subdivision levels of the ladder's icospheres (20 · 4^level triangles).
const LADDER: [u32; 3] = [4, 5, 6];

fn ladder(c: &mut Criterion) {
    // Off the sheets' axis, so the sphere's symmetric vertices do not land on the junction.
    let centre = [0.013, -0.021, 0.017];
    let crack = junction_network([0.0; 3], 1.5, 64);
    let (p, t, tp) = big_tet(0);
    let lookup = PieceLookup {
        positions: &p,
        tets: &t,
        tet_piece: &tp,
    };
    let options = AssembleOptions {
        validate: false,
        ..AssembleOptions::default()
    };
    let mut g = c.benchmark_group("assemble_ladder");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sampling_mode(SamplingMode::Flat);
    for level in LADDER {
        let e = icosphere(level, 1.0, centre);
        // Once with validation, so the timed runs are known to produce valid fragments.
        let checked = assemble(&e.0, &e.1, &crack, &lookup, &AssembleOptions::default())
            .expect("the ladder's fragments are valid");
        println!(
            "assemble ladder: E {} triangles, crack {} vertices {} faces: {} fragments",
            e.1.len(),
            crack.vertices.len(),
            crack.faces.len(),
            checked.fragments.len()
        );
        g.throughput(Throughput::Elements(e.1.len() as u64));
        g.bench_with_input(BenchmarkId::new("triangles", e.1.len()), &e, |b, e| {
            b.iter(|| assemble(&e.0, &e.1, &crack, &lookup, &options).expect("assemble"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench, ladder);
criterion_main!(benches);
