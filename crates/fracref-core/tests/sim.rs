//! The simulator and its lattice: mesh invariants, physics invariants, determinism.

use fracref_core::mesh::tet::{signed_volume, tet_shape, TetShape};
use fracref_core::mesh::tri::surface_problems;
use fracref_core::mesh::vec3::{add, norm, scale, sub, Vec3};
#[path = "common/shapes.rs"]
mod shapes;

use shapes::icosphere;

use fracref_core::sim::{
    lattice, simulate, tet_components, Body, Lattice, LatticeSize, Material, Scene, SimError,
    SimOptions, GRAVITY,
};

fn ball(tets: usize) -> (Vec<Vec3>, Vec<[u32; 3]>, Lattice) {
    let (v, f) = icosphere(3, 0.1, [0.0, 0.0, 0.0]);
    assert!(surface_problems(&v, &f).is_empty());
    let l = lattice(&v, &f, LatticeSize::Tets(tets)).unwrap();
    (v, f, l)
}

fn scene_of(l: &Lattice, lift: f64) -> Scene {
    let positions: Vec<Vec3> = l
        .vertices
        .iter()
        .map(|p| add(*p, [0.0, lift, 0.0]))
        .collect();
    Scene {
        rest: l.vertices.clone(),
        tets: l.tets.clone(),
        inside_fraction: l.inside_fraction.clone(),
        velocities: vec![[0.0; 3]; positions.len()],
        positions,
        gravity: [0.0, -9.81, 0.0],
        ..Default::default()
    }
}

fn barycentric_inside(p: [Vec3; 4], x: Vec3) -> bool {
    let v = signed_volume(p[0], p[1], p[2], p[3]);
    let tol = -1e-9 * v.abs();
    signed_volume(x, p[1], p[2], p[3]) >= tol
        && signed_volume(p[0], x, p[2], p[3]) >= tol
        && signed_volume(p[0], p[1], x, p[3]) >= tol
        && signed_volume(p[0], p[1], p[2], x) >= tol
}

#[test]
fn lattice_tets_are_valid_connected_and_enclose_the_surface() {
    let (v, _f, l) = ball(400);
    assert!(
        l.tets.len() > 200 && l.tets.len() < 800,
        "{} tets",
        l.tets.len()
    );
    for t in &l.tets {
        let p = t.map(|i| l.vertices[i as usize]);
        assert_eq!(tet_shape(p, *t), TetShape::Valid);
    }
    let (_, components) = tet_components(&l.tets, l.vertices.len());
    assert_eq!(components, 1);
    for x in &v {
        assert!(
            l.tets
                .iter()
                .any(|t| barycentric_inside(t.map(|i| l.vertices[i as usize]), *x)),
            "surface vertex {x:?} is outside every tet"
        );
    }
    // Every node is used, and the inside-weighted volume is the sphere's volume.
    let mut used = vec![false; l.vertices.len()];
    l.tets
        .iter()
        .flatten()
        .for_each(|&i| used[i as usize] = true);
    assert!(used.iter().all(|&u| u));
    let weighted: f64 = l
        .tets
        .iter()
        .zip(&l.inside_fraction)
        .map(|(t, fr)| {
            assert!((0.0..=1.0).contains(fr));
            let p = t.map(|i| l.vertices[i as usize]);
            signed_volume(p[0], p[1], p[2], p[3]) * fr
        })
        .sum();
    let exact = fracref_core::mesh::tri::signed_volume(&v, &_f);
    assert!(
        (weighted / exact - 1.0).abs() < 0.05,
        "{weighted} vs {exact}"
    );
}

#[test]
fn lattice_rejects_bad_sizes() {
    let (v, f) = icosphere(1, 1.0, [0.0; 3]);
    assert!(matches!(
        lattice(&v, &f, LatticeSize::Tets(3)),
        Err(SimError::TooFewTets { .. })
    ));
    assert!(matches!(
        lattice(&v, &f, LatticeSize::Cell(1e-4)),
        Err(SimError::TooManyTets { .. })
    ));
    assert!(matches!(
        lattice(&v, &f, LatticeSize::Cell(-1.0)),
        Err(SimError::BadParameter { .. })
    ));
}

