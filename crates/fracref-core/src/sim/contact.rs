//! Contact between separated pieces.
//!
//! Pieces are the groups of tets joined through shared nodes (what a reader of the animation
//! sees as one piece). Every substep, each node on the boundary of a piece is tested against
//! the tets of the other pieces (the boundary nodes are binned on a uniform grid at their
//! current positions, and each tet looks up the cells its box covers). The two sides of a
//! crack that has not run through are one piece and are not kept apart here: doing so (for
//! nodes away from the crack front) pushed the cracks on (the brittle pot's drop broke into 44
//! pieces instead of 29, over the drop's 40), opened most slits past healing (323 of the rock
//! smash's 657 healed faces were left), and when the kept frames were settled with it, inverted
//! tets (21 in the jello tear, 34 in the clay squash). Settling uses the final pieces instead
//! ([`super::settle`]). A node found inside such a tet is pushed out through the nearest of
//! the tet's boundary faces (for a tet with none,
//! deeper than the surface layer: straight to the piece's nearest boundary face), and the face's
//! three nodes are pushed back
//! by the opposite amount, in proportion to their inverse masses and barycentric weights (a
//! positional point–triangle constraint, as for the ground), with Coulomb friction on the
//! tangential slip.

use crate::mesh::bvh::Aabb;
use crate::mesh::tet::{barycentric, RestFaces, TET_FACES};
use crate::mesh::tri::closest_point_triangle;
use crate::mesh::vec3::{add, dot, norm, scale, sub, Vec3};
use crate::mesh::UnionFind;
use rayon::prelude::*;
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use super::fracture::outward_normal;

#[derive(Clone)]
pub(crate) struct Contact {
    /// Piece of each tet and node (node-connected components).
    piece_of_tet: Vec<u32>,
    piece_of_node: Vec<u32>,
    pieces: usize,
    /// Local boundary faces of each tet, as a bit mask.
    boundary: Vec<u8>,
    /// For a tet without boundary faces: its neighbour one hop closer to the nearest boundary
    /// tet (`u32::MAX` for a boundary tet). A node found inside a tet with no boundary face is
    /// pushed out through the nearest boundary face of the boundary tet this path leads to.
    exit: Vec<u32>,
    /// Tets tested against (all of them: a node that got past the surface layer is walked out).
    surface_tets: Vec<u32>,
    /// The boundary faces binned on the grid (for nodes deeper than the surface layer), and
    /// the calls of [`Contact::resolve`] since they were: rebuilt when needed and at least
    /// [`FACE_GRID_AGE`] calls old (faces move a small fraction of a cell per substep, and the
    /// distances are taken at the current positions).
    face_grid: Vec<(u64, u32, u8)>,
    face_grid_age: usize,
    surface_nodes: Vec<u32>,
    /// Grid cell size (about the largest rest edge).
    cell: f64,
}

/// See [`Contact::face_grid`].
const FACE_GRID_AGE: usize = 8;

/// See [`Contact::resolve_until`].
const STRAIGHT_AFTER: usize = 2;

/// Nodes binned on the contact grid: each cell's nodes, found by the cell's key.
struct NodeGrid {
    nodes: Vec<u32>,
    cells: HashMap<u64, (u32, u32), BuildHasherDefault<CellHasher>>,
}

impl NodeGrid {
    fn new(nodes: &[u32], x: &[Vec3], h: f64) -> Self {
        let mut entries: Vec<(u64, u32)> = nodes
            .iter()
            .map(|&i| (key(x[i as usize].map(|v| (v / h).floor() as i64)), i))
            .collect();
        entries.sort_unstable();
        let mut cells = HashMap::with_capacity_and_hasher(entries.len(), Default::default());
        let mut start = 0;
        while start < entries.len() {
            let k = entries[start].0;
            let end = start + entries[start..].iter().take_while(|e| e.0 == k).count();
            cells.insert(k, (start as u32, end as u32));
            start = end;
        }
        NodeGrid {
            nodes: entries.into_iter().map(|e| e.1).collect(),
            cells,
        }
    }

    fn cell(&self, key: u64) -> &[u32] {
        self.cells
            .get(&key)
            .map_or(&[], |&(a, b)| &self.nodes[a as usize..b as usize])
    }
}

