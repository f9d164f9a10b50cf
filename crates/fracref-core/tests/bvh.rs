//! The core's one BVH (`mesh::bvh`) against brute force: box, ray and radius queries, closest
//! items with index ties, refits, and the triangle wrapper's closest points and near-box
//! queries. Random boxes from a fixed seed; the tree must not depend on the thread count.

use fracref_core::mesh::bvh::{Aabb, Bvh, TriangleBvh, CLOSEST_LEAF};
use fracref_core::mesh::tri::closest_point_triangle;
use fracref_core::mesh::vec3::{dot, sub, Vec3};
use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn uniform(rng: &mut Pcg64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

fn point(rng: &mut Pcg64, r: f64) -> Vec3 {
    [0, 1, 2].map(|_| uniform(rng, -r, r))
}

/// `n` random boxes in `[-1, 1]³` of sides up to `size`, with a few exact duplicates (ties).
fn boxes(seed: u64, n: usize, size: f64) -> Vec<Aabb> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut out: Vec<Aabb> = (0..n)
        .map(|_| {
            let c = point(&mut rng, 1.0);
            let h = [0, 1, 2].map(|_| uniform(&mut rng, 0.0, 0.5 * size));
            Aabb {
                lo: [c[0] - h[0], c[1] - h[1], c[2] - h[2]],
                hi: [c[0] + h[0], c[1] + h[1], c[2] + h[2]],
            }
        })
        .collect();
    for k in 0..n / 10 {
        out[n - 1 - k] = out[k];
    }
    out
}

fn sorted(mut v: Vec<u32>) -> Vec<u32> {
    v.sort_unstable();
    v
}

/// Candidates must contain every exact answer and nothing twice.
fn assert_superset(cand: &[u32], exact: &[u32], what: &str) {
    let c = sorted(cand.to_vec());
    assert!(
        c.windows(2).all(|w| w[0] < w[1]),
        "{what}: duplicate candidates"
    );
    for i in exact {
        assert!(c.binary_search(i).is_ok(), "{what}: item {i} missed");
    }
}

#[test]
fn box_queries_match_brute_force() {
    for (seed, n, leaf) in [(1, 0, 8), (2, 1, 8), (3, 7, 1), (4, 300, 4), (5, 5000, 8)] {
        let b = boxes(seed, n, 0.2);
        let bvh = Bvh::build_with_leaf(&b, leaf);
        assert_eq!(bvh.len(), n);
        assert_eq!(bvh.is_empty(), n == 0);
        assert_eq!(
            sorted(bvh.items_in_order().to_vec()),
            (0..n as u32).collect::<Vec<_>>()
        );
        let mut rng = Pcg64::seed_from_u64(seed + 100);
        for _ in 0..200 {
            let q = Aabb::of(&[point(&mut rng, 1.2), point(&mut rng, 1.2)]).inflated(-0.3);
            let exact: Vec<u32> = (0..n as u32)
                .filter(|&i| b[i as usize].overlaps(&q))
                .collect();
            let mut cand = vec![u32::MAX];
            bvh.query(&q, &mut cand);
            assert_eq!(cand[0], u32::MAX, "query appends");
            assert_superset(&cand[1..], &exact, "box query");
            let mut out = vec![u32::MAX];
            bvh.query_exact(&q, &b, &mut out);
            assert_eq!(out[1..], exact[..], "exact box query, in id order");
        }
    }
}

#[test]
fn radius_queries_match_brute_force() {
    let b = boxes(6, 2000, 0.15);
    let bvh = Bvh::build(&b);
    let mut rng = Pcg64::seed_from_u64(7);
    let mut hits = 0;
    for _ in 0..300 {
        let o = point(&mut rng, 1.5);
        let r = uniform(&mut rng, 0.0, 0.4);
        let exact: Vec<u32> = (0..b.len() as u32)
            .filter(|&i| b[i as usize].distance2(o) <= r * r)
            .collect();
        hits += exact.len();
        let mut cand = Vec::new();
        bvh.query_near(o, r, &mut cand);
        assert_superset(&cand, &exact, "radius query");
    }
    assert!(hits > 200, "{hits} hits: the test should exercise hits");
}

