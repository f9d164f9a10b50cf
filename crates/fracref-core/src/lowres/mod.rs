//! The low-resolution fracture animation (`DESIGN.md` §2.1) and stage ①, crack extraction.
//!
//! Tets never change identity; fracture duplicates nodes, and the node set is the one after
//! all duplications, so every frame has the same shape. Twins (copies of one rest node) share
//! a rest position and are identified either by `node_origin` or, when it is absent, by exact
//! equality of rest positions.

mod animation;
mod crack;
mod problem;

pub use animation::{LowresAnimation, RestVertices};
pub use crack::{extract_crack, Crack, CrackEdge, CrackEdgeKind, CrackInvariant, ExtractOptions};
pub use problem::LowresProblem;
