//! Stage ⑤/⑥: binding and frame evaluation on procedural block fractures.

mod common;

use fracref_core::lowres::{extract_crack, Crack, ExtractOptions, LowresAnimation};
use fracref_core::mesh::vec3::{add, distance, sub, Vec3};
use fracref_core::rig::{
    barycentric, bind, tet_distance, triangle_distance, BindPoints, CrackFaces, Embedding, Rig,
    RigError,
};

const T0: f64 = 0.5;

/// Rotation by `a` about z then translation, applied about the centre `c`.
fn rigid(x: Vec3, c: Vec3, a: f64, shift: Vec3) -> Vec3 {
    let d = sub(x, c);
    let r = [
        a.cos() * d[0] - a.sin() * d[1],
        a.sin() * d[0] + a.cos() * d[1],
        d[2],
    ];
    add(add(c, r), shift)
}

fn motion(t: f64) -> (f64, Vec3) {
    let s = (t - T0).max(0.0);
    (0.8 * s, [0.7 * s, 0.2 * s, -0.3 * s])
}

const CENTRE: Vec3 = [1.5, 0.5, 0.5];

/// `two_pieces`' topology with the right piece (x > 1) moving rigidly (rotating and
/// translating) from t = 0.5; the left one stays.
fn rigid_pieces(frames: usize) -> LowresAnimation {
    let mut anim = common::two_pieces(frames);
    let n = anim.rest_positions.len();
    let mut right = vec![false; n];
    for t in &anim.tets {
        if common::centroid(&anim.rest_positions, *t)[0] > 1.0 {
            for &v in t {
                right[v as usize] = true;
            }
        }
    }
    for (k, &t) in anim.times.clone().iter().enumerate() {
        let (a, shift) = motion(t);
        for (i, &moves) in right.iter().enumerate() {
            let x = anim.rest_positions[i];
            anim.frames[k * n + i] = if moves { rigid(x, CENTRE, a, shift) } else { x };
        }
    }
    anim
}

struct Case {
    anim: LowresAnimation,
    crack: Crack,
    points: Vec<Vec3>,
    piece: Vec<u32>,
    crack_face: Vec<Option<u32>>,
}

impl Case {
    fn bind(&self) -> Result<Rig, RigError> {
        bind(
            Embedding {
                rest_positions: &self.anim.rest_positions,
                tets: &self.anim.tets,
                tet_piece: &self.crack.tet_piece,
            },
            CrackFaces::of(&self.crack),
            BindPoints {
                positions: &self.points,
                piece: &self.piece,
                crack_face: &self.crack_face,
            },
        )
    }

    fn frame(&self, k: usize) -> &[Vec3] {
        let n = self.anim.rest_positions.len();
        &self.anim.frames[k * n..(k + 1) * n]
    }

    fn piece_at(&self, x: f64) -> u32 {
        let t = (0..self.anim.tets.len())
            .find(|&t| {
                let c = common::centroid(&self.anim.rest_positions, self.anim.tets[t]);
                (c[0] > 1.0) == (x > 1.0)
            })
            .unwrap();
        self.crack.tet_piece[t]
    }
}

/// Points throughout the block and slightly outside it, with their piece by side of x = 1
/// (exterior vertices), plus points on the crack plane x = 1 once per side (crack vertices).
fn case(anim: LowresAnimation) -> Case {
    let crack = extract_crack(&anim, &ExtractOptions::default()).unwrap();
    let mut c = Case {
        anim,
        crack,
        points: vec![],
        piece: vec![],
        crack_face: vec![],
    };
    let (left, right) = (c.piece_at(0.0), c.piece_at(2.0));
    for i in 0..=12 {
        for j in 0..=5 {
            for k in 0..=5 {
                let x = [
                    -0.05 + 2.1 * i as f64 / 12.0,
                    -0.05 + 1.1 * j as f64 / 5.0,
                    -0.05 + 1.1 * k as f64 / 5.0,
                ];
                if (x[0] - 1.0).abs() < 1e-9 {
                    continue;
                }
                c.points.push(x);
                c.piece.push(if x[0] < 1.0 { left } else { right });
                c.crack_face.push(None);
            }
        }
    }
    // Exterior vertices a little across the crack plane, as a refined crack leaves them.
    for j in 0..=4 {
        for (x0, p) in [(1.03, left), (0.97, right)] {
            c.points.push([x0, 0.1 + 0.2 * j as f64, 0.45]);
            c.piece.push(p);
            c.crack_face.push(None);
        }
    }
    for j in 0..=7 {
        for k in 0..=7 {
            let x = [
                1.0,
                0.03 + 0.94 * j as f64 / 7.0,
                0.97 - 0.94 * k as f64 / 7.0,
            ];
            let f = (0..c.crack.faces.len() as u32)
                .min_by(|&a, &b| {
                    let d = |f: u32| {
                        let v = c.crack.faces[f as usize].map(|v| c.crack.vertices[v as usize]);
                        triangle_distance(x, v[0], v[1], v[2])
                    };
                    d(a).total_cmp(&d(b)).then(a.cmp(&b))
                })
                .unwrap();
            for p in [left, right] {
                c.points.push(x);
                c.piece.push(p);
                c.crack_face.push(Some(f));
            }
        }
    }
    c
}

