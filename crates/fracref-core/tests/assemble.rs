//! Stage ④: fragments from E and a crack network are closed, manifold, outward, add up to E's
//! volume, and trace back to their source faces.

#[path = "common/shapes.rs"]
mod shapes;

use fracref_core::assemble::{
    assemble, validate_fragments, AssembleError, AssembleOptions, FaceKind, FragmentProblem,
    Fragments, PieceLookup,
};
use fracref_core::mesh::tri::{signed_volume, unit_normal};
use fracref_core::mesh::vec3::{dot, norm, sub, triangle_normal2, Vec3};
use fracref_core::refine::RefinedCrack;
use proptest::prelude::*;
use shapes::*;

fn run(e: &Mesh, crack: &RefinedCrack, far_piece: u32) -> Result<Fragments, AssembleError> {
    let (p, t, tp) = big_tet(far_piece);
    let lookup = PieceLookup {
        positions: &p,
        tets: &t,
        tet_piece: &tp,
    };
    assemble(&e.0, &e.1, crack, &lookup, &AssembleOptions::default())
}

/// Assemble and check every invariant beyond validity (which `assemble` already checks):
/// provenance of faces and corners, orientation against the source faces.
#[allow(clippy::needless_range_loop)]
fn check(e: &Mesh, crack: &RefinedCrack, far_piece: u32) -> Fragments {
    let out = run(e, crack, far_piece).unwrap_or_else(|err| panic!("{err}"));
    assert!(validate_fragments(&out.fragments, Some(out.exterior_volume)).is_empty());
    let total: f64 = out.fragments.iter().map(|f| f.volume()).sum();
    let expected = signed_volume(&e.0, &e.1);
    assert!(
        (total - expected).abs() <= 1e-6 * expected,
        "{total} vs {expected}"
    );
    let offset = out.crack_offset;
    for frag in &out.fragments {
        assert!(frag.volume() > 0.0);
        for (k, f) in frag.faces.iter().enumerate() {
            let p = f.map(|v| frag.vertices[v as usize]);
            let n = unit_normal(p[0], p[1], p[2]);
            // Slivers along a cut curve (three nearly collinear cut points) have rounded
            // normals; only well-shaped faces are checked against their source plane.
            let twice_area = norm(triangle_normal2(p[0], p[1], p[2]));
            let longest = (0..3)
                .map(|i| norm(sub(p[i], p[(i + 1) % 3])))
                .fold(0.0, f64::max);
            let shaped = twice_area > 1e-6 * longest * longest;
            let src = frag.face_source[k] as usize;
            match frag.face_kind[k] {
                FaceKind::Exterior => {
                    let q = e.1[src].map(|v| e.0[v as usize]);
                    let m = unit_normal(q[0], q[1], q[2]);
                    assert!(
                        !shaped || dot(n, m) > 0.0,
                        "exterior face {k} flipped against E face {src}"
                    );
                    for c in 0..3 {
                        let b = frag.corner_bary[k][c];
                        let x: Vec3 = std::array::from_fn(|i| {
                            b[0] * q[0][i] + b[1] * q[1][i] + b[2] * q[2][i]
                        });
                        assert!(norm(sub(x, p[c])) < 1e-9, "corner bary of face {k}");
                    }
                }
                FaceKind::Fracture => {
                    let q = crack.faces[src].map(|v| {
                        let x = crack.vertices[v as usize];
                        [x[0] + offset[0], x[1] + offset[1], x[2] + offset[2]]
                    });
                    let m = unit_normal(q[0], q[1], q[2]);
                    assert!(
                        !shaped || dot(n, m).abs() > 0.99,
                        "fracture face {k} not in crack face {src}"
                    );
                    assert!(frag.corner_bary[k][0][0].is_nan());
                }
            }
        }
        for (v, c) in frag.vertex_crack_face.iter().enumerate() {
            if let Some(c) = c {
                assert!((*c as usize) < crack.faces.len(), "vertex {v}");
            }
        }
    }
    out
}

