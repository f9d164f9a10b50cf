//! The data model of `*.lowres.npz` and its validation.

use std::collections::HashMap;

use super::problem::{first_few, LowresProblem};
use crate::mesh::tet::{tet_shape, RestFaces, TetShape};
use crate::mesh::vec3::{bounding_box, distance, Vec3};

/// A low-resolution fracture animation (`DESIGN.md` §2.1).
///
/// Shapes: `N` nodes (after all duplications), `M` tets, `F` frames, `K` crack faces.
#[derive(Debug, Clone, Default)]
pub struct LowresAnimation {
    /// #N × 3 material-space position of each node; twins share one.
    pub rest_positions: Vec<Vec3>,
    /// #M × 4 tet → node in the final (fully duplicated) topology, positively oriented at rest.
    pub tets: Vec<[u32; 4]>,
    /// #F seconds, strictly increasing.
    pub times: Vec<f64>,
    /// #F·#N world positions, frame-major: node `n` of frame `k` is `frames[k * N + n]`.
    pub frames: Vec<Vec3>,
    /// #K × 2 pairs of tets that shared a face at rest and are separated at the end, or `None`
    /// to derive them from the topology.
    pub crack_tets: Option<Vec<[u32; 2]>>,
    /// #K time each of those faces separated; present exactly when `crack_tets` is.
    pub crack_times: Option<Vec<f64>>,
    /// #N rest node each node was duplicated from (a root is its own origin), or `None` to
    /// identify twins by equal rest positions.
    pub node_origin: Option<Vec<u32>>,
}

/// What validation computes on the way: everything stage ① needs besides the animation.
#[derive(Debug, Clone)]
pub(crate) struct Analysis {
    /// Twins.
    pub rest: RestVertices,
    /// Faces matched through rest vertices.
    pub faces: RestFaces,
    /// Separated faces, in `crack_tets` order when given, else in rest-face order.
    pub separations: Vec<super::crack::Separation>,
}

/// The node → rest vertex map: twins map to the same rest vertex, named by its smallest node.
#[derive(Debug, Clone)]
pub struct RestVertices {
    /// #N: the rest vertex (a node id) each node belongs to.
    pub of_node: Vec<u32>,
}

impl LowresAnimation {
    /// Number of nodes `N`.
    pub fn node_count(&self) -> usize {
        self.rest_positions.len()
    }

    /// Number of frames `F`.
    pub fn frame_count(&self) -> usize {
        self.times.len()
    }

    /// The #N world positions of frame `k`.
    pub fn frame(&self, k: usize) -> &[Vec3] {
        let n = self.node_count();
        &self.frames[k * n..(k + 1) * n]
    }

    /// Mean length of the tet edges at rest (each tet's six edges counted once per tet).
    pub fn mean_edge_length(&self) -> f64 {
        let p = &self.rest_positions;
        let mut sum = 0.0;
        for t in &self.tets {
            for i in 0..4 {
                for j in i + 1..4 {
                    sum += distance(p[t[i] as usize], p[t[j] as usize]);
                }
            }
        }
        if self.tets.is_empty() {
            0.0
        } else {
            sum / (6 * self.tets.len()) as f64
        }
    }

    /// Identify twins. With `node_origin`, each node maps to the root of its origin chain;
    /// without, to the smallest node at exactly the same rest position. The result names each
    /// rest vertex by its smallest node id.
    ///
    /// Fails on an origin cycle; indices must already be in range.
    pub fn rest_vertices(&self) -> Result<RestVertices, LowresProblem> {
        let n = self.node_count();
        let mut of_node: Vec<u32> = vec![u32::MAX; n];
        match &self.node_origin {
            Some(origin) => {
                #[allow(clippy::needless_range_loop)] // `start` is also the chain's first node
                for start in 0..n {
                    let mut node = start;
                    let mut steps = 0;
                    while origin[node] as usize != node {
                        node = origin[node] as usize;
                        steps += 1;
                        if steps > n {
                            return Err(LowresProblem::OriginCycle { node: start });
                        }
                    }
                    of_node[start] = node as u32;
                }
                // Name each rest vertex by its smallest member so both identification rules
                // agree on the names.
                let mut smallest: HashMap<u32, u32> = HashMap::new();
                for (i, &root) in of_node.iter().enumerate() {
                    smallest.entry(root).or_insert(i as u32);
                }
                for r in of_node.iter_mut() {
                    *r = smallest[r];
                }
            }
            None => {
                let mut first: HashMap<[u64; 3], u32> = HashMap::with_capacity(n);
                for (i, p) in self.rest_positions.iter().enumerate() {
                    // `+ 0.0` folds -0.0 into 0.0 so both signs of zero are one position.
                    let key = [
                        (p[0] + 0.0).to_bits(),
                        (p[1] + 0.0).to_bits(),
                        (p[2] + 0.0).to_bits(),
                    ];
                    of_node[i] = *first.entry(key).or_insert(i as u32);
                }
            }
        }
        Ok(RestVertices { of_node })
    }

    /// Every problem found, most fundamental first. Checks stop at the first layer that
    /// fails (shapes, then index ranges, then geometry and topology, then the crack pairs),
    /// since later checks would index out of range. An empty list means the animation is valid.
    pub fn validate(&self) -> Vec<LowresProblem> {
        self.analyse().err().unwrap_or_default()
    }

