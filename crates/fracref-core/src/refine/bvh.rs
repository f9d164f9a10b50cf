//! A bounding-volume hierarchy over axis-aligned boxes: overlap queries (intersection
//! candidates), closest-point search (the cage) and ray crossing queries (inside tests).
//!
//! Built by a deterministic median split, so the same boxes give the same tree and the same
//! query order on any thread count. Leaves can be refitted (grown) in place when an item's box
//! changes, without a rebuild.

// Index loops over the three coordinates or corners read closest to the formulas.
#![allow(clippy::needless_range_loop)]

use crate::mesh::Vec3;

/// An axis-aligned box `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub lo: Vec3,
    /// Upper corner.
    pub hi: Vec3,
}

impl Aabb {
    /// The empty box (contains nothing; `union` with it is the identity).
    pub const EMPTY: Aabb = Aabb {
        lo: [f64::INFINITY; 3],
        hi: [f64::NEG_INFINITY; 3],
    };

    /// The box of `points`.
    pub fn of(points: &[Vec3]) -> Aabb {
        let mut b = Aabb::EMPTY;
        for p in points {
            b.grow(*p);
        }
        b
    }

    /// Enlarge to contain `p`.
    #[inline]
    pub fn grow(&mut self, p: Vec3) {
        for k in 0..3 {
            self.lo[k] = self.lo[k].min(p[k]);
            self.hi[k] = self.hi[k].max(p[k]);
        }
    }

    /// The smallest box containing both.
    #[inline]
    pub fn union(&self, o: &Aabb) -> Aabb {
        let mut b = *self;
        for k in 0..3 {
            b.lo[k] = b.lo[k].min(o.lo[k]);
            b.hi[k] = b.hi[k].max(o.hi[k]);
        }
        b
    }

    /// Whether the closed boxes share a point.
    #[inline]
    pub fn overlaps(&self, o: &Aabb) -> bool {
        (0..3).all(|k| self.lo[k] <= o.hi[k] && o.lo[k] <= self.hi[k])
    }

    /// The box grown by `m` on every side.
    #[inline]
    pub fn inflated(&self, m: f64) -> Aabb {
        Aabb {
            lo: [self.lo[0] - m, self.lo[1] - m, self.lo[2] - m],
            hi: [self.hi[0] + m, self.hi[1] + m, self.hi[2] + m],
        }
    }

    /// Squared distance from `p` to the box (0 inside).
    #[inline]
    pub fn distance2(&self, p: Vec3) -> f64 {
        let mut d = 0.0;
        for k in 0..3 {
            let e = (self.lo[k] - p[k]).max(p[k] - self.hi[k]).max(0.0);
            d += e * e;
        }
        d
    }

    /// Whether the ray `o + t·dir`, `t ≥ 0`, meets the box (slab test; `inv` = 1/dir).
    #[inline]
    fn hit_by_ray(&self, o: Vec3, inv: Vec3) -> bool {
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for k in 0..3 {
            let a = (self.lo[k] - o[k]) * inv[k];
            let b = (self.hi[k] - o[k]) * inv[k];
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        t0 <= t1
    }

    fn centre(&self, k: usize) -> f64 {
        0.5 * (self.lo[k] + self.hi[k])
    }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    bb: Aabb,
    /// Inner node: its children; leaf: `u32::MAX` in both.
    left: u32,
    right: u32,
    /// Leaf: range into `items`.
    start: u32,
    count: u32,
}

/// The hierarchy over `n` items with one box each. Item ids are `0..n`.
#[derive(Debug, Clone)]
pub struct Bvh {
    nodes: Vec<Node>,
    items: Vec<u32>,
    parent: Vec<u32>,
    leaf_of: Vec<u32>,
}

const LEAF: usize = 8;

impl Bvh {
    /// Build over `boxes` (#items). Deterministic.
    pub fn build(boxes: &[Aabb]) -> Bvh {
        let mut items: Vec<u32> = (0..boxes.len() as u32).collect();
        let mut bvh = Bvh {
            nodes: Vec::with_capacity(2 * boxes.len() / LEAF + 1),
            items: Vec::new(),
            parent: Vec::new(),
            leaf_of: vec![u32::MAX; boxes.len()],
        };
        if !boxes.is_empty() {
            bvh.split(boxes, &mut items, 0, u32::MAX);
        }
        bvh.items = items;
        for (n, node) in bvh.nodes.iter().enumerate() {
            if node.left == u32::MAX {
                for &i in &bvh.items[node.start as usize..(node.start + node.count) as usize] {
                    bvh.leaf_of[i as usize] = n as u32;
                }
            }
        }
        bvh
    }

