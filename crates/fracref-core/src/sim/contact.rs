//! Contact between separated pieces.
//!
//! Pieces are the groups of tets joined through shared nodes (what a reader of the animation
//! sees as one piece). Every substep, each node on the boundary of a piece is tested against
//! the boundary tets of the other pieces (the boundary nodes are binned on a uniform grid at their
//! current positions, and each boundary tet looks up the cells its box covers). A node found inside such a tet is pushed out
//! through the nearest of the tet's boundary faces, and the face's three nodes are pushed back
//! by the opposite amount, in proportion to their inverse masses and barycentric weights (a
//! positional point–triangle constraint, as for the ground), with Coulomb friction on the
//! tangential slip.

use crate::mesh::tet::{RestFaces, TET_FACES};
use crate::mesh::vec3::{add, dot, norm, scale, sub, Vec3};
use crate::mesh::UnionFind;

use super::fracture::outward_normal;

pub(crate) struct Contact {
    /// Piece of each tet and node (node-connected components).
    piece_of_tet: Vec<u32>,
    piece_of_node: Vec<u32>,
    pieces: usize,
    /// Local boundary faces of each tet, as a bit mask.
    boundary: Vec<u8>,
    /// For a tet without boundary faces: the local face towards the nearest boundary tet (a
    /// node found inside is walked out through it, one tet per pass).
    exit: Vec<u8>,
    /// Tets tested against (all of them: a node that got past the surface layer is walked out).
    surface_tets: Vec<u32>,
    surface_nodes: Vec<u32>,
    /// Grid cell size (about the largest rest edge).
    cell: f64,
}

fn key(c: [i64; 3]) -> u64 {
    let f = |x: i64| ((x + (1 << 20)) as u64) & ((1 << 21) - 1);
    f(c[0]) | (f(c[1]) << 21) | (f(c[2]) << 42)
}

impl Contact {
    /// `cell`: smallest grid cell size (about the largest tet edge).
    pub fn new(cell: f64) -> Self {
        Contact {
            piece_of_tet: vec![],
            piece_of_node: vec![],
            pieces: 1,
            boundary: vec![],
            exit: vec![],
            surface_tets: vec![],
            surface_nodes: vec![],
            cell,
        }
    }

    /// Pieces (node-connected components) of the current topology.
    pub fn pieces(&self) -> usize {
        self.pieces
    }

    /// Recompute pieces and boundaries after the topology changed.
    pub fn refresh(&mut self, tets: &[[u32; 4]], node_count: usize) {
        let mut sets = UnionFind::new(node_count);
        for t in tets {
            for &v in &t[1..] {
                sets.union(t[0], v);
            }
        }
        let mut id = vec![u32::MAX; node_count];
        let mut count = 0u32;
        self.piece_of_node = vec![u32::MAX; node_count];
        for v in 0..node_count {
            let r = sets.find(v as u32) as usize;
            if id[r] == u32::MAX {
                id[r] = count;
                count += 1;
            }
            self.piece_of_node[v] = id[r];
        }
        self.piece_of_tet = tets
            .iter()
            .map(|t| self.piece_of_node[t[0] as usize])
            .collect();
        // Count pieces that own tets (isolated nodes do not count).
        let mut seen = vec![false; count as usize];
        for &p in &self.piece_of_tet {
            seen[p as usize] = true;
        }
        self.pieces = seen.iter().filter(|&&s| s).count();
        let identity: Vec<u32> = (0..node_count as u32).collect();
        let faces = RestFaces::build(tets, &identity);
        self.boundary = vec![0u8; tets.len()];
        let mut on_surface = vec![false; node_count];
        for f in &faces.boundary {
            self.boundary[f.tet as usize] |= 1 << f.local;
            for v in f.nodes(tets) {
                on_surface[v as usize] = true;
            }
        }
        self.surface_tets = (0..tets.len() as u32).collect();
        // Hops to the nearest boundary tet, breadth first from the boundary.
        let m = tets.len();
        let mut nbr = vec![[u32::MAX; 4]; m];
        for [a, b] in &faces.interior {
            nbr[a.tet as usize][a.local as usize] = b.tet;
            nbr[b.tet as usize][b.local as usize] = a.tet;
        }
        let mut hops = vec![u32::MAX; m];
        let mut queue: Vec<u32> = (0..m as u32)
            .filter(|&t| self.boundary[t as usize] != 0)
            .collect();
        for &t in &queue {
            hops[t as usize] = 0;
        }
        self.exit = vec![0u8; m];
        let mut head = 0;
        while head < queue.len() {
            let t = queue[head] as usize;
            head += 1;
            for l in 0..4 {
                let o = nbr[t][l];
                if o != u32::MAX && hops[o as usize] == u32::MAX {
                    hops[o as usize] = hops[t] + 1;
                    // The face of `o` shared with `t`.
                    let back = (0..4)
                        .find(|&k| nbr[o as usize][k] == t as u32)
                        .unwrap_or(0);
                    self.exit[o as usize] = back as u8;
                    queue.push(o);
                }
            }
        }
        self.surface_nodes = (0..node_count as u32)
            .filter(|&v| on_surface[v as usize])
            .collect();
    }