/// A multiplicative hash of a cell key (the keys are already well spread over 63 bits).
#[derive(Default)]
struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(5) ^ b as u64).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (v ^ (v >> 29)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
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
            face_grid: vec![],
            face_grid_age: usize::MAX,
            surface_nodes: vec![],
            cell,
        }
    }

    /// Pieces (node-connected components) of the current topology.
    #[cfg(test)]
    pub fn pieces(&self) -> usize {
        self.pieces
    }

    /// Forget what was binned at earlier positions (before positions jump, e.g. to another
    /// frame).
    pub fn moved_on(&mut self) {
        self.face_grid_age = usize::MAX;
    }

    /// The grid cell size.
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// Whether [`Contact::resolve`] has anything to do: several pieces.
    pub fn active(&self) -> bool {
        self.pieces > 1
    }

    /// Recompute pieces and boundaries after the topology changed.
    pub fn refresh(&mut self, tets: &[[u32; 4]], node_count: usize) {
        self.face_grid_age = usize::MAX;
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
        self.exit = vec![u32::MAX; m];
        let mut head = 0;
        while head < queue.len() {
            let t = queue[head] as usize;
            head += 1;
            for o in nbr[t] {
                if o != u32::MAX && hops[o as usize] == u32::MAX {
                    hops[o as usize] = hops[t] + 1;
                    self.exit[o as usize] = t as u32;
                    queue.push(o);
                }
            }
        }
        self.surface_nodes = (0..node_count as u32)
            .filter(|&v| on_surface[v as usize])
            .collect();
    }

    /// Every (tet, boundary node) with the node strictly inside the tet, of another piece, at
    /// the positions `x`, in tet order.
    pub fn intrusions(&self, x: &[Vec3], tets: &[[u32; 4]]) -> Vec<(u32, u32)> {
        let grid = NodeGrid::new(&self.surface_nodes, x, self.cell);
        self.intrusions_into(&grid, &self.surface_tets, x, tets)
    }

    /// [`Contact::intrusions`] of the nodes binned in `grid` into the tets in `into` (in the
    /// order of `into`; in parallel). A node is found from the cells it was binned in.
    fn intrusions_into(
        &self,
        grid: &NodeGrid,
        into: &[u32],
        x: &[Vec3],
        tets: &[[u32; 4]],
    ) -> Vec<(u32, u32)> {
        let h = self.cell;
        let reach = self.reach(grid, x);
        into.par_iter()
            .flat_map_iter(|&t| {
                let tet = tets[t as usize];
                let pt = self.piece_of_tet[t as usize];
                let p = tet.map(|v| x[v as usize]);
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                for q in p {
                    for c in 0..3 {
                        lo[c] = lo[c].min(q[c]);
                        hi[c] = hi[c].max(q[c]);
                    }
                }
                let mut near: Vec<(u32, u32)> = Vec::new();
                let tet_box = Aabb { lo, hi };
                if !reach[pt as usize].iter().any(|b| b.overlaps(&tet_box)) {
                    return near; // no binned node of another piece can be in the tet's box
                }
                let a = lo.map(|v| (v / h).floor() as i64);
                let b = hi.map(|v| (v / h).floor() as i64);
                if (0..3).any(|c| b[c] - a[c] > 4) {
                    return near; // a tet torn far out of shape: no contact through it
                }
                for k in a[2]..=b[2] {
                    for j in a[1]..=b[1] {
                        for i in a[0]..=b[0] {
                            for &v in grid.cell(key([i, j, k])) {
                                let q = x[v as usize];
                                if self.piece_of_node[v as usize] != pt
                                    && (0..3).all(|c| q[c] >= lo[c] && q[c] <= hi[c])
                                    && barycentric(p, q).is_some_and(|l| l.iter().all(|&l| l > 0.0))
                                {
                                    near.push((t, v));
                                }
                            }
                        }
                    }
                }
                near
            })
            .collect()
    }

    /// For each piece, the boxes of the nodes binned in `grid` of the other pieces that overlap
    /// the box of its own nodes (at `x`): a tet of the piece whose box meets none of them
    /// holds no node of another piece, and [`Contact::intrusions_into`] skips it.
    fn reach(&self, grid: &NodeGrid, x: &[Vec3]) -> Vec<Vec<Aabb>> {
        let count = self
            .piece_of_node
            .iter()
            .map(|&p| p as usize + 1)
            .max()
            .unwrap_or(0);
        let mut own = vec![Aabb::EMPTY; count];
        for (v, &p) in self.piece_of_node.iter().enumerate() {
            own[p as usize].grow(x[v]);
        }
        let mut binned = vec![Aabb::EMPTY; count];
        for &v in &grid.nodes {
            binned[self.piece_of_node[v as usize] as usize].grow(x[v as usize]);
        }
        (0..count)
            .map(|p| {
                (0..count)
                    .filter(|&q| q != p && own[p].overlaps(&binned[q]))
                    .map(|q| binned[q])
                    .collect()
            })
            .collect()
    }

    /// Push nodes out of the tets they intrude into ([`Contact::intrusions`]), one pass.
    /// Returns the deepest penetration resolved.
    pub fn resolve(
        &mut self,
        x: &mut [Vec3],
        x_prev: &[Vec3],
        inv_mass: &[f64],
        tets: &[[u32; 4]],
        mu: f64,
    ) -> f64 {
        if !self.active() {
            return 0.0;
        }
        self.face_grid_age = self.face_grid_age.saturating_add(1);
        let pairs = self.intrusions(x, tets);
        self.push_out(&pairs, x, x_prev, inv_mass, tets, mu, false)
    }

    /// [`Contact::resolve`] without friction, pass after pass (at most `passes`), each followed
    /// by `after(x, start, deepest)` (which may move nodes too, and says whether to go on).
    /// After the first pass only what moved is looked at again (the moved nodes against every
    /// tet, every node against the tets with a moved node): a node pushed out of one tet can
    /// land in the next. From the [`STRAIGHT_AFTER`]th pass on, nodes go straight to the
    /// nearest boundary face (a node in a crevice between two boundary faces went back and
    /// forth between their tets, by micrometres a pass). Returns the deepest penetration
    /// resolved.
    pub fn resolve_until(
        &mut self,
        x: &mut [Vec3],
        inv_mass: &[f64],
        tets: &[[u32; 4]],
        passes: usize,
        mut after: impl FnMut(&mut [Vec3], &[Vec3], f64) -> bool,
    ) -> f64 {
        if !self.active() {
            return 0.0;
        }
        self.face_grid_age = self.face_grid_age.saturating_add(1);
        let mut pairs = self.intrusions(x, tets);
        let mut deepest: f64 = 0.0;
        for pass in 0..passes {
            if pairs.is_empty() {
                break;
            }
            let start = x.to_vec();
            let d = self.push_out(
                &pairs,
                x,
                &start,
                inv_mass,
                tets,
                0.0,
                pass >= STRAIGHT_AFTER,
            );
            deepest = deepest.max(d);
            if !after(x, &start, d) {
                break;
            }
            let moved: Vec<bool> = x.iter().zip(&start).map(|(a, b)| a != b).collect();
            let nodes: Vec<u32> = self
                .surface_nodes
                .iter()
                .copied()
                .filter(|&v| moved[v as usize])
                .collect();
            let touched: Vec<u32> = (0..tets.len() as u32)
                .filter(|&t| tets[t as usize].iter().any(|&v| moved[v as usize]))
                .collect();
            let all = NodeGrid::new(&self.surface_nodes, x, self.cell);
            let again = NodeGrid::new(&nodes, x, self.cell);
            pairs = self.intrusions_into(&again, &self.surface_tets, x, tets);
            pairs.extend(self.intrusions_into(&all, &touched, x, tets));
            pairs.sort_unstable();
            pairs.dedup();
        }
        deepest
    }

    /// One Gauss–Seidel pass over `pairs` (tet, node), in order. A node goes out through the
    /// nearest boundary face of the tet it is in (`nearest`: straight to the nearest boundary
    /// face of that piece around it, as a node in a tet without boundary faces always does).
    #[allow(clippy::too_many_arguments)]
    fn push_out(
        &mut self,
        pairs: &[(u32, u32)],
        x: &mut [Vec3],
        x_prev: &[Vec3],
        inv_mass: &[f64],
        tets: &[[u32; 4]],
        mu: f64,
        nearest: bool,
    ) -> f64 {
        let h = self.cell;
        let mut deepest: f64 = 0.0;
        let mut face_grid = std::mem::take(&mut self.face_grid);
        for &(t, i) in pairs {
            let t = t as usize;
            let tet = tets[t];
            let pt = self.piece_of_tet[t];
            let i = i as usize;
            let p = tet.map(|v| x[v as usize]);
            let Some(bary) = barycentric(p, x[i]) else {
                continue;
            };
            if bary.iter().any(|&b| !(b > 0.0)) {
                continue;
            }
            // The nearest boundary face of the tet; in a tet with none (a node that went
            // deeper than the surface layer: pushing it one tet at a time lost to its own
            // piece's elasticity, which pulled it back every substep), the piece's nearest
            // boundary face within a cell, else the nearest boundary face of the boundary tet
            // its path to the surface leads to.
            let mut best = nearest_face_behind(p, self.boundary[t], x[i]);
            let mut owner = t;
            if self.boundary[t] == 0 || nearest {
                if self.face_grid_age >= FACE_GRID_AGE {
                    face_grid = self.boundary_face_grid(x, tets);
                    self.face_grid_age = 0;
                }
                if let Some((d, o, l, n)) =
                    nearest_boundary_face(&face_grid, x, tets, x[i], pt, &self.piece_of_tet, h)
                {
                    best = Some((d, l, n));
                    owner = o;
                }
            }
            if best.is_none() {
                // No boundary face of the piece within a cell: the boundary tet the path to
                // the surface leads to.
                for _ in 0..64 {
                    if self.boundary[owner] != 0 || self.exit[owner] == u32::MAX {
                        break;
                    }
                    owner = self.exit[owner] as usize;
                }
                if self.boundary[owner] == 0 {
                    continue;
                }
                let q = tets[owner].map(|v| x[v as usize]);
                best = nearest_face_behind(q, self.boundary[owner], x[i]);
            }
            let otet = tets[owner];
            let Some((depth, l, n)) = best else {
                continue;
            };
            let fv = TET_FACES[l].map(|c| otet[c] as usize);
            let fb = if owner == t {
                let fb = TET_FACES[l].map(|c| bary[c]);
                let s: f64 = fb.iter().sum();
                if !(s > 1e-12) {
                    continue;
                }
                fb.map(|b| b / s)
            } else {
                let proj = add(x[i], scale(n, depth));
                let Some(w) = triangle_weights(fv.map(|v| x[v]), proj) else {
                    continue;
                };
                w
            };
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
        self.face_grid = face_grid;
        deepest
    }
}

