//! Stage ⑦ sequence writer: layouts, bad topology, parallel writes, moved normals.

use fracref_core::export::{move_normals, write_frames, FrameJob, SequenceMesh, Topology};

/// A unit tetrahedron's surface as one fragment: 4 vertices, faces 0..2 exterior, 3 fracture.
fn tet() -> (Vec<[f32; 3]>, Vec<[u32; 3]>, Vec<u8>, Vec<[[f64; 2]; 3]>) {
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let f = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
    (
        v,
        f,
        vec![0, 0, 0, 1],
        vec![[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]; 4],
    )
}

#[test]
fn obj_and_ply_frames_have_the_documented_layout() {
    let (v, f, k, uv) = tet();
    let (off, foff) = ([0, 4], [0, 4]);
    let topo = Topology {
        offsets: &off,
        face_offsets: &foff,
        faces: &f,
        face_kind: &k,
    };
    let obj = SequenceMesh::obj(topo, &uv, &["fragment_000".into()]).unwrap();
    let mut buf = Vec::new();
    obj.frame(&mut buf, "frame 0", &v);
    let text = String::from_utf8(buf).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[..3], ["# frame 0", "mtllib fracref.mtl", "v 0 0 0"]);
    assert_eq!(lines.iter().filter(|l| l.starts_with("v ")).count(), 4);
    assert_eq!(lines.iter().filter(|l| l.starts_with("vt ")).count(), 12);
    let mats: Vec<&str> = lines
        .iter()
        .filter(|l| l.starts_with("usemtl"))
        .copied()
        .collect();
    assert_eq!(mats, ["usemtl exterior", "usemtl fracture"]);
    assert_eq!(*lines.last().unwrap(), "f 2/10 3/11 4/12");
    let ply = SequenceMesh::ply(topo).unwrap();
    let mut buf = Vec::new();
    ply.frame(&mut buf, "frame 0", &v);
    let end = buf.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert_eq!(buf.len() - end, 4 * 12 + 4 * 18);
    assert_eq!(buf[end + 48 + 17], 0); // first face: exterior
    assert_eq!(buf[buf.len() - 1], 1); // last face: fracture
}

#[test]
fn bad_topology_is_refused_with_the_fragment_and_face() {
    let (_, mut f, k, uv) = tet();
    f[2] = [0, 3, 9];
    let (off, foff) = ([0, 4], [0, 4]);
    let topo = Topology {
        offsets: &off,
        face_offsets: &foff,
        faces: &f,
        face_kind: &k,
    };
    let err = SequenceMesh::obj(topo, &uv, &["a".into()])
        .unwrap_err()
        .to_string();
    assert!(err.contains("fragment 0 face 2"), "{err}");
}

#[test]
fn frames_written_in_parallel_match_one_by_one() {
    let (v, f, k, _) = tet();
    let (off, foff) = ([0, 4], [0, 4]);
    let topo = Topology {
        offsets: &off,
        face_offsets: &foff,
        faces: &f,
        face_kind: &k,
    };
    let ply = SequenceMesh::ply(topo).unwrap();
    let dir = std::env::temp_dir().join(format!("fracref-export-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let jobs: Vec<FrameJob> = (0..6)
        .map(|j| FrameJob {
            file: format!("f{j}.ply"),
            header: format!("frame {j}"),
        })
        .collect();
    let shift = |j: usize| {
        v.iter()
            .map(|p| [p[0] + j as f32, p[1], p[2]])
            .collect::<Vec<_>>()
    };
    let sizes = write_frames(&ply, &dir, &jobs, |j, out| {
        out.copy_from_slice(&shift(j));
        Ok::<(), String>(())
    })
    .unwrap();
    for (j, job) in jobs.iter().enumerate() {
        let mut want = Vec::new();
        ply.frame(&mut want, &job.header, &shift(j));
        let got = std::fs::read(dir.join(&job.file)).unwrap();
        assert_eq!(got, want);
        assert_eq!(sizes[j], want.len() as u64);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn normals_turn_with_their_tet() {
    let rest = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    // Rotated 90° about z: (x, y, z) -> (-y, x, z).
    let rotated: Vec<[f64; 3]> = rest.iter().map(|p| [-p[1], p[0], p[2]]).collect();
    let quads = [[0i64, 1, 2, 3]];
    // With Dm = I the rest term is the normal itself.
    let m = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
    let mut out = [[0f32; 3]; 2];
    move_normals(
        &rotated,
        &quads,
        &[0, 0],
        &[0, 0],
        &m,
        &m,
        &[f64::INFINITY; 2],
        0.0,
        &mut out,
    )
    .unwrap();
    assert_eq!(out, [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    let err = move_normals(
        &rotated,
        &[[0, 1, 2, 7]],
        &[0, 0],
        &[0, 0],
        &m,
        &m,
        &[0.0; 2],
        0.0,
        &mut out,
    );
    assert!(err.is_err());
}
