//! Stage ① and the low-res animation model, on procedural fixtures.

mod common;

use common::*;
use fracref_core::lowres::{extract_crack, CrackEdgeKind, ExtractOptions, LowresProblem};
use fracref_core::mesh::vec3::{dot, sub, triangle_normal2};

fn extract(anim: &fracref_core::lowres::LowresAnimation) -> fracref_core::lowres::Crack {
    let crack = extract_crack(anim, &ExtractOptions::default()).expect("valid fixture");
    crack.validate().expect("crack invariants");
    crack
}

fn count_kind(crack: &fracref_core::lowres::Crack, kind: CrackEdgeKind) -> usize {
    crack.edges.iter().filter(|e| e.kind == kind).count()
}

/// Every face's normal points from its tet a into its tet b.
fn assert_oriented(
    anim: &fracref_core::lowres::LowresAnimation,
    crack: &fracref_core::lowres::Crack,
) {
    for (k, f) in crack.faces.iter().enumerate() {
        let p = f.map(|v| crack.vertices[v as usize]);
        let n = triangle_normal2(p[0], p[1], p[2]);
        let [a, b] = crack.face_tets[k];
        let ca = centroid(&anim.rest_positions, anim.tets[a as usize]);
        let cb = centroid(&anim.rest_positions, anim.tets[b as usize]);
        assert!(dot(n, sub(cb, ca)) > 0.0, "face {k} points from b to a");
    }
}

#[test]
fn two_pieces_split_by_a_plane() {
    let anim = two_pieces(11);
    assert!(anim.validate().is_empty());
    let crack = extract(&anim);
    assert_eq!(crack.piece_count, 2);
    // The plane x = 1 crosses 2 × 2 cube faces, each split into two triangles.
    assert_eq!(crack.faces.len(), 8);
    assert_eq!(crack.vertices.len(), 9);
    assert!(crack.vertices.iter().all(|v| v[0] == 1.0));
    assert_oriented(&anim, &crack);
    assert!(crack.face_pieces.iter().all(|&p| p == [0, 1]));
    assert!((0..8).all(|k| !crack.is_partial(k)));
    // The right piece starts moving at t = 0.5: the first frame past the tolerance is t = 0.6.
    assert!(
        crack.face_times.iter().all(|&t| (t - 0.6).abs() < 1e-12),
        "{:?}",
        crack.face_times
    );
    assert_eq!(count_kind(&crack, CrackEdgeKind::Junction), 0);
    assert_eq!(count_kind(&crack, CrackEdgeKind::Tip), 0);
    assert_eq!(count_kind(&crack, CrackEdgeKind::Boundary), 8);
    let tets_per_piece: Vec<usize> = (0..2)
        .map(|p| crack.tet_piece.iter().filter(|&&q| q == p).count())
        .collect();
    assert_eq!(tets_per_piece, vec![48, 48]);
}

#[test]
fn three_pieces_meet_at_a_junction() {
    let anim = three_pieces(9);
    let crack = extract(&anim);
    assert_eq!(crack.piece_count, 3);
    assert_oriented(&anim, &crack);
    // Junction edges run along x = y = 1, one per cube layer in z.
    let junctions: Vec<_> = crack
        .edges
        .iter()
        .filter(|e| e.kind == CrackEdgeKind::Junction)
        .collect();
    assert_eq!(junctions.len(), 2);
    for e in junctions {
        for v in e.vertices {
            let p = crack.vertices[v as usize];
            assert_eq!((p[0], p[1]), (1.0, 1.0));
        }
    }
    // Region 1 starts moving at 0.25, so its faces separate at the next frame (0.375); faces
    // between the two others wait for region 2, which starts at 0.5 (0.625).
    for k in 0..crack.faces.len() {
        let pieces = crack.face_pieces[k];
        let t = crack.face_times[k];
        let regions = crack.face_tets[k]
            .map(|x| region3(centroid(&anim.rest_positions, anim.tets[x as usize])));
        let expected = if regions.contains(&1) { 0.375 } else { 0.625 };
        assert!(
            (t - expected).abs() < 1e-12,
            "face {k} pieces {pieces:?} time {t}"
        );
    }
}