    /// Push nodes out of the other pieces' tets. Returns the deepest penetration resolved.
    pub fn resolve(
        &self,
        x: &mut [Vec3],
        x_prev: &[Vec3],
        inv_mass: &[f64],
        tets: &[[u32; 4]],
        mu: f64,
    ) -> f64 {
        if self.pieces < 2 {
            return 0.0;
        }
        let h = self.cell;
        // The boundary nodes binned at their current positions.
        let mut grid: Vec<(u64, u32)> = self
            .surface_nodes
            .iter()
            .map(|&i| (key(x[i as usize].map(|v| (v / h).floor() as i64)), i))
            .collect();
        grid.sort_unstable();
        let mut deepest: f64 = 0.0;
        let mut near: Vec<u32> = Vec::new();
        for &t in &self.surface_tets {
            let t = t as usize;
            let tet = tets[t];
            let pt = self.piece_of_tet[t];
            let p0 = tet.map(|v| x[v as usize]);
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            for q in p0 {
                for c in 0..3 {
                    lo[c] = lo[c].min(q[c]);
                    hi[c] = hi[c].max(q[c]);
                }
            }
            let a = lo.map(|v| (v / h).floor() as i64);
            let b = hi.map(|v| (v / h).floor() as i64);
            if (0..3).any(|c| b[c] - a[c] > 4) {
                continue; // a tet torn far out of shape: no contact through it
            }
            near.clear();
            for k in a[2]..=b[2] {
                for j in a[1]..=b[1] {
                    for i in a[0]..=b[0] {
                        let kq = key([i, j, k]);
                        let mut g = grid.partition_point(|e| e.0 < kq);
                        while g < grid.len() && grid[g].0 == kq {
                            let v = grid[g].1;
                            g += 1;
                            let q = x[v as usize];
                            if self.piece_of_node[v as usize] != pt
                                && (0..3).all(|c| q[c] >= lo[c] && q[c] <= hi[c])
                            {
                                near.push(v);
                            }
                        }
                    }
                }
            }
            for &i in &near {
                let i = i as usize;
                let p = tet.map(|v| x[v as usize]);
                let Some(bary) = barycentric(p, x[i]) else {
                    continue;
                };
                if bary.iter().any(|&b| !(b > 0.0)) {
                    continue;
                }
                // The nearest boundary face of the tet; in a tet with none (a node that went
                // deeper than the surface layer), the face towards the nearest boundary tet, a
                // little beyond it, which walks the node a tet closer to the surface each pass.
                let mut best: Option<(f64, usize, Vec3)> = None;
                let deep = self.boundary[t] == 0;
                let mask = if deep {
                    1u8 << self.exit[t]
                } else {
                    self.boundary[t]
                };
                for l in 0..4 {
                    if mask & (1 << l) == 0 {
                        continue;
                    }
                    let n = outward_normal(p, l);
                    let f0 = p[TET_FACES[l][0]];
                    let depth = -dot(sub(x[i], f0), n);
                    if depth >= 0.0 && best.map_or(true, |b| depth < b.0) {
                        best = Some((depth, l, n));
                    }
                }
                let Some((mut depth, l, n)) = best else {
                    continue;
                };
                if deep {
                    depth += 1e-3 * h;
                }
                let fv = TET_FACES[l].map(|c| tet[c] as usize);
                let mut fb = TET_FACES[l].map(|c| bary[c]);
                let s: f64 = fb.iter().sum();
                if !(s > 1e-12) {
                    continue;
                }
                fb = fb.map(|b| b / s);
                let wp = inv_mass[i];
                let wsum = wp + (0..3).map(|k| inv_mass[fv[k]] * fb[k] * fb[k]).sum::<f64>();
                if !(wsum > 0.0) {
                    continue;
                }
                deepest = deepest.max(depth);
                // At most a quarter cell per pass, on both sides alike (momentum is kept): a
                // deep overlap is resolved over a few substeps instead of by a kick that the
                // speed cap would have to clip.
                let lam = depth.min(0.25 * h) / wsum;
                x[i] = add(x[i], scale(n, wp * lam));
                for k in 0..3 {
                    let w = inv_mass[fv[k]] * fb[k];
                    x[fv[k]] = sub(x[fv[k]], scale(n, w * lam));
                }
                // Friction: cancel the relative tangential slip of this substep, up to μ·depth.
                let mut face_move = [0.0; 3];
                for k in 0..3 {
                    face_move = add(face_move, scale(sub(x[fv[k]], x_prev[fv[k]]), fb[k]));
                }
                let rel = sub(sub(x[i], x_prev[i]), face_move);
                let tang = sub(rel, scale(n, dot(rel, n)));
                let slip = norm(tang);
                if slip > 0.0 && mu > 0.0 {
                    let cancel = (mu * depth / slip).min(1.0) / wsum;
                    x[i] = sub(x[i], scale(tang, wp * cancel));
                    for k in 0..3 {
                        let w = inv_mass[fv[k]] * fb[k];
                        x[fv[k]] = add(x[fv[k]], scale(tang, w * cancel));
                    }
                }
            }
        }
        deepest
    }
}