#[test]
fn closest_is_the_smallest_distance_then_id() {
    let b = boxes(8, 3000, 0.05);
    let bvh = Bvh::build_with_leaf(&b, CLOSEST_LEAF);
    let mut rng = Pcg64::seed_from_u64(9);
    for k in 0..300 {
        let p = point(&mut rng, 1.3);
        // Box distance (many exact ties: zero inside overlapping boxes, the duplicates).
        let d2 = |i: u32| b[i as usize].distance2(p);
        let brute = (0..b.len() as u32)
            .map(|i| (d2(i), i))
            .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)))
            .unwrap();
        assert_eq!(bvh.closest(p, d2), Some((brute.1, brute.0)));
        // An exact distance above the box distance: to the box's centre.
        let centre = |i: u32| {
            let c = [0, 1, 2].map(|a| 0.5 * (b[i as usize].lo[a] + b[i as usize].hi[a]));
            dot(sub(p, c), sub(p, c))
        };
        let brute = (0..b.len() as u32)
            .map(|i| (centre(i), i))
            .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)))
            .unwrap();
        assert_eq!(bvh.closest(p, centre), Some((brute.1, brute.0)));
        // Within a bound: the same answer when it is within, else none.
        let max = if k % 2 == 0 { brute.0 } else { 0.9 * brute.0 };
        let within = bvh.closest_within(p, max, centre);
        assert_eq!(within, (brute.0 <= max).then_some((brute.1, brute.0)));
    }
    assert!(Bvh::build(&[]).closest([0.0; 3], |_| 0.0).is_none());
}

#[test]
fn closest_box_on_a_grid_with_index_ties() {
    // A grid of boxes and a copy of the first one at the end: equal distances go to the
    // smaller index.
    let b: Vec<Aabb> = (0..50)
        .map(|i| {
            let (x, y) = ((i % 7) as f64, (i / 7) as f64);
            Aabb {
                lo: [x, y, 0.0],
                hi: [x + 0.5, y + 0.5, 0.5],
            }
        })
        .chain(std::iter::once(Aabb {
            lo: [0.0; 3],
            hi: [0.5; 3],
        }))
        .collect();
    let bvh = Bvh::build(&b);
    for q in [[0.2, 0.2, 0.2], [3.3, 2.7, -1.0], [10.0, 10.0, 10.0]] {
        let dist = |i: u32| b[i as usize].distance2(q);
        let brute = (0..b.len() as u32)
            .map(|i| (dist(i), i))
            .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)))
            .unwrap();
        assert_eq!(bvh.closest(q, dist), Some((brute.1, brute.0)));
    }
}

#[test]
fn refit_and_grown_items_stay_conservative() {
    let mut b = boxes(10, 1500, 0.1);
    let mut bvh = Bvh::build(&b);
    let mut rng = Pcg64::seed_from_u64(11);
    // Move every box, refit, and grow a few further.
    for bb in b.iter_mut() {
        let d = point(&mut rng, 0.3);
        *bb = bb.union(&Aabb {
            lo: [bb.lo[0] + d[0], bb.lo[1] + d[1], bb.lo[2] + d[2]],
            hi: [bb.hi[0] + d[0], bb.hi[1] + d[1], bb.hi[2] + d[2]],
        });
    }
    bvh.refit(&b);
    for i in (0..b.len() as u32).step_by(37) {
        let far = Aabb::of(&[point(&mut rng, 1.5)]).inflated(0.05);
        b[i as usize] = b[i as usize].union(&far);
        bvh.grow_item(i, &far);
    }
    let all = b.iter().fold(Aabb::EMPTY, |a, x| a.union(x));
    assert_eq!(bvh.bounds(), all);
    for _ in 0..200 {
        let q = Aabb::of(&[point(&mut rng, 1.5)]).inflated(0.2);
        let exact: Vec<u32> = (0..b.len() as u32)
            .filter(|&i| b[i as usize].overlaps(&q))
            .collect();
        let mut cand = Vec::new();
        bvh.query(&q, &mut cand);
        assert_superset(&cand, &exact, "query after refit");
        let mut out = Vec::new();
        bvh.query_exact(&q, &b, &mut out);
        assert_eq!(out, exact);
    }
}

#[test]
fn the_tree_does_not_depend_on_the_thread_count() {
    // Over the parallel-build threshold, so subtrees are built on both threads.
    let b = boxes(12, 20_000, 0.02);
    let build = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| Bvh::build(&b))
    };
    let (one, two) = (build(1), build(2));
    assert_eq!(one.items_in_order(), two.items_in_order());
    let mut rng = Pcg64::seed_from_u64(13);
    for _ in 0..100 {
        let q = Aabb::of(&[point(&mut rng, 1.0)]).inflated(0.1);
        let (mut a, mut c) = (Vec::new(), Vec::new());
        one.query(&q, &mut a);
        two.query(&q, &mut c);
        assert_eq!(a, c, "same candidates in the same order");
    }
}

