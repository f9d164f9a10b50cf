//! Contact settled on the frames the animation keeps.
//!
//! The simulator resolves contact with one Gauss–Seidel pass per substep, which leaves what a
//! push moves into the next tet (the tip of a sliver in a crevice, a stack of pieces pressed
//! together), and closing the slits afterwards ([`super::heal`]) moves the tets of the
//! merged copies by up to its tolerance, into whatever they touch. Measured on the rock smash
//! at 2,800 tets: nodes up to 1.7 % of the object's size deep in another piece after the
//! simulation, 5.2 % after healing. [`settle_frames`] runs the simulator's own contact
//! ([`Contact::resolve_until`]) on each kept frame, pass after pass, until no push is deeper
//! than [`SETTLED`] of a cell (at most [`SETTLE_PASSES`]), as a projection of positions only:
//! the simulation's velocities are not touched (three passes on every substep instead cost
//! about twice the simulation).
//!
//! The pieces are those of the final topology, so the two sides of a crack that will run
//! through are kept apart before it has (one piece in the simulation, they pass into each
//! other where the crack closes again). In each frame, the nodes of one rest vertex
//! that coincide there (copies of a face not separated yet) are one node with their summed
//! mass, and move together, so no gap opens before a crack's time.

use super::contact::Contact;
use super::solver::{keep_volume, M3};
use crate::mesh::vec3::{add, sub, Vec3};
use rayon::prelude::*;

/// Contact passes per frame at most (each finds the intrusions again). Most frames settle in
/// a few; with 12, one frame of the armadillo drop kept a node 1.03 % of the object's size
/// deep (0.30 % with 20). Frames that settle early stop early, so the bound costs little.
pub(crate) const SETTLE_PASSES: usize = 20;

/// A frame is settled when a pass pushes nothing deeper than this fraction of the grid cell
/// (about the largest rest edge). Measured on the brittle pot's drop: some 120 intrusions
/// about 0.15 % of the object's size deep were still pushed back and forth after 16 passes.
/// Passes cost: on the rock smash (2,800 tets, 61 frames) 12 passes left 0.78 % of the
/// object's size at most (8 left 1.00 %).
const SETTLED: f64 = 0.02;

/// While settling, a tet squeezed below this fraction of its rest volume is pushed back to it.
/// Lower than the simulation's limit ([`super::solver::MIN_VOLUME`], 0.3): settling has only
/// to keep its pushes from flattening or inverting a tet, and each volume push undoes part of
/// a contact push, so it acts on nearly flat tets alone.
const SETTLE_MIN_VOLUME: f64 = 0.1;

/// What settling needs of the final topology.
pub(crate) struct Settling<'a> {
    /// The tets, and the rest vertex of each node.
    pub tets: &'a [[u32; 4]],
    pub rest_vertex: &'a [u32],
    /// Per node: 0 for gripped and prescribed nodes, which do not move. Pushes share the
    /// depth by it, as in the simulation, so the centre of mass of two pieces pushed apart
    /// stays where it was.
    pub inv_mass: &'a [f64],
    /// Nodes are kept above it.
    pub ground: Option<f64>,
    /// The contact grid's cell (about the largest rest edge).
    pub cell: f64,
    /// For elastic materials, per tet: `Dm⁻¹` of its rest shape and its mean rest edge; a
    /// volume limit ([`SETTLE_MIN_VOLUME`]) then holds after every pass, as in the simulation
    /// (a push out of another piece inverted a tet of a flying piece for the rest of a clip).
    /// `None` for plastic materials, whose rest shapes flow.
    pub rest_shapes: Option<&'a [(M3, f64)]>,
}