#[test]
fn a_slit_is_a_partial_crack_in_one_piece() {
    let anim = slit(3);
    let crack = extract(&anim);
    assert_eq!(crack.piece_count, 1);
    // Two of the four squares on x = 1, two triangles each.
    assert_eq!(crack.faces.len(), 4);
    assert!((0..4).all(|k| crack.is_partial(k)));
    assert_oriented(&anim, &crack);
    // The slit's edges along y = 0.5 are inside the block: its tip.
    assert_eq!(count_kind(&crack, CrackEdgeKind::Tip), 2);
    for tip in crack.edges.iter().filter(|e| e.kind == CrackEdgeKind::Tip) {
        assert!(tip
            .vertices
            .iter()
            .all(|&v| crack.vertices[v as usize][1] == 0.5));
        assert!(!tip.on_cage);
    }
    // Static frames: the twins never move apart, so the faces take the last frame's time.
    assert!(crack.face_times.iter().all(|&t| t == 1.0));
}

#[test]
fn no_crack_gives_one_piece_and_an_empty_crack() {
    let anim = no_crack(5);
    let crack = extract(&anim);
    assert_eq!(crack.piece_count, 1);
    assert!(crack.faces.is_empty() && crack.vertices.is_empty() && crack.edges.is_empty());
}

#[test]
fn given_crack_data_matches_the_derived_one() {
    let mut anim = three_pieces(9);
    let derived = extract(&anim);
    anim.crack_tets = Some(derived.face_tets.clone());
    anim.crack_times = Some(derived.face_times.clone());
    let given = extract(&anim);
    assert_eq!(given.faces, derived.faces);
    assert_eq!(given.face_times, derived.face_times);
    assert_eq!(given.tet_piece, derived.tet_piece);
    // Given rows in reverse order and reversed pairs: faces follow the rows and flip.
    let rows: Vec<[u32; 2]> = derived
        .face_tets
        .iter()
        .rev()
        .map(|&[a, b]| [b, a])
        .collect();
    anim.crack_tets = Some(rows.clone());
    anim.crack_times = Some(derived.face_times.iter().rev().copied().collect());
    let flipped = extract(&anim);
    assert_eq!(flipped.face_tets, rows);
    assert_oriented(&anim, &flipped);
    assert_eq!(flipped.face_row, (0..rows.len() as u32).collect::<Vec<_>>());
}

#[test]
fn twins_are_found_without_node_origin() {
    let mut anim = two_pieces(5);
    let with = extract(&anim);
    anim.node_origin = None;
    let without = extract(&anim);
    assert_eq!(with.faces, without.faces);
    assert_eq!(with.vertex_node, without.vertex_node);
}

fn problems(anim: &fracref_core::lowres::LowresAnimation) -> Vec<LowresProblem> {
    let p = anim.validate();
    assert!(!p.is_empty(), "expected a problem");
    assert!(extract_crack(anim, &ExtractOptions::default()).is_err());
    p
}

#[test]
fn node_out_of_range_is_reported() {
    let mut anim = two_pieces(3);
    anim.tets[7][2] = 10_000;
    let p = problems(&anim);
    assert!(matches!(
        p[0],
        LowresProblem::NodeOutOfRange {
            key: "tets",
            row: 7,
            node: 10_000,
            ..
        }
    ));
    assert_eq!(p[0].key(), "tets");
}

#[test]
fn inverted_and_degenerate_tets_are_listed() {
    let mut anim = two_pieces(3);
    anim.tets[3].swap(0, 1);
    anim.tets[5].swap(2, 3);
    let t = anim.tets[9];
    anim.tets[9] = [t[0], t[1], t[2], t[2]];
    let p = problems(&anim);
    assert!(
        p.contains(&LowresProblem::InvertedTets {
            count: 2,
            first: vec![3, 5]
        }),
        "{p:?}"
    );
    assert!(
        p.contains(&LowresProblem::DegenerateTets {
            count: 1,
            first: vec![9]
        }),
        "{p:?}"
    );
}

#[test]
fn times_must_increase() {
    let mut anim = two_pieces(4);
    anim.times[2] = anim.times[1];
    let p = problems(&anim);
    assert!(matches!(
        p[0],
        LowresProblem::TimesNotIncreasing {
            index: 2,
            prev_index: 1,
            ..
        }
    ));
}

