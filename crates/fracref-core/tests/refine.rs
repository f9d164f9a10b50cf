//! Stage ③: crack refinement, on procedural fixtures with analytic fields defined here (so the
//! tests do not depend on the field presets).

mod common;

use common::*;
use fracref_core::field::{SeparationField, Uniform};
use fracref_core::lowres::{extract_crack, Crack, ExtractOptions, LowresAnimation};
use fracref_core::mesh::tri::{self_intersections, self_intersections_all};
use fracref_core::mesh::vec3::{add, distance, dot, norm, scale, sub, Vec3};
use fracref_core::refine::constraints::closest_point_triangle;
use fracref_core::refine::{
    flow, refine_crack, remesh, Network, RefineError, RefineOptions, RefinedCrack, Refinement,
    Surface, VertexKind,
};

fn extract(anim: &LowresAnimation) -> Crack {
    extract_crack(anim, &ExtractOptions::default()).expect("valid fixture")
}

/// A rock-like separation field: strength with a weak layer at x = `x0` modulated by a cellular
/// sine pattern, times the stress proxy (1 + (d/w)²) with d the distance to the low-res crack
/// (brute force).
struct Rock {
    x0: f64,
    w: f64,
    crack: Vec<[Vec3; 3]>,
}

impl Rock {
    fn new(crack: &Crack, x0: f64) -> Rock {
        Rock {
            x0,
            w: 0.75,
            crack: crack
                .faces
                .iter()
                .map(|f| f.map(|v| crack.vertices[v as usize]))
                .collect(),
        }
    }

    /// s and ∇s.
    fn s(&self, x: Vec3) -> (f64, Vec3) {
        let sig2 = 0.01;
        let g = (-(x[0] - self.x0).powi(2) / sig2).exp();
        let h = 0.75 + 0.25 * (5.0 * x[1]).sin() * (5.0 * x[2]).sin();
        let s = 1.0 - 0.8 * g * h;
        let ds = [
            -0.8 * h * g * (-2.0 * (x[0] - self.x0) / sig2),
            -0.8 * g * 0.25 * 5.0 * (5.0 * x[1]).cos() * (5.0 * x[2]).sin(),
            -0.8 * g * 0.25 * 5.0 * (5.0 * x[1]).sin() * (5.0 * x[2]).cos(),
        ];
        (s, ds)
    }

    /// The closest point of the low-res crack.
    fn closest(&self, x: Vec3) -> Vec3 {
        let mut best = (f64::INFINITY, x);
        for t in &self.crack {
            let (q, _) = closest_point_triangle(x, t[0], t[1], t[2]);
            let d = distance(q, x);
            if d < best.0 {
                best = (d, q);
            }
        }
        best.1
    }

    fn distance(&self, x: Vec3) -> f64 {
        distance(self.closest(x), x)
    }
}

impl SeparationField for Rock {
    fn sample(&self, x: Vec3) -> (f64, Vec3) {
        let (s, ds) = self.s(x);
        let r = sub(x, self.closest(x));
        let w2 = self.w * self.w;
        let p = 1.0 + dot(r, r) / w2;
        (s * p, add(scale(ds, p), scale(r, 2.0 * s / w2)))
    }

    fn strength(&self, x: Vec3) -> f64 {
        self.s(x).0
    }
}

fn options() -> RefineOptions {
    RefineOptions {
        iterations: 3,
        flow_steps: 6,
        vertex_budget: 400,
        check_invariants: true,
        ..Default::default()
    }
}

fn run(anim: &LowresAnimation, field: &dyn SeparationField, o: &RefineOptions) -> Refinement {
    let crack = extract(anim);
    refine_crack(&crack, anim, field, None, o).expect("refinement succeeds")
}

fn area_weighted_strength(c: &RefinedCrack, field: &dyn SeparationField) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for f in &c.faces {
        let p = f.map(|v| c.vertices[v as usize]);
        let a = 0.5 * norm(fracref_core::mesh::vec3::triangle_normal2(p[0], p[1], p[2]));
        let m = scale(add(add(p[0], p[1]), p[2]), 1.0 / 3.0);
        num += a * field.strength(m);
        den += a;
    }
    num / den
}

fn edges(c: &RefinedCrack) -> Vec<[u32; 2]> {
    let mut e: Vec<[u32; 2]> = c
        .faces
        .iter()
        .flat_map(|f| (0..3).map(move |i| [f[i].min(f[(i + 1) % 3]), f[i].max(f[(i + 1) % 3])]))
        .collect();
    e.sort_unstable();
    e.dedup();
    e
}