fn pieces(out: &Fragments) -> Vec<u32> {
    out.fragments.iter().map(|f| f.piece).collect()
}

#[test]
fn a_plane_through_a_sphere_makes_two_halves() {
    let e = icosphere(2, 1.0, [0.0; 3]);
    let mut b = CrackBuilder::default();
    b.plane([0.01, 0.02, 0.03], [0.3, 0.2, 1.0], 2.0, 6, [0, 1]);
    let crack = b.build();
    let out = check(&e, &crack, 0);
    assert_eq!(pieces(&out), vec![0, 1]);
    assert_eq!(
        out.crack_offset, [0.0; 3],
        "general position needs no offset"
    );
    // The half on the front of the plane is piece 1.
    let c = [0.01, 0.02, 0.03];
    let n = [0.3, 0.2, 1.0];
    for frag in &out.fragments {
        let mean: f64 = frag
            .vertices
            .iter()
            .map(|&p| plane_side(p, c, n))
            .sum::<f64>()
            / frag.vertices.len() as f64;
        assert_eq!(mean > 0.0, frag.piece == 1);
    }
    // Each half: E's faces on its side plus one disk of fracture faces.
    for frag in &out.fragments {
        assert!(frag.face_kind.contains(&FaceKind::Fracture));
        assert!(frag.face_kind.contains(&FaceKind::Exterior));
    }
}

#[test]
fn a_crack_missing_e_leaves_it_whole_in_the_lookup_piece() {
    let e = icosphere(1, 1.0, [0.0; 3]);
    let mut b = CrackBuilder::default();
    b.plane([0.0, 0.0, 3.0], [0.0, 0.0, 1.0], 1.0, 2, [0, 1]);
    let out = check(&e, &b.build(), 4);
    assert_eq!(pieces(&out), vec![4]);
    assert_eq!(out.fragments[0].faces.len(), e.1.len());
}

#[test]
fn junctions_of_three_and_four_pieces() {
    for k in [3, 4] {
        let e = icosphere(2, 1.0, [0.05, -0.03, 0.02]);
        let mut b = CrackBuilder::default();
        b.junction(k, 2.0, 2.0, 0.1, 5);
        let out = check(&e, &b.build(), 0);
        assert_eq!(pieces(&out), (0..k as u32).collect::<Vec<_>>());
    }
}

#[test]
fn a_slit_contributes_both_sides_joined_at_its_tip() {
    let e = icosphere(2, 1.0, [0.0; 3]);
    let mut b = CrackBuilder::default();
    // Half a plane y = 0.013, x ≥ −0.2: the tip line crosses the sphere.
    b.sheet(
        4,
        4,
        |s, t| [-0.2 + 2.2 * s, 0.013, (2.0 * t - 1.0) * 2.0],
        [0, 0],
        |_, _| false,
    );
    let crack = b.build();
    let out = check(&e, &crack, 0);
    assert_eq!(pieces(&out), vec![0]);
    let frag = &out.fragments[0];
    let fracture = frag
        .face_kind
        .iter()
        .filter(|&&k| k == FaceKind::Fracture)
        .count();
    assert!(fracture > 0 && fracture % 2 == 0, "both sides: {fracture}");
}

#[test]
fn a_slit_floating_inside_is_a_closed_zero_volume_shell() {
    let e = icosphere(1, 1.0, [0.0; 3]);
    let mut b = CrackBuilder::default();
    b.plane([0.01, 0.0, 0.02], [0.1, 1.0, 0.2], 0.3, 3, [2, 2]);
    let crack = b.build();
    let out = check(&e, &crack, 2);
    assert_eq!(pieces(&out), vec![2]);
    // Both sides: twice the slit's area in fracture faces.
    let frag = &out.fragments[0];
    let area = |p: [Vec3; 3]| 0.5 * norm(triangle_normal2(p[0], p[1], p[2]));
    let fracture: f64 = (0..frag.faces.len())
        .filter(|&k| frag.face_kind[k] == FaceKind::Fracture)
        .map(|k| area(frag.faces[k].map(|v| frag.vertices[v as usize])))
        .sum();
    let slit: f64 = crack
        .faces
        .iter()
        .map(|f| area(f.map(|v| crack.vertices[v as usize])))
        .sum();
    assert!(
        (fracture - 2.0 * slit).abs() < 1e-9,
        "{fracture} vs 2 × {slit}"
    );
}