    /// Validate, and keep what validation had to compute: the twins, the rest-face table and
    /// the separated faces. Stage ① builds on it.
    pub(crate) fn analyse(&self) -> Result<Analysis, Vec<LowresProblem>> {
        let mut problems = self.validate_shapes();
        if !problems.is_empty() {
            return Err(problems);
        }
        problems.extend(self.validate_ranges());
        if !problems.is_empty() {
            return Err(problems);
        }
        let rest = self.rest_vertices().map_err(|p| vec![p])?;
        problems.extend(self.validate_twins(&rest));
        problems.extend(self.validate_tets(&rest));
        problems.extend(self.validate_times());
        let faces = RestFaces::build(&self.tets, &rest.of_node);
        if let Some(first) = faces.overfull.first() {
            problems.push(LowresProblem::OverfullFaces {
                count: faces.overfull.len(),
                first: first.iter().map(|f| f.tet as usize).collect(),
            });
        }
        if !problems.is_empty() {
            return Err(problems);
        }
        let separations = super::crack::separated_faces(self, &faces)?;
        Ok(Analysis {
            rest,
            faces,
            separations,
        })
    }

    fn validate_shapes(&self) -> Vec<LowresProblem> {
        let mut problems = Vec::new();
        let (n, f) = (self.node_count(), self.frame_count());
        if f == 0 {
            problems.push(LowresProblem::NoFrames);
        }
        if self.frames.len() != n * f {
            problems.push(LowresProblem::Length {
                key: "frames",
                actual: self.frames.len(),
                expected: n * f,
                why: "one position per node per time",
            });
        }
        match (&self.crack_tets, &self.crack_times) {
            (Some(pairs), Some(times)) if pairs.len() != times.len() => {
                problems.push(LowresProblem::Length {
                    key: "crack_times",
                    actual: times.len(),
                    expected: pairs.len(),
                    why: "one time per crack_tets row",
                })
            }
            (Some(_), None) => problems.push(LowresProblem::CrackHalf {
                key: "crack_tets",
                missing: "crack_times",
            }),
            (None, Some(_)) => problems.push(LowresProblem::CrackHalf {
                key: "crack_times",
                missing: "crack_tets",
            }),
            _ => {}
        }
        if let Some(origin) = &self.node_origin {
            if origin.len() != n {
                problems.push(LowresProblem::Length {
                    key: "node_origin",
                    actual: origin.len(),
                    expected: n,
                    why: "one origin per node",
                });
            }
        }
        problems
    }

    fn validate_ranges(&self) -> Vec<LowresProblem> {
        let mut problems = Vec::new();
        let n = self.node_count();
        let bad_node = |key: &'static str, row: usize, node: u32| LowresProblem::NodeOutOfRange {
            key,
            row,
            node,
            nodes: n,
        };
        if let Some((row, node)) = self
            .tets
            .iter()
            .enumerate()
            .find_map(|(i, t)| t.iter().find(|&&v| v as usize >= n).map(|&v| (i, v)))
        {
            problems.push(bad_node("tets", row, node));
        }
        if let Some(origin) = &self.node_origin {
            if let Some((row, &node)) = origin.iter().enumerate().find(|(_, &v)| v as usize >= n) {
                problems.push(bad_node("node_origin", row, node));
            }
        }
        if let Some(pairs) = &self.crack_tets {
            let m = self.tets.len();
            if let Some((row, tet)) = pairs
                .iter()
                .enumerate()
                .find_map(|(i, p)| p.iter().find(|&&t| t as usize >= m).map(|&t| (i, t)))
            {
                problems.push(LowresProblem::TetOutOfRange { row, tet, tets: m });
            }
        }
        problems
    }

    fn validate_twins(&self, rest: &RestVertices) -> Vec<LowresProblem> {
        if self.node_origin.is_none() {
            return Vec::new(); // twins are equal rest positions by construction
        }
        let p = &self.rest_positions;
        let diag = bounding_box(p).map_or(0.0, |(lo, hi)| distance(lo, hi));
        let tol = 1e-9 * diag.max(f64::MIN_POSITIVE);
        let mut bad = rest.of_node.iter().enumerate().filter_map(|(i, &r)| {
            let d = distance(p[i], p[r as usize]);
            (d > tol).then_some((i, r as usize, d))
        });
        match bad.next() {
            None => Vec::new(),
            Some((node, origin, distance)) => vec![LowresProblem::TwinRestMismatch {
                count: 1 + bad.count(),
                node,
                origin,
                distance,
            }],
        }
    }

    fn validate_tets(&self, rest: &RestVertices) -> Vec<LowresProblem> {
        let p = &self.rest_positions;
        let (mut inverted, mut degenerate) = (Vec::new(), Vec::new());
        for (i, t) in self.tets.iter().enumerate() {
            let corners = t.map(|v| p[v as usize]);
            let rv = t.map(|v| rest.of_node[v as usize]);
            match tet_shape(corners, rv) {
                TetShape::Valid => {}
                TetShape::Inverted => inverted.push(i),
                TetShape::Degenerate => degenerate.push(i),
            }
        }
        let mut problems = Vec::new();
        if !inverted.is_empty() {
            problems.push(LowresProblem::InvertedTets {
                count: inverted.len(),
                first: first_few(&inverted),
            });
        }
        if !degenerate.is_empty() {
            problems.push(LowresProblem::DegenerateTets {
                count: degenerate.len(),
                first: first_few(&degenerate),
            });
        }
        problems
    }

    fn validate_times(&self) -> Vec<LowresProblem> {
        self.times
            .windows(2)
            .enumerate()
            .find(|(_, w)| !(w[1] > w[0]))
            .map(|(i, w)| LowresProblem::TimesNotIncreasing {
                index: i + 1,
                value: w[1],
                prev_index: i,
                prev: w[0],
            })
            .into_iter()
            .collect()
    }
}