#[test]
fn frames_of_the_wrong_length_are_reported() {
    let mut anim = two_pieces(4);
    anim.frames.pop();
    let p = problems(&anim);
    assert!(matches!(p[0], LowresProblem::Length { key: "frames", .. }));
}

#[test]
fn crack_pairs_are_checked_against_the_topology() {
    let base = two_pieces(3);
    let crack = extract(&base);
    let ok_pairs = crack.face_tets.clone();
    let ok_times = crack.face_times.clone();

    let mut anim = base.clone();
    let mut pairs = ok_pairs.clone();
    pairs[0] = [0, 47]; // tets far apart
    anim.crack_tets = Some(pairs);
    anim.crack_times = Some(ok_times.clone());
    let p = problems(&anim);
    assert!(
        p.iter()
            .any(|x| matches!(x, LowresProblem::CrackPairNotNeighbours { row: 0, .. })),
        "{p:?}"
    );
    assert!(
        p.iter()
            .any(|x| matches!(x, LowresProblem::CrackPairsMissing { count: 1, .. })),
        "{p:?}"
    );

    // A pair of neighbours within one piece still shares its nodes.
    let rv = base.rest_vertices().unwrap();
    let faces = fracref_core::mesh::tet::RestFaces::build(&base.tets, &rv.of_node);
    let intact = faces
        .interior
        .iter()
        .find(|[a, b]| crack.tet_piece[a.tet as usize] == crack.tet_piece[b.tet as usize])
        .unwrap();
    let mut anim = base.clone();
    let mut pairs = ok_pairs.clone();
    pairs.push([intact[0].tet, intact[1].tet]);
    let mut times = ok_times.clone();
    times.push(0.5);
    anim.crack_tets = Some(pairs);
    anim.crack_times = Some(times);
    let p = problems(&anim);
    assert!(
        p.iter()
            .any(|x| matches!(x, LowresProblem::CrackPairNotSplit { row: 8, .. })),
        "{p:?}"
    );

    let mut anim = base.clone();
    let mut pairs = ok_pairs.clone();
    pairs.push(pairs[2]);
    let mut times = ok_times.clone();
    times.push(0.5);
    anim.crack_tets = Some(pairs);
    anim.crack_times = Some(times);
    let p = problems(&anim);
    assert!(
        p.iter().any(|x| matches!(
            x,
            LowresProblem::CrackPairDuplicate {
                first: 2,
                row: 8,
                ..
            }
        )),
        "{p:?}"
    );

    let mut anim = base.clone();
    anim.crack_tets = Some(ok_pairs.clone());
    let p = problems(&anim);
    assert!(matches!(
        p[0],
        LowresProblem::CrackHalf {
            key: "crack_tets",
            ..
        }
    ));

    let mut anim = base.clone();
    anim.crack_tets = Some(vec![[0, 1_000]]);
    anim.crack_times = Some(vec![0.0]);
    let p = problems(&anim);
    assert!(matches!(
        p[0],
        LowresProblem::TetOutOfRange {
            row: 0,
            tet: 1_000,
            ..
        }
    ));
}

#[test]
fn twins_must_share_their_rest_position() {
    let mut anim = two_pieces(3);
    let origin = anim.node_origin.clone().unwrap();
    let twin = origin
        .iter()
        .enumerate()
        .position(|(i, &o)| o as usize != i)
        .unwrap();
    anim.rest_positions[twin][2] += 0.01;
    let p = problems(&anim);
    assert!(
        p.iter()
            .any(|x| matches!(x, LowresProblem::TwinRestMismatch { count: 1, .. })),
        "{p:?}"
    );
}

#[test]
fn origin_cycles_are_reported() {
    let mut anim = two_pieces(3);
    let origin = anim.node_origin.as_mut().unwrap();
    origin[0] = 1;
    origin[1] = 0;
    let p = problems(&anim);
    assert!(matches!(p[0], LowresProblem::OriginCycle { .. }), "{p:?}");
}

#[test]
fn extraction_is_deterministic() {
    let a = extract(&three_pieces(9));
    let b = extract(&three_pieces(9));
    assert_eq!(a.faces, b.faces);
    assert_eq!(a.face_times, b.face_times);
    assert_eq!(a.edges, b.edges);
}
