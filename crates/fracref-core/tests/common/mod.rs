//! Procedural fixtures shared by the integration tests: a block of Kuhn-subdivided cubes,
//! fractured along faces chosen by a predicate, with pieces moving apart after a time.
#![allow(dead_code)]

use fracref_core::lowres::LowresAnimation;
use fracref_core::mesh::tet::{duplicate_nodes, signed_volume, RestFaces};
use fracref_core::mesh::vec3::{add, scale, Vec3};

/// A block of `n[0] × n[1] × n[2]` cubes of side `h`, six positively oriented tets per cube
/// (the Kuhn subdivision, face-conforming across cubes).
pub fn kuhn_block(n: [usize; 3], h: f64) -> (Vec<Vec3>, Vec<[u32; 4]>) {
    let id = |i: usize, j: usize, k: usize| (i + (n[0] + 1) * (j + (n[1] + 1) * k)) as u32;
    let mut rest = Vec::new();
    for k in 0..=n[2] {
        for j in 0..=n[1] {
            for i in 0..=n[0] {
                rest.push([i as f64 * h, j as f64 * h, k as f64 * h]);
            }
        }
    }
    let perms = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut tets = Vec::new();
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                for p in perms {
                    let mut c = [i, j, k];
                    let mut t = [id(c[0], c[1], c[2]); 4];
                    for (s, &axis) in p.iter().enumerate() {
                        c[axis] += 1;
                        t[s + 1] = id(c[0], c[1], c[2]);
                    }
                    let v = t.map(|x| rest[x as usize]);
                    if signed_volume(v[0], v[1], v[2], v[3]) < 0.0 {
                        t.swap(2, 3);
                    }
                    tets.push(t);
                }
            }
        }
    }
    (rest, tets)
}

/// Centroid of a tet.
pub fn centroid(rest: &[Vec3], t: [u32; 4]) -> Vec3 {
    let mut c = [0.0; 3];
    for v in t {
        c = add(c, rest[v as usize]);
    }
    scale(c, 0.25)
}

/// Fracture `tets` along every interior face for which `separate(centroid_a, centroid_b,
/// face_centroid)` holds; returns (rest positions, tets, node_origin) after duplication.
pub fn fracture(
    rest: &[Vec3],
    tets: &[[u32; 4]],
    separate: impl Fn(Vec3, Vec3, Vec3) -> bool,
) -> (Vec<Vec3>, Vec<[u32; 4]>, Vec<u32>) {
    let rv: Vec<u32> = (0..rest.len() as u32).collect();
    let faces = RestFaces::build(tets, &rv);
    let flags: Vec<bool> = faces
        .interior
        .iter()
        .map(|[a, b]| {
            let n = a.nodes(tets);
            let fc = scale(
                add(
                    add(rest[n[0] as usize], rest[n[1] as usize]),
                    rest[n[2] as usize],
                ),
                1.0 / 3.0,
            );
            separate(
                centroid(rest, tets[a.tet as usize]),
                centroid(rest, tets[b.tet as usize]),
                fc,
            )
        })
        .collect();
    let (new_tets, origin) = duplicate_nodes(tets, &rv, &faces, &flags);
    let new_rest = origin.iter().map(|&o| rest[o as usize]).collect();
    (new_rest, new_tets, origin)
}

/// An animation of `frames` frames over one second in which every node moves by
/// `motion(centroid of the first tet using it, t)`.
pub fn animate(
    rest: Vec<Vec3>,
    tets: Vec<[u32; 4]>,
    origin: Option<Vec<u32>>,
    frames: usize,
    motion: impl Fn(Vec3, f64) -> Vec3,
) -> LowresAnimation {
    let times: Vec<f64> = (0..frames)
        .map(|k| k as f64 / (frames - 1).max(1) as f64)
        .collect();
    let mut owner = vec![u32::MAX; rest.len()];
    for (t, tet) in tets.iter().enumerate() {
        for &v in tet {
            if owner[v as usize] == u32::MAX {
                owner[v as usize] = t as u32;
            }
        }
    }
    let mut all = Vec::with_capacity(frames * rest.len());
    for &t in &times {
        for (n, p) in rest.iter().enumerate() {
            let c = centroid(&rest, tets[owner[n] as usize]);
            all.push(add(*p, motion(c, t)));
        }
    }
    LowresAnimation {
        rest_positions: rest,
        tets,
        times,
        frames: all,
        crack_tets: None,
        crack_times: None,
        node_origin: origin,
    }
}

/// Separation after `t0`: a linear ramp of `dir`.
pub fn apart(dir: Vec3, t0: f64, t: f64) -> Vec3 {
    scale(dir, (t - t0).max(0.0))
}

/// A 4 × 2 × 2 block of side-0.5 cubes (2 × 1 × 1 units) split at x = 1 into two pieces; the
/// right piece starts moving at t = 0.5.
pub fn two_pieces(frames: usize) -> LowresAnimation {
    let (rest, tets) = kuhn_block([4, 2, 2], 0.5);
    let (rest, tets, origin) = fracture(&rest, &tets, |a, b, _| (a[0] < 1.0) != (b[0] < 1.0));
    animate(rest, tets, Some(origin), frames, |c, t| {
        if c[0] > 1.0 {
            apart([1.0, 0.0, 0.0], 0.5, t)
        } else {
            [0.0; 3]
        }
    })
}

/// Which of three regions a point is in: x ≥ 1 is 2, else y ≥ 1 is 1, else 0.
pub fn region3(c: Vec3) -> u32 {
    if c[0] >= 1.0 {
        2
    } else if c[1] >= 1.0 {
        1
    } else {
        0
    }
}

/// A 4 × 4 × 2 block (2 × 2 × 1 units) split into three pieces meeting along the line
/// x = y = 1; pieces move apart at t = 0.25 (region 1) and t = 0.5 (region 2).
pub fn three_pieces(frames: usize) -> LowresAnimation {
    let (rest, tets) = kuhn_block([4, 4, 2], 0.5);
    let (rest, tets, origin) = fracture(&rest, &tets, |a, b, _| region3(a) != region3(b));
    animate(rest, tets, Some(origin), frames, |c, t| match region3(c) {
        1 => apart([0.0, 1.0, 0.0], 0.25, t),
        2 => apart([1.0, 0.0, 0.0], 0.5, t),
        _ => [0.0; 3],
    })
}

/// A 4 × 2 × 2 block with a slit: the faces on x = 1 with y < 0.5 are separated, the rest of
/// that plane is intact, so there is one piece. Static frames.
pub fn slit(frames: usize) -> LowresAnimation {
    let (rest, tets) = kuhn_block([4, 2, 2], 0.5);
    let (rest, tets, origin) = fracture(&rest, &tets, |a, b, f| {
        (a[0] < 1.0) != (b[0] < 1.0) && f[1] < 0.5
    });
    animate(rest, tets, Some(origin), frames, |_, _| [0.0; 3])
}

/// An intact block falling under gravity.
pub fn no_crack(frames: usize) -> LowresAnimation {
    let (rest, tets) = kuhn_block([2, 2, 2], 0.5);
    animate(rest, tets, None, frames, |_, t| [0.0, 0.0, -4.9 * t * t])
}