#[test]
fn a_sphere_crack_inside_and_across_e() {
    let e = icosphere(2, 1.0, [0.0; 3]);
    for c in [[0.1, 0.0, 0.05], [0.7, 0.1, 0.05]] {
        let mut b = CrackBuilder::default();
        b.sphere(1, 0.5, c, [1, 0]);
        let out = check(&e, &b.build(), 0);
        assert_eq!(pieces(&out), vec![0, 1]);
    }
}

#[test]
fn a_wavy_sheet_through_a_torus() {
    let e = torus(24, 10, 1.0, 0.35);
    let mut b = CrackBuilder::default();
    wavy(&mut b, 0.03, 0.2, 2.0, 2.0, 20, [0, 1]);
    let out = check(&e, &b.build(), 0);
    assert_eq!(pieces(&out), vec![0, 1]);
}

#[test]
fn a_plane_through_box_vertices_and_edges_is_perturbed_into_general_position() {
    // x = 0 contains a grid line of vertices and edges on four sides of the box.
    let e = boxed([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0], 4);
    let mut b = CrackBuilder::default();
    b.plane([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 2.0, 4, [0, 1]);
    let out = check(&e, &b.build(), 0);
    assert_ne!(out.crack_offset, [0.0; 3]);
    assert_eq!(pieces(&out), vec![0, 1]);
    let v: Vec<f64> = out.fragments.iter().map(|f| f.volume()).collect();
    assert!(
        (v[0] - 4.0).abs() < 1e-6 && (v[1] - 4.0).abs() < 1e-6,
        "{v:?}"
    );
}

#[test]
fn a_crack_ending_exactly_on_e_is_extended_through_it() {
    // E is the cage itself: the sheet's boundary lies on E's faces, edges and vertices.
    let e = boxed([0.0, 0.0, 0.0], [2.0, 1.0, 1.0], 4);
    let mut b = CrackBuilder::default();
    b.plane([1.0, 0.5, 0.5], [1.0, 0.0, 0.0], 0.5, 4, [0, 1]);
    let out = check(&e, &b.build(), 0);
    assert_eq!(pieces(&out), vec![0, 1]);
    let v: Vec<f64> = out.fragments.iter().map(|f| f.volume()).collect();
    assert!(
        (v[0] - 1.0).abs() < 1e-6 && (v[1] - 1.0).abs() < 1e-6,
        "{v:?}"
    );
    // Without the extension the sheet only touches E and cannot separate the halves.
    let (p, t, tp) = big_tet(0);
    let lookup = PieceLookup {
        positions: &p,
        tets: &t,
        tet_piece: &tp,
    };
    let mut b = CrackBuilder::default();
    b.plane([1.0, 0.5, 0.5], [1.0, 0.0, 0.0], 0.5, 4, [0, 1]);
    let options = AssembleOptions {
        boundary_extension: 0.0,
        ..AssembleOptions::default()
    };
    assert!(assemble(&e.0, &e.1, &b.build(), &lookup, &options).is_err());
}

/// A sheet between pieces 0 and 1 ending on E's flat bottom (the cage's bottom there, as a
/// lattice plane at E's lowest point makes it), and a slit of piece 1 leaving the sheet's
/// bottom edge upward: the edges where the two meet lie on E but are no open boundary, so
/// only the sheet's free boundary used to be pushed out. The general-position shift then
/// moved them inside E, and piece 0's side of the sheet met the slit's underside (piece 1)
/// around them: `PieceConflict` (scorpion_odedstein.obj, issue #21).
fn sheet_and_slit_meeting_on_e() -> RefinedCrack {
    let mut b = CrackBuilder::default();
    let x = 1.037;
    // The sheet x = 1.037 over y ∈ [−0.48, 1.52], z ∈ [0, 1.5]: front (x > 1.037) piece 1.
    b.sheet(
        8,
        6,
        |s, t| [x, -0.48 + 2.0 * s, 1.5 * t],
        [0, 1],
        |_, j| j == 0,
    );
    // The slit from its bottom edge y ∈ [0.27, 0.77] up into piece 1 at 45°.
    b.sheet(
        2,
        2,
        |s, t| [x + 0.3 * t, 0.27 + 0.5 * s, 0.3 * t],
        [1, 1],
        |_, j| j == 0,
    );
    b.build()
}

#[test]
fn a_sheet_and_a_slit_meeting_on_e_are_pushed_out_together() {
    let e = boxed([0.0, 0.0, 0.0], [2.0, 1.0, 1.0], 4);
    let crack = sheet_and_slit_meeting_on_e();
    let out = check(&e, &crack, 0);
    assert_eq!(pieces(&out), vec![0, 1]);
    let v: Vec<f64> = out.fragments.iter().map(|f| f.volume()).collect();
    assert!(
        (v[0] - 1.037).abs() < 1e-6 && (v[1] - 0.963).abs() < 1e-6,
        "{v:?}"
    );
    // The slit is inside piece 1: both its sides are in fragment 1.
    let slit = crack.faces.len() - 8;
    let sides = out.fragments[1]
        .face_kind
        .iter()
        .zip(&out.fragments[1].face_source)
        .filter(|(&k, &s)| k == FaceKind::Fracture && s as usize >= slit)
        .count();
    assert!(sides >= 16 && sides % 2 == 0, "{sides}");
}

#[test]
fn a_plane_grazing_e_at_a_vertex() {
    let e = icosphere(2, 1.0, [0.0; 3]);
    let top = e.0.iter().map(|p| p[2]).fold(f64::MIN, f64::max);
    let mut b = CrackBuilder::default();
    b.plane([0.0, 0.0, top], [0.0, 0.0, 1.0], 2.0, 3, [0, 1]);
    let out = check(&e, &b.build(), 0);
    assert!(pieces(&out).contains(&0));
}

#[test]
fn a_thin_slab_cut_across() {
    let e = boxed([-1.0, -1.0, -0.005], [1.0, 1.0, 0.005], 3);
    let mut b = CrackBuilder::default();
    b.plane([0.123, 0.05, 0.0], [1.0, 0.3, 0.05], 2.0, 5, [0, 1]);
    let out = check(&e, &b.build(), 0);
    assert_eq!(pieces(&out), vec![0, 1]);
}

#[test]
fn disagreeing_pieces_are_an_error_naming_the_faces() {
    let e = icosphere(1, 1.0, [0.0; 3]);
    let mut b = CrackBuilder::default();
    b.plane([0.0, 0.0, 0.01], [0.0, 0.1, 1.0], 2.0, 2, [0, 1]);
    let mut crack = b.build();
    crack.face_pieces[0] = [1, 0];
    let err = run(&e, &crack, 0).unwrap_err();
    assert!(matches!(err, AssembleError::PieceConflict { .. }), "{err}");
    assert!(err.to_string().contains("crack face"));
}

#[test]
fn an_open_surface_is_rejected() {
    let mut e = icosphere(1, 1.0, [0.0; 3]);
    e.1.pop();
    let crack = CrackBuilder::default().build();
    let err = run(&e, &crack, 0).unwrap_err();
    assert!(matches!(err, AssembleError::Surface(_)), "{err}");
    assert!(err.to_string().contains("open"));
}

#[test]
fn validation_names_an_open_fragment_and_a_volume_mismatch() {
    let e = icosphere(1, 1.0, [0.0; 3]);
    let mut b = CrackBuilder::default();
    b.plane([0.0, 0.0, 0.01], [0.0, 0.1, 1.0], 2.0, 2, [0, 1]);
    let mut out = check(&e, &b.build(), 0);
    out.fragments[1].faces.pop();
    let problems = validate_fragments(&out.fragments, None);
    let text: Vec<String> = problems.iter().map(|p| p.to_string()).collect();
    assert!(
        text.iter()
            .any(|t| t.starts_with("fragment 1") && t.contains("open")),
        "{text:?}"
    );
    let half = validate_fragments(&out.fragments[..1], Some(out.exterior_volume));
    assert!(
        matches!(half.as_slice(), [FragmentProblem::Volume { .. }]),
        "{half:?}"
    );
}

#[test]
fn output_is_deterministic_across_thread_counts() {
    let e = icosphere(2, 1.0, [0.0; 3]);
    let mut b = CrackBuilder::default();
    b.junction(3, 2.0, 2.0, 0.3, 6);
    let crack = b.build();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| check(&e, &crack, 0));
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap()
        .install(|| check(&e, &crack, 0));
    for (a, b) in one.fragments.iter().zip(&two.fragments) {
        assert_eq!(a.faces, b.faces);
        assert_eq!(a.vertices, b.vertices);
        assert_eq!(a.face_source, b.face_source);
    }
}

