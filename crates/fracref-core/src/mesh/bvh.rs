//! The bounding-volume hierarchy of the core: one tree over axis-aligned boxes for every
//! stage — overlap candidates (intersection tests, corefinement), ray crossings (inside
//! tests), points within a radius (binding) and closest-item search with a caller-supplied
//! distance (the cage, the crack, containing tets). [`TriangleBvh`] adds the triangles
//! themselves, for exact closest points on a triangle mesh and the inside test (the stress
//! proxy, the voxelizer, refinement's cage and exterior surface).
//!
//! Built by a deterministic median split along the widest axis of the box centres (ties by
//! item id), so the same boxes give the same tree and the same query order on any thread
//! count; large subtrees are built in parallel, into the same tree. Leaves can be refitted
//! (grown) in place when an item's box changes, without a rebuild.
//!
//! Queries are read-only and thread-safe. Overlap, ray and radius queries return the items of
//! every leaf whose node box passes the test: a superset of the items whose own boxes pass,
//! which callers test exactly. The closest query returns the item with the smallest
//! `(distance, id)`, whatever the tree.

// Index loops over the three coordinates or corners read closest to the formulas.
#![allow(clippy::needless_range_loop)]

use crate::mesh::inside::inside;
use crate::mesh::tri::closest_point_triangle;
use crate::mesh::vec3::{dot, sub, Vec3};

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

    /// The box of `points` (#P × 3); [`EMPTY`](Self::EMPTY) for none.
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

    /// Squared distance between the two boxes (0 when they overlap).
    #[inline]
    pub fn box_distance2(&self, o: &Aabb) -> f64 {
        let mut d = 0.0;
        for k in 0..3 {
            let e = (self.lo[k] - o.hi[k]).max(o.lo[k] - self.hi[k]).max(0.0);
            d += e * e;
        }
        d
    }

    #[inline]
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

impl Node {
    #[inline]
    fn is_leaf(&self) -> bool {
        self.left == u32::MAX
    }

    #[inline]
    fn range(&self) -> std::ops::Range<usize> {
        self.start as usize..(self.start + self.count) as usize
    }
}

/// The hierarchy over `n` items with one box each. Item ids are `0..n`.
#[derive(Debug, Clone, Default)]
pub struct Bvh {
    /// Pre-order (a node, then its left subtree, then its right one).
    nodes: Vec<Node>,
    /// Item ids in leaf order.
    items: Vec<u32>,
    /// #nodes: the parent of each node, `u32::MAX` for the root.
    parent: Vec<u32>,
    /// #items: the leaf holding each item.
    leaf_of: Vec<u32>,
}

/// Items per leaf (at most), by default.
pub const LEAF: usize = 8;

/// Items per leaf for trees mostly asked for closest items ([`TriangleBvh`], binding): an
/// exact distance costs more than a box test, so leaves are smaller.
pub const CLOSEST_LEAF: usize = 4;

/// Subtrees over more items than this are built in parallel (into the same tree).
const PARALLEL: usize = 4096;

impl Bvh {
    /// Build over `boxes` (#items) with leaves of up to [`LEAF`] items. Deterministic: the
    /// tree does not depend on the thread count.
    pub fn build(boxes: &[Aabb]) -> Bvh {
        Bvh::build_with_leaf(boxes, LEAF)
    }