fn quick(duration: f64) -> SimOptions {
    SimOptions {
        duration,
        fps: 30.0,
        substeps: 20,
        ..Default::default()
    }
}

fn unbreakable() -> Material {
    Material {
        strength: f64::INFINITY,
        ..Material::brittle()
    }
}

#[test]
fn free_fall_matches_half_g_t_squared() {
    let (_, _, l) = ball(200);
    let scene = scene_of(&l, 0.0);
    let opts = quick(0.3);
    let out = simulate(&scene, &unbreakable(), &opts, &mut |_, _| true).unwrap();
    assert!(out.animation.validate().is_empty());
    let n = out.animation.node_count();
    let dt = 1.0 / (opts.fps * opts.substeps as f64);
    for (k, &t) in out.animation.times.iter().enumerate() {
        let fr = out.animation.frame(k);
        let mean_drop: f64 = (0..n)
            .map(|i| scene.positions[i][1] - fr[i][1])
            .sum::<f64>()
            / n as f64;
        let expected = 0.5 * 9.81 * t * t;
        assert!(
            (mean_drop - expected).abs() <= 9.81 * t * dt + 1e-9,
            "t = {t}: fell {mean_drop}, expected {expected}"
        );
    }
    assert_eq!(out.separated_faces, 0);
}

fn node_masses(anim: &fracref_core::lowres::LowresAnimation, frac: &[f64]) -> Vec<f64> {
    let mut m = vec![0.0; anim.node_count()];
    for (t, tet) in anim.tets.iter().enumerate() {
        let p = tet.map(|i| anim.rest_positions[i as usize]);
        let w = signed_volume(p[0], p[1], p[2], p[3]) * frac[t].clamp(0.05, 1.0);
        for &i in tet {
            m[i as usize] += w / 4.0;
        }
    }
    m
}

#[test]
fn momentum_is_conserved_without_gravity_and_contact_even_while_breaking() {
    let (_, _, l) = ball(300);
    let mut scene = scene_of(&l, 0.0);
    scene.gravity = [0.0; 3];
    // Spin about y fast enough to tear the ball apart, and drift along x.
    scene.velocities = scene
        .positions
        .iter()
        .map(|p| add([0.5, 0.0, 0.0], scale([p[2], 0.0, -p[0]], 100.0)))
        .collect();
    // Closing slits afterwards moves nodes by up to a fraction of an edge, without regard to
    // their masses: this checks the solver's physics, so it keeps every slit.
    let keep_slits = SimOptions {
        heal_slits: 0.0,
        ..quick(0.2)
    };
    let out = simulate(&scene, &Material::brittle(), &keep_slits, &mut |_, _| true).unwrap();
    let anim = &out.animation;
    assert!(anim.validate().is_empty());
    assert!(out.pieces > 1, "the spin should break the ball");
    let m = node_masses(anim, &l.inside_fraction);
    let total: f64 = m.iter().sum();
    // The initial momentum, from the unsplit lattice's masses.
    let m0 = node_masses(
        &fracref_core::lowres::LowresAnimation {
            rest_positions: l.vertices.clone(),
            tets: l.tets.clone(),
            ..Default::default()
        },
        &l.inside_fraction,
    );
    let mut p0 = [0.0; 3];
    for (mi, vi) in m0.iter().zip(&scene.velocities) {
        p0 = add(p0, scale(*vi, *mi / total));
    }
    let com = |k: usize| -> Vec3 {
        let fr = anim.frame(k);
        let mut c = [0.0; 3];
        for i in 0..m.len() {
            c = add(c, scale(fr[i], m[i] / total));
        }
        c
    };
    let c0 = com(0);
    for k in 1..anim.frame_count() {
        let expected = add(c0, scale(p0, anim.times[k]));
        let err = norm(sub(com(k), expected));
        assert!(err < 1e-9, "frame {k}: centre of mass off by {err}");
    }
}