#[test]
fn gradient_matches_finite_differences() {
    let anim = two_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    // Perturb the planar crack so every term of the gradient is exercised.
    let x: Vec<Vec3> = crack
        .vertices
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let t = i as f64;
            add(
                *p,
                [
                    0.05 * (1.3 * t).sin(),
                    0.03 * (0.7 * t).cos(),
                    0.04 * (2.1 * t).sin(),
                ],
            )
        })
        .collect();
    let g = flow::gradient_of(&field, &x, &crack.faces);
    let h = 1e-6;
    for v in 0..x.len() {
        for k in 0..3 {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[v][k] += h;
            xm[v][k] -= h;
            let fd = (flow::energy_of(&field, &xp, &crack.faces)
                - flow::energy_of(&field, &xm, &crack.faces))
                / (2.0 * h);
            assert!(
                (fd - g[v][k]).abs() <= 1e-6 * (1.0 + fd.abs()),
                "vertex {v} axis {k}: analytic {} vs finite difference {fd}",
                g[v][k]
            );
        }
    }
}

#[test]
fn energy_decreases_at_every_accepted_step_also_at_the_finest_resolution() {
    let anim = two_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let r = run(&anim, &field, &options());
    assert_eq!(r.stats.energies.len(), 3);
    for (phase, e) in r.stats.energies.iter().enumerate() {
        for w in e.windows(2) {
            assert!(
                w[1] < w[0],
                "phase {phase}: energy rose {} -> {}",
                w[0],
                w[1]
            );
        }
    }
    // The last phase runs on the finest mesh and still takes steps.
    let last = r.stats.energies.last().unwrap();
    assert!(
        last.len() >= 3,
        "the flow stalled on the refined mesh: {last:?}"
    );
    assert!(r.stats.vertices_out > 3 * r.stats.vertices_in);
}

#[test]
fn refined_crack_is_intersection_free() {
    let anim = three_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let r = run(&anim, &field, &options());
    let all = self_intersections_all(&r.crack.vertices, &r.crack.faces);
    assert!(all.is_empty(), "intersecting faces {all:?}");
    assert_eq!(self_intersections(&r.crack.vertices, &r.crack.faces), all);
}

#[test]
fn bvh_checker_agrees_with_all_pairs_on_a_tangled_soup() {
    // A deterministic soup of small random triangles in a box: many intersect.
    let mut s = 12345u64;
    let mut rnd = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for t in 0..300u32 {
        let c = [rnd(), rnd(), rnd()];
        for _ in 0..3 {
            vertices.push(add(
                c,
                [0.2 * rnd() - 0.1, 0.2 * rnd() - 0.1, 0.2 * rnd() - 0.1],
            ));
        }
        faces.push([3 * t, 3 * t + 1, 3 * t + 2]);
    }
    let all = self_intersections_all(&vertices, &faces);
    assert!(!all.is_empty());
    let mut all_sorted = all.clone();
    all_sorted.sort_unstable();
    assert_eq!(self_intersections(&vertices, &faces), all_sorted);
}

#[test]
fn cage_boundary_vertices_lie_on_the_cage() {
    let anim = three_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let r = run(&anim, &field, &options());
    let cage = Surface::cage(&anim);
    let tol = 1e-9 * cage.diagonal();
    let mut count = 0;
    for (v, &k) in r.crack.vertex_kind.iter().enumerate() {
        if k == VertexKind::Boundary {
            let (_, d2) = cage.closest(r.crack.vertices[v]).unwrap();
            assert!(
                d2.sqrt() <= tol,
                "boundary vertex {v} is {} off the cage",
                d2.sqrt()
            );
            count += 1;
        }
    }
    assert!(count > 20, "only {count} boundary vertices");
}

#[test]
fn planar_crack_in_a_uniform_field_stays_planar() {
    let anim = two_pieces(3);
    let o = RefineOptions {
        target_edge: 0.05,
        ..options()
    };
    let r = run(&anim, &Uniform { strength: 0.5 }, &o);
    assert!(r.stats.splits > 0, "the test should refine");
    for (v, p) in r.crack.vertices.iter().enumerate() {
        assert!(
            (p[0] - 1.0).abs() <= 1e-12,
            "vertex {v} left the plane: {p:?}"
        );
    }
    // No insertion: a uniform field is resolved exactly by any mesh.
    assert_eq!(r.stats.insertions, 0);
}

#[test]
fn rock_field_pulls_the_crack_into_weak_material_within_the_stress_band() {
    let anim = two_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let before = area_weighted_strength(&RefinedCrack::from_crack(&crack), &field);
    let r = run(&anim, &field, &options());
    let after = area_weighted_strength(&r.crack, &field);
    assert!(after < before - 0.2, "mean strength {before} -> {after}");
    for (v, p) in r.crack.vertices.iter().enumerate() {
        let d = field.distance(*p);
        assert!(
            d <= field.w,
            "vertex {v} is {d} from the low-res crack (band {})",
            field.w
        );
    }
    assert!(r.stats.insertions > 0);
}

fn piece_pairs(faces: &[[u32; 2]]) -> Vec<[u32; 2]> {
    let mut p = faces.to_vec();
    p.sort_unstable();
    p.dedup();
    p
}

