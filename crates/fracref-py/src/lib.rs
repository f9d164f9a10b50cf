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

/// Seconds of the core's fixed reference kernel (`iterations` None: its default length),
/// single-threaded, with the GIL released; benchmarks report times in its units.
#[pyfunction]
#[pyo3(signature = (iterations=None))]
fn reference_kernel_seconds(py: Python<'_>, iterations: Option<u64>) -> f64 {
    use fracref_core::reference::{reference_kernel, REFERENCE_ITERATIONS};
    let n = iterations.unwrap_or(REFERENCE_ITERATIONS);
    py.detach(|| {
        let t = std::time::Instant::now();
        std::hint::black_box(reference_kernel(n));
        t.elapsed().as_secs_f64()
    })
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(reference_kernel_seconds, m)?)?;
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