#[test]
fn a_rigidly_moving_piece_moves_exactly_rigidly_after_the_switch() {
    let c = case(rigid_pieces(11));
    let rig = c.bind().unwrap();
    let right = c.piece_at(2.0);
    let mut checked = 0;
    for (k, &t) in c.anim.times.iter().enumerate() {
        let out = rig.evaluate(c.frame(k), t).unwrap();
        let (a, shift) = motion(t);
        for (i, &x) in out.iter().enumerate() {
            // A vertex that never switches follows a tet of its own piece from the start.
            let follows_own = t >= rig.switch_time[i] || rig.switch_time[i] == f64::INFINITY;
            if c.piece[i] == right && t >= T0 && follows_own {
                let want = rigid(c.points[i], CENTRE, a, shift);
                assert!(
                    distance(x, want) < 1e-12,
                    "vertex {i} at t = {t}: {x:?} vs {want:?}"
                );
                checked += 1;
            }
        }
    }
    assert!(
        checked > 1000,
        "only {checked} vertex-frames after the switch"
    );
}

#[test]
fn crack_copies_coincide_exactly_until_their_face_separates_then_open() {
    let c = case(common::three_pieces(21));
    let rig = c.bind().unwrap();
    let copies: Vec<(usize, usize)> = (0..c.points.len())
        .filter(|&i| c.crack_face[i].is_some() && i + 1 < c.points.len())
        .filter(|&i| c.points[i] == c.points[i + 1] && c.piece[i] != c.piece[i + 1])
        .map(|i| (i, i + 1))
        .collect();
    assert!(!copies.is_empty());
    let mut opened = 0;
    for (k, &t) in c.anim.times.iter().enumerate() {
        let out = rig.evaluate(c.frame(k), t).unwrap();
        for &(i, j) in &copies {
            let face = c.crack_face[i].unwrap() as usize;
            assert_eq!(
                rig.switch_time[i].min(rig.switch_time[j]),
                c.crack.face_times[face]
            );
            if t < c.crack.face_times[face] {
                assert_eq!(
                    out[i], out[j],
                    "copies {i}, {j} apart before t = {}",
                    c.crack.face_times[face]
                );
            } else if c.crack.face_pieces[face][0] != c.crack.face_pieces[face][1]
                && t > c.crack.face_times[face] + 0.1
            {
                assert!(
                    distance(out[i], out[j]) > 1e-3,
                    "copies {i}, {j} still together at t = {t}"
                );
                opened += 1;
            }
        }
    }
    assert!(opened > 0);
}

/// The whole block's motion: turning about z through `[1, 0.5, 0.5]` and drifting from t = 0.
fn body(x: Vec3, t: f64) -> Vec3 {
    rigid(x, [1.0, 0.5, 0.5], 0.9 * t, [0.4 * t, -0.3 * t, 0.25 * t])
}

