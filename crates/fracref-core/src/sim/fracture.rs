//! The fracture criterion: which faces separate in a substep.
//!
//! Three rules make the solver break things into cracks rather than dust:
//!
//! - **Nonlocal stress.** A face compares the stress averaged over a neighbourhood of about two
//!   elements (tets whose rest centroids lie within [`NONLOCAL_RADIUS`] mean edges, weighted by
//!   volume and a smooth bell `(1 − d²/R²)²`, and only tets still joined to the tet through
//!   unseparated faces) with its strength, so one overloaded tet does not shatter.
//! - **Propagation.** A face on a crack front (sharing an edge with an open face, at most about
//!   60° from its plane, see [`FRONT_COS`]) separates at
//!   [`PROPAGATE`] × its strength, the stress concentration at a crack tip that the averaging
//!   smooths out; elsewhere a crack may nucleate at full strength, at most [`NUCLEATE`] per
//!   substep. Cracks therefore grow from the most overloaded face into its neighbours instead of
//!   opening independent faces everywhere.
//! - **Minimum piece.** A face is not separated when that would cut off a group of tets
//!   (through unseparated faces) smaller than `min_volume`, so nothing smaller than the minimum
//!   piece ever breaks off.
//!
//! Besides the traction, a face separates when its normal stretch (the local stretch of its two
//! tets along the face's rest normal) passes `1 + (crack_stretch − 1) × its relative strength`:
//! an element stretched beyond what its material allows breaks rather than turning into a spike.
//!
//! Everything is deterministic: candidates are sorted by their overload, ties by face index.

// Index loops over 3 × 3 matrices and parallel per-tet arrays read as the math they implement.
#![allow(clippy::needless_range_loop)]

use rayon::prelude::*;

use super::solver::M3;
use crate::mesh::tet::{signed_volume, RestFaces, TET_FACES};
use crate::mesh::vec3::{cross, distance, dot, norm, scale, sub, Vec3};
use crate::mesh::UnionFind;

/// Radius of the nonlocal average, in mean rest edge lengths (about two elements across).
pub const NONLOCAL_RADIUS: f64 = 1.0;
/// Fraction of its strength at which a face on a crack front separates.
pub const PROPAGATE: f64 = 0.8;
/// A face continues a crack only when its normal is within about 60° of the open face's
/// (`|n · n'| ≥ FRONT_COS`): cracks grow as sheets, not as clouds of damage.
pub const FRONT_COS: f64 = 0.5;
/// Most new cracks started per substep (fronts grow on top of these).
pub const NUCLEATE: usize = 2;
/// Radius, in mean rest edges, around a separated face within which no new crack starts (the
/// stress there is relieved by the crack, or will be once it grows).
pub const SHADOW_RADIUS: f64 = 3.0;
/// The fewest tets a piece may have, whatever `min_piece` says.
pub const MIN_PIECE_TETS: usize = 6;

/// Per-face fracture state and the precomputed neighbourhoods.
pub(crate) struct Fracture {
    /// Interior faces sharing an edge with each face (CSR).
    nbr_start: Vec<u32>,
    nbr: Vec<u32>,
    /// Interior face index of each tet's local faces (`u32::MAX`: boundary).
    tet_face: Vec<[u32; 4]>,
    /// Nonlocal neighbourhood of each tet (CSR), itself included, with weights.
    nl_start: Vec<u32>,
    nl: Vec<u32>,
    nl_w: Vec<f64>,
    /// Tets within [`SHADOW_RADIUS`] of each tet (CSR), and whether a separated face lies that
    /// near: no new crack starts there.
    shadow_start: Vec<u32>,
    shadow: Vec<u32>,
    shadowed: Vec<bool>,
    /// Rest unit normal of each interior face.
    normal: Vec<Vec3>,
    /// Traction strength of each face (material strength × multiplier × jitter).
    strength: Vec<f64>,
    /// Stretch at which each face separates (`INFINITY`: never by stretch).
    stretch_limit: Vec<f64>,
    /// Rest volume of each tet.
    volume: Vec<f64>,
    /// Smallest group of tets that may break off.
    min_volume: f64,
    /// Mean rest edge length of the tets (each tet's six edges).
    pub mean_edge: f64,
    /// Faces separated so far.
    pub flagged: Vec<bool>,
    /// Faces sharing an edge with a separated face.
    front: Vec<bool>,
    /// Component of each tet through unseparated faces.
    comp: Vec<u32>,
    /// Lowest face threshold (strength × PROPAGATE), for the cheap early-out.
    min_threshold: f64,
    // Scratch.
    mark: Vec<u32>,
    stamp: u32,
    queue: Vec<u32>,
}