#[test]
fn junctions_survive_refinement() {
    let anim = three_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let r = run(&anim, &field, &options());
    assert_eq!(
        piece_pairs(&r.crack.face_pieces),
        piece_pairs(&crack.face_pieces)
    );
    let junctions = r
        .crack
        .vertex_kind
        .iter()
        .filter(|&&k| k == VertexKind::Junction)
        .count();
    assert!(junctions > 3, "{junctions} junction vertices");
    // Every junction vertex still has faces of all three sheets around it.
    for (v, &k) in r.crack.vertex_kind.iter().enumerate() {
        if k != VertexKind::Junction {
            continue;
        }
        let around: Vec<[u32; 2]> = r
            .crack
            .faces
            .iter()
            .zip(&r.crack.face_pieces)
            .filter(|(f, _)| f.contains(&(v as u32)))
            .map(|(_, p)| *p)
            .collect();
        assert_eq!(piece_pairs(&around).len(), 3, "junction vertex {v}");
    }
}

#[test]
fn slits_survive_refinement_with_fixed_tips() {
    let anim = slit(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let r = run(&anim, &field, &options());
    assert_eq!(piece_pairs(&r.crack.face_pieces), vec![[0, 0]]);
    let tips: Vec<usize> = (0..r.crack.vertices.len())
        .filter(|&v| r.crack.vertex_kind[v] == VertexKind::Tip)
        .collect();
    assert!(tips.len() > 1);
    for v in tips {
        // Tips are fixed: the original ones stay, inserted ones lie on the tip line y = 0.5.
        let p = r.crack.vertices[v];
        assert_eq!((p[0], p[1]), (1.0, 0.5), "tip vertex {v} moved: {p:?}");
    }
}

#[test]
fn minimum_edge_length_and_vertex_budget_are_respected() {
    let anim = three_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let target = 0.06;
    let o = RefineOptions {
        target_edge: target,
        flow_steps: 0,
        travel_sweeps: 0,
        vertex_budget: 100_000,
        ..options()
    };
    let r = run(&anim, &field, &o);
    let nv0 = crack.vertices.len() as u32;
    for [a, b] in edges(&r.crack) {
        if a >= nv0 || b >= nv0 {
            let l = distance(r.crack.vertices[a as usize], r.crack.vertices[b as usize]);
            assert!(
                l >= target * (1.0 - 1e-12),
                "edge {a}-{b} of length {l} < {target}"
            );
        }
    }
    assert!(r.stats.vertices_out > 100);
    let small = RefineOptions {
        vertex_budget: 90,
        ..o
    };
    let r = run(&anim, &field, &small);
    assert!(
        r.crack.vertices.len() <= 90,
        "{} vertices",
        r.crack.vertices.len()
    );
    assert!(
        r.crack.vertices.len() >= 80,
        "budget unused: {}",
        r.crack.vertices.len()
    );
}

#[test]
fn long_edges_are_split_down_to_the_maximum() {
    let anim = three_pieces(3);
    let o = RefineOptions {
        target_edge: 0.05,
        max_edge: 0.15,
        flow_steps: 0,
        travel_sweeps: 0,
        vertex_budget: 100_000,
        ..options()
    };
    let r = run(&anim, &Uniform { strength: 1.0 }, &o);
    for [a, b] in edges(&r.crack) {
        let l = distance(r.crack.vertices[a as usize], r.crack.vertices[b as usize]);
        assert!(l <= 0.15 + 1e-12, "edge {a}-{b} of length {l}");
    }
}

#[test]
fn same_seed_same_mesh_bit_for_bit_on_one_or_two_threads() {
    let anim = three_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let o = RefineOptions {
        check_invariants: false,
        ..options()
    };
    let on = |k: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(k)
            .build()
            .unwrap()
            .install(|| refine_crack(&crack, &anim, &field, None, &o).unwrap().crack)
    };
    let (a, b) = (on(1), on(2));
    let bits = |c: &RefinedCrack| {
        c.vertices
            .iter()
            .flatten()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(a.faces, b.faces);
    assert_eq!(a.vertex_source_face, b.vertex_source_face);
    let other = refine_crack(&crack, &anim, &field, None, &RefineOptions { seed: 7, ..o }).unwrap();
    assert_ne!(bits(&other.crack), bits(&a), "the seed has no effect");
}

#[test]
fn correspondence_and_time_are_inherited() {
    let anim = three_pieces(5);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let r = run(&anim, &field, &options());
    for (k, &s) in r.crack.face_source.iter().enumerate() {
        assert_eq!(r.crack.face_times[k], crack.face_times[s as usize]);
        assert_eq!(r.crack.face_pieces[k], crack.face_pieces[s as usize]);
    }
    // The correspondence of every vertex is a point of the low-res crack near it.
    for (v, p) in r.crack.vertices.iter().enumerate() {
        let f = crack.faces[r.crack.vertex_source_face[v] as usize];
        let w = r.crack.vertex_source_bary[v];
        let mut q = [0.0; 3];
        for i in 0..3 {
            q = add(q, scale(crack.vertices[f[i] as usize], w[i]));
        }
        assert!(
            distance(q, *p) <= 0.75,
            "vertex {v} corresponds to a far point"
        );
    }
}

#[test]
fn exterior_surface_keeps_the_outside_coarse() {
    let anim = two_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    // E: a box covering the bottom of the block (z < 0.3); fine up to 2 × max_edge above it.
    let (v, f) = box_surface([-0.1, -0.1, -0.1], [2.1, 1.1, 0.3]);
    let e = Surface::new(&v, &f);
    assert!(e.contains([1.0, 0.5, 0.2]) && !e.contains([1.0, 0.5, 0.8]));
    let o = RefineOptions {
        target_edge: 0.03,
        vertex_budget: 3000,
        ..options()
    };
    let r = refine_crack(&crack, &anim, &field, Some(&e), &o).unwrap();
    let (lo, hi) = r.crack.vertices.iter().fold((0, 0), |(lo, hi), p| {
        if p[2] < 0.3 {
            (lo + 1, hi)
        } else if p[2] > 0.7 {
            (lo, hi + 1)
        } else {
            (lo, hi)
        }
    });
    assert!(lo > 2 * hi, "{lo} vertices inside E, {hi} outside");
}

/// A closed box, counter-clockwise seen from outside.
fn box_surface(lo: Vec3, hi: Vec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let v: Vec<Vec3> = (0..8)
        .map(|i| {
            [
                if i & 1 == 0 { lo[0] } else { hi[0] },
                if i & 2 == 0 { lo[1] } else { hi[1] },
                if i & 4 == 0 { lo[2] } else { hi[2] },
            ]
        })
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let f = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    (v, f)
}

#[test]
fn bad_options_are_rejected_with_a_hint() {
    let anim = two_pieces(3);
    let crack = extract(&anim);
    let o = RefineOptions {
        target_edge: 0.1,
        max_edge: 0.15,
        ..options()
    };
    let e = refine_crack(&crack, &anim, &Uniform { strength: 1.0 }, None, &o).unwrap_err();
    assert!(matches!(
        e,
        RefineError::Option {
            name: "max_edge",
            ..
        }
    ));
    assert!(e.to_string().contains("2 × target_edge"));
    let other = three_pieces(3);
    let big = extract(&other);
    let e = refine_crack(&big, &anim, &Uniform { strength: 1.0 }, None, &options()).unwrap_err();
    assert!(matches!(e, RefineError::Mismatch { .. }));
}

#[test]
fn guard_refuses_the_moves_that_would_intersect_and_keeps_the_others() {
    use fracref_core::refine::guard::guard_step;
    // Sheet A: the unit square at z = 0; sheet B: a smaller square above it at z = 0.1.
    let old: Vec<Vec3> = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.2, 0.2, 0.1],
        [0.8, 0.2, 0.1],
        [0.8, 0.8, 0.1],
        [0.2, 0.8, 0.1],
        [0.0, 0.0, 5.0],
        [1.0, 0.0, 5.0],
        [0.0, 1.0, 5.0],
    ];
    // A third sheet far away, whose move is harmless.
    let faces = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [8, 9, 10]];
    assert!(self_intersections_all(&old, &faces).is_empty());
    let mut new = old.clone();
    new[4][2] = -0.5; // pokes through sheet A
    new[10][2] = 5.3; // harmless
    let report = guard_step(&old, &mut new, &faces);
    assert_eq!(report.refused, 1);
    assert_eq!(new[4], old[4]);
    assert_eq!(new[10][2], 5.3);
    assert!(self_intersections_all(&new, &faces).is_empty());
    // Turning a face over is refused too.
    let mut flipped = old.clone();
    flipped[5] = [0.1, 0.9, 0.1];
    flipped[4] = [0.9, 0.1, 0.1];
    guard_step(&old, &mut flipped, &faces);
    assert!(self_intersections_all(&flipped, &faces).is_empty());
    assert!(flipped[4] == old[4] || flipped[5] == old[5]);
}