fn drop_scene(l: &Lattice) -> Scene {
    let mut scene = scene_of(l, 1.0);
    scene.ground = Some(-0.1 - 1e-3);
    scene
}

#[test]
fn infinite_strength_never_separates_and_low_strength_shatters() {
    let (_, _, l) = ball(300);
    let scene = drop_scene(&l);
    let whole = simulate(&scene, &unbreakable(), &quick(0.6), &mut |_, _| true).unwrap();
    assert!(whole.animation.validate().is_empty());
    assert_eq!(whole.separated_faces, 0);
    assert_eq!(whole.pieces, 1);
    assert_eq!(whole.animation.node_count(), l.vertices.len());
    let weak = Material {
        strength: 2.0e3,
        ..Material::brittle()
    };
    let broken = simulate(&scene, &weak, &quick(0.6), &mut |_, _| true).unwrap();
    assert!(broken.animation.validate().is_empty());
    assert!(broken.pieces >= 3, "only {} pieces", broken.pieces);
    let times = broken.animation.crack_times.as_ref().unwrap();
    // Nothing breaks before the ball reaches the ground (about 0.45 s after release).
    assert!(
        times.iter().all(|&t| t > 0.4),
        "{:?}",
        times.iter().cloned().fold(f64::INFINITY, f64::min)
    );
    // Pieces do not explode: nothing ends far from where a fall and a bounce could take it.
    let last = broken.animation.frame(broken.animation.frame_count() - 1);
    let extent = last
        .iter()
        .map(|p| norm(sub(*p, [0.0, -0.1, 0.0])))
        .fold(0.0, f64::max);
    assert!(extent < 2.0, "a node flew {extent} m away");
    for p in last {
        assert!(p[1] > -0.1 - 0.02, "a node sank into the ground: {p:?}");
    }
}

#[test]
fn same_seed_same_output_bit_for_bit_whatever_the_thread_count() {
    let (_, _, l) = ball(300);
    let scene = drop_scene(&l);
    let weak = Material {
        strength: 2.0e3,
        ..Material::brittle()
    };
    let run = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let opts = SimOptions { seed, ..quick(0.6) };
            simulate(&scene, &weak, &opts, &mut |_, _| true)
                .unwrap()
                .animation
        })
    };
    let a = run(1, 7);
    let b = run(2, 7);
    let (v, f) = icosphere(3, 0.1, [0.0, 0.0, 0.0]);
    let mesh = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| lattice(&v, &f, LatticeSize::Tets(300)).unwrap())
    };
    let (l1, l2) = (mesh(1), mesh(2));
    assert_eq!(l1.tets, l2.tets);
    assert_eq!(l1.vertices, l2.vertices);
    assert_eq!(l1.inside_fraction, l2.inside_fraction);
    assert!(!a.crack_tets.as_ref().unwrap().is_empty());
    assert_eq!(a.tets, b.tets);
    assert_eq!(a.crack_tets, b.crack_tets);
    let bits = |x: &[Vec3]| x.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.frames), bits(&b.frames));
    assert_eq!(
        a.crack_times
            .as_ref()
            .unwrap()
            .iter()
            .map(|t| t.to_bits())
            .collect::<Vec<_>>(),
        b.crack_times
            .as_ref()
            .unwrap()
            .iter()
            .map(|t| t.to_bits())
            .collect::<Vec<_>>()
    );
    let c = run(2, 8);
    assert_ne!(
        bits(&a.frames),
        bits(&c.frames),
        "the seed should change the cracks"
    );
}

