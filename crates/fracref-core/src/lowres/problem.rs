//! Everything that can be wrong with a low-res animation, one variant per kind of mistake.

use thiserror::Error;

/// How many offending element ids a problem lists before it says "and N more".
pub(crate) const LIST: usize = 5;

/// A defect of a [`super::LowresAnimation`]. Each message names the element and says how to
/// fix the input; [`LowresProblem::key`] names the `.lowres.npz` key it concerns.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LowresProblem {
    /// An array has the wrong number of rows.
    #[error("has {actual} rows but {expected} were expected ({why})")]
    Length {
        /// The key concerned.
        key: &'static str,
        /// Rows found.
        actual: usize,
        /// Rows expected.
        expected: usize,
        /// Where the expectation comes from.
        why: &'static str,
    },
    /// A node index is out of range.
    #[error("row {row} refers to node {node}, but there are only {nodes} nodes (valid ids are 0 to {last})", last = .nodes.saturating_sub(1))]
    NodeOutOfRange {
        /// The key concerned (`tets` or `node_origin`).
        key: &'static str,
        /// Offending row.
        row: usize,
        /// Offending node id.
        node: u32,
        /// Number of nodes.
        nodes: usize,
    },
    /// A tet index is out of range.
    #[error("row {row} refers to tet {tet}, but there are only {tets} tets")]
    TetOutOfRange {
        /// Offending row of `crack_tets`.
        row: usize,
        /// Offending tet id.
        tet: u32,
        /// Number of tets.
        tets: usize,
    },
    /// Tets with negative volume at rest.
    #[error("{count} tet(s) are inverted at rest (negative volume), first ids {first:?}; list each tet's corners so that (b-a)·((c-a)×(d-a)) > 0, e.g. swap its last two nodes")]
    InvertedTets {
        /// How many.
        count: usize,
        /// The first few ids.
        first: Vec<usize>,
    },
    /// Tets with zero volume at rest, or with two corners on the same rest vertex.
    #[error("{count} tet(s) are degenerate at rest (zero volume or a repeated vertex), first ids {first:?}; remove them or re-mesh")]
    DegenerateTets {
        /// How many.
        count: usize,
        /// The first few ids.
        first: Vec<usize>,
    },
    /// A rest face shared by three or more tets.
    #[error("{count} rest face(s) are shared by three or more tets (first: tets {first:?}); the tet mesh must be a manifold volume")]
    OverfullFaces {
        /// How many faces.
        count: usize,
        /// The tets of the first one.
        first: Vec<usize>,
    },
    /// `times` is not strictly increasing.
    #[error("must be strictly increasing, but times[{index}] = {value} follows times[{prev_index}] = {prev}")]
    TimesNotIncreasing {
        /// Index of the offending time.
        index: usize,
        /// Its value.
        value: f64,
        /// Index of the one before.
        prev_index: usize,
        /// Its value.
        prev: f64,
    },
    /// No frames at all.
    #[error("is empty: an animation needs at least one frame")]
    NoFrames,
    /// `node_origin` forms a cycle instead of pointing at a root node.
    #[error("node {node} is in a cycle of origins; each duplicate must point (directly or in a chain) to a node that is its own origin")]
    OriginCycle {
        /// A node on the cycle.
        node: usize,
    },
    /// Twins whose rest positions differ.
    #[error("{count} duplicated node(s) have a rest position different from their origin's (first: node {node} is {distance:.3e} away from node {origin}); twins must share one rest position")]
    TwinRestMismatch {
        /// How many.
        count: usize,
        /// First offending node.
        node: usize,
        /// Its origin.
        origin: usize,
        /// The distance between their rest positions.
        distance: f64,
    },
    /// Only one of `crack_tets` and `crack_times` is present.
    #[error("is given without {missing}; give both or neither (fracref derives both from the topology and the frames)")]
    CrackHalf {
        /// The key present.
        key: &'static str,
        /// The key missing.
        missing: &'static str,
    },
    /// A `crack_tets` pair that did not share a face at rest.
    #[error("row {row} pairs tets {a} and {b}, which did not share a face at rest; list only pairs of face neighbours")]
    CrackPairNotNeighbours {
        /// Offending row.
        row: usize,
        /// First tet.
        a: u32,
        /// Second tet.
        b: u32,
    },
    /// A `crack_tets` pair whose tets still share the face's three nodes at the end.
    #[error("row {row} pairs tets {a} and {b}, but they still share all three nodes of their face, so it cannot have separated; duplicate the face's nodes or drop the row")]
    CrackPairNotSplit {
        /// Offending row.
        row: usize,
        /// First tet.
        a: u32,
        /// Second tet.
        b: u32,
    },
    /// The same pair listed twice.
    #[error("rows {first} and {row} list the same pair of tets {a} and {b}")]
    CrackPairDuplicate {
        /// Earlier row.
        first: usize,
        /// Later row.
        row: usize,
        /// First tet.
        a: u32,
        /// Second tet.
        b: u32,
    },
    /// Faces that separated in the topology but are missing from `crack_tets`.
    #[error("misses {count} face(s) whose tets no longer share their nodes (first: tets {a} and {b}); list them, or drop crack_tets and crack_times to derive both")]
    CrackPairsMissing {
        /// How many.
        count: usize,
        /// First tet of the first missing pair.
        a: u32,
        /// Second tet.
        b: u32,
    },
}

impl LowresProblem {
    /// The `.lowres.npz` key the problem concerns.
    pub fn key(&self) -> &'static str {
        use LowresProblem::*;
        match self {
            Length { key, .. } | NodeOutOfRange { key, .. } | CrackHalf { key, .. } => key,
            TetOutOfRange { .. }
            | CrackPairNotNeighbours { .. }
            | CrackPairNotSplit { .. }
            | CrackPairDuplicate { .. }
            | CrackPairsMissing { .. } => "crack_tets",
            InvertedTets { .. } | DegenerateTets { .. } | OverfullFaces { .. } => "tets",
            TimesNotIncreasing { .. } | NoFrames => "times",
            OriginCycle { .. } | TwinRestMismatch { .. } => "node_origin",
        }
    }
}

/// The first [`LIST`] entries of `ids`.
pub(crate) fn first_few(ids: &[usize]) -> Vec<usize> {
    ids.iter().take(LIST).copied().collect()
}
