//! Stage ②: strength fields, the stress proxy and the narrow band, on procedural cases.

mod common;

use std::sync::Arc;

use common::*;
use fracref_core::field::stress::{default_width, mean_edge_length};
use fracref_core::field::*;
use fracref_core::lowres::{extract_crack, Crack, ExtractOptions};
use fracref_core::mesh::tri::closest_point_triangle;
use fracref_core::mesh::vec3::{distance, dot, sub, Vec3};

/// Deterministic pseudo-random points in the box [lo, hi] (a 64-bit LCG; no dependency).
fn points(n: usize, lo: Vec3, hi: Vec3, seed: u64) -> Vec<Vec3> {
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| [0, 1, 2].map(|a| lo[a] + (hi[a] - lo[a]) * next()))
        .collect()
}

/// Central finite differences of `f` at `x` with step `h`.
fn fd(f: &dyn Fn(Vec3) -> f64, x: Vec3, h: f64) -> Vec3 {
    [0, 1, 2].map(|a| {
        let (mut p, mut m) = (x, x);
        p[a] += h;
        m[a] -= h;
        (f(p) - f(m)) / (2.0 * h)
    })
}

/// Assert the gradient agrees with finite differences at every point; `what` names the field.
fn assert_gradient(what: &str, f: &dyn Fn(Vec3) -> (f64, Vec3), pts: &[Vec3], h: f64, tol: f64) {
    for x in pts {
        let (_, g) = f(*x);
        let n = fd(&|p| f(p).0, *x, h);
        let scale = 1.0 + g.iter().map(|v| v.abs()).fold(0.0, f64::max);
        for a in 0..3 {
            assert!(
                (g[a] - n[a]).abs() <= tol * scale,
                "{what} at {x:?}: gradient {g:?}, finite differences {n:?}"
            );
        }
    }
}

fn preset_field(name: &str, seed: u64) -> Arc<dyn StrengthField> {
    preset(
        name,
        &PresetParams {
            seed,
            ..Default::default()
        },
    )
    .expect("valid preset")
}

fn two_piece_crack() -> Crack {
    extract_crack(&two_pieces(11), &ExtractOptions::default()).expect("valid fixture")
}

