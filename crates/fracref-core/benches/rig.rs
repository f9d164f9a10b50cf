//! Frame evaluation (stage ⑥): 174,000 output vertices bound to a fractured block, one frame and
//! 240 streamed frames; then the size ladder `rig_evaluate` (one frame of 10k, 40k and 160k
//! vertices). `cargo bench -p fracref-core --bench rig`.

use std::time::Duration;

use criterion::{
    criterion_group, criterion_main, BenchmarkId, Criterion, SamplingMode, Throughput,
};
use fracref_core::lowres::{extract_crack, ExtractOptions, LowresAnimation};
use fracref_core::rig::{bind, BindPoints, CrackFaces, Embedding, Rig};
use std::hint::black_box;

#[path = "../tests/common/mod.rs"]
mod common;

const VERTICES: usize = 174_000;
const FRAMES: usize = 240;

/// A 10 × 10 × 6 block of Kuhn-subdivided cubes of side 0.1, split at x = 0.5 into two pieces
/// that drift apart from t = 1 s; 240 frames at 24 fps.
fn animation() -> LowresAnimation {
    let (rest, tets) = common::kuhn_block([10, 10, 6], 0.1);
    let (rest, tets, origin) =
        common::fracture(&rest, &tets, |a, b, _| (a[0] < 0.5) != (b[0] < 0.5));
    let mut right = vec![false; rest.len()];
    for t in &tets {
        if t.iter().map(|&v| rest[v as usize][0]).sum::<f64>() / 4.0 > 0.5 {
            t.iter().for_each(|&v| right[v as usize] = true);
        }
    }
    let times: Vec<f64> = (0..FRAMES).map(|k| k as f64 / 24.0).collect();
    let mut frames = Vec::with_capacity(FRAMES * rest.len());
    for &t in &times {
        for (i, p) in rest.iter().enumerate() {
            let s = if right[i] {
                0.2 * (t - 1.0).max(0.0)
            } else {
                0.0
            };
            frames.push([p[0] + s, p[1], p[2] - 0.05 * t * t]);
        }
    }
    LowresAnimation {
        rest_positions: rest,
        tets,
        times,
        frames,
        crack_tets: None,
        crack_times: None,
        node_origin: Some(origin),
    }
}

/// `count` points on a deterministic lattice through the block, each in the piece of its side.
fn rig(anim: &LowresAnimation, count: usize) -> Rig {
    let crack = extract_crack(anim, &ExtractOptions::default()).expect("a valid animation");
    let left = crack.tet_piece[0];
    let right = crack
        .tet_piece
        .iter()
        .copied()
        .find(|&p| p != left)
        .unwrap_or(left);
    let mut positions = Vec::with_capacity(count);
    let mut piece = Vec::with_capacity(count);
    for i in 0..count {
        // A low-discrepancy (additive recurrence) sequence: deterministic, evenly spread.
        let f = |a: f64| (0.5 + a * i as f64).fract();
        let x = [
            f(0.754_877_666) * 1.0,
            f(0.569_840_291) * 1.0,
            f(0.430_159_709) * 0.6,
        ];
        piece.push(if x[0] < 0.5 { left } else { right });
        positions.push(x);
    }
    let none = vec![None; count];
    bind(
        Embedding {
            rest_positions: &anim.rest_positions,
            tets: &anim.tets,
            tet_piece: &crack.tet_piece,
        },
        CrackFaces::of(&crack),
        BindPoints {
            positions: &positions,
            piece: &piece,
            crack_face: &none,
        },
    )
    .expect("bind")
}

fn bench(c: &mut Criterion) {
    let anim = animation();
    let rig = rig(&anim, VERTICES);
    let n = anim.rest_positions.len();
    let mut out = vec![[0.0; 3]; rig.len()];
    let mut g = c.benchmark_group("rig");
    g.sample_size(10);
    g.bench_function("evaluate one frame (174k vertices)", |b| {
        b.iter(|| {
            rig.evaluate_into(&anim.frames[100 * n..101 * n], anim.times[100], &mut out)
                .unwrap();
            black_box(&out);
        })
    });
    g.bench_function("evaluate 240 frames streamed (174k vertices)", |b| {
        b.iter(|| {
            rig.for_each_frame(&anim, |_, _, x| {
                black_box(x);
            })
            .unwrap();
        })
    });
    g.finish();
}

/// Vertex counts of the evaluation ladder.
const LADDER: [usize; 3] = [10_000, 40_000, 160_000];

fn ladder(c: &mut Criterion) {
    let anim = animation();
    let n = anim.rest_positions.len();
    let frame = &anim.frames[100 * n..101 * n];
    let mut g = c.benchmark_group("rig_evaluate");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sampling_mode(SamplingMode::Flat);
    for count in LADDER {
        let rig = rig(&anim, count);
        let mut out = vec![[0.0; 3]; count];
        g.throughput(Throughput::Elements(count as u64));
        g.bench_function(BenchmarkId::new("vertices", count), |b| {
            b.iter(|| {
                rig.evaluate_into(frame, anim.times[100], &mut out).unwrap();
                black_box(&out);
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench, ladder);
criterion_main!(benches);