#[test]
fn plastic_clay_keeps_its_squashed_shape_and_elastic_rebounds() {
    use fracref_core::lowres::LowresAnimation;
    use fracref_core::sim::Plate;
    let (_, _, l) = ball(300);
    let mut scene = scene_of(&l, 0.0);
    let (bottom, top) = scene
        .positions
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p[1]), b.max(p[1]))
        });
    scene.ground = Some(bottom);
    // Press for 0.3 s (by a fifth of the height), then take the plate away.
    scene.plates = vec![Plate {
        point: [0.0, top, 0.0],
        normal: [0.0, -1.0, 0.0],
        velocity: [0.0, -0.2, 0.0],
        release: 0.3,
    }];
    let height = |anim: &LowresAnimation, k: usize| {
        let fr = anim.frame(k);
        let (lo, hi) = fr
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p[1]), b.max(p[1]))
            });
        hi - lo
    };
    let volume = |anim: &LowresAnimation, k: usize| -> f64 {
        let fr = anim.frame(k);
        anim.tets
            .iter()
            .map(|t| {
                let p = t.map(|i| fr[i as usize]);
                signed_volume(p[0], p[1], p[2], p[3])
            })
            .sum()
    };
    let clay = Material {
        strength: f64::INFINITY,
        friction: 0.0,
        ..Material::clay()
    };
    let elastic = Material {
        yield_strain: f64::INFINITY,
        ..clay
    };
    let opts = quick(1.0);
    let plastic = simulate(&scene, &clay, &opts, &mut |_, _| true)
        .unwrap()
        .animation;
    let springy = simulate(&scene, &elastic, &opts, &mut |_, _| true)
        .unwrap()
        .animation;
    for anim in [&plastic, &springy] {
        assert!(anim.validate().is_empty());
        let last = anim.frame_count() - 1;
        // Volume is kept (stable Neo-Hookean, volume-preserving plastic flow).
        let (v0, v1) = (volume(anim, 0), volume(anim, last));
        assert!((v1 / v0 - 1.0).abs() < 0.1, "volume {v0} → {v1}");
    }
    let last = plastic.frame_count() - 1;
    let h0 = height(&plastic, 0);
    let hp = height(&plastic, last);
    let strain = |anim: &LowresAnimation| -> f64 {
        // Mean relative change of the tet edge lengths: zero for any rigid motion.
        let (fr, rest) = (anim.frame(anim.frame_count() - 1), &anim.rest_positions);
        let mut sum = 0.0;
        for t in &anim.tets {
            for (a, b) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
                let (i, j) = (t[a] as usize, t[b] as usize);
                sum += (norm(sub(fr[i], fr[j])) / norm(sub(rest[i], rest[j])) - 1.0).abs();
            }
        }
        sum / (6 * anim.tets.len()) as f64
    };
    let (sp, se) = (strain(&plastic), strain(&springy));
    assert!(
        hp < 0.9 * h0,
        "the plate should squash the ball: {hp} vs {h0}"
    );
    assert!(
        sp > 0.04,
        "clay should keep its squashed shape: mean edge strain {sp}"
    );
    assert!(
        se < 0.5 * sp,
        "elastic material should spring back: mean edge strain {se} vs {sp}"
    );
}

#[test]
fn bad_parameters_are_reported() {
    let (_, _, l) = ball(100);
    let mut scene = scene_of(&l, 0.0);
    let bad = Material {
        poisson: 0.5,
        ..Material::brittle()
    };
    assert!(matches!(
        simulate(&scene, &bad, &quick(0.1), &mut |_, _| true),
        Err(SimError::BadParameter {
            name: "poisson",
            ..
        })
    ));
    scene.spheres = vec![fracref_core::sim::Sphere {
        center: [1.0, 0.0, 0.0],
        velocity: [-1e4, 0.0, 0.0],
        radius: 0.05,
        release: f64::INFINITY,
    }];
    assert!(matches!(
        simulate(&scene, &Material::brittle(), &quick(0.1), &mut |_, _| true),
        Err(SimError::Unstable { .. })
    ));
    scene.spheres.clear();
    scene.face_strength = Some(vec![1.0; 3]);
    assert!(matches!(
        simulate(&scene, &Material::brittle(), &quick(0.1), &mut |_, _| true),
        Err(SimError::Length {
            name: "face_strength",
            ..
        })
    ));
    assert!(matches!(
        simulate(
            &scene_of(&l, 0.0),
            &Material::brittle(),
            &quick(0.1),
            &mut |_, _| false
        ),
        Err(SimError::Interrupted)
    ));
}