/// A closed axis-aligned box as 12 outward triangles.
fn box_mesh(lo: Vec3, hi: Vec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let v: Vec<Vec3> = (0..8)
        .map(|i| {
            [
                if i & 1 == 0 { lo[0] } else { hi[0] },
                if i & 2 == 0 { lo[1] } else { hi[1] },
                if i & 4 == 0 { lo[2] } else { hi[2] },
            ]
        })
        .collect();
    let f = vec![
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    (v, f)
}

/// A closed UV sphere.
fn sphere(centre: Vec3, r: f64, n: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    use std::f64::consts::PI;
    let mut v = vec![[centre[0], centre[1], centre[2] + r]];
    for i in 1..n {
        let t = PI * i as f64 / n as f64;
        for j in 0..2 * n {
            let p = PI * j as f64 / n as f64;
            v.push([
                centre[0] + r * t.sin() * p.cos(),
                centre[1] + r * t.sin() * p.sin(),
                centre[2] + r * t.cos(),
            ]);
        }
    }
    v.push([centre[0], centre[1], centre[2] - r]);
    let ring = |i: usize, j: usize| (1 + (i - 1) * 2 * n + j % (2 * n)) as u32;
    let last = (v.len() - 1) as u32;
    let mut f = Vec::new();
    for j in 0..2 * n {
        f.push([0, ring(1, j), ring(1, j + 1)]);
        f.push([last, ring(n - 1, j + 1), ring(n - 1, j)]);
    }
    for i in 1..n - 1 {
        for j in 0..2 * n {
            f.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
            f.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
        }
    }
    (v, f)
}

#[test]
fn every_preset_has_exact_gradients_and_stays_in_range() {
    let pts = points(300, [-1.0, -1.0, -1.0], [1.0, 1.0, 1.0], 1);
    for name in PRESETS {
        let s = preset_field(name, 7);
        assert!(s.s_min() > 0.0, "{name}");
        for x in &pts {
            let (v, _) = s.eval(*x);
            assert!(
                v >= s.s_min() - 1e-12 && v <= 1.0 + 1e-12,
                "{name}: s = {v} at {x:?}"
            );
        }
        assert_gradient(name, &|x| s.eval(x), &pts, 1e-6, 1e-4);
    }
}

#[test]
fn presets_vary_except_uniform() {
    let pts = points(500, [0.0; 3], [1.0; 3], 2);
    for name in PRESETS {
        let s = preset_field(name, 3);
        let values: Vec<f64> = pts.iter().map(|&x| s.eval(x).0).collect();
        let spread = values.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - values.iter().cloned().fold(f64::INFINITY, f64::min);
        if name == "uniform" {
            assert_eq!(spread, 0.0);
        } else if name == "glass" {
            assert!(
                spread > 0.01 && spread <= 0.1 + 1e-12,
                "glass spread {spread}"
            );
        } else {
            assert!(spread > 0.3, "{name}: spread {spread} too small");
        }
    }
}

#[test]
fn same_seed_same_field_different_seed_different_field() {
    let pts = points(200, [-1.0; 3], [1.0; 3], 3);
    for name in ["rock", "clay", "wood", "marble", "glass"] {
        let (a, b, c) = (
            preset_field(name, 11),
            preset_field(name, 11),
            preset_field(name, 12),
        );
        let va: Vec<u64> = pts.iter().map(|&x| a.eval(x).0.to_bits()).collect();
        let vb: Vec<u64> = pts.iter().map(|&x| b.eval(x).0.to_bits()).collect();
        let vc: Vec<u64> = pts.iter().map(|&x| c.eval(x).0.to_bits()).collect();
        assert_eq!(va, vb, "{name}");
        assert_ne!(va, vc, "{name}");
    }
}

#[test]
fn bulk_sampling_is_identical_on_one_and_two_threads() {
    let crack = two_piece_crack();
    let direct = Arc::new(
        StressField::from_crack(preset_field("rock", 5), &crack, &StressOptions::default())
            .unwrap(),
    );
    let band = NarrowBand::build(
        direct.clone(),
        &BandOptions {
            voxel: Some(0.05),
            ..Default::default()
        },
    )
    .unwrap();
    let pts = points(20_000, [-0.5; 3], [2.5, 1.5, 1.5], 4);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let band = NarrowBand::build(
                direct.clone(),
                &BandOptions {
                    voxel: Some(0.05),
                    ..Default::default()
                },
            )
            .unwrap();
            let (psi, grad) = sample_many(&band, &pts);
            let bits: Vec<u64> = psi
                .iter()
                .chain(grad.iter().flatten())
                .map(|v| v.to_bits())
                .collect();
            bits
        })
    };
    let one = run(1);
    assert_eq!(one, run(2));
    let (psi, _) = sample_many(&band, &pts);
    assert_eq!(psi[0].to_bits(), one[0]);
}