#[test]
fn guard_refuses_a_face_swinging_through_its_neighbour_around_their_edge() {
    use fracref_core::refine::guard::guard_step;
    // Two faces on the edge (0, 1) along x, 20° apart; the third face lies across from them.
    let deg = std::f64::consts::PI / 180.0;
    let at = |a: f64| [0.5, a.cos(), a.sin()];
    let old: Vec<Vec3> = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        at(0.0),
        at(20.0 * deg),
        at(180.0 * deg),
    ];
    let faces = vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]];
    assert!(self_intersections_all(&old, &faces).is_empty());
    // Face 1 turns from +20° to −20°, through face 0: no static test sees it (they only share
    // the edge, before and after), but the cyclic order around the edge changed.
    let mut new = old.clone();
    new[3] = at(-20.0 * deg);
    assert!(self_intersections_all(&new, &faces).is_empty());
    let report = guard_step(&old, &mut new, &faces);
    assert_eq!(report.refused, 1);
    assert_eq!(new[3], old[3]);
    // Turning the other way, away from face 0 and towards face 2 (still clear of it), is fine.
    let mut new = old.clone();
    new[3] = at(90.0 * deg);
    assert_eq!(guard_step(&old, &mut new, &faces).refused, 0);
    assert_eq!(new[3], at(90.0 * deg));
}