/// Volume fraction of every piece (tets joined through shared nodes) of the final topology.
fn piece_fractions(anim: &fracref_core::lowres::LowresAnimation) -> Vec<f64> {
    let n = anim.node_count();
    let mut sets = fracref_core::mesh::UnionFind::new(n);
    for t in &anim.tets {
        for &v in &t[1..] {
            sets.union(t[0], v);
        }
    }
    let mut vol = vec![0.0; n];
    let mut total = 0.0;
    for t in &anim.tets {
        let p = t.map(|i| anim.rest_positions[i as usize]);
        let v = signed_volume(p[0], p[1], p[2], p[3]).abs();
        let r = sets.find(t[0]) as usize;
        vol[r] += v;
        total += v;
    }
    vol.into_iter()
        .filter(|&v| v > 0.0)
        .map(|v| v / total)
        .collect()
}

#[test]
fn nothing_smaller_than_the_minimum_piece_breaks_off() {
    let (_, _, l) = ball(300);
    let scene = drop_scene(&l);
    let weak = Material {
        strength: 2.0e3,
        ..Material::brittle()
    };
    for min_piece in [0.01, 0.1] {
        let opts = SimOptions {
            min_piece,
            ..quick(0.6)
        };
        let out = simulate(&scene, &weak, &opts, &mut |_, _| true).unwrap();
        let fractions = piece_fractions(&out.animation);
        assert!(fractions.len() >= 2, "min_piece {min_piece}: did not break");
        let smallest = fractions.iter().cloned().fold(1.0, f64::min);
        assert!(
            smallest >= min_piece - 1e-12,
            "min_piece {min_piece}: a piece of {smallest}"
        );
    }
    let bad = SimOptions {
        min_piece: 0.5,
        ..quick(0.1)
    };
    assert!(matches!(
        simulate(&scene, &weak, &bad, &mut |_, _| true),
        Err(SimError::BadParameter {
            name: "min_piece",
            ..
        })
    ));
}

#[test]
fn plastic_flow_never_stretches_an_edge_past_the_limit() {
    let (_, _, l) = ball(300);
    let scene = scene_of(&l, 0.0);
    let mut squash = scene.clone();
    squash.ground = Some(-0.1 - 1e-3);
    squash.plates = vec![fracref_core::sim::Plate {
        point: [0.0, 0.1, 0.0],
        normal: [0.0, -1.0, 0.0],
        velocity: [0.0, -0.15, 0.0],
        release: 0.8,
    }];
    let clay = Material {
        strength: f64::INFINITY,
        max_stretch: 1.6,
        ..Material::clay()
    };
    let anim = simulate(&squash, &clay, &quick(1.0), &mut |_, _| true)
        .unwrap()
        .animation;
    let last = anim.frame(anim.frame_count() - 1);
    let mut worst: f64 = 0.0;
    for t in &anim.tets {
        for (a, b) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
            let rest = norm(sub(
                anim.rest_positions[t[a] as usize],
                anim.rest_positions[t[b] as usize],
            ));
            let now = norm(sub(last[t[a] as usize], last[t[b] as usize]));
            worst = worst.max(now / rest);
        }
    }
    // Plastic stretch ≤ 1.6 plus a small elastic part once the plate has lifted.
    assert!(worst < 1.6 * 1.15, "an edge stretched {worst} ×");
    // And it did flow: the ball stays flatter than it was.
    let height = |k: usize| {
        let fr = anim.frame(k);
        let ys = fr.iter().map(|p| p[1]);
        ys.clone().fold(f64::NEG_INFINITY, f64::max) - ys.fold(f64::INFINITY, f64::min)
    };
    assert!(height(anim.frame_count() - 1) < 0.85 * height(0));
}