#[test]
fn wood_is_anisotropic_along_its_axis() {
    for axis in [[0.0, 0.0, 1.0], [1.0, 1.0, 0.0]] {
        let s = preset(
            "wood",
            &PresetParams {
                axis: Some(axis),
                seed: 4,
                ..Default::default()
            },
        )
        .unwrap();
        let n = 1.0 / dot(axis, axis).sqrt();
        let a = axis.map(|c| c * n);
        // A direction across the axis.
        let across = if a[2].abs() > 0.5 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 0.0, 1.0]
        };
        let variance = |dir: Vec3| {
            let mut total = 0.0;
            for start in points(20, [0.2; 3], [0.6; 3], 9) {
                let v: Vec<f64> = (0..100)
                    .map(|i| {
                        let t = i as f64 * 0.004;
                        s.eval([0, 1, 2].map(|k| start[k] + t * dir[k])).0
                    })
                    .collect();
                let mean = v.iter().sum::<f64>() / v.len() as f64;
                total += v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
            }
            total
        };
        let (along, cross) = (variance(a), variance(across));
        assert!(
            cross > 5.0 * along,
            "axis {axis:?}: variance along {along}, across {cross}"
        );
        // The mean squared directional derivative: s changes far faster across the axis.
        let energy = |dir: Vec3| {
            points(2000, [-0.5; 3], [0.5; 3], 15)
                .iter()
                .map(|&x| dot(s.eval(x).1, dir).powi(2))
                .sum::<f64>()
        };
        let (along, cross) = (energy(a), energy(across));
        assert!(
            cross > 50.0 * along,
            "axis {axis:?}: ∂s² along {along}, across {cross}"
        );
    }
}

#[test]
fn unknown_preset_and_bad_parameters_are_clear_errors() {
    let e = preset("granite", &PresetParams::default()).err().unwrap();
    let msg = e.to_string();
    assert!(
        msg.contains("granite") && msg.contains("rock") && msg.contains("glass"),
        "{msg}"
    );
    for s_min in [0.0, -0.5, f64::NAN, 1.5] {
        let e = preset(
            "rock",
            &PresetParams {
                s_min: Some(s_min),
                ..Default::default()
            },
        )
        .err()
        .unwrap();
        assert!(e.to_string().contains("s_min"), "{e}");
    }
    let e = preset(
        "clay",
        &PresetParams {
            scale: Some(0.0),
            ..Default::default()
        },
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("scale"));
    let e = preset(
        "wood",
        &PresetParams {
            axis: Some([0.0; 3]),
            ..Default::default()
        },
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("axis"));
}

fn volume_options() -> VolumeOptions {
    VolumeOptions {
        origin: [-0.5, 0.0, 0.25],
        spacing: [0.25, 0.5, 0.2],
        value_range: [0.0, 10.0],
        s_min: 0.2,
        invert: false,
        outside: Outside::Clamp,
    }
}

fn volume_values(dims: [usize; 3]) -> Vec<f64> {
    let mut v = Vec::new();
    for i in 0..dims[0] {
        for j in 0..dims[1] {
            for k in 0..dims[2] {
                v.push(
                    5.0 + 4.0 * ((i as f64 * 0.9).sin() * (j as f64 * 0.7 + k as f64 * 0.3).cos()),
                );
            }
        }
    }
    v
}

#[test]
fn volume_interpolates_its_mapped_samples_with_exact_gradients() {
    let dims = [5, 4, 6];
    let raw = volume_values(dims);
    let opts = volume_options();
    let vol = Volume::new(&raw, dims, &opts).unwrap();
    // At the samples: the mapped values.
    for i in 0..dims[0] {
        for j in 0..dims[1] {
            for k in 0..dims[2] {
                let x = vol.grid().node(i, j, k);
                let expect = 0.2 + 0.8 * raw[(i * dims[1] + j) * dims[2] + k] / 10.0;
                assert!((vol.eval(x).0 - expect).abs() < 1e-12);
            }
        }
    }
    let hi = vol.grid().max_corner();
    let pts = points(300, opts.origin, hi, 5);
    assert_gradient("volume", &|x| vol.eval(x), &pts, 1e-7, 1e-5);
    // Outside: clamped to the nearest boundary value, or the constant.
    let outside = [hi[0] + 3.0, 0.3, 0.5];
    let edge = [hi[0], 0.3, 0.5];
    assert_eq!(vol.eval(outside).0, vol.eval(edge).0);
    assert_eq!(vol.eval(outside).1[0], 0.0);
    let constant = Volume::new(
        &raw,
        dims,
        &VolumeOptions {
            outside: Outside::Constant(1.0),
            ..opts
        },
    )
    .unwrap();
    assert_eq!(constant.eval(outside), (1.0, [0.0; 3]));
    // Inverted: high values weak.
    let inv = Volume::new(
        &raw,
        dims,
        &VolumeOptions {
            invert: true,
            ..opts
        },
    )
    .unwrap();
    let x = vol.grid().node(1, 1, 1);
    assert!((vol.eval(x).0 - 0.2 + inv.eval(x).0 - 1.0).abs() < 1e-12);
}