#[test]
fn guard_refuses_folding_two_faces_onto_each_other_and_keeps_moves_that_open_them() {
    use fracref_core::refine::guard::guard_step;
    // Faces 0 and 1 on the edge (0, 1) along x; face 2 across from them.
    let deg = std::f64::consts::PI / 180.0;
    let at = |a: f64| [0.5, a.cos(), a.sin()];
    let start = |opening: f64| -> Vec<Vec3> {
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            at(0.0),
            at(opening * deg),
            at(180.0 * deg),
        ]
    };
    let faces = vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]];
    let guarded = |from: f64, to: f64| -> usize {
        let old = start(from);
        let mut new = old.clone();
        new[3] = at(to * deg);
        let refused = guard_step(&old, &mut new, &faces).refused;
        assert_eq!(new[3], if refused > 0 { old[3] } else { at(to * deg) });
        refused
    };
    // Folding a 20° opening to 5° (no intersection, no swing: the same side throughout).
    assert_eq!(guarded(20.0, 5.0), 1);
    // Down to 12° is not folded; opening further is always fine.
    assert_eq!(guarded(20.0, 12.0), 0);
    assert_eq!(guarded(20.0, 90.0), 0);
    // A pair folded already may open, not fold further.
    assert_eq!(guarded(5.0, 8.0), 0);
    assert_eq!(guarded(5.0, 3.0), 1);
    // ... and does not hold back a move elsewhere.
    let old = start(5.0);
    let mut new = old.clone();
    new[4] = at(150.0 * deg);
    assert_eq!(guard_step(&old, &mut new, &faces).refused, 0);
    assert_eq!(new[4], at(150.0 * deg));
}

#[test]
fn cage_curves_are_held_on_the_cage_and_outside_the_exterior_surface() {
    use fracref_core::refine::constraints::keep_cage_curves_outside;
    // The cage: the boundary of the unit cube block; E: a smaller box inside it.
    let anim = two_pieces(3);
    let cage = Surface::cage(&anim);
    let (bv, bf) = box_surface([0.05, 0.05, 0.05], [1.95, 0.95, 0.95]);
    let e = Surface::new(&bv, &bf);
    let edges = [[0u32, 1], [1, 2]];
    // A curve on the face y = 0 of the cage.
    let old: Vec<Vec3> = vec![[0.5, 0.0, 0.2], [0.8, 0.0, 0.5], [1.0, 0.0, 0.8]];
    // Sliding along that face keeps the chords on the cage.
    let mut new = old.clone();
    new[1] = [0.9, 0.0, 0.4];
    assert_eq!(
        keep_cage_curves_outside(&edges, &cage, Some(&e), &old, &mut new),
        0
    );
    assert_eq!(new[1], [0.9, 0.0, 0.4]);
    // Sliding over the edge y = 0, z = 0 onto the face z = 0: the chords cut through the
    // material and the move is undone.
    let mut new = old.clone();
    new[0] = [0.5, 0.3, 0.0];
    assert_eq!(
        keep_cage_curves_outside(&edges, &cage, Some(&e), &old, &mut new),
        1
    );
    assert_eq!(new, old);
    // A chord across the block (from the face y = 1 to the face y = 0) meets E too; undoing
    // its moved end leaves the other chord cutting through, so that is undone as well.
    let mut new = old.clone();
    new[0] = [0.5, 1.0, 0.7];
    new[1] = [0.8, 1.0, 0.5];
    assert!(e.meets_segment(new[1], new[2]));
    keep_cage_curves_outside(&edges, &cage, Some(&e), &old, &mut new);
    assert_eq!(new, old);
}

/// The smallest angle of any face, in degrees.
fn smallest_angle(c: &RefinedCrack) -> f64 {
    c.faces
        .iter()
        .flat_map(|f| {
            let p = f.map(|v| c.vertices[v as usize]);
            (0..3).map(move |i| {
                let (u, w) = (sub(p[(i + 1) % 3], p[i]), sub(p[(i + 2) % 3], p[i]));
                (dot(u, w) / (norm(u) * norm(w))).clamp(-1.0, 1.0).acos()
            })
        })
        .fold(f64::INFINITY, f64::min)
        .to_degrees()
}

