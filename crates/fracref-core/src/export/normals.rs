//! Face-corner normals of the exported fragments: the corners that share one normal (smooth
//! fans, grouped once at rest) and the normals moved by the rig at every frame.

use rayon::prelude::*;

use super::ExportError;

/// The smooth fans of a triangle mesh: corner `3 f + i` (vertex `faces[f][i]`) gets a label
/// `0..k`, equal for the corners around a vertex that are joined through edges whose two
/// faces are of the same `kind` and meet at an angle whose cosine is at least `cos_crease`
/// (`unit_normals` per face); every other edge is a crease. Labels are numbered in the order
/// of their first corner, so the result is deterministic and each fragment's labels (its
/// corners being one run) are one run too. An edge with more than two faces joins its faces
/// in sorted order, pairwise. Serial apart from the edge sort.
pub fn smooth_fans(
    faces: &[[u32; 3]],
    kind: &[u8],
    unit_normals: &[[f64; 3]],
    cos_crease: f64,
) -> Result<Vec<u32>, ExportError> {
    let m = faces.len();
    if kind.len() != m || unit_normals.len() != m {
        return Err(ExportError::Shape(
            "smooth_fans: one kind and one normal per face".into(),
        ));
    }
    let corners = 3 * m;
    if corners > u32::MAX as usize {
        return Err(ExportError::Shape("smooth_fans: too many corners".into()));
    }
    // Half-edges (corner h: from faces[h / 3][h % 3] to the next corner's vertex), sorted by
    // their undirected edge, ties by half-edge: the two of an edge are neighbours.
    let vertex = |h: usize| faces[h / 3][h % 3];
    let next = |h: usize| h - h % 3 + (h % 3 + 1) % 3;
    let mut half: Vec<(u64, u32)> = (0..corners)
        .map(|h| {
            let (a, b) = (vertex(h) as u64, vertex(next(h)) as u64);
            ((a.min(b) << 32) | a.max(b), h as u32)
        })
        .collect();
    half.par_sort_unstable();
    let mut parent: Vec<u32> = (0..corners as u32).collect();
    fn root(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            let up = parent[parent[i as usize] as usize];
            parent[i as usize] = up; // path halving
            i = up;
        }
        i
    }
    let join = |parent: &mut Vec<u32>, a: usize, b: usize| {
        let (ra, rb) = (root(parent, a as u32), root(parent, b as u32));
        // The smaller root wins, so the union does not depend on the order of joins.
        let (lo, hi) = (ra.min(rb), ra.max(rb));
        parent[hi as usize] = lo;
    };
    for w in half.windows(2) {
        if w[0].0 != w[1].0 {
            continue;
        }
        let (h1, h2) = (w[0].1 as usize, w[1].1 as usize);
        let (f1, f2) = (h1 / 3, h2 / 3);
        let (n1, n2) = (unit_normals[f1], unit_normals[f2]);
        let cos = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2];
        if kind[f1] != kind[f2] || !(cos >= cos_crease) {
            continue;
        }
        // The corners of the edge's two vertices in the two faces, matched by vertex (so
        // whatever the faces' orientation): a half-edge's start corner is itself, its end
        // corner the next one.
        let (x, y) = (vertex(h1), vertex(next(h1)));
        let at = |h: usize, v: u32| if vertex(h) == v { h } else { next(h) };
        join(&mut parent, h1, at(h2, x));
        join(&mut parent, next(h1), at(h2, y));
    }
    let mut label = vec![u32::MAX; corners];
    let mut fan = vec![0u32; corners];
    let mut count = 0u32;
    for (c, f) in fan.iter_mut().enumerate() {
        let r = root(&mut parent, c as u32) as usize;
        if label[r] == u32::MAX {
            label[r] = count;
            count += 1;
        }
        *f = label[r];
    }
    Ok(fan)
}

/// Normals moved by the rig (see `fracref.export.normals`): value `i` follows tet
/// `quads[q_before[i]]` before `switch[i]` and `quads[q_after[i]]` from then on; its normal is
/// `cof(Ds) m` normalised, with `Ds` the tet's edge matrix at `frame` (the sign of its
/// determinant taken out) and `m` the value's precomputed rest term for that side. Parallel
/// over values; `out` has one row per value.
#[allow(clippy::too_many_arguments)]
pub fn move_normals(
    frame: &[[f64; 3]],
    quads: &[[i64; 4]],
    q_before: &[i64],
    q_after: &[i64],
    m_before: &[[f64; 3]],
    m_after: &[[f64; 3]],
    switch: &[f64],
    time: f64,
    out: &mut [[f32; 3]],
) -> Result<(), ExportError> {
    let k = out.len();
    if [
        q_before.len(),
        q_after.len(),
        m_before.len(),
        m_after.len(),
        switch.len(),
    ]
    .iter()
    .any(|&n| n != k)
    {
        return Err(ExportError::Shape(
            "move_normals: one entry per value in every array".into(),
        ));
    }
    let node = |i: i64| -> Result<[f64; 3], ExportError> {
        frame
            .get(usize::try_from(i).unwrap_or(usize::MAX))
            .copied()
            .ok_or_else(|| {
                ExportError::Shape(format!(
                    "node {i} is outside the frame of {} nodes",
                    frame.len()
                ))
            })
    };
    let cof: Vec<[[f64; 3]; 3]> = quads
        .par_iter()
        .map(|q| {
            let p0 = node(q[0])?;
            let e = |i: usize| -> Result<[f64; 3], ExportError> {
                let p = node(q[i])?;
                Ok([p[0] - p0[0], p[1] - p0[1], p[2] - p0[2]])
            };
            let (a, b, c) = (e(1)?, e(2)?, e(3)?);
            let cross = |u: [f64; 3], v: [f64; 3]| {
                [
                    u[1] * v[2] - u[2] * v[1],
                    u[2] * v[0] - u[0] * v[2],
                    u[0] * v[1] - u[1] * v[0],
                ]
            };
            let (bc, ca, ab) = (cross(b, c), cross(c, a), cross(a, b));
            let det = a[0] * bc[0] + a[1] * bc[1] + a[2] * bc[2];
            let s = if det < 0.0 { -1.0 } else { 1.0 };
            // Columns b×c, c×a, a×b, stored as columns: cof[col][row].
            Ok([bc.map(|x| s * x), ca.map(|x| s * x), ab.map(|x| s * x)])
        })
        .collect::<Result<_, _>>()?;
    let u = cof.len();
    let pick = |q: i64| usize::try_from(q).ok().filter(|&q| q < u);
    out.par_iter_mut().enumerate().try_for_each(|(i, o)| {
        let (q, m) = if time >= switch[i] {
            (q_after[i], m_after[i])
        } else {
            (q_before[i], m_before[i])
        };
        let c = &cof[pick(q)
            .ok_or_else(|| ExportError::Shape(format!("value {i} names tet {q} of {u}")))?];
        let n = [0, 1, 2].map(|r| c[0][r] * m[0] + c[1][r] * m[1] + c[2][r] * m[2]);
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let s = if len > 0.0 { 1.0 / len } else { 0.0 };
        *o = n.map(|x| (x * s) as f32);
        Ok(())
    })
}
