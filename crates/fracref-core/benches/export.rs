//! The sequence writer (stage ⑦): one OBJ and one PLY frame formatted in memory for a ladder of
//! 10k, 40k and 160k vertices (a closed grid-like fragment, about two faces per vertex, half of
//! them fracture faces), and 8 OBJ frames of 40k vertices written to a temporary folder in
//! parallel. `cargo bench -p fracref-core --bench export`.

use std::time::Duration;

use criterion::{
    criterion_group, criterion_main, BenchmarkId, Criterion, SamplingMode, Throughput,
};
use fracref_core::export::{write_frames, FrameJob, SequenceMesh, Topology};
use std::hint::black_box;

/// `count` vertices on a `side × side` sheet (positions deterministic), two triangles per cell.
fn sheet(count: usize) -> (Vec<[f32; 3]>, Vec<[u32; 3]>, Vec<u8>, Vec<[[f64; 2]; 3]>) {
    let side = (count as f64).sqrt() as usize;
    let n = side * side;
    let pos: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let (x, y) = ((i % side) as f32, (i / side) as f32);
            [
                0.013 * x + 0.1,
                0.0171 * y - 0.3,
                (0.05 * x).sin() * (0.07 * y).cos(),
            ]
        })
        .collect();
    let mut faces = Vec::new();
    for y in 0..side - 1 {
        for x in 0..side - 1 {
            let v = (y * side + x) as u32;
            let s = side as u32;
            faces.push([v, v + 1, v + s + 1]);
            faces.push([v, v + s + 1, v + s]);
        }
    }
    let kind = (0..faces.len()).map(|j| (j % 2) as u8).collect();
    let uv = faces
        .iter()
        .map(|f| f.map(|v| [f64::from(v % 97) / 97.0, f64::from(v % 89) / 89.0]))
        .collect();
    (pos, faces, kind, uv)
}

const LADDER: [usize; 3] = [10_000, 40_000, 160_000];

fn frames(c: &mut Criterion) {
    let mut g = c.benchmark_group("sequence_frame");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sampling_mode(SamplingMode::Flat);
    for count in LADDER {
        let (pos, faces, kind, uv) = sheet(count);
        let offsets = [0, pos.len()];
        let face_offsets = [0, faces.len()];
        let topo = Topology {
            offsets: &offsets,
            face_offsets: &face_offsets,
            faces: &faces,
            face_kind: &kind,
        };
        let obj = SequenceMesh::obj(topo, &uv, &["fragment_000".to_string()]).unwrap();
        let ply = SequenceMesh::ply(topo).unwrap();
        for (name, mesh) in [("obj", &obj), ("ply", &ply)] {
            let mut buf = Vec::new();
            mesh.frame(&mut buf, "frame", &pos);
            g.throughput(Throughput::Bytes(buf.len() as u64));
            g.bench_function(BenchmarkId::new(name, pos.len()), |b| {
                b.iter(|| {
                    buf.clear();
                    mesh.frame(&mut buf, "frame", &pos);
                    black_box(&buf);
                })
            });
        }
    }
    g.finish();
}

fn write(c: &mut Criterion) {
    let (pos, faces, kind, uv) = sheet(40_000);
    let offsets = [0, pos.len()];
    let face_offsets = [0, faces.len()];
    let topo = Topology {
        offsets: &offsets,
        face_offsets: &face_offsets,
        faces: &faces,
        face_kind: &kind,
    };
    let obj = SequenceMesh::obj(topo, &uv, &["fragment_000".to_string()]).unwrap();
    let dir = std::env::temp_dir().join(format!("fracref-bench-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let jobs: Vec<FrameJob> = (0..8)
        .map(|k| FrameJob {
            file: format!("frame_{k:04}.obj"),
            header: format!("frame {k}"),
        })
        .collect();
    let mut buf = Vec::new();
    obj.frame(&mut buf, "frame 0", &pos);
    let mut g = c.benchmark_group("sequence_write");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .sampling_mode(SamplingMode::Flat);
    g.throughput(Throughput::Bytes(8 * buf.len() as u64));
    g.bench_function("obj_8_frames_40k", |b| {
        b.iter(|| {
            write_frames(&obj, &dir, &jobs, |_, out: &mut [[f32; 3]]| {
                out.copy_from_slice(&pos);
                Ok::<(), String>(())
            })
            .unwrap()
        })
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, frames, write);
criterion_main!(benches);