/// For each crack face of `anim` (tet pairs of `crack_tets`): whether the two tets are in one
/// piece (a slit), and the largest distance between its twin node pairs over all frames, and
/// over the frames strictly before its separation time.
fn crack_face_openings(anim: &fracref_core::lowres::LowresAnimation) -> Vec<(bool, f64, f64)> {
    let (piece, _) = tet_components(&anim.tets, anim.node_count());
    let origin = anim.node_origin.as_ref().unwrap();
    let times = anim.crack_times.as_ref().unwrap();
    anim.crack_tets
        .as_ref()
        .unwrap()
        .iter()
        .zip(times)
        .map(|(&[a, b], &t)| {
            let (ta, tb) = (anim.tets[a as usize], anim.tets[b as usize]);
            let (mut all, mut before) = (0.0f64, 0.0f64);
            for &na in &ta {
                let Some(&nb) = tb
                    .iter()
                    .find(|&&m| origin[m as usize] == origin[na as usize])
                else {
                    continue;
                };
                for f in 0..anim.frame_count() {
                    let x = anim.frame(f);
                    let d = norm(sub(x[na as usize], x[nb as usize]));
                    all = all.max(d);
                    if anim.times[f] < t - 1e-9 {
                        before = before.max(d);
                    }
                }
            }
            (piece[a as usize] == piece[b as usize], all, before)
        })
        .collect()
}

#[test]
fn slits_that_never_opened_are_closed_and_nothing_else_changes() {
    let (_, _, l) = ball(400);
    let scene = drop_scene(&l);
    let weak = Material {
        strength: 3.0e3,
        ..Material::brittle()
    };
    let keep = SimOptions {
        heal_slits: 0.0,
        ..quick(0.6)
    };
    let raw = simulate(&scene, &weak, &keep, &mut |_, _| true).unwrap();
    let healed = simulate(&scene, &weak, &quick(0.6), &mut |_, _| true).unwrap();
    assert_eq!(raw.healed_faces, 0);
    // heal_slits = 0 keeps every face flagged by fracture: as many crack rows as faces whose
    // tets no longer share their nodes.
    assert_eq!(
        raw.separated_faces,
        raw.animation.crack_tets.as_ref().unwrap().len()
    );
    assert!(raw.animation.validate().is_empty());
    assert!(healed.animation.validate().is_empty());
    let edge = raw.animation.mean_edge_length();
    let tolerance = SimOptions::default().heal_slits * edge;
    let raw_faces = crack_face_openings(&raw.animation);
    let unopened = raw_faces
        .iter()
        .filter(|&&(slit, opened, _)| slit && opened <= tolerance)
        .count();
    assert!(unopened > 0, "the case must leave slits that never opened");
    assert!(healed.healed_faces >= unopened);
    // The pieces are the same; every crack face between two pieces, and every slit that
    // opened, is still there with its time; no slit that never opened is.
    assert_eq!(healed.pieces, raw.pieces);
    let pairs = |a: &fracref_core::lowres::LowresAnimation| -> Vec<([u32; 2], u64)> {
        a.crack_tets
            .as_ref()
            .unwrap()
            .iter()
            .zip(a.crack_times.as_ref().unwrap())
            .map(|(p, t)| (*p, t.to_bits()))
            .collect()
    };
    let (raw_pairs, healed_pairs) = (pairs(&raw.animation), pairs(&healed.animation));
    for (k, &(slit, opened, _)) in raw_faces.iter().enumerate() {
        let present = healed_pairs.contains(&raw_pairs[k]);
        assert_eq!(present, !slit || opened > tolerance, "crack face {k}");
    }
    assert_eq!(healed_pairs.len(), raw_pairs.len() - unopened);
    assert!(healed.animation.node_count() < raw.animation.node_count());
    // No gap opens earlier through the merge: before its time a face is open no more than it
    // was without healing.
    let early = |faces: &[(bool, f64, f64)], pairs: &[([u32; 2], u64)]| -> Vec<([u32; 2], f64)> {
        pairs.iter().zip(faces).map(|(p, f)| (p.0, f.2)).collect()
    };
    let raw_early = early(&raw_faces, &raw_pairs);
    for (pair, before) in early(&crack_face_openings(&healed.animation), &healed_pairs) {
        let was = raw_early.iter().find(|r| r.0 == pair).unwrap().1;
        assert!(
            before <= was + 1e-12,
            "{pair:?} open {before} before its time, was {was}"
        );
    }
    // Merged nodes move as their copies did, within the tolerance.
    let (last_raw, last_healed) = (
        raw.animation.frame(raw.animation.frame_count() - 1),
        healed.animation.frame(healed.animation.frame_count() - 1),
    );
    let centre = |x: &[Vec3]| {
        let s = x.iter().fold([0.0; 3], |s, p| add(s, *p));
        scale(s, 1.0 / x.len() as f64)
    };
    assert!(norm(sub(centre(last_raw), centre(last_healed))) < tolerance);
}