#[test]
fn aabb_helpers() {
    let a = Aabb::of(&[[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]);
    assert_eq!(a.lo, [0.0; 3]);
    assert_eq!(a.hi, [1.0, 2.0, 3.0]);
    assert_eq!(Aabb::of(&[]), Aabb::EMPTY);
    assert_eq!(Aabb::EMPTY.union(&a), a);
    assert!(!Aabb::EMPTY.overlaps(&a));
    let b = Aabb::of(&[[1.0, 2.0, 3.0], [4.0, 4.0, 4.0]]);
    assert!(a.overlaps(&b), "closed boxes touching at a corner");
    assert_eq!(a.distance2([0.5, 1.0, 1.0]), 0.0);
    assert_eq!(a.distance2([-1.0, 4.0, 3.0]), 1.0 + 4.0);
    let c = Aabb::of(&[[3.0, 0.0, 5.0], [4.0, 1.0, 6.0]]);
    assert_eq!(a.box_distance2(&c), 4.0 + 4.0);
    assert_eq!(c.box_distance2(&a), 4.0 + 4.0);
    assert_eq!(a.box_distance2(&b), 0.0);
    assert_eq!(a.inflated(0.5).lo, [-0.5; 3]);
    let mut g = a;
    g.grow([-1.0, 5.0, 0.0]);
    assert_eq!((g.lo, g.hi), ([-1.0, 0.0, 0.0], [1.0, 5.0, 3.0]));
}

/// A fan of triangles in different planes (`n` + 2 vertices), and random extra triangles.
fn triangles(n: u32, seed: u64) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut v: Vec<Vec3> = (0..n + 2)
        .map(|i| {
            let t = i as f64 * 0.7;
            [
                t.cos() * (1.0 + 0.1 * i as f64),
                t.sin(),
                0.3 * (t * 1.3).sin(),
            ]
        })
        .collect();
    let mut f: Vec<[u32; 3]> = (0..n).map(|i| [i, i + 1, i + 2]).collect();
    let mut rng = Pcg64::seed_from_u64(seed);
    for _ in 0..n {
        let c = point(&mut rng, 2.0);
        let k = v.len() as u32;
        for _ in 0..3 {
            let d = point(&mut rng, 0.2);
            v.push([c[0] + d[0], c[1] + d[1], c[2] + d[2]]);
        }
        f.push([k, k + 1, k + 2]);
    }
    (v, f)
}

#[test]
fn triangle_closest_point_matches_brute_force() {
    let (v, f) = triangles(200, 14);
    let bvh = TriangleBvh::build(&v, &f);
    assert_eq!(bvh.len(), f.len());
    let mut rng = Pcg64::seed_from_u64(15);
    for i in 0..500 {
        // Random points, and points exactly on vertices (distance 0, shared by faces).
        let p = if i % 10 == 0 {
            v[i % 202]
        } else {
            point(&mut rng, 3.0)
        };
        let (d2b, fb, cb) = f
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let c =
                    closest_point_triangle(p, v[t[0] as usize], v[t[1] as usize], v[t[2] as usize])
                        .0;
                (dot(sub(p, c), sub(p, c)), k as u32, c)
            })
            .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)))
            .unwrap();
        assert_eq!(bvh.closest(p), (d2b, cb, fb), "at {p:?}");
        assert_eq!(bvh.closest_within(p, d2b), Some((d2b, cb, fb)));
        if d2b > 0.0 {
            assert_eq!(bvh.closest_within(p, 0.5 * d2b), None);
        }
    }
    let (d2, x, face) = bvh.closest([f64::NAN, 0.0, 0.0]);
    assert!(d2.is_nan() && x[0].is_nan() && face == u32::MAX);
}

#[test]
fn triangles_near_a_box_match_brute_force() {
    let (v, f) = triangles(300, 16);
    let bvh = TriangleBvh::build(&v, &f);
    let all = f.iter().fold(Aabb::EMPTY, |a, t| {
        a.union(&Aabb::of(&t.map(|i| v[i as usize])))
    });
    assert_eq!(bvh.bounds(), all);
    let mut rng = Pcg64::seed_from_u64(17);
    let mut found = 0;
    for _ in 0..300 {
        let bb = Aabb::of(&[point(&mut rng, 2.5)]).inflated(uniform(&mut rng, 0.0, 0.3));
        let max_d2 = uniform(&mut rng, 0.0, 0.1);
        let exact: Vec<u32> = (0..f.len() as u32)
            .filter(|&k| {
                let tb = Aabb::of(&f[k as usize].map(|i| v[i as usize]));
                assert_eq!(bvh.triangle_box(k), tb);
                tb.box_distance2(&bb) <= max_d2
            })
            .collect();
        found += exact.len();
        assert_eq!(sorted(bvh.triangles_near_box(&bb, max_d2)), exact);
        assert_eq!(bvh.any_near_box(&bb, max_d2), !exact.is_empty());
    }
    assert!(found > 100, "{found}: the test should find triangles");
    assert_eq!(bvh.triangle(0), f[0].map(|i| v[i as usize]));
}
