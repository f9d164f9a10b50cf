//! # fracref-core
//!
//! The pure-Rust core of fracref: every piece of geometry and simulation behind the
//! *Physics-Inspired Adaptive Fracture Refinement* pipeline (Chen, Yao, Feng, Wang, ACM TOG
//! 33(4), 2014). It never links Python, so `cargo test` runs on its own; the `fracref-py`
//! crate wraps it.
//!
//! Modules follow the pipeline of `DESIGN.md`, and dependencies point down it:
//!
//! - [`cancel`]: the process-global cancel flag the long loops check (Ctrl-C, SIGTERM).
//! - [`mesh`]: tet and triangle connectivity, small vector algebra, validation helpers.
//! - [`lowres`]: the low-resolution fracture animation, its validation, and stage ① (crack
//!   extraction: pieces, separated faces, separation times).
//! - [`field`]: stage ②, the separation field ψ sampled by refinement.
//! - [`refine`]: stage ③, the refined crack network.
//! - [`assemble`]: stage ④, cutting the exterior surface with the crack into closed fragments.
//! - [`rig`]: stages ⑤ and ⑥, binding output vertices to the low-res tets and evaluating frames.
//! - [`export`]: stage ⑦'s OBJ/PLY sequences, written in parallel over frames.
//! - [`sim`]: the built-in low-res fracture simulator (XPBD, fracture by node duplication) and
//!   its embedding mesh (a body-centred-cubic lattice clipped to a surface).
//!
//! Naming follows the libigl convention: `V` #V × 3 positions, `F` #F × 3 triangles
//! (counter-clockwise seen from outside), `T` #T × 4 tets (positively oriented).
#![warn(missing_docs)]
// `!(x > y)` is used on purpose throughout: unlike `x <= y`, it is also true when x is NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod assemble;
pub mod cancel;
pub(crate) mod check;
pub mod export;
pub mod field;
pub mod lowres;
pub mod mesh;
pub mod reference;
pub mod refine;
pub mod rig;
pub mod sim;