#[test]
fn remeshing_keeps_angles_bounded_and_vertices_apart() {
    // Many coarse-to-fine rounds under a field with detail everywhere: splits of sides that
    // are not the longest, and insertions next to an edge, used to flatten faces into needles
    // whose apexes nearly coincide with the vertices across their long edge.
    let anim = three_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let target = 0.04;
    let o = RefineOptions {
        target_edge: target,
        iterations: 6,
        flow_steps: 0,
        vertex_budget: 100_000,
        ..options()
    };
    let r = run(&anim, &field, &o);
    assert!(
        r.stats.insertions > 100 && r.stats.splits > 100,
        "{:?}",
        r.stats
    );
    let angle = smallest_angle(&r.crack);
    assert!(angle > 1.0, "a face has an angle of {angle}°");
    let adjacent: std::collections::HashSet<[u32; 2]> = edges(&r.crack).into_iter().collect();
    let v = &r.crack.vertices;
    for a in 0..v.len() {
        for b in a + 1..v.len() {
            let d = distance(v[a], v[b]);
            assert!(
                d >= 0.25 * target || adjacent.contains(&[a as u32, b as u32]),
                "vertices {a} and {b} are {d} apart but not joined by an edge"
            );
        }
    }
}

#[test]
fn a_flat_sheet_does_not_slide_in_a_field_that_varies_only_along_it() {
    // ψ varies within the plane x = 1 of the sheet only. The surface cannot lower ∫ψ by moving
    // (every normal move makes it larger), but sliding vertices over the sheet can, by
    // shrinking the faces where ψ is high: the flow must not do that.
    struct InPlane;
    impl SeparationField for InPlane {
        fn sample(&self, x: Vec3) -> (f64, Vec3) {
            let (s, c) = ((4.0 * x[1]).sin(), (4.0 * x[2]).cos());
            (
                1.5 + s * c,
                [
                    0.0,
                    4.0 * (4.0 * x[1]).cos() * c,
                    -4.0 * s * (4.0 * x[2]).sin(),
                ],
            )
        }
        fn strength(&self, x: Vec3) -> f64 {
            self.sample(x).0
        }
    }
    let anim = two_pieces(3);
    let crack = extract(&anim);
    let mut net = fracref_core::refine::Network::from_crack(&crack);
    // Uneven triangles, so the in-plane gradient is not zero by symmetry.
    for f in 0..net.face_count() as u32 {
        net.split_face(f, [0.2, 0.3, 0.5]);
    }
    let before = net.positions.clone();
    // The premise: the unrestricted gradient does push sheet vertices along the sheet.
    let g = flow::gradient_of(&InPlane, &net.positions, &net.faces);
    let sliding = (0..net.vertex_count())
        .filter(|&v| net.kind[v] == VertexKind::Interior)
        .map(|v| g[v][1].hypot(g[v][2]))
        .fold(0.0, f64::max);
    assert!(
        sliding > 1e-3,
        "in-plane gradient {sliding}: the test shows nothing"
    );
    let options = flow::FlowOptions {
        steps: 20,
        checks: true,
        ..Default::default()
    };
    flow::flow(
        &mut net,
        &InPlane,
        &mut flow::Samples::default(),
        &Surface::cage(&anim),
        None,
        &options,
        0.0,
    )
    .expect("valid network");
    for (v, (p, q)) in before.iter().zip(&net.positions).enumerate() {
        assert!(
            distance(*p, *q) <= 1e-12,
            "vertex {v} slid from {p:?} to {q:?}"
        );
    }
}

/// A field that counts its samples (for the sample cache).
struct Counting<'a> {
    inner: &'a dyn SeparationField,
    count: std::sync::atomic::AtomicUsize,
}

impl SeparationField for Counting<'_> {
    fn sample(&self, x: Vec3) -> (f64, Vec3) {
        self.count
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.inner.sample(x)
    }

    fn strength(&self, x: Vec3) -> f64 {
        self.inner.strength(x)
    }
}

#[test]
fn samples_are_taken_again_only_where_the_network_changed_and_match_a_full_sampling() {
    let anim = three_pieces(3);
    let crack = extract(&anim);
    let rock = Rock::new(&crack, 1.15);
    let field = Counting {
        inner: &rock,
        count: Default::default(),
    };
    let mut net = Network::from_crack(&crack);
    let mut samples = flow::Samples::default();
    samples.update(&field, &net.positions);
    let n0 = net.vertex_count();
    assert_eq!(field.count.load(std::sync::atomic::Ordering::Relaxed), n0);
    net.split_face(0, [0.2, 0.3, 0.5]);
    let [a, b] = net.edges()[3];
    net.split_edge(a, b);
    net.positions[1][0] += 1e-3;
    net.validate().unwrap();
    samples.update(&field, &net.positions);
    // Two new vertices and one moved one.
    assert_eq!(
        field.count.load(std::sync::atomic::Ordering::Relaxed),
        n0 + 3
    );
    let (psi, grad) = flow::sample(&rock, &net.positions);
    let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&samples.psi), bits(&psi));
    assert_eq!(
        bits(&samples.grad.concat()),
        bits(&grad.concat()),
        "gradients differ from a full sampling"
    );
    // Fewer positions (another network): the cache keeps the common prefix and drops the rest.
    let fewer = &net.positions[..n0 - 2];
    samples.update(&field, fewer);
    assert_eq!(samples.psi.len(), n0 - 2);
    assert_eq!(
        field.count.load(std::sync::atomic::Ordering::Relaxed),
        n0 + 3,
        "nothing to sample again"
    );
    assert_eq!(bits(&samples.psi), bits(&psi[..n0 - 2]));
}