    /// [`build`](Self::build) with leaves of up to `leaf` items (≥ 1): smaller leaves suit
    /// costly per-item distances (closest queries), larger ones cheap exact tests.
    pub fn build_with_leaf(boxes: &[Aabb], leaf: usize) -> Bvh {
        let leaf = leaf.max(1);
        let mut items: Vec<u32> = (0..boxes.len() as u32).collect();
        let nodes = if boxes.is_empty() {
            Vec::new()
        } else {
            subtree(boxes, &mut items, 0, leaf)
        };
        let mut parent = vec![u32::MAX; nodes.len()];
        let mut leaf_of = vec![u32::MAX; boxes.len()];
        for (n, node) in nodes.iter().enumerate() {
            if node.is_leaf() {
                for &i in &items[node.range()] {
                    leaf_of[i as usize] = n as u32;
                }
            } else {
                parent[node.left as usize] = n as u32;
                parent[node.right as usize] = n as u32;
            }
        }
        Bvh {
            nodes,
            items,
            parent,
            leaf_of,
        }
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

    /// The box of every item (the root's box); [`Aabb::EMPTY`] when empty.
    pub fn bounds(&self) -> Aabb {
        self.nodes.first().map_or(Aabb::EMPTY, |n| n.bb)
    }

    /// Refit every node to new item boxes (#items, same items as built): O(n), no rebuild. The
    /// tree stays valid for any boxes; its quality degrades only as items move far.
    pub fn refit(&mut self, boxes: &[Aabb]) {
        // Children come after their parent (pre-order), so a reverse sweep sees them first.
        for n in (0..self.nodes.len()).rev() {
            let node = self.nodes[n];
            let bb = if node.is_leaf() {
                self.items[node.range()]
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

    /// Call `f` with the items of every leaf whose box passes `enter` (which every node on
    /// the way passed too), in tree order. `enter` must hold for a box whenever it holds for
    /// a box inside it, or items are missed.
    #[inline]
    pub fn visit(&self, mut enter: impl FnMut(&Aabb) -> bool, mut f: impl FnMut(&[u32])) {
        if self.nodes.is_empty() {
            return;
        }
        // A median split of up to 2³² items is at most 32 levels deep: a fixed stack suffices.
        let mut stack = [0u32; 80];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            if !enter(&node.bb) {
                continue;
            }
            if node.is_leaf() {
                f(&self.items[node.range()]);
            } else {
                stack[top] = node.right;
                stack[top + 1] = node.left;
                top += 2;
            }
        }
    }

    /// Every item whose box may overlap `bb` (all whose box does, and others sharing a leaf
    /// with them), in tree order, appended to `out`.
    pub fn query(&self, bb: &Aabb, out: &mut Vec<u32>) {
        self.visit(|n| n.overlaps(bb), |items| out.extend_from_slice(items));
    }

    /// The items whose box overlaps `bb` exactly (`boxes`: #items, those the tree was built
    /// or refitted over), appended to `out` in increasing id order.
    pub fn query_exact(&self, bb: &Aabb, boxes: &[Aabb], out: &mut Vec<u32>) {
        let first = out.len();
        self.visit(
            |n| n.overlaps(bb),
            |items| {
                out.extend(
                    items
                        .iter()
                        .copied()
                        .filter(|&i| boxes[i as usize].overlaps(bb)),
                )
            },
        );
        out[first..].sort_unstable();
    }

    /// Every item whose box may be within `radius` of `p` (as [`query`](Self::query)),
    /// appended to `out`.
    pub fn query_near(&self, p: Vec3, radius: f64, out: &mut Vec<u32>) {
        let r2 = radius * radius;
        self.visit(
            |n| !(n.distance2(p) > r2),
            |items| out.extend_from_slice(items),
        );
    }

    /// The item minimising `dist2(item)` (squared distance of `p` to it; each item's value
    /// must be at least the squared distance from `p` to its box) with its value; ties go to
    /// the smaller item id. `None` when empty.
    pub fn closest(&self, p: Vec3, dist2: impl FnMut(u32) -> f64) -> Option<(u32, f64)> {
        self.closest_within(p, f64::INFINITY, dist2)
    }

    /// Like [`closest`](Self::closest), among the items with `dist2(item) ≤ max_d2` only
    /// (boxes farther are not searched); `None` when there is none.
    pub fn closest_within(
        &self,
        p: Vec3,
        max_d2: f64,
        mut dist2: impl FnMut(u32) -> f64,
    ) -> Option<(u32, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best: Option<(u32, f64)> = None;
        // At most one pending sibling per level (see `visit`).
        let mut stack = [(0u32, 0.0f64); 80];
        stack[0] = (0, self.nodes[0].bb.distance2(p));
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let (n, d) = stack[top];
            if d > best.map_or(max_d2, |b| b.1) {
                continue;
            }
            let node = &self.nodes[n as usize];
            if node.is_leaf() {
                for &i in &self.items[node.range()] {
                    let di = dist2(i);
                    let better = match best {
                        None => !(di > max_d2),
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
                    stack[top] = (node.right, dr);
                    stack[top + 1] = (node.left, dl);
                } else {
                    stack[top] = (node.left, dl);
                    stack[top + 1] = (node.right, dr);
                }
                top += 2;
            }
        }
        best
    }
}

/// The subtree over `items` (whose first element sits at `start` in the full list), in
/// pre-order with its root first; child indices relative to the returned list.
fn subtree(boxes: &[Aabb], items: &mut [u32], start: usize, leaf: usize) -> Vec<Node> {
    let mut nodes = Vec::with_capacity(2 * items.len() / leaf + 1);
    if items.len() > PARALLEL {
        let (left, right) = split(boxes, items, start, &mut nodes);
        let mid = left.len();
        let (l, r) = rayon::join(
            || subtree(boxes, left, start, leaf),
            || subtree(boxes, right, start + mid, leaf),
        );
        let shift = |sub: Vec<Node>, by: u32| {
            sub.into_iter().map(move |mut node| {
                if !node.is_leaf() {
                    node.left += by;
                    node.right += by;
                }
                node
            })
        };
        let nl = l.len() as u32;
        nodes[0].left = 1;
        nodes[0].right = 1 + nl;
        nodes.reserve(l.len() + r.len());
        nodes.extend(shift(l, 1));
        nodes.extend(shift(r, 1 + nl));
    } else {
        serial(boxes, items, start, leaf, &mut nodes);
    }
    nodes
}

/// Append the subtree over `items` to `nodes` (pre-order); returns its root's index.
fn serial(
    boxes: &[Aabb],
    items: &mut [u32],
    start: usize,
    leaf: usize,
    nodes: &mut Vec<Node>,
) -> u32 {
    let id = nodes.len() as u32;
    if items.len() <= leaf {
        nodes.push(node_over(boxes, items, start));
        return id;
    }
    let (left, right) = split(boxes, items, start, nodes);
    let mid = left.len();
    let l = serial(boxes, left, start, leaf, nodes);
    let r = serial(boxes, right, start + mid, leaf, nodes);
    nodes[id as usize].left = l;
    nodes[id as usize].right = r;
    id
}

/// A node over `items` (its box; a leaf until given children).
fn node_over(boxes: &[Aabb], items: &[u32], start: usize) -> Node {
    Node {
        bb: items
            .iter()
            .fold(Aabb::EMPTY, |b, &i| b.union(&boxes[i as usize])),
        left: u32::MAX,
        right: u32::MAX,
        start: start as u32,
        count: items.len() as u32,
    }
}

/// Push the inner node over `items` (more than a leaf holds) and split them at the median of the
/// box centres along the widest axis of the centres (ties by id): the two halves.
fn split<'a>(
    boxes: &[Aabb],
    items: &'a mut [u32],
    start: usize,
    nodes: &mut Vec<Node>,
) -> (&'a mut [u32], &'a mut [u32]) {
    let mut cb = Aabb::EMPTY;
    for &i in items.iter() {
        let b = &boxes[i as usize];
        cb.grow([b.centre(0), b.centre(1), b.centre(2)]);
    }
    nodes.push(node_over(boxes, items, start));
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
    items.split_at_mut(mid)
}

/// A [`Bvh`] over the triangles of a mesh, with their corners copied in (it stands alone):
/// exact closest points, the triangles near a box, and whether a point is inside.
#[derive(Debug, Clone)]
pub struct TriangleBvh {
    bvh: Bvh,
    /// #F triangle corners.
    triangles: Vec<[Vec3; 3]>,
    /// #F triangle boxes.
    boxes: Vec<Aabb>,
}

impl TriangleBvh {
    /// Build over `faces` (#F × 3 into `vertices` #V × 3); ids must be in range.
    pub fn build(vertices: &[Vec3], faces: &[[u32; 3]]) -> Self {
        let triangles: Vec<[Vec3; 3]> = faces
            .iter()
            .map(|f| f.map(|v| vertices[v as usize]))
            .collect();
        let boxes: Vec<Aabb> = triangles.iter().map(|t| Aabb::of(t)).collect();
        TriangleBvh {
            bvh: Bvh::build_with_leaf(&boxes, CLOSEST_LEAF),
            triangles,
            boxes,
        }
    }

    /// The corners of triangle `face`.
    #[inline]
    pub fn triangle(&self, face: u32) -> [Vec3; 3] {
        self.triangles[face as usize]
    }

    /// The box of triangle `face`.
    #[inline]
    pub fn triangle_box(&self, face: u32) -> Aabb {
        self.boxes[face as usize]
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// Whether there is no triangle.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The closest point of the mesh to `x`: `(squared distance, closest point, face)`, ties
    /// to the smaller face. A non-finite `x` or an empty mesh gives `(NaN, x, u32::MAX)`.
    pub fn closest(&self, x: Vec3) -> (f64, Vec3, u32) {
        self.closest_within(x, f64::INFINITY)
            .unwrap_or((f64::NAN, x, u32::MAX))
    }

    /// Like [`closest`](Self::closest), but only looking within squared distance `max_d2`;
    /// `None` when nothing is that close.
    pub fn closest_within(&self, x: Vec3, max_d2: f64) -> Option<(f64, Vec3, u32)> {
        if x.iter().any(|c| !c.is_finite()) {
            return None;
        }
        let point = |f: u32| {
            let t = &self.triangles[f as usize];
            closest_point_triangle(x, t[0], t[1], t[2]).0
        };
        let (f, d2) = self.bvh.closest_within(x, max_d2, |f| {
            let r = sub(x, point(f));
            let d2 = dot(r, r);
            // A degenerate triangle's NaN is never the closest.
            if d2.is_nan() {
                f64::INFINITY
            } else {
                d2
            }
        })?;
        (d2 < f64::INFINITY).then(|| (d2, point(f), f))
    }

    /// Whether some triangle's box is within squared distance `max_d2` of `bb` (true whenever
    /// a triangle is within that distance).
    pub fn any_near_box(&self, bb: &Aabb, max_d2: f64) -> bool {
        let found = std::cell::Cell::new(false);
        self.bvh.visit(
            |n| !found.get() && !(n.box_distance2(bb) > max_d2),
            |items| {
                if items
                    .iter()
                    .any(|&f| !(self.boxes[f as usize].box_distance2(bb) > max_d2))
                {
                    found.set(true);
                }
            },
        );
        found.get()
    }

    /// Every triangle whose box is within squared distance `max_d2` of `bb` (a superset of
    /// the triangles within that distance), in leaf order: spatially coherent, and a function
    /// of the mesh alone.
    pub fn triangles_near_box(&self, bb: &Aabb, max_d2: f64) -> Vec<u32> {
        let mut out = Vec::new();
        self.bvh.visit(
            |n| !(n.box_distance2(bb) > max_d2),
            |items| {
                out.extend(
                    items
                        .iter()
                        .copied()
                        .filter(|&f| !(self.boxes[f as usize].box_distance2(bb) > max_d2)),
                )
            },
        );
        out
    }

    /// The box of every triangle.
    pub fn bounds(&self) -> Aabb {
        self.bvh.bounds()
    }

    /// Every triangle whose box may overlap `bb` (as [`Bvh::query`]), appended to `out`.
    pub fn query(&self, bb: &Aabb, out: &mut Vec<u32>) {
        self.bvh.query(bb, out);
    }

    /// Whether `p` is inside the mesh, which must be closed: [`inside`](crate::mesh::inside)
    /// on the triangles whose boxes may hold the vertical line through `p`.
    pub fn contains(&self, p: Vec3) -> bool {
        let mut column = Vec::new();
        self.bvh.visit(
            |n| n.lo[0] <= p[0] && p[0] <= n.hi[0] && n.lo[1] <= p[1] && p[1] <= n.hi[1],
            |items| column.extend_from_slice(items),
        );
        inside(column.iter().map(|&f| self.triangles[f as usize]), p)
    }
}
