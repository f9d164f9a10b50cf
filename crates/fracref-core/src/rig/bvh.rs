//! A static axis-aligned bounding-box tree over primitives (tets, triangles), for the
//! containing-tet and closest-primitive queries of binding.
//!
//! Built once by median splits along the longest axis of the centroid box; queries are
//! read-only, so one tree serves all threads. Results never depend on traversal order: the
//! closest query returns the primitive with the smallest `(distance, index)`.

use crate::mesh::Vec3;

const LEAF_SIZE: usize = 4;

#[derive(Debug, Clone)]
struct Node {
    lo: Vec3,
    hi: Vec3,
    /// Leaf: first primitive in `order`; inner: index of the left child.
    first: u32,
    /// Leaf: number of primitives (> 0); inner: 0.
    count: u32,
    /// Inner: right child.
    right: u32,
}

/// A bounding-box tree over `n` primitives, each given by its box.
#[derive(Debug, Clone, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    /// Primitive ids in leaf order.
    order: Vec<u32>,
}

/// Squared distance from `p` to the box `[lo, hi]` (0 inside).
#[inline]
fn box_distance2(p: Vec3, lo: Vec3, hi: Vec3) -> f64 {
    let mut d = 0.0;
    for k in 0..3 {
        let e = if p[k] < lo[k] {
            lo[k] - p[k]
        } else if p[k] > hi[k] {
            p[k] - hi[k]
        } else {
            0.0
        };
        d += e * e;
    }
    d
}

impl Bvh {
    /// A tree over the boxes `boxes[i] = (lo, hi)`; primitive `i` is named by its index.
    pub fn build(boxes: &[(Vec3, Vec3)]) -> Self {
        let mut order: Vec<u32> = (0..boxes.len() as u32).collect();
        let centre: Vec<Vec3> = boxes
            .iter()
            .map(|(lo, hi)| {
                [
                    0.5 * (lo[0] + hi[0]),
                    0.5 * (lo[1] + hi[1]),
                    0.5 * (lo[2] + hi[2]),
                ]
            })
            .collect();
        let mut nodes = Vec::with_capacity(2 * boxes.len() / LEAF_SIZE + 1);
        if !boxes.is_empty() {
            Self::split(boxes, &centre, &mut order, 0, &mut nodes);
        }
        Bvh { nodes, order }
    }

    fn split(
        boxes: &[(Vec3, Vec3)],
        centre: &[Vec3],
        order: &mut [u32],
        offset: usize,
        nodes: &mut Vec<Node>,
    ) -> u32 {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut clo = [f64::INFINITY; 3];
        let mut chi = [f64::NEG_INFINITY; 3];
        for &i in order.iter() {
            let (a, b) = boxes[i as usize];
            let c = centre[i as usize];
            for k in 0..3 {
                lo[k] = lo[k].min(a[k]);
                hi[k] = hi[k].max(b[k]);
                clo[k] = clo[k].min(c[k]);
                chi[k] = chi[k].max(c[k]);
            }
        }
        let id = nodes.len() as u32;
        nodes.push(Node {
            lo,
            hi,
            first: offset as u32,
            count: order.len() as u32,
            right: 0,
        });
        if order.len() <= LEAF_SIZE {
            return id;
        }
        let axis = (0..3)
            .max_by(|&a, &b| (chi[a] - clo[a]).total_cmp(&(chi[b] - clo[b])))
            .unwrap_or(0);
        // Ties broken by index so the tree (and nothing else) is a function of the input.
        order.sort_unstable_by(|&a, &b| {
            centre[a as usize][axis]
                .total_cmp(&centre[b as usize][axis])
                .then(a.cmp(&b))
        });
        let mid = order.len() / 2;
        let (left, right) = order.split_at_mut(mid);
        let l = Self::split(boxes, centre, left, offset, nodes);
        let r = Self::split(boxes, centre, right, offset + mid, nodes);
        let node = &mut nodes[id as usize];
        node.first = l;
        node.count = 0;
        node.right = r;
        id
    }

    /// Number of primitives.
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// Whether the tree holds no primitive.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// Call `f(i)` for every primitive whose box is within `radius` of `p`, in tree order.
    pub fn for_each_near(&self, p: Vec3, radius: f64, mut f: impl FnMut(u32)) {
        if self.nodes.is_empty() {
            return;
        }
        let r2 = radius * radius;
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if box_distance2(p, node.lo, node.hi) > r2 {
                continue;
            }
            if node.count > 0 {
                let start = node.first as usize;
                for &i in &self.order[start..start + node.count as usize] {
                    f(i);
                }
            } else {
                stack.push(node.right);
                stack.push(node.first);
            }
        }
    }

    /// The primitive with the smallest `(distance(i), i)`, where `distance(i)` is the exact
    /// distance from `p` to primitive `i` (at least the distance to its box). `None` when empty.
    pub fn closest(&self, p: Vec3, mut distance: impl FnMut(u32) -> f64) -> Option<(u32, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best: Option<(u32, f64)> = None;
        let mut stack: Vec<(u32, f64)> = vec![(0, 0.0)];
        while let Some((n, d2)) = stack.pop() {
            // Keep boxes at exactly the best distance: an equal-distance primitive with a
            // smaller index may be inside.
            if let Some((_, bd)) = best {
                if d2 > bd * bd {
                    continue;
                }
            }
            let node = &self.nodes[n as usize];
            if node.count > 0 {
                let start = node.first as usize;
                for &i in &self.order[start..start + node.count as usize] {
                    let d = distance(i);
                    let better = match best {
                        None => true,
                        Some((bi, bd)) => d < bd || (d == bd && i < bi),
                    };
                    if better {
                        best = Some((i, d));
                    }
                }
            } else {
                let (a, b) = (node.first, node.right);
                let da = box_distance2(p, self.nodes[a as usize].lo, self.nodes[a as usize].hi);
                let db = box_distance2(p, self.nodes[b as usize].lo, self.nodes[b as usize].hi);
                // Nearer child last, so it is popped first.
                if da <= db {
                    stack.push((b, db));
                    stack.push((a, da));
                } else {
                    stack.push((a, da));
                    stack.push((b, db));
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_box_matches_brute_force_with_index_ties() {
        let boxes: Vec<(Vec3, Vec3)> = (0..50)
            .map(|i| {
                let x = (i % 7) as f64;
                let y = (i / 7) as f64;
                ([x, y, 0.0], [x + 0.5, y + 0.5, 0.5])
            })
            .chain(std::iter::once(([0.0, 0.0, 0.0], [0.5, 0.5, 0.5])))
            .collect();
        let bvh = Bvh::build(&boxes);
        for q in [[0.2, 0.2, 0.2], [3.3, 2.7, -1.0], [10.0, 10.0, 10.0]] {
            let dist = |i: u32| box_distance2(q, boxes[i as usize].0, boxes[i as usize].1).sqrt();
            let (i, d) = bvh.closest(q, dist).unwrap();
            let brute = (0..boxes.len() as u32)
                .map(|i| (dist(i), i))
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                .unwrap();
            assert_eq!((d, i), brute);
        }
        assert_eq!(bvh.closest([0.1, 0.1, 0.1], |_| 0.0).unwrap().0, 0);
        assert!(Bvh::build(&[]).closest([0.0; 3], |_| 0.0).is_none());
    }
}