fn mean_edge(crack: &Crack) -> f64 {
    let mut sum = 0.0;
    for f in &crack.faces {
        for i in 0..3 {
            sum += distance(
                crack.vertices[f[i] as usize],
                crack.vertices[f[(i + 1) % 3] as usize],
            );
        }
    }
    sum / (3 * crack.faces.len()) as f64
}

/// Split, insert and flip once on the three-piece crack, validating after every mutation.
fn remesh_once(anim: &LowresAnimation, field: &dyn SeparationField) -> (Network, usize) {
    let crack = extract(anim);
    let cage = Surface::cage(anim);
    let mut net = Network::from_crack(&crack);
    let h = mean_edge(&crack) / 8.0;
    let sizing = remesh::Sizing {
        exterior: None,
        near: 0.0,
        coarse_factor: 4.0,
    };
    let lengths = remesh::Lengths {
        min_edge: h,
        max_edge: 3.0 * h,
    };
    let coarse = remesh::Lengths {
        max_edge: 6.0 * h,
        ..lengths
    };
    let mut samples = flow::Samples::default();
    remesh::split_long_edges(&mut net, &cage, &sizing, &coarse, 2000, true).unwrap();
    remesh::insert_candidates(
        &mut net,
        field,
        &mut samples,
        &sizing,
        &lengths,
        &remesh::Insertion {
            candidates: 4,
            tolerance: 1e-4,
            seed: 3,
            round: 0,
            quota: 300,
        },
        true,
    )
    .unwrap();
    let flips = remesh::flip_edges(&mut net, field, &mut samples, &lengths, true).unwrap();
    (net, flips)
}

#[test]
fn remeshing_is_the_same_on_one_or_two_threads_and_stays_valid_and_intersection_free() {
    let anim = three_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let on = |k: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(k)
            .build()
            .unwrap()
            .install(|| remesh_once(&anim, &field))
    };
    let ((a, flips), (b, _)) = (on(1), on(2));
    assert!(flips > 0, "the fixture makes no flip");
    let bits = |n: &Network| {
        n.positions
            .iter()
            .flatten()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(a.faces, b.faces);
    a.validate().unwrap();
    assert!(self_intersections(&a.positions, &a.faces).is_empty());
}

#[test]
fn edge_lists_match_a_brute_force_enumeration() {
    let anim = three_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let (net, _) = remesh_once(&anim, &field);
    let mut all: Vec<[u32; 2]> = net
        .faces
        .iter()
        .flat_map(|f| (0..3).map(move |i| [f[i].min(f[(i + 1) % 3]), f[i].max(f[(i + 1) % 3])]))
        .collect();
    all.sort_unstable();
    all.dedup();
    assert_eq!(net.edges(), all);
    let curves: Vec<[u32; 2]> = all
        .iter()
        .copied()
        .filter(|&[a, b]| {
            net.is_cage_edge(a, b) || (!net.is_tip_edge(a, b) && net.edge_faces(a, b).len() == 1)
        })
        .collect();
    assert!(!curves.is_empty());
    assert_eq!(net.cage_curve_edges(), curves);
    for &[a, b] in &all {
        assert_eq!(net.edge_face_count(a, b), net.edge_faces(a, b).len());
        assert!(net.is_edge(a, b) && net.is_edge(b, a));
    }
}

