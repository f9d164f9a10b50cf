//! Bindings of `fracref_core::cancel`: the flag a signal handler sets to stop the native loops.

use pyo3::prelude::*;

/// Ask every running native loop (refinement, simulation, assembly) to stop at its next
/// check; the call in progress then raises `KeyboardInterrupt`. Safe from any thread.
#[pyfunction]
fn cancel_request() {
    fracref_core::cancel::request();
}

/// Clear a cancel request, so that native work runs again.
#[pyfunction]
fn cancel_reset() {
    fracref_core::cancel::reset();
}

/// Whether a cancel request is pending.
#[pyfunction]
fn cancel_requested() -> bool {
    fracref_core::cancel::is_requested()
}

/// The `KeyboardInterrupt` a cancelled native call raises.
pub fn cancelled_error() -> PyErr {
    pyo3::exceptions::PyKeyboardInterrupt::new_err("cancelled")
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(cancel_request, m)?)?;
    m.add_function(wrap_pyfunction!(cancel_reset, m)?)?;
    m.add_function(wrap_pyfunction!(cancel_requested, m)?)?;
    Ok(())
}