#[test]
fn before_any_separation_every_vertex_follows_the_intact_moving_body() {
    // `rigid_pieces`, carried by the body motion: everything moves from t = 0, the right piece
    // parts from the left only from t = 0.5 (its faces separate at the frame after).
    let mut anim = rigid_pieces(11);
    let n = anim.rest_positions.len();
    for (k, &t) in anim.times.iter().enumerate() {
        for x in &mut anim.frames[k * n..(k + 1) * n] {
            *x = body(*x, t);
        }
    }
    let c = case(anim);
    let rig = c.bind().unwrap();
    let first = c
        .crack
        .face_times
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    assert!(
        first > T0,
        "the faces separate after the pieces start parting"
    );
    assert!(rig.switch_time.iter().all(|&s| s >= first));
    let copies: Vec<(usize, usize)> = (0..c.points.len() - 1)
        .filter(|&i| c.crack_face[i].is_some() && c.points[i] == c.points[i + 1])
        .map(|i| (i, i + 1))
        .collect();
    assert_eq!(copies.len(), 64, "one pair per crack point of `case`");
    let mut moving = 0;
    for (k, &t) in c.anim.times.iter().enumerate() {
        if t <= 0.0 || t >= first {
            continue;
        }
        let out = rig.evaluate(c.frame(k), t).unwrap();
        for (i, &x) in out.iter().enumerate() {
            let want = body(c.points[i], t);
            assert!(
                distance(x, want) < 1e-12,
                "vertex {i} at t = {t}: {x:?} vs the body's {want:?}"
            );
            assert!(
                distance(x, c.points[i]) > 0.02,
                "vertex {i} at rest at t = {t}"
            );
        }
        for &(i, j) in &copies {
            assert_eq!(
                distance(out[i], out[j]),
                0.0,
                "copies {i}, {j} apart at t = {t}"
            );
        }
        moving += 1;
    }
    assert_eq!(moving, 5, "the frames t = 0.1 .. 0.5");
}

#[test]
fn bound_tets_are_the_brute_force_closest_with_index_ties() {
    let c = case(common::three_pieces(3));
    let rig = c.bind().unwrap();
    let corners: Vec<[Vec3; 4]> = c
        .anim
        .tets
        .iter()
        .map(|t| t.map(|v| c.anim.rest_positions[v as usize]))
        .collect();
    let key = |t: usize, x: Vec3| tet_distance(corners[t], barycentric(corners[t], x).unwrap(), x);
    for (i, &x) in c.points.iter().enumerate() {
        let brute = (0..corners.len())
            .min_by(|&a, &b| key(a, x).total_cmp(&key(b, x)).then(a.cmp(&b)))
            .unwrap();
        assert_eq!(rig.before.tet[i] as usize, brute, "vertex {i}");
        let own = (0..corners.len())
            .filter(|&t| c.crack.tet_piece[t] == c.piece[i])
            .min_by(|&a, &b| key(a, x).total_cmp(&key(b, x)).then(a.cmp(&b)))
            .unwrap();
        let after = rig.after.tet[i] as usize;
        assert_eq!(key(after, x), key(own, x), "vertex {i}");
        if c.crack.tet_piece[brute] == c.piece[i] {
            assert_eq!(rig.switch_time[i], f64::INFINITY);
            assert_eq!(after, brute);
        } else {
            assert_eq!(after, own);
        }
    }
}

#[test]
fn binding_does_not_depend_on_the_thread_count() {
    let c = case(common::three_pieces(5));
    let many = c.bind().unwrap();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| c.bind().unwrap());
    assert_eq!(many, one);
    let frame = c.frame(4);
    let a = many.evaluate(frame, 1.0).unwrap();
    let b = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| one.evaluate(frame, 1.0).unwrap());
    assert_eq!(a, b);
}

#[test]
fn exterior_vertices_inside_another_piece_switch_at_the_crack_between_them() {
    let c = case(common::two_pieces(11));
    let rig = c.bind().unwrap();
    let t = c.crack.face_times[0];
    let mut foreign = 0;
    for i in 0..rig.len() {
        let q = c.crack.tet_piece[rig.before.tet[i] as usize];
        if c.crack_face[i].is_none() && q != c.piece[i] {
            assert_eq!(rig.switch_time[i], t);
            foreign += 1;
        } else if c.crack_face[i].is_none() {
            assert_eq!(rig.switch_time[i], f64::INFINITY);
        }
    }
    assert_eq!(foreign, 10, "the vertices placed across the crack plane");
}

#[test]
fn streaming_matches_frame_by_frame_evaluation() {
    let c = case(common::three_pieces(6));
    let rig = c.bind().unwrap();
    let mut seen = 0;
    rig.for_each_frame(&c.anim, |k, t, out| {
        assert_eq!(out, rig.evaluate(c.frame(k), t).unwrap().as_slice());
        seen += 1;
    })
    .unwrap();
    assert_eq!(seen, 6);
}