/// Barycentric coordinates of `q` in tet `p`, or `None` when the tet is flat.
fn barycentric(p: [Vec3; 4], q: Vec3) -> Option<[f64; 4]> {
    let (e1, e2, e3) = (sub(p[1], p[0]), sub(p[2], p[0]), sub(p[3], p[0]));
    let d = dot(e1, crate::mesh::vec3::cross(e2, e3));
    if !(d.abs() > 1e-30) {
        return None;
    }
    let r = sub(q, p[0]);
    let b1 = dot(r, crate::mesh::vec3::cross(e2, e3)) / d;
    let b2 = dot(e1, crate::mesh::vec3::cross(r, e3)) / d;
    let b3 = dot(e1, crate::mesh::vec3::cross(e2, r)) / d;
    Some([1.0 - b1 - b2 - b3, b1, b2, b3])
}

#[cfg(test)]
mod tests {
    use super::Contact;

    #[test]
    fn the_tets_of_one_piece_are_one_piece_whatever_their_node_order() {
        // Two tets sharing a face, corners listed from high ids to low: the union-find this
        // replaced re-pointed the first corner's root at every smaller corner in turn and lost
        // the earlier links, so one tet counted as several pieces (and contact ran inside it).
        let tets = [[4, 3, 1, 2], [3, 1, 2, 0]];
        let mut c = Contact::new(1.0);
        c.refresh(&tets, 5);
        assert_eq!(c.pieces(), 1);
        assert!(c.piece_of_node.iter().all(|&p| p == 0));
        let apart = [[7, 5, 6, 4], [3, 1, 2, 0]];
        c.refresh(&apart, 8);
        assert_eq!(c.pieces(), 2);
    }
}