impl Fracture {
    /// `strength`: per-face traction strength; `stretch_limit`: per-face stretch at failure;
    /// `min_piece`: the smallest piece as a fraction of the total volume (floored at
    /// [`MIN_PIECE_TETS`] mean tets).
    pub fn new(
        rest: &[Vec3],
        tets: &[[u32; 4]],
        faces: &RestFaces,
        strength: Vec<f64>,
        stretch_limit: Vec<f64>,
        min_piece: f64,
    ) -> Self {
        let m = tets.len();
        let k = faces.interior.len();
        let mut tet_face = vec![[u32::MAX; 4]; m];
        let mut normal = Vec::with_capacity(k);
        let mut edge_faces: Vec<([u32; 2], u32)> = Vec::with_capacity(3 * k);
        for (fi, [a, b]) in faces.interior.iter().enumerate() {
            tet_face[a.tet as usize][a.local as usize] = fi as u32;
            tet_face[b.tet as usize][b.local as usize] = fi as u32;
            let nodes = a.nodes(tets);
            let p = nodes.map(|v| rest[v as usize]);
            let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
            let l = norm(n);
            normal.push(if l > 0.0 { scale(n, 1.0 / l) } else { [0.0; 3] });
            for e in 0..3 {
                let (u, v) = (nodes[e], nodes[(e + 1) % 3]);
                edge_faces.push(([u.min(v), u.max(v)], fi as u32));
            }
        }
        edge_faces.sort_unstable();
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); k];
        let mut i = 0;
        while i < edge_faces.len() {
            let mut j = i;
            while j < edge_faces.len() && edge_faces[j].0 == edge_faces[i].0 {
                j += 1;
            }
            for x in i..j {
                for y in i..j {
                    if x != y {
                        lists[edge_faces[x].1 as usize].push(edge_faces[y].1);
                    }
                }
            }
            i = j;
        }
        let mut nbr_start = vec![0u32];
        let mut nbr = Vec::new();
        for mut l in lists {
            l.sort_unstable();
            l.dedup();
            nbr.extend_from_slice(&l);
            nbr_start.push(nbr.len() as u32);
        }
        // Nonlocal neighbourhoods from rest centroids binned on a grid of the radius.
        let mut edge_sum = 0.0;
        let mut volume = Vec::with_capacity(m);
        let mut centroid = Vec::with_capacity(m);
        for t in tets {
            let p = t.map(|v| rest[v as usize]);
            for (x, y) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
                edge_sum += distance(p[x], p[y]);
            }
            volume.push(signed_volume(p[0], p[1], p[2], p[3]).abs());
            centroid.push([0, 1, 2].map(|c| 0.25 * (p[0][c] + p[1][c] + p[2][c] + p[3][c])));
        }
        let mean_edge = edge_sum / (6.0 * m.max(1) as f64);
        let radius = NONLOCAL_RADIUS * mean_edge;
        let (nl_start, nl, dist) = within(&centroid, radius);
        let nl_w: Vec<f64> = nl
            .iter()
            .zip(&dist)
            .map(|(&s, &d)| volume[s as usize] * (1.0 - (d / radius).powi(2)).powi(2))
            .collect();
        let (shadow_start, shadow, _) = within(&centroid, SHADOW_RADIUS * mean_edge);
        let total: f64 = volume.iter().sum();
        let mean = total / m.max(1) as f64;
        let min_threshold = strength.iter().fold(f64::INFINITY, |a, &b| a.min(b)) * PROPAGATE;
        let mut fr = Fracture {
            nbr_start,
            nbr,
            tet_face,
            nl_start,
            nl,
            nl_w,
            shadow_start,
            shadow,
            shadowed: vec![false; m],
            normal,
            strength,
            stretch_limit,
            volume,
            min_volume: (min_piece * total).max(MIN_PIECE_TETS as f64 * mean),
            mean_edge,
            flagged: vec![false; k],
            front: vec![false; k],
            comp: vec![0; m],
            min_threshold,
            mark: vec![0; m],
            stamp: 0,
            queue: Vec::new(),
        };
        fr.components(faces);
        fr
    }

    /// Recompute the components through unseparated faces.
    fn components(&mut self, faces: &RestFaces) {
        let m = self.comp.len();
        let mut sets = UnionFind::new(m);
        for (fi, [a, b]) in faces.interior.iter().enumerate() {
            if !self.flagged[fi] {
                sets.union(a.tet, b.tet);
            }
        }
        for t in 0..m {
            self.comp[t] = sets.find(t as u32);
        }
    }

    /// Whether the tets reached from `start` through unseparated faces hold at least the
    /// minimum piece volume (searching no further than that).
    fn big_enough(&mut self, faces: &RestFaces, start: u32) -> bool {
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.mark.fill(0);
            self.stamp = 1;
        }
        self.queue.clear();
        self.queue.push(start);
        self.mark[start as usize] = self.stamp;
        let mut vol = 0.0;
        let mut head = 0;
        while head < self.queue.len() {
            let t = self.queue[head] as usize;
            head += 1;
            vol += self.volume[t];
            if vol >= self.min_volume {
                return true;
            }
            for l in 0..4 {
                let fi = self.tet_face[t][l];
                if fi == u32::MAX || self.flagged[fi as usize] {
                    continue;
                }
                let [a, b] = faces.interior[fi as usize];
                let o = if a.tet as usize == t { b.tet } else { a.tet };
                if self.mark[o as usize] != self.stamp {
                    self.mark[o as usize] = self.stamp;
                    self.queue.push(o);
                }
            }
        }
        false
    }

    /// One fracture step. `stress[t]`: Cauchy stress of tet `t` rotated back to the rest frame
    /// (`Rᵀ σ R`, so neighbours' stresses can be averaged and compared with rest normals); `strain[t]`: its right
    /// Cauchy–Green tensor `FᵀF` relative to the original rest shape; `tension[t]`: an upper
    /// bound of any normal traction of `stress[t]` (its Frobenius norm). Flags at most
    /// `max_sep` faces and returns them.
    pub fn step(
        &mut self,
        faces: &RestFaces,
        stress: &[M3],
        strain: &[M3],
        tension: &[f64],
        max_sep: usize,
    ) -> Vec<usize> {
        let m = stress.len();
        // Nonlocal stress where some neighbour could reach a threshold (an upper bound test):
        // the neighbourhoods are symmetric, so those are the neighbours of the tets that do;
        // per tet and per face in parallel (each reads the others only), in order.
        let mut hot = vec![false; m];
        for (s, &ts) in tension.iter().enumerate() {
            if ts >= self.min_threshold {
                for &t in &self.nl[self.nl_start[s] as usize..self.nl_start[s + 1] as usize] {
                    hot[t as usize] = true;
                }
            }
        }
        let avg: Vec<Option<M3>> = (0..m)
            .into_par_iter()
            .map(|t| {
                if !hot[t] {
                    return None;
                }
                let range = self.nl_start[t] as usize..self.nl_start[t + 1] as usize;
                let mut sum = [[0.0; 3]; 3];
                let mut wsum = 0.0;
                for i in range {
                    let s = self.nl[i] as usize;
                    if self.comp[s] != self.comp[t] {
                        continue;
                    }
                    let w = self.nl_w[i];
                    wsum += w;
                    for r in 0..3 {
                        for c in 0..3 {
                            sum[r][c] += w * stress[s][r][c];
                        }
                    }
                }
                (wsum > 0.0).then(|| sum.map(|row| row.map(|x| x / wsum)))
            })
            .collect();
        let mut candidates: Vec<(f64, bool, usize)> = faces
            .interior
            .par_iter()
            .enumerate()
            .filter_map(|(fi, [a, b])| {
                if self.flagged[fi] {
                    return None;
                }
                let (ta, tb) = (a.tet as usize, b.tet as usize);
                let nv = self.normal[fi];
                let mut ratio: f64 = 0.0;
                if let (Some(sa), Some(sb)) = (&avg[ta], &avg[tb]) {
                    let mut tn = 0.0;
                    for r in 0..3 {
                        for c in 0..3 {
                            tn += nv[r] * 0.5 * (sa[r][c] + sb[r][c]) * nv[c];
                        }
                    }
                    ratio = tn / self.strength[fi];
                }
                let limit = self.stretch_limit[fi];
                if limit.is_finite() {
                    let (ca, cb) = (&strain[ta], &strain[tb]);
                    let mut s2 = 0.0;
                    for r in 0..3 {
                        for c in 0..3 {
                            s2 += nv[r] * 0.5 * (ca[r][c] + cb[r][c]) * nv[c];
                        }
                    }
                    let stretch = s2.max(0.0).sqrt();
                    ratio = ratio.max((stretch - 1.0) / (limit - 1.0));
                }
                let front = self.front[fi];
                let need = if front { PROPAGATE } else { 1.0 };
                (ratio > need).then_some((ratio / need, front, fi))
            })
            .collect();
        if candidates.is_empty() {
            return Vec::new();
        }
        candidates.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.2.cmp(&y.2)));
        let mut taken = Vec::new();
        let mut nucleated = 0;
        for &(_, front, fi) in &candidates {
            if taken.len() == max_sep {
                break;
            }
            let [a, b] = faces.interior[fi];
            if !front
                && (nucleated == NUCLEATE
                    || self.shadowed[a.tet as usize]
                    || self.shadowed[b.tet as usize])
            {
                continue;
            }
            self.flagged[fi] = true;
            if !(self.big_enough(faces, a.tet) && self.big_enough(faces, b.tet)) {
                self.flagged[fi] = false;
                continue;
            }
            if !front {
                nucleated += 1;
            }
            taken.push(fi);
        }
        if !taken.is_empty() {
            for &fi in &taken {
                for j in self.nbr_start[fi] as usize..self.nbr_start[fi + 1] as usize {
                    let g = self.nbr[j] as usize;
                    if dot(self.normal[g], self.normal[fi]).abs() >= FRONT_COS {
                        self.front[g] = true;
                    }
                }
                for side in faces.interior[fi] {
                    let t = side.tet as usize;
                    for j in self.shadow_start[t] as usize..self.shadow_start[t + 1] as usize {
                        self.shadowed[self.shadow[j] as usize] = true;
                    }
                }
            }
            self.components(faces);
        }
        taken
    }
}