#[test]
fn bad_input_is_a_typed_error() {
    let mut c = case(common::two_pieces(3));
    let good = c.bind().unwrap();
    assert!(matches!(
        good.evaluate(&c.frame(0)[1..], 0.0),
        Err(RigError::Length { what: "frame", .. })
    ));
    c.piece[3] = 7;
    assert!(matches!(
        c.bind(),
        Err(RigError::EmptyPiece {
            vertex: 3,
            piece: 7,
            ..
        })
    ));
    c.piece[3] = 0;
    c.crack_face[5] = Some(10_000);
    assert!(matches!(
        c.bind(),
        Err(RigError::CrackFace { vertex: 5, .. })
    ));
    c.crack_face[5] = None;
    c.points[2][1] = f64::NAN;
    let err = c.bind().unwrap_err();
    assert_eq!(err, RigError::NonFinite { vertex: 2 });
    assert!(err.to_string().contains("vertex 2"));
    let mut bad = good.clone();
    bad.after.nodes[0][0] = 1_000_000;
    assert!(matches!(
        bad.validate(),
        Err(RigError::WeightNode { row: 0, .. })
    ));
    assert!(good.validate().is_ok());
}

#[test]
fn float32_evaluation_and_run_bounds_match_the_float64_result() {
    let c = case(common::three_pieces(4));
    let rig = c.bind().unwrap();
    let x64 = rig.evaluate(c.frame(3), 1.0).unwrap();
    let mut x32 = vec![[0f32; 3]; rig.len()];
    rig.evaluate_with(c.frame(3), 1.0, &mut x32, |x| x.map(|v| v as f32))
        .unwrap();
    assert!(x64.iter().zip(&x32).all(|(a, b)| a.map(|v| v as f32) == *b));
    let offsets = [0, 10, 10, rig.len()];
    let bounds = fracref_core::rig::run_bounds(&x32, &offsets);
    assert_eq!(bounds[1], [[0.0; 3]; 2]);
    for (r, w) in offsets.windows(2).enumerate().filter(|(_, w)| w[0] < w[1]) {
        for k in 0..3 {
            let col = x32[w[0]..w[1]].iter().map(|p| p[k]);
            assert_eq!(bounds[r][0][k], col.clone().fold(f32::INFINITY, f32::min));
            assert_eq!(bounds[r][1][k], col.fold(f32::NEG_INFINITY, f32::max));
        }
    }
}

#[test]
fn no_vertex_leaves_its_piece_before_its_switch_even_at_a_junction() {
    // Three pieces meeting along x = y = 1; the one holding the lowest tets (which win the
    // containing-tet ties on the junction) leaves first.
    let (rest, tets) = common::kuhn_block([4, 4, 2], 0.5);
    let (rest, tets, origin) = common::fracture(&rest, &tets, |a, b, _| {
        common::region3(a) != common::region3(b)
    });
    let anim = common::animate(rest, tets, Some(origin), 21, |c, t| {
        match common::region3(c) {
            0 => common::apart([-0.7, -0.7, 0.0], 0.25, t),
            1 => common::apart([0.0, 1.0, 0.0], 0.5, t),
            _ => common::apart([1.0, 0.0, 0.0], 0.75, t),
        }
    });
    let mut c = case(anim);
    // The junction line x = y = 1, where the three pieces meet: a copy per piece and per crack
    // face of that piece through the point (the one assembly would name is any of them).
    let pieces: Vec<u32> = (0..c.crack.piece_count as u32).collect();
    for z in [0.0, 0.3, 0.5, 1.0] {
        let x = [1.0, 1.0, z];
        for &p in &pieces {
            for f in 0..c.crack.faces.len() as u32 {
                let v = c.crack.faces[f as usize].map(|v| c.crack.vertices[v as usize]);
                if c.crack.face_pieces[f as usize].contains(&p)
                    && triangle_distance(x, v[0], v[1], v[2]) < 1e-12
                {
                    c.points.push(x);
                    c.piece.push(p);
                    c.crack_face.push(Some(f));
                }
            }
        }
    }
    let rig = c.bind().unwrap();
    let (before, after) = (rig.before.clone(), rig.after.clone());
    let only = |w: &fracref_core::rig::Weights| Rig {
        node_count: rig.node_count,
        before: w.clone(),
        after: w.clone(),
        switch_time: vec![f64::INFINITY; rig.len()],
    };
    let (b, a) = (only(&before), only(&after));
    for (k, &t) in c.anim.times.iter().enumerate() {
        let xb = b.evaluate(c.frame(k), t).unwrap();
        let xa = a.evaluate(c.frame(k), t).unwrap();
        for i in 0..rig.len() {
            if t < rig.switch_time[i] && rig.switch_time[i].is_finite() {
                assert!(
                    distance(xb[i], xa[i]) < 1e-12,
                    "vertex {i} at {:?} (piece {}) follows a tet that left its piece at t = {t} < {}",
                    c.points[i],
                    c.piece[i],
                    rig.switch_time[i]
                );
            }
        }
    }
}