#[test]
fn bad_volumes_are_clear_errors() {
    let dims = [3, 3, 3];
    let mut raw = volume_values(dims);
    let opts = volume_options();
    assert!(Volume::new(&raw[..26], dims, &opts)
        .err()
        .unwrap()
        .to_string()
        .contains("27"));
    assert!(Volume::new(&raw[..9], [3, 3, 1], &opts)
        .err()
        .unwrap()
        .to_string()
        .contains("at least 2"));
    raw[13] = f64::NAN;
    let e = Volume::new(&raw, dims, &opts).err().unwrap();
    assert_eq!(
        e,
        FieldError::NotFinite {
            what: "volume",
            index: 13
        }
    );
    raw[13] = 1.0;
    for bad in [
        VolumeOptions { s_min: 0.0, ..opts },
        VolumeOptions {
            value_range: [1.0, 1.0],
            ..opts
        },
        VolumeOptions {
            spacing: [0.1, -0.1, 0.1],
            ..opts
        },
    ] {
        assert!(Volume::new(&raw, dims, &bad).is_err());
    }
}

#[test]
fn voxelized_mesh_is_weak_inside_and_strong_outside() {
    // A box whose faces lie exactly on grid rows (degenerate ray hits) and a sphere.
    let (bv, bf) = box_mesh([0.0, 0.0, 0.0], [1.0, 0.5, 0.75]);
    let (sv, sf) = sphere([0.3, -0.2, 0.1], 0.6, 12);
    for (name, v, f, centre) in [
        ("box", bv, bf, [0.5, 0.25, 0.375]),
        ("sphere", sv, sf, [0.3, -0.2, 0.1]),
    ] {
        let field = Voxelized::new(&v, &f, 0.1, 1.0, 0.1, Some(0.025)).unwrap();
        assert!((field.eval(centre).0 - 0.1).abs() < 1e-9, "{name} centre");
        assert_eq!(field.eval([5.0, 5.0, 5.0]).0, 1.0);
        // Every grid node's sign agrees with the exact inside test.
        let phi = field.signed_distance();
        let inside_exact = |x: Vec3| {
            if name == "box" {
                x[0] > 0.0 && x[0] < 1.0 && x[1] > 0.0 && x[1] < 0.5 && x[2] > 0.0 && x[2] < 0.75
            } else {
                distance(x, centre) < 0.6
            }
        };
        let mut checked = 0;
        for i in 0..phi.dims[0] {
            for j in 0..phi.dims[1] {
                for k in 0..phi.dims[2] {
                    let x = phi.node(i, j, k);
                    let value = phi.values[phi.index(i, j, k)];
                    // Skip nodes on or within a facet's sag of the surface.
                    if value.abs() < 0.03 {
                        continue;
                    }
                    assert_eq!(value < 0.0, inside_exact(x), "{name} node {x:?} φ={value}");
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000);
        let pts = points(300, [-0.4, -0.9, -0.6], [1.1, 0.6, 0.8], 6);
        assert_gradient(name, &|x| field.eval(x), &pts, 1e-7, 1e-5);
        // Strong inside instead.
        let strong = Voxelized::new(&v, &f, 1.0, 0.3, 0.1, None).unwrap();
        assert!((strong.eval(centre).0 - 1.0).abs() < 1e-9);
        assert!((strong.eval([5.0; 3]).0 - 0.3).abs() < 1e-12);
    }
    let (v, f) = box_mesh([0.0; 3], [1.0; 3]);
    assert!(Voxelized::new(&v, &f, 0.0, 1.0, 0.1, None).is_err());
    assert!(Voxelized::new(&v, &[], 0.1, 1.0, 0.1, None).is_err());
    assert!(Voxelized::new(&v, &[[0, 1, 9]], 0.1, 1.0, 0.1, None)
        .err()
        .unwrap()
        .to_string()
        .contains("vertex 9"));
}

#[test]
fn composition_combines_values_and_gradients() {
    let rock = preset_field("rock", 1);
    let clay = preset_field("clay", 2);
    let pts = points(200, [-1.0; 3], [1.0; 3], 7);
    let ops = [
        ComposeOp::Min,
        ComposeOp::Max,
        ComposeOp::Multiply,
        ComposeOp::Blend(vec![1.0, 3.0]),
    ];
    for op in ops {
        let c = Compose::new(vec![rock.clone(), clay.clone()], op.clone()).unwrap();
        for x in &pts {
            let (a, b) = (rock.eval(*x).0, clay.eval(*x).0);
            let expect = match op {
                ComposeOp::Min => a.min(b),
                ComposeOp::Max => a.max(b),
                ComposeOp::Multiply => a * b,
                ComposeOp::Blend(_) => 0.25 * a + 0.75 * b,
            };
            let v = c.eval(*x).0;
            assert!((v - expect).abs() < 1e-12);
            assert!(v >= c.s_min() - 1e-12 && v <= 1.0 + 1e-12);
        }
        assert_gradient(&format!("{op:?}"), &|x| c.eval(x), &pts, 1e-6, 1e-4);
    }
    assert!(Compose::new(vec![], ComposeOp::Min).is_err());
    assert!(Compose::new(vec![rock.clone()], ComposeOp::Blend(vec![1.0, 1.0])).is_err());
    assert!(Compose::new(vec![rock], ComposeOp::Blend(vec![0.0])).is_err());
}

#[test]
fn stress_proxy_is_the_exact_distance_to_the_crack() {
    let crack = two_piece_crack();
    let w = default_width(&crack.vertices, &crack.faces);
    // The crack is the plane x = 1 cut into right triangles of legs 0.5.
    let mean = mean_edge_length(&crack.vertices, &crack.faces);
    assert!(mean > 0.5 && mean < 0.5 * 2f64.sqrt());
    assert!((w - WIDTH_EDGES * mean).abs() < 1e-15);
    let strength = preset_field("clay", 3);
    let psi = StressField::from_crack(strength.clone(), &crack, &StressOptions::default()).unwrap();
    for x in points(300, [-1.0; 3], [3.0, 2.0, 2.0], 8) {
        let brute = crack
            .faces
            .iter()
            .map(|f| {
                let c = closest_point_triangle(
                    x,
                    crack.vertices[f[0] as usize],
                    crack.vertices[f[1] as usize],
                    crack.vertices[f[2] as usize],
                )
                .0;
                distance(x, c)
            })
            .fold(f64::INFINITY, f64::min);
        assert!((psi.distance(x) - brute).abs() < 1e-12);
        let s = strength.eval(x).0;
        let (v, _) = psi.sample(x);
        assert!((v - s * (1.0 + (brute / w).powi(2))).abs() < 1e-12);
        assert!(v >= s && v > 0.0);
    }
    // On the crack ψ = s.
    let on = [1.0, 0.3, 0.7];
    assert!((psi.sample(on).0 - strength.eval(on).0).abs() < 1e-15);
    let pts = points(300, [-0.5; 3], [2.5, 1.5, 1.5], 9);
    assert_gradient("ψ direct", &|x| psi.sample(x), &pts, 1e-6, 1e-4);
    // A crack without faces is an error that says what to do.
    let e = StressField::new(strength, &[], &[], &StressOptions::default())
        .err()
        .unwrap();
    assert!(e.to_string().contains("strength field alone"), "{e}");
}

#[test]
fn outside_the_exterior_surface_the_strength_is_one() {
    let crack = two_piece_crack();
    let (v, f) = box_mesh([0.25, 0.25, 0.25], [1.75, 0.75, 0.75]);
    let psi = StressField::from_crack(
        preset_field("rock", 2),
        &crack,
        &StressOptions {
            surface: Some((v, f)),
            surface_width: Some(0.1),
            surface_voxel: Some(0.02),
            ..Default::default()
        },
    )
    .unwrap();
    let plain = StressField::from_crack(preset_field("rock", 2), &crack, &StressOptions::default())
        .unwrap();
    for x in points(200, [0.3; 3], [1.7, 0.7, 0.7], 10) {
        assert_eq!(psi.strength(x), plain.strength(x), "inside E");
    }
    for x in points(200, [-1.0, 1.0, -1.0], [3.0, 2.0, 2.0], 11) {
        assert_eq!(psi.strength(x), 1.0, "outside E at {x:?}");
    }
    let pts = points(300, [0.0; 3], [2.0, 1.0, 1.0], 12);
    assert_gradient("ψ with E", &|x| psi.sample(x), &pts, 1e-7, 1e-4);
}

#[test]
fn narrow_band_gradient_is_that_of_its_interpolant() {
    let crack = two_piece_crack();
    let direct = Arc::new(
        StressField::from_crack(preset_field("marble", 1), &crack, &StressOptions::default())
            .unwrap(),
    );
    let voxel = 0.04;
    let band = NarrowBand::build(
        direct.clone(),
        &BandOptions {
            voxel: Some(voxel),
            radius: Some(0.3),
            ..Default::default()
        },
    )
    .unwrap();
    let pts: Vec<Vec3> = points(2000, [0.75, 0.0, 0.0], [1.25, 1.0, 1.0], 13)
        .into_iter()
        .filter(|&x| band.covers(x))
        .collect();
    assert!(pts.len() > 1900);
    // FD of the interpolant: a small step so both samples stay in one cell almost always.
    assert_gradient("band", &|x| band.sample(x), &pts, 1e-7 * voxel, 1e-5);
    // The interpolant converges to the exact field as the voxel shrinks.
    let error = |voxel: f64| {
        let band = NarrowBand::build(
            direct.clone(),
            &BandOptions {
                voxel: Some(voxel),
                radius: Some(0.3),
                ..Default::default()
            },
        )
        .unwrap();
        pts.iter()
            .map(|&x| (band.sample(x).0 - direct.sample(x).0).abs())
            .sum::<f64>()
    };
    let (coarse, fine) = (error(0.04), error(0.01));
    assert!(
        fine < 0.3 * coarse,
        "interpolation error {coarse} at 0.04, {fine} at 0.01"
    );
    // Every point within the radius is served by the band; far points fall back to direct.
    for x in points(2000, [-1.0; 3], [3.0, 2.0, 2.0], 14) {
        let d = direct.distance(x);
        if d <= 0.3 {
            assert!(band.covers(x), "{x:?} at distance {d} not in the band");
        }
        if !band.covers(x) {
            assert_eq!(band.sample(x), direct.sample(x));
        }
        assert!(band.sample(x).0 > 0.0);
    }
}

#[test]
fn narrow_band_matches_the_field_at_its_nodes_and_memory_follows_area() {
    let crack = two_piece_crack();
    let direct = Arc::new(
        StressField::from_crack(
            preset_field("uniform", 0),
            &crack,
            &StressOptions::default(),
        )
        .unwrap(),
    );
    let opts = BandOptions {
        voxel: Some(0.02),
        radius: Some(0.2),
        ..Default::default()
    };
    let band = NarrowBand::build(direct.clone(), &opts).unwrap();
    // Near the plane ψ = 1 + ((x − 1)/w)², whose trilinear interpolation error is at most
    // h²/(4w²) ≈ 1.8e-4 for h = 0.02.
    let node = [1.0 + 0.02, 0.5, 0.5];
    let (v, _) = band.sample(node);
    let exact = direct.sample(node).0;
    assert!((v - exact).abs() < 2e-4, "{v} vs {exact}");
    // Lazy: only the sampled point's block is filled; filling all holds the whole cover.
    assert_eq!(band.filled_count(), 1);
    assert!(band.memory_bytes() < 729 * 4 * band.block_count());
    band.fill_all();
    assert_eq!(band.filled_count(), band.block_count());
    assert!(band.memory_bytes() >= 729 * 4 * band.block_count());
    // Half the crack area (a slit of half the plane) → about half the blocks.
    let anim = slit(3);
    let half = extract_crack(&anim, &ExtractOptions::default()).unwrap();
    let half_direct = Arc::new(
        StressField::from_crack(
            preset_field("uniform", 0),
            &half,
            &StressOptions {
                width: Some(direct.width()),
                ..Default::default()
            },
        )
        .unwrap(),
    );
    let half_band = NarrowBand::build(half_direct, &opts).unwrap();
    let ratio = half_band.block_count() as f64 / band.block_count() as f64;
    assert!(
        ratio > 0.4 && ratio < 0.75,
        "blocks {} vs {}",
        half_band.block_count(),
        band.block_count()
    );
    assert!(band.memory_bytes() < 2 * 729 * 4 * band.block_count());
    let far = [1.0, 0.5, 0.5 + 5.0];
    assert!(!band.covers(far));
    let d = sub(far, [1.0, 0.5, 1.0]);
    assert!((band.sample(far).0 - (1.0 + dot(d, d) / direct.width().powi(2))).abs() < 1e-12);
    assert!(NarrowBand::build(
        direct,
        &BandOptions {
            voxel: Some(-1.0),
            radius: None,
            ..Default::default()
        }
    )
    .is_err());
}

/// The two-piece crack with the rock preset, for the lazy-band tests.
fn rock_direct() -> Arc<StressField> {
    Arc::new(
        StressField::from_crack(
            preset_field("rock", 7),
            &two_piece_crack(),
            &StressOptions::default(),
        )
        .unwrap(),
    )
}

fn band_with(direct: &Arc<StressField>, eager: bool) -> NarrowBand {
    NarrowBand::build(
        direct.clone(),
        &BandOptions {
            voxel: Some(0.04),
            radius: Some(0.2),
            eager,
        },
    )
    .unwrap()
}

#[test]
fn lazy_blocks_are_filled_once_with_the_values_of_an_eager_fill() {
    let direct = rock_direct();
    let lazy = band_with(&direct, false);
    let eager = band_with(&direct, true);
    assert_eq!(lazy.filled_count(), 0);
    assert_eq!(eager.filled_count(), eager.block_count());
    assert_eq!(lazy.block_count(), eager.block_count());
    let pts: Vec<Vec3> = points(5_000, [0.8, 0.0, 0.0], [1.2, 0.4, 0.4], 11)
        .into_iter()
        .filter(|&x| lazy.covers(x))
        .collect();
    assert!(pts.len() > 500);
    let first = sample_many(&lazy, &pts);
    let filled = lazy.filled_count();
    assert!(filled > 0 && filled < lazy.block_count(), "{filled} blocks");
    let ptrs: Vec<*const f32> = pts
        .iter()
        .map(|&x| lazy.filled_block(x).unwrap().1.as_ptr())
        .collect();
    // Sampling again fills nothing new and keeps every block where it was.
    let second = sample_many(&lazy, &pts);
    assert_eq!(first, second);
    assert_eq!(lazy.filled_count(), filled);
    for (x, p) in pts.iter().zip(&ptrs) {
        assert_eq!(lazy.filled_block(*x).unwrap().1.as_ptr(), *p);
    }
    // Same samples and same stored values as the eager band, and the stored values are the
    // direct ψ at the nodes (rounded to f32), bit for bit.
    assert_eq!(first, sample_many(&eager, &pts));
    for &x in pts.iter().step_by(97) {
        let (corner, values) = lazy.filled_block(x).unwrap();
        assert_eq!(values, eager.filled_block(x).unwrap().1);
        for (n, &v) in values.iter().enumerate().step_by(13) {
            let (i, j, k) = (n / 81, (n / 9) % 9, n % 9);
            let node = lazy.node(corner[0] + i, corner[1] + j, corner[2] + k);
            assert_eq!(v.to_bits(), (direct.sample(node).0 as f32).to_bits());
        }
    }
}

#[test]
fn lazy_band_is_identical_on_one_and_two_threads() {
    let direct = rock_direct();
    let pts = points(20_000, [-0.5; 3], [2.5, 1.5, 1.5], 12);
    let run = |threads: usize, eager: bool| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let band = band_with(&direct, eager);
            let (psi, grad) = sample_many(&band, &pts);
            let bits: Vec<u64> = psi
                .iter()
                .chain(grad.iter().flatten())
                .map(|v| v.to_bits())
                .collect();
            (bits, band.filled_count())
        })
    };
    let one = run(1, false);
    let two = run(2, false);
    assert_eq!(one, two);
    assert_eq!(one.0, run(2, true).0);
}

