//! A static bounding-volume hierarchy over triangles, for candidate intersection pairs.
//!
//! Median split on the longest axis of the centroid box; leaves of up to [`LEAF`] triangles.
//! Built once, queried from many threads (it is immutable after construction).

use crate::mesh::Vec3;

/// Triangles per leaf.
const LEAF: usize = 4;

/// An axis-aligned box `(min, max)`.
pub(crate) type Aabb = (Vec3, Vec3);

/// The box of a triangle, grown by `pad` on every side.
pub(crate) fn triangle_box(p: [Vec3; 3], pad: f64) -> Aabb {
    let mut lo = p[0];
    let mut hi = p[0];
    for q in &p[1..] {
        for k in 0..3 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    for k in 0..3 {
        lo[k] -= pad;
        hi[k] += pad;
    }
    (lo, hi)
}

fn overlaps(a: &Aabb, b: &Aabb) -> bool {
    (0..3).all(|k| !(a.0[k] > b.1[k]) && !(b.0[k] > a.1[k]))
}

fn union(a: &Aabb, b: &Aabb) -> Aabb {
    let mut out = *a;
    for k in 0..3 {
        out.0[k] = out.0[k].min(b.0[k]);
        out.1[k] = out.1[k].max(b.1[k]);
    }
    out
}

struct Node {
    bounds: Aabb,
    /// Leaf: `items[start..end]`; inner: children `left`, `left + 1`… stored as indices.
    start: u32,
    end: u32,
    /// For an inner node, its two children; `u32::MAX` for a leaf.
    children: [u32; 2],
}

/// The hierarchy over a list of boxes; queries return the indices of the boxes they overlap.
pub(crate) struct Bvh {
    nodes: Vec<Node>,
    items: Vec<u32>,
    boxes: Vec<Aabb>,
}

impl Bvh {
    /// Build over `boxes` (#B).
    pub(crate) fn new(boxes: Vec<Aabb>) -> Self {
        let mut items: Vec<u32> = (0..boxes.len() as u32).collect();
        let nodes = if boxes.is_empty() {
            Vec::new()
        } else {
            build(&boxes, &mut items, 0)
        };
        Bvh {
            nodes,
            items,
            boxes,
        }
    }

    /// Every box overlapping `query`, appended to `out` in increasing index order.
    pub(crate) fn query(&self, query: &Aabb, out: &mut Vec<u32>) {
        let first = out.len();
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !overlaps(&node.bounds, query) {
                continue;
            }
            if node.children[0] == u32::MAX {
                for &i in &self.items[node.start as usize..node.end as usize] {
                    if overlaps(&self.boxes[i as usize], query) {
                        out.push(i);
                    }
                }
            } else {
                stack.extend(node.children);
            }
        }
        out[first..].sort_unstable();
    }
}

/// Subtrees over more items than this are built in parallel.
const PARALLEL: usize = 4096;

/// The subtree over `items` (whose first element sits at `offset` in the full list), its
/// root first, child indices relative to the returned list.
fn build(boxes: &[Aabb], items: &mut [u32], offset: usize) -> Vec<Node> {
    let bounds = items
        .iter()
        .map(|&i| boxes[i as usize])
        .reduce(|a, b| union(&a, &b))
        .expect("non-empty");
    let mut nodes = vec![Node {
        bounds,
        start: offset as u32,
        end: (offset + items.len()) as u32,
        children: [u32::MAX; 2],
    }];
    if items.len() <= LEAF {
        return nodes;
    }
    let centre = |i: u32, k: usize| boxes[i as usize].0[k] + boxes[i as usize].1[k];
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for &i in items.iter() {
        for k in 0..3 {
            lo[k] = lo[k].min(centre(i, k));
            hi[k] = hi[k].max(centre(i, k));
        }
    }
    let axis = (0..3)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    let mid = items.len() / 2;
    items.select_nth_unstable_by(mid, |&a, &b| {
        centre(a, axis).total_cmp(&centre(b, axis)).then(a.cmp(&b))
    });
    let n = items.len();
    let (left, right) = items.split_at_mut(mid);
    let (l, r) = if n > PARALLEL {
        rayon::join(
            || build(boxes, left, offset),
            || build(boxes, right, offset + mid),
        )
    } else {
        (
            build(boxes, left, offset),
            build(boxes, right, offset + mid),
        )
    };
    let shift = |sub: Vec<Node>, by: u32| {
        sub.into_iter().map(move |mut node| {
            if node.children[0] != u32::MAX {
                node.children = node.children.map(|c| c + by);
            }
            node
        })
    };
    let (nl, nr) = (l.len() as u32, r.len() as u32);
    nodes[0].children = [1, 1 + nl];
    nodes.reserve((nl + nr) as usize);
    nodes.extend(shift(l, 1));
    nodes.extend(shift(r, 1 + nl));
    nodes
}
