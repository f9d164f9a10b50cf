//! The built-in low-resolution fracture simulator and its embedding mesh.
//!
//! - [`lattice`](mod@lattice): a body-centred-cubic lattice clipped to a closed surface, with the fraction of
//!   each tet inside it (for mass weighting).
//! - [`Scene`] (the object placed in the world, with its ground, colliders and gripped nodes;
//!   one constructor per scenario) and [`Material`] (parameters and presets).
//! - [`solver`]: an XPBD solver (Macklin, Müller, Chentanez 2016; small steps, Macklin et al.
//!   2019) with corotated constraints (deviatoric `‖F − R‖` and volume `det F − 1`, both zero
//!   at rest; see the module doc for why not stable Neo-Hookean), multiplicative plasticity,
//!   kinematic colliders, contact between pieces ([`contact`](mod@contact)), and fracture along
//!   tet faces by node duplication ([`fracture`](mod@fracture): nonlocal stress, crack fronts,
//!   a minimum piece; slits that never opened are closed afterwards, [`heal`](mod@heal), and
//!   contact is settled on the kept frames, [`settle`](mod@settle)). It writes a
//!   [`crate::lowres::LowresAnimation`].
//!
//! Why XPBD rather than implicit Euler: it is stable for any stiffness at a fixed step (the
//! compliance form never overshoots, and the volume constraint recovers inverted tets), it
//! needs no linear solve, so topology changes from fracture cost nothing beyond the
//! node duplication, and the many small substeps it uses resolve impacts and contact well. Its
//! price, a stiffness that depends on the step for very stiff materials, does not matter for a
//! coarse simulation whose job is where and when things break.

pub mod contact;
pub mod fracture;
mod heal;
pub mod lattice;
mod material;
mod scene;
mod settle;
pub mod solver;

use thiserror::Error;

pub use fracture::{MIN_PIECE_TETS, NONLOCAL_RADIUS, NUCLEATE, PROPAGATE};
pub use lattice::{lattice, tet_components, Lattice, LatticeSize};
pub use material::Material;
pub use scene::{Body, Plate, Prescribed, Scene, Sphere, GRAVITY};
pub use solver::{simulate, SimOptions, SimOutcome};

/// Why a simulation or a lattice could not be built. Messages say how to fix the input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimError {
    /// The surface has no volume.
    #[error("the surface encloses no volume; give a closed, outward surface")]
    EmptySurface,
    /// Too few tets requested or produced.
    #[error("{requested} tets are too few to simulate fracture (at least {min}); ask for more tets or a smaller cell", min = lattice::MIN_TETS)]
    TooFewTets {
        /// Requested (or produced) count.
        requested: usize,
    },
    /// Too many tets requested.
    #[error("{requested} tets are more than the simulator handles ({max}); ask for fewer tets or a larger cell", max = lattice::MAX_TETS)]
    TooManyTets {
        /// Requested (or estimated) count.
        requested: usize,
    },
    /// A parameter is out of range.
    #[error("{name} = {value} {why}")]
    BadParameter {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        why: &'static str,
    },
    /// An array has the wrong length.
    #[error("{name} has {actual} entries, expected {expected}")]
    Length {
        /// Array name.
        name: &'static str,
        /// Its length.
        actual: usize,
        /// The length it must have.
        expected: usize,
    },
    /// The mesh given to the solver is invalid.
    #[error("tet {tet} {why}")]
    BadTet {
        /// The tet.
        tet: usize,
        /// What is wrong.
        why: &'static str,
    },
    /// Something moves farther than a safe fraction of a tet per substep.
    #[error("{what} moves {per_step:.3e} per substep, more than half the smallest tet edge ({edge:.3e}); lower its speed, use fewer tets, or more substeps")]
    Unstable {
        /// Which object.
        what: &'static str,
        /// Distance per substep.
        per_step: f64,
        /// Smallest edge.
        edge: f64,
    },
    /// The progress callback asked to stop, or cancellation was requested
    /// ([`crate::cancel::request`]).
    #[error("interrupted")]
    Interrupted,
}
