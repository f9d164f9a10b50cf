//! `fracref._core`: the PyO3 bindings of `fracref-core`.
//!
//! Only conversion, error mapping and releasing the GIL live here; every algorithm is in the
//! core crate. The Python package (`python/fracref`) validates arguments before calling in and
//! wraps these functions in its public API; `_core.pyi` is their typed signature.

// Bindings return tuples of NumPy arrays; spelling their types out is clearer than aliases.
#![allow(clippy::type_complexity)]

use pyo3::prelude::*;

mod assemble;
mod cancel;
mod convert;
mod defaults;
mod errors;
mod export;
mod field;
mod lowres;
mod mesh;
mod refine;
mod rig;
mod sim;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    cancel::register(m)?;
    defaults::register(m)?;
    lowres::register(m)?;
    field::register(m)?;
    mesh::register(m)?;
    assemble::register(m)?;
    refine::register(m)?;
    rig::register(m)?;
    sim::register(m)?;
    export::register(m)?;
    Ok(())
}