#[test]
fn fast_guard_matches_the_reference_bit_for_bit_on_random_moves_of_a_refined_network() {
    use fracref_core::refine::guard::{guard_step, guard_step_reference, Guard};
    let anim = three_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.15);
    let (mut net, _) = remesh_once(&anim, &field);
    // Finer (a few thousand faces), so the tree has depth and leaves of unrelated faces.
    let h = mean_edge(&crack) / 24.0;
    let sizing = remesh::Sizing {
        exterior: None,
        near: 0.0,
        coarse_factor: 4.0,
    };
    let lengths = remesh::Lengths {
        min_edge: h,
        max_edge: 3.0 * h,
    };
    remesh::split_long_edges(
        &mut net,
        &Surface::cage(&anim),
        &sizing,
        &lengths,
        20_000,
        false,
    )
    .unwrap();
    assert!(net.faces.len() > 2000, "{} faces", net.faces.len());
    let mut s = 777u64;
    let mut rnd = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let bits = |p: &[Vec3]| p.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    // One guard kept over all moves (the flow's refitted tree) and fresh ones.
    let mut kept = Guard::default();
    let mut refused_somewhere = false;
    for (round, amplitude) in [0.05, 0.3, 1.0, 3.0, 0.3, 1.0].into_iter().enumerate() {
        // Two of three vertices move (a random direction and length up to `amplitude` h);
        // some moves push faces through others, turn them over or swing them around edges.
        let mut proposed: Vec<Vec3> = net
            .positions
            .iter()
            .map(|&x| {
                let step = [rnd() - 0.5, rnd() - 0.5, rnd() - 0.5];
                if rnd() < 1.0 / 3.0 {
                    x
                } else {
                    add(x, scale(step, 2.0 * amplitude * h))
                }
            })
            .collect();
        // Some faces collapsed exactly (a corner onto another): degenerate triangles too.
        for f in net.faces.iter().step_by(37) {
            proposed[f[2] as usize] = proposed[f[0] as usize];
        }
        let mut reference = proposed.clone();
        let expected = guard_step_reference(&net.positions, &mut reference, &net.faces);
        let mut fresh = proposed.clone();
        let got = guard_step(&net.positions, &mut fresh, &net.faces);
        let mut refit = proposed.clone();
        let got_refit = kept.step(&net.positions, &mut refit, &net.faces);
        let mut one = proposed.clone();
        let got_one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| guard_step(&net.positions, &mut one, &net.faces));
        for (p, r) in [(&fresh, got), (&refit, got_refit), (&one, got_one)] {
            assert_eq!(bits(p), bits(&reference), "round {round}");
            assert_eq!(r.refused, expected.refused, "round {round}");
        }
        // The same tree (a fresh build) offers the same candidates; a refitted one others.
        assert_eq!(got.pairs_tested, expected.pairs_tested, "round {round}");
        assert_eq!(got_one.pairs_tested, expected.pairs_tested, "round {round}");
        refused_somewhere |= expected.refused > 0;
        assert_eq!(
            self_intersections(&reference, &net.faces),
            Vec::<[u32; 2]>::new(),
            "round {round}"
        );
    }
    assert!(
        refused_somewhere,
        "no move was refused: the test decides nothing"
    );
}

/// The mean distance of the refined crack's vertices from the plane x = 1 of the low-res crack.
fn mean_departure(c: &RefinedCrack) -> f64 {
    c.vertices.iter().map(|p| (p[0] - 1.0).abs()).sum::<f64>() / c.vertices.len() as f64
}

#[test]
fn line_searches_let_the_crack_travel_to_a_weak_layer_half_an_element_away() {
    // The weak layer lies 0.3 (0.6 of a low-res edge) beside the planar crack: the explicit
    // flow alone, capped at a fraction of the edges per step, stays near the plane; the line
    // searches reach the layer. Both keep every guarantee (checked after every phase).
    let anim = two_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.3);
    let stay = RefineOptions {
        travel_sweeps: 0,
        ..options()
    };
    let go = options();
    let (a, b) = (run(&anim, &field, &stay), run(&anim, &field, &go));
    let (da, db) = (mean_departure(&a.crack), mean_departure(&b.crack));
    assert!(db > 0.15, "travelled only {db} (flow alone {da})");
    assert!(db > 2.0 * da, "line searches {db} vs flow alone {da}");
    assert!(b.stats.travel_moves > 0 && b.stats.travel_distance > 0.0);
    let (sa, sb) = (
        area_weighted_strength(&a.crack, &field),
        area_weighted_strength(&b.crack, &field),
    );
    assert!(
        sb < sa,
        "mean strength with line searches {sb}, without {sa}"
    );
    // Intersection-free (the checks already ran after every phase; once more on the output).
    assert!(self_intersections(&b.crack.vertices, &b.crack.faces).is_empty());
}

#[test]
fn travel_lowers_the_energy_at_every_sweep_and_keeps_the_network_valid() {
    use fracref_core::refine::travel::{travel, TravelOptions};
    let anim = three_pieces(3);
    let crack = extract(&anim);
    let field = Rock::new(&crack, 1.2);
    let (mut net, _) = remesh_once(&anim, &field);
    let cage = Surface::cage(&anim);
    let mut samples = flow::Samples::default();
    let before = net.positions.clone();
    let report = travel(
        &mut net,
        &field,
        &mut samples,
        &cage,
        None,
        &TravelOptions {
            checks: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(report.moved > 0);
    for w in report.energies.windows(2) {
        assert!(
            w[1] < w[0],
            "energy rose over a sweep: {:?}",
            report.energies
        );
    }
    // The energy reported is the network's.
    let e = flow::energy_of(&field, &net.positions, &net.faces);
    assert!((e - report.energies.last().unwrap()).abs() <= 1e-12 * e);
    net.validate().unwrap();
    assert!(self_intersections(&net.positions, &net.faces).is_empty());
    // Fixed vertices stayed.
    for v in 0..before.len() {
        if net.constraint[v] == fracref_core::refine::Constraint::Fixed {
            assert_eq!(net.positions[v], before[v]);
        }
    }
}