impl Settling<'_> {
    /// Settle the contact in every frame of `frames` (frame-major, `rest_vertex.len()` nodes
    /// per frame): push out the nodes that intrude into tets of other pieces, and keep nodes
    /// above the ground. Returns the deepest intrusion found, in scene units.
    pub(crate) fn frames(&self, frames: &mut [Vec3]) -> f64 {
        let n = self.rest_vertex.len();
        if n == 0 {
            return 0.0;
        }
        let mut contact = Contact::new(self.cell);
        contact.refresh(self.tets, n);
        if !contact.active() {
            return 0.0;
        }
        // Frames are independent: settled in parallel, each on its own copy of the contact
        // state.
        frames
            .par_chunks_mut(n)
            .map_init(|| contact.clone(), |contact, x| self.frame(contact, x))
            .reduce(|| 0.0, f64::max)
    }

    /// [`Settling::frames`] on one frame `x`, with `contact` refreshed on its topology.
    fn frame(&self, contact: &mut Contact, x: &mut [Vec3]) -> f64 {
        let (tets, rest_vertex, inv_mass) = (self.tets, self.rest_vertex, self.inv_mass);
        let n = rest_vertex.len();
        contact.moved_on();
        // The frame's classes: copies of a rest vertex that coincide (only those with more
        // than one member are listed).
        let mut order: Vec<u32> = (0..n as u32).collect();
        let bits = |x: &[Vec3], j: u32| x[j as usize].map(f64::to_bits);
        order.sort_unstable_by_key(|&j| (rest_vertex[j as usize], bits(x, j), j));
        let mut classes: Vec<Vec<u32>> = Vec::new();
        let mut k = 0;
        while k < order.len() {
            let i = order[k];
            let mut e = k + 1;
            while e < order.len()
                && rest_vertex[order[e] as usize] == rest_vertex[i as usize]
                && bits(x, order[e]) == bits(x, i)
            {
                e += 1;
            }
            if e - k > 1 {
                classes.push(order[k..e].to_vec());
            }
            k = e;
        }
        // Coincident copies are one node of this frame, with their summed mass (none moves
        // when one is held); each push on one of them moves them all.
        let mut w = inv_mass.to_vec();
        for c in &classes {
            let held = c.iter().any(|&j| !(inv_mass[j as usize] > 0.0));
            let mass: f64 = c.iter().map(|&j| 1.0 / inv_mass[j as usize]).sum();
            for &j in c {
                w[j as usize] = if held { 0.0 } else { 1.0 / mass };
            }
        }
        contact.resolve_until(x, &w, tets, SETTLE_PASSES, |x, start, d| {
            // Shallow pushes go on between pieces pressed together (each pass pushes some
            // faces into the next piece by a little): those are left.
            let mut go_on = d > SETTLED * self.cell;
            if let Some(shapes) = self.rest_shapes {
                for (t, tet) in tets.iter().enumerate() {
                    if tet.iter().any(|&j| x[j as usize] != start[j as usize]) {
                        let (b, edge) = &shapes[t];
                        keep_volume(x, &w, *tet, b, *edge, SETTLE_MIN_VOLUME, self.ground);
                    }
                }
            }
            for c in &classes {
                let origin = start[c[0] as usize];
                let mut p = origin;
                for &j in c {
                    p = add(p, sub(x[j as usize], origin));
                }
                for &j in c {
                    x[j as usize] = p;
                }
            }
            if let Some(y) = self.ground {
                // Coincident copies are at one height, so they stay together.
                for (q, &w) in x.iter_mut().zip(&w) {
                    if w > 0.0 && q[1] < y {
                        q[1] = y;
                        go_on = true;
                    }
                }
            }
            go_on
        })
    }
}

#[cfg(test)]
mod tests {
    use super::{Settling, SETTLED};
    use crate::mesh::tet::barycentric;
    use crate::mesh::vec3::{dot, norm, sub, Vec3};

    #[test]
    fn an_intruding_node_is_pushed_out_and_coincident_copies_stay_together() {
        // Piece A: tet 0 and tet 1 across the face of rest vertices 1, 2, 3, separated in
        // the final topology (tet 1 holds copies 4, 5, 6 of them) but not yet in this frame
        // (the copies coincide). Piece B: one tet whose corner 8 is inside tet 0, near that
        // face, in the second frame.
        let a: [Vec3; 4] = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let apex: Vec3 = [0.6, 0.6, 0.6];
        let tip: Vec3 = [0.3, 0.3, 0.3];
        let b_rest: [Vec3; 4] = [
            [0.3, 0.3, 1.3],
            [1.3, 0.3, 1.3],
            [0.3, 1.3, 1.3],
            [1.0, 1.0, 2.0],
        ];
        let tets = vec![[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]];
        let rest_vertex: Vec<u32> = vec![0, 1, 2, 3, 1, 2, 3, 4, 5, 6, 7, 8];
        let frame = |b_tip: Vec3| -> Vec<Vec3> {
            let mut x = a.to_vec();
            x.extend([a[1], a[2], a[3], apex]);
            x.push(b_tip);
            x.extend(&b_rest[1..]);
            x
        };
        let mut frames: Vec<Vec3> = frame(b_rest[0]);
        let untouched = frames.clone();
        frames.extend(frame(tip));
        let inv_mass = vec![1.0; rest_vertex.len()];
        let settling = Settling {
            tets: &tets,
            rest_vertex: &rest_vertex,
            inv_mass: &inv_mass,
            ground: Some(-1.0),
            cell: 1.0,
            rest_shapes: None,
        };
        let deepest = settling.frames(&mut frames);
        assert!(deepest > 0.0);
        let n = rest_vertex.len();
        assert_eq!(
            &frames[..n],
            &untouched[..],
            "a frame without intrusions stays as it was"
        );
        let x = &frames[n..];
        // Out of tet 0, or inside it by no more than a settled frame leaves (the face it is
        // pushed through, x + y + z = 1 at the start, moves back too).
        let p = tets[0].map(|v| x[v as usize]);
        let inside = barycentric(p, x[8]).is_some_and(|l| l.iter().all(|&l| l > 1e-9));
        let n = crate::mesh::vec3::cross(sub(p[2], p[1]), sub(p[3], p[1]));
        let depth = -dot(sub(x[8], p[1]), n) / norm(n);
        assert!(
            !inside || depth <= SETTLED * 1.0,
            "B's corner is still {depth} inside tet 0 at {:?}",
            x[8]
        );
        assert!(depth < 0.5 * 0.058, "pushed {depth} out of 0.058");
        for (p, q) in [(1, 4), (2, 5), (3, 6)] {
            assert_eq!(
                x[p], x[q],
                "copies {p} and {q} came apart before their crack opened"
            );
        }
        assert!(x.iter().all(|p| p[1] >= -1.0));
    }
}