    fn split(&mut self, boxes: &[Aabb], items: &mut [u32], start: usize, parent: u32) -> u32 {
        let id = self.nodes.len() as u32;
        let mut bb = Aabb::EMPTY;
        let mut cb = Aabb::EMPTY;
        for &i in items.iter() {
            let b = &boxes[i as usize];
            bb = bb.union(b);
            cb.grow([b.centre(0), b.centre(1), b.centre(2)]);
        }
        self.nodes.push(Node {
            bb,
            left: u32::MAX,
            right: u32::MAX,
            start: start as u32,
            count: items.len() as u32,
        });
        self.parent.push(parent);
        if items.len() <= LEAF {
            return id;
        }
        let ext = [0, 1, 2].map(|k| cb.hi[k] - cb.lo[k]);
        let axis = (0..3)
            .max_by(|&a, &b| ext[a].total_cmp(&ext[b]))
            .unwrap_or(0);
        let mid = items.len() / 2;
        items.select_nth_unstable_by(mid, |&a, &b| {
            boxes[a as usize]
                .centre(axis)
                .total_cmp(&boxes[b as usize].centre(axis))
                .then(a.cmp(&b))
        });
        let (l, r) = items.split_at_mut(mid);
        let left = self.split(boxes, l, start, id);
        let right = self.split(boxes, r, start + mid, id);
        self.nodes[id as usize].left = left;
        self.nodes[id as usize].right = right;
        id
    }

    /// The items in leaf order (spatially coherent): iterating queries in this order keeps
    /// the tree and the data in cache.
    pub fn items_in_order(&self) -> &[u32] {
        &self.items
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.leaf_of.len()
    }

    /// Whether there are no items.
    pub fn is_empty(&self) -> bool {
        self.leaf_of.is_empty()
    }

    /// Refit every node to new item boxes (#items, same items as built): O(n), no rebuild. The
    /// tree stays valid for any boxes; its quality degrades only as items move far.
    pub fn refit(&mut self, boxes: &[Aabb]) {
        // Children are created after their parent, so a reverse sweep sees children first.
        for n in (0..self.nodes.len()).rev() {
            let node = self.nodes[n];
            let bb = if node.left == u32::MAX {
                self.items[node.start as usize..(node.start + node.count) as usize]
                    .iter()
                    .fold(Aabb::EMPTY, |b, &i| b.union(&boxes[i as usize]))
            } else {
                self.nodes[node.left as usize]
                    .bb
                    .union(&self.nodes[node.right as usize].bb)
            };
            self.nodes[n].bb = bb;
        }
    }

    /// Grow the box of `item` to also contain `bb` (a refit of its leaf and ancestors; boxes
    /// only grow, so earlier query guarantees stay conservative).
    pub fn grow_item(&mut self, item: u32, bb: &Aabb) {
        let mut n = self.leaf_of[item as usize];
        while n != u32::MAX {
            let node = &mut self.nodes[n as usize];
            node.bb = node.bb.union(bb);
            n = self.parent[n as usize];
        }
    }

    /// Every item whose box overlaps `bb`, in tree order, appended to `out`.
    pub fn query(&self, bb: &Aabb, out: &mut Vec<u32>) {
        if self.nodes.is_empty() {
            return;
        }
        // A median split of up to 2³² items is at most 32 levels deep: a fixed stack suffices.
        let mut stack = [0u32; 80];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            if !node.bb.overlaps(bb) {
                continue;
            }
            if node.left == u32::MAX {
                out.extend_from_slice(
                    &self.items[node.start as usize..(node.start + node.count) as usize],
                );
            } else {
                stack[top] = node.right;
                stack[top + 1] = node.left;
                top += 2;
            }
        }
    }

    /// Every item whose box a ray `o + t·dir` (t ≥ 0) meets, appended to `out`.
    pub fn query_ray(&self, o: Vec3, dir: Vec3, out: &mut Vec<u32>) {
        if self.nodes.is_empty() {
            return;
        }
        let inv = dir.map(|d| 1.0 / d);
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !node.bb.hit_by_ray(o, inv) {
                continue;
            }
            if node.left == u32::MAX {
                out.extend_from_slice(
                    &self.items[node.start as usize..(node.start + node.count) as usize],
                );
            } else {
                stack.push(node.right);
                stack.push(node.left);
            }
        }
    }

    /// The item minimising `dist2(item)` (squared distance of `p` to it; each item's value
    /// must be at least the squared distance from `p` to its box) with its value; ties go to
    /// the smaller item id. `None` when empty.
    pub fn closest(&self, p: Vec3, mut dist2: impl FnMut(u32) -> f64) -> Option<(u32, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best: Option<(u32, f64)> = None;
        let mut stack = vec![(0u32, self.nodes[0].bb.distance2(p))];
        while let Some((n, d)) = stack.pop() {
            if let Some((_, bd)) = best {
                if d > bd {
                    continue;
                }
            }
            let node = &self.nodes[n as usize];
            if node.left == u32::MAX {
                for &i in &self.items[node.start as usize..(node.start + node.count) as usize] {
                    let di = dist2(i);
                    let better = match best {
                        None => true,
                        Some((bi, bd)) => di < bd || (di == bd && i < bi),
                    };
                    if better {
                        best = Some((i, di));
                    }
                }
            } else {
                let dl = self.nodes[node.left as usize].bb.distance2(p);
                let dr = self.nodes[node.right as usize].bb.distance2(p);
                // Visit the nearer child first (pushed last).
                if dl <= dr {
                    stack.push((node.right, dr));
                    stack.push((node.left, dl));
                } else {
                    stack.push((node.left, dl));
                    stack.push((node.right, dr));
                }
            }
        }
        best
    }
}