fn direction() -> impl Strategy<Value = Vec3> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter("non-zero", |v| norm([v.0, v.1, v.2]) > 0.2)
        .prop_map(|v| [v.0, v.1, v.2])
}

fn point(r: f64) -> impl Strategy<Value = Vec3> {
    (-r..r, -r..r, -r..r).prop_map(|v| [v.0, v.1, v.2])
}

fn shape() -> impl Strategy<Value = usize> {
    0..3usize
}

fn surface(which: usize) -> Mesh {
    match which {
        0 => icosphere(2, 1.0, [0.0; 3]),
        1 => torus(16, 8, 1.0, 0.4),
        _ => boxed([-0.9, -0.8, -0.7], [0.9, 0.8, 0.7], 3),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, rng_seed: proptest::test_runner::RngSeed::Fixed(6), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_planes_cut_every_shape_validly(which in shape(), c in point(0.5), n in direction(), c2 in point(0.5), n2 in direction()) {
        let e = surface(which);
        let mut b = CrackBuilder::default();
        b.plane(c, n, 2.5, 4, [0, 1]);
        // A second, small plane: a floating slit, wholly on one side of the first (a crack
        // network never intersects itself), so of that side's piece.
        let d = plane_side(c2, c, n) / norm(n);
        prop_assume!(d.abs() > 0.45);
        let p = u32::from(d > 0.0);
        b.plane(c2, n2, 0.3, 2, [p, p]);
        check(&e, &b.build(), 0);
    }

    #[test]
    fn random_spheres_and_wavy_sheets(which in shape(), c in point(0.6), r in 0.2..0.9f64, z in -0.4..0.4f64, amp in 0.0..0.3f64) {
        let e = surface(which);
        let mut b = CrackBuilder::default();
        b.sphere(1, r, c, [1, 0]);
        let out = check(&e, &b.build(), 0);
        prop_assert!(!out.fragments.is_empty());
        let mut b = CrackBuilder::default();
        wavy(&mut b, z, amp, 3.0, 2.0, 10, [0, 1]);
        check(&e, &b.build(), 0);
    }

    #[test]
    fn random_junctions(which in shape(), k in 3..5usize, phase in 0.0..6.3f64) {
        let e = surface(which);
        let mut b = CrackBuilder::default();
        b.junction(k, 2.5, 2.5, phase, 4);
        check(&e, &b.build(), 0);
    }
}