fn body_of(l: &Lattice, meters_per_unit: f64) -> Body {
    Body {
        rest: l.vertices.clone(),
        tets: l.tets.clone(),
        inside_fraction: l.inside_fraction.clone(),
        face_strength: None,
        meters_per_unit,
    }
}

fn column(points: &[Vec3], k: usize) -> (f64, f64, f64) {
    let c = points.iter().map(|p| p[k]);
    let n = points.len() as f64;
    (
        c.clone().fold(f64::INFINITY, f64::min),
        c.clone().fold(f64::NEG_INFINITY, f64::max),
        c.sum::<f64>() / n,
    )
}

#[test]
fn scenario_scenes_place_the_body_and_its_surroundings_as_documented() {
    let (_, _, l) = ball(300);
    let s = 2.0; // the ball is 0.2 units across: 0.4 m
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
    let drop = Scene::drop(body_of(&l, s), 0.5, 30.0);
    assert!(drop
        .rest
        .iter()
        .zip(&l.vertices)
        .all(|(r, v)| *r == scale(*v, s)));
    assert_eq!((drop.ground, drop.gravity), (Some(0.0), GRAVITY));
    let (low, _, _) = column(&drop.positions, 1);
    assert!(close(low, 0.5) && close(column(&drop.positions, 0).2, 0.0));
    assert!(close(column(&drop.positions, 2).2, 0.0));
    simulate(&drop, &Material::brittle(), &quick(0.05), &mut |_, _| true).unwrap();

    // The projectile reaches the body's far side at the impact time, level with its middle.
    let smash = Scene::smash(body_of(&l, s), 8.0, None, 0.1);
    let ball_x = column(&smash.positions, 0);
    let sphere = smash.spheres[0];
    let box_diag = norm(sub(
        [0, 1, 2].map(|k| column(&smash.rest, k).1),
        [0, 1, 2].map(|k| column(&smash.rest, k).0),
    ));
    assert!(close(sphere.radius, 0.3 * box_diag));
    assert!(close(sphere.center[0] - sphere.radius - 0.8, ball_x.1));
    assert!(sphere.release > 0.1 && close(sphere.velocity[0], -8.0));

    let tear = Scene::tear(body_of(&l, s), 0.5, 0.2).unwrap();
    let (lo, hi, _) = column(&tear.positions, 0);
    let [first, last] = [&tear.prescribed[0], &tear.prescribed[1]];
    assert_eq!(
        (first.velocity, last.velocity),
        ([-0.5, 0.0, 0.0], [0.5, 0.0, 0.0])
    );
    assert!(first
        .nodes
        .iter()
        .all(|&v| tear.positions[v as usize][0] <= lo + 0.2 * (hi - lo)));
    assert!(last
        .nodes
        .iter()
        .all(|&v| tear.positions[v as usize][0] >= hi - 0.2 * (hi - lo)));
    assert!(!first.nodes.is_empty() && !last.nodes.is_empty());
    assert!(close(column(&tear.positions, 1).0, 0.5 * box_diag));

    let bend = Scene::bend(body_of(&l, s), 0.3, 0.15, 3.0, 2.0).unwrap();
    let grain = bend.face_strength.as_ref().unwrap();
    assert!(grain
        .iter()
        .all(|&g| (1.0 / 3.0 - 1e-12..=1.0 + 1e-12).contains(&g)));
    assert!(grain.iter().any(|&g| g < 0.34) && grain.iter().any(|&g| g > 0.5));
    assert_eq!(bend.prescribed[0].velocity, [0.0; 3]);
    assert_eq!(bend.prescribed[1].velocity, [0.0, -0.3, 0.0]);
    let pushed = column(
        &bend.prescribed[1]
            .nodes
            .iter()
            .map(|&v| bend.positions[v as usize])
            .collect::<Vec<_>>(),
        1,
    );
    assert!(
        pushed.0 - 0.3 * 2.0 > 0.0,
        "the pushed end reaches the ground"
    );

    let squash = Scene::squash(body_of(&l, s), None, 0.6, None, 2.0);
    let (_, top, _) = column(&squash.positions, 1);
    let plate = squash.plates[0];
    assert_eq!(
        (plate.point[1], plate.normal, plate.release),
        (top, [0.0, -1.0, 0.0], 1.4)
    );
    assert!(close(plate.velocity[1], -0.6 * top / 1.4));
}