#[test]
fn default_voxel_follows_the_refinement_resolution() {
    let crack = two_piece_crack();
    let edge = mean_edge_length(&crack.vertices, &crack.faces);
    let direct = |name: &str, scale: f64| {
        let s = preset(
            name,
            &PresetParams {
                scale: Some(scale),
                ..Default::default()
            },
        )
        .unwrap();
        Arc::new(StressField::from_crack(s, &crack, &StressOptions::default()).unwrap())
    };
    let voxel = |d: &Arc<StressField>| {
        NarrowBand::build(d.clone(), &BandOptions::default())
            .unwrap()
            .voxel()
    };
    // No feature (uniform): a quarter of the stress width w = 1.5 ℓ.
    let uniform = direct("uniform", 1.0);
    assert!((voxel(&uniform) - 0.25 * uniform.width()).abs() < 1e-12);
    // Features far finer than the refinement resolves: the refinement's target edge ℓ / 8.
    let fine = direct("rock", 1e-3);
    assert!((voxel(&fine) - edge / 8.0).abs() < 1e-12);
    assert!(fine.mean_edge() == edge);
    // In between: half the smallest feature.
    let mid = direct("rock", 3.0);
    let half_feature = 0.5 * mid.strength_source().feature_size();
    assert!(
        half_feature > edge / 8.0 && half_feature < 0.25 * mid.width(),
        "edge {edge}, feature {half_feature}"
    );
    assert!((voxel(&mid) - half_feature).abs() < 1e-12);
    assert_eq!(voxel(&mid), band::default_voxel(&mid, mid.width()));
}

#[test]
fn tiled_signed_distance_grid_equals_per_node_bvh_queries() {
    let (v, f) = sphere([0.3, -0.2, 0.1], 0.7, 12);
    let (voxel, cutoff) = (0.045, 0.12);
    let grid =
        voxelized::signed_distance_grid("mesh", &v, &f, voxel, cutoff + voxel, cutoff).unwrap();
    let bvh = fracref_core::mesh::bvh::TriangleBvh::build(&v, &f);
    let mut near = 0;
    for i in 0..grid.dims[0] {
        for j in 0..grid.dims[1] {
            for k in 0..grid.dims[2] {
                let x = grid.node(i, j, k);
                let d = bvh
                    .closest_within(x, cutoff * cutoff)
                    .map_or(cutoff, |(d2, _, _)| d2.sqrt());
                near += usize::from(d < cutoff);
                assert_eq!(
                    grid.values[grid.index(i, j, k)].abs().to_bits(),
                    d.to_bits()
                );
            }
        }
    }
    assert!(near > 100, "{near} nodes within the cutoff");
}