impl Contact {
    /// Every boundary face (tet, local face) binned, at the current positions, in the grid
    /// cells its box covers, sorted by cell.
    fn boundary_face_grid(&self, x: &[Vec3], tets: &[[u32; 4]]) -> Vec<(u64, u32, u8)> {
        let h = self.cell;
        let mut out = Vec::new();
        for (t, &mask) in self.boundary.iter().enumerate() {
            for l in 0..4u8 {
                if mask & (1 << l) == 0 {
                    continue;
                }
                let f = TET_FACES[l as usize].map(|c| x[tets[t][c] as usize]);
                let lo = [0, 1, 2].map(|c| (f[0][c].min(f[1][c]).min(f[2][c]) / h).floor() as i64);
                let hi = [0, 1, 2].map(|c| (f[0][c].max(f[1][c]).max(f[2][c]) / h).floor() as i64);
                if (0..3).any(|c| hi[c] - lo[c] > 4) {
                    continue;
                }
                for k in lo[2]..=hi[2] {
                    for j in lo[1]..=hi[1] {
                        for i in lo[0]..=hi[0] {
                            out.push((key([i, j, k]), t as u32, l));
                        }
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }
}

/// Among the faces of tet `p` in `mask`, the nearest one whose plane `q` is behind: (depth,
/// local face, outward normal).
fn nearest_face_behind(p: [Vec3; 4], mask: u8, q: Vec3) -> Option<(f64, usize, Vec3)> {
    let mut best: Option<(f64, usize, Vec3)> = None;
    for l in 0..4 {
        if mask & (1 << l) == 0 {
            continue;
        }
        let n = outward_normal(p, l);
        let depth = -dot(sub(q, p[TET_FACES[l][0]]), n);
        if depth >= 0.0 && best.map_or(true, |b| depth < b.0) {
            best = Some((depth, l, n));
        }
    }
    best
}

/// The boundary face of piece `piece` nearest to `q` among those binned in the 3 × 3 × 3 cells
/// around it, when `q` is behind it: (distance, tet, local face, unit direction from `q` to the
/// face's nearest point).
fn nearest_boundary_face(
    faces: &[(u64, u32, u8)],
    x: &[Vec3],
    tets: &[[u32; 4]],
    q: Vec3,
    piece: u32,
    piece_of_tet: &[u32],
    h: f64,
) -> Option<(f64, usize, usize, Vec3)> {
    let c = q.map(|v| (v / h).floor() as i64);
    let mut best: Option<(f64, usize, usize, Vec3)> = None;
    for dk in -1..=1 {
        for dj in -1..=1 {
            for di in -1..=1 {
                let kq = key([c[0] + di, c[1] + dj, c[2] + dk]);
                let mut g = faces.partition_point(|e| e.0 < kq);
                while g < faces.len() && faces[g].0 == kq {
                    let (t, l) = (faces[g].1 as usize, faces[g].2 as usize);
                    g += 1;
                    if piece_of_tet[t] != piece {
                        continue;
                    }
                    let p = tets[t].map(|v| x[v as usize]);
                    let f = TET_FACES[l].map(|k| p[k]);
                    let (cp, _) = closest_point_triangle(q, f[0], f[1], f[2]);
                    let d = norm(sub(cp, q));
                    if best.is_some_and(|b| d >= b.0) {
                        continue;
                    }
                    // Behind the face's plane, pushed straight to its nearest point.
                    let n = outward_normal(p, l);
                    if -dot(sub(q, f[0]), n) >= 0.0 && d > 0.0 {
                        best = Some((d, t, l, scale(sub(cp, q), 1.0 / d)));
                    }
                }
            }
        }
    }
    best
}

/// Barycentric weights of the point of triangle `p` nearest to `q` (a point on its plane):
/// clamped to the triangle and summing to 1, or `None` for a degenerate triangle.
fn triangle_weights(p: [Vec3; 3], q: Vec3) -> Option<[f64; 3]> {
    let n = crate::mesh::vec3::cross(sub(p[1], p[0]), sub(p[2], p[0]));
    let nn = dot(n, n);
    if !(nn > 1e-300) {
        return None;
    }
    let w = [1, 2, 0].map(|k| {
        let (a, b) = (p[k], p[(k + 1) % 3]);
        dot(crate::mesh::vec3::cross(sub(b, a), sub(q, a)), n) / nn
    });
    let w = w.map(|v| v.max(0.0));
    let s: f64 = w.iter().sum();
    if !(s > 0.0) {
        return None;
    }
    Some(w.map(|v| v / s))
}

#[cfg(test)]
mod tests {
    use super::Contact;
    use crate::mesh::tet::{barycentric, TET_FACES};
    use crate::mesh::tri::closest_point_triangle;
    use crate::mesh::vec3::{add, dot, norm, sub, Vec3};
    use crate::sim::lattice::{lattice, LatticeSize};

    /// A closed, outward cube [0, 1]³.
    fn cube() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let v: Vec<Vec3> = (0..8)
            .map(|i| [(i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64])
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

    #[test]
    fn a_node_deeper_than_the_surface_layer_is_pushed_straight_out() {
        // Piece B: a lattice block. Piece A: one loose tet with a corner at the centroid of a
        // tet of B that has no boundary face, as near B's surface as such a tet gets. It used
        // to be walked out through one face of that tet (a lattice direction) per call, while
        // its own piece pulled it back; now it goes straight to B's nearest boundary point.
        let (v, f) = cube();
        let block = lattice(&v, &f, LatticeSize::Cell(0.2)).unwrap();
        let mut x = block.vertices.clone();
        let mut tets = block.tets.clone();
        let mut contact = Contact::new(0.2);
        contact.refresh(&tets, x.len());
        let b_faces: Vec<[Vec3; 3]> = (0..tets.len())
            .flat_map(|t| (0..4).map(move |l| (t, l)))
            .filter(|&(t, l)| contact.boundary[t] & (1 << l) != 0)
            .map(|(t, l)| TET_FACES[l].map(|c| x[tets[t][c] as usize]))
            .collect();
        // B's nearest boundary point to `q`, by brute force.
        let nearest = |q: Vec3| {
            b_faces
                .iter()
                .map(|f| closest_point_triangle(q, f[0], f[1], f[2]).0)
                .min_by(|a, b| norm(sub(*a, q)).total_cmp(&norm(sub(*b, q))))
                .unwrap()
        };
        let centre = |t: usize| {
            let p = tets[t].map(|k| x[k as usize]);
            [0, 1, 2].map(|c| p.iter().map(|q| q[c]).sum::<f64>() / 4.0)
        };
        let deep = (0..tets.len())
            .filter(|&t| contact.boundary[t] == 0)
            .min_by(|&a, &b| {
                let d = |t: usize| norm(sub(nearest(centre(t)), centre(t)));
                d(a).total_cmp(&d(b))
            })
            .expect("a block 5 cells across has interior tets");
        let start = centre(deep);
        let target = nearest(start);
        let n = x.len() as u32;
        x.extend([
            start,
            add(start, [0.1, 0.0, 0.0]),
            add(start, [0.0, 0.1, 0.0]),
            add(start, [0.0, 0.0, 0.1]),
        ]);
        tets.push([n, n + 1, n + 2, n + 3]);
        contact.refresh(&tets, x.len());
        assert!(contact.active());
        // Only the intruding node moves (B and the rest of A are fixed).
        let mut inv_mass = vec![0.0; x.len()];
        inv_mass[n as usize] = 1.0;
        let x_prev = x.clone();
        contact.resolve(&mut x, &x_prev, &inv_mass, &tets, 0.0);
        let moved = sub(x[n as usize], start);
        let wanted = sub(target, start);
        let cos = dot(moved, wanted) / (norm(moved) * norm(wanted));
        assert!(
            cos > 0.999,
            "moved {moved:?}, towards B's nearest boundary point {wanted:?}"
        );
        assert!(
            norm(moved) >= norm(wanted).min(0.05) * (1.0 - 1e-9),
            "at most the cap short"
        );
        for _ in 0..12 {
            let x_prev = x.clone();
            contact.resolve(&mut x, &x_prev, &inv_mass, &tets, 0.0);
        }
        let q = x[n as usize];
        let inside_b = (0..block.tets.len()).any(|t| {
            barycentric(tets[t].map(|k| x[k as usize]), q)
                .is_some_and(|l| l.iter().all(|&l| l > 1e-9))
        });
        assert!(!inside_b, "the node is still inside the block at {q:?}");
    }

    #[test]
    fn intrusions_are_every_node_inside_a_tet_of_another_piece() {
        // Three lattice blocks overlapping in part (one far off, whose box meets no other),
        // their nodes jittered: the grid and the piece boxes must not lose a pair that
        // testing every node against every tet finds.
        let (v, f) = cube();
        let block = lattice(&v, &f, LatticeSize::Cell(0.25)).unwrap();
        let (mut x, mut tets) = (Vec::new(), Vec::new());
        for offset in [[0.0, 0.0, 0.0], [0.37, 0.21, 0.13], [5.0, 0.0, 0.0]] {
            let n = x.len() as u32;
            x.extend(block.vertices.iter().map(|&p| add(p, offset)));
            tets.extend(block.tets.iter().map(|t| t.map(|k| k + n)));
        }
        let mut seed = 7u64;
        for p in &mut x {
            for c in p.iter_mut() {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                *c += 0.02 * ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
            }
        }
        let mut contact = Contact::new(0.25 * 3f64.sqrt());
        contact.refresh(&tets, x.len());
        assert_eq!(contact.pieces(), 3);
        let mut found = contact.intrusions(&x, &tets);
        found.sort_unstable();
        let mut all = Vec::new();
        for (t, tet) in tets.iter().enumerate() {
            let p = tet.map(|k| x[k as usize]);
            for &v in &contact.surface_nodes {
                if contact.piece_of_node[v as usize] != contact.piece_of_tet[t]
                    && barycentric(p, x[v as usize]).is_some_and(|l| l.iter().all(|&l| l > 0.0))
                {
                    all.push((t as u32, v));
                }
            }
        }
        assert!(all.len() > 20, "the blocks overlap: {} pairs", all.len());
        assert_eq!(found, all);
    }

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