#[test]
fn scenario_parameters_out_of_range_are_reported() {
    let (_, _, l) = ball(300);
    let name = |r: Result<Scene, SimError>| match r {
        Err(SimError::BadParameter { name, .. }) => name,
        other => panic!("{other:?}"),
    };
    assert_eq!(name(Scene::tear(body_of(&l, 1.0), 0.5, 0.5)), "grip");
    assert_eq!(
        name(Scene::bend(body_of(&l, 1.0), 0.3, 0.0, 3.0, 1.0)),
        "grip"
    );
    assert_eq!(
        name(Scene::bend(body_of(&l, 1.0), 0.3, 0.1, 0.5, 1.0)),
        "grain"
    );
    let short = Body {
        face_strength: Some(vec![1.0; 3]),
        ..body_of(&l, 1.0)
    };
    assert!(matches!(
        Scene::bend(short, 0.3, 0.1, 3.0, 1.0),
        Err(SimError::Length {
            name: "face_strength",
            ..
        })
    ));
}

#[test]
fn a_hard_landing_flattens_or_inverts_no_tet() {
    // A soft ball dropped from 2 m onto the ground: the bottom layer took the impact and was
    // squeezed flat against the ground (zero or negative volume) before the volume limit.
    let (_, _, l) = ball(300);
    let mut scene = scene_of(&l, 2.0);
    scene.ground = Some(-0.1);
    let jello = Material {
        strength: f64::INFINITY,
        ..Material::jello()
    };
    let anim = simulate(&scene, &jello, &quick(1.0), &mut |_, _| true)
        .unwrap()
        .animation;
    let mut smallest = f64::INFINITY;
    for k in 0..anim.frame_count() {
        let x = anim.frame(k);
        for t in &anim.tets {
            let p = t.map(|v| x[v as usize]);
            let r = t.map(|v| anim.rest_positions[v as usize]);
            let ratio =
                signed_volume(p[0], p[1], p[2], p[3]) / signed_volume(r[0], r[1], r[2], r[3]);
            smallest = smallest.min(ratio);
        }
    }
    assert!(smallest > 0.25, "a tet kept {smallest} of its volume");
}