/// Outward unit normal of local face `l` of a tet with corners `p` (any orientation).
pub(crate) fn outward_normal(p: [Vec3; 4], l: usize) -> Vec3 {
    let f = TET_FACES[l];
    let n = cross(sub(p[f[1]], p[f[0]]), sub(p[f[2]], p[f[0]]));
    let n = if dot(n, sub(p[l], p[f[0]])) > 0.0 {
        scale(n, -1.0)
    } else {
        n
    };
    let len = norm(n);
    if len > 0.0 {
        scale(n, 1.0 / len)
    } else {
        [0.0; 3]
    }
}

/// For each point, the points within `radius` of it (itself included; symmetric: `s` is in the
/// list of `t` exactly when `t` is in that of `s`), in index order, as CSR
/// `(start, items, distances)`; points binned on a grid of the radius.
fn within(centroid: &[Vec3], radius: f64) -> (Vec<u32>, Vec<u32>, Vec<f64>) {
    let key = |c: Vec3| c.map(|x| (x / radius).floor() as i64);
    let mut binned: Vec<([i64; 3], u32)> = centroid
        .iter()
        .enumerate()
        .map(|(t, &c)| (key(c), t as u32))
        .collect();
    binned.sort_unstable();
    let mut start = vec![0u32];
    let mut items = Vec::new();
    let mut dist = Vec::new();
    let mut found: Vec<(u32, f64)> = Vec::new();
    for &ct in centroid {
        let c = key(ct);
        found.clear();
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let q = [c[0] + dx, c[1] + dy, c[2] + dz];
                    let lo = binned.partition_point(|e| e.0 < q);
                    for &(kq, s) in &binned[lo..] {
                        if kq != q {
                            break;
                        }
                        let d = distance(ct, centroid[s as usize]);
                        if d < radius {
                            found.push((s, d));
                        }
                    }
                }
            }
        }
        found.sort_unstable_by_key(|e| e.0);
        for &(s, d) in &found {
            items.push(s);
            dist.push(d);
        }
        start.push(items.len() as u32);
    }
    (start, items, dist)
}
