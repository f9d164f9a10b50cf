//! The one place where core errors become Python exceptions of the `fracref.errors` family.

use fracref_core::lowres::LowresProblem;
use pyo3::prelude::*;
use pyo3::types::PyList;

/// `(key, message)` pairs for a list of low-res problems.
pub fn problem_list<'py>(
    py: Python<'py>,
    problems: &[LowresProblem],
) -> PyResult<Bound<'py, PyList>> {
    PyList::new(py, problems.iter().map(|p| (p.key(), p.to_string())))
}

/// A `fracref.errors.LowresError` carrying every problem.
pub fn lowres_error(py: Python<'_>, problems: &[LowresProblem]) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let cls = py.import("fracref.errors")?.getattr("LowresError")?;
        let list = problem_list(py, problems)?;
        let exc = cls.call_method1("from_problems", (list,))?;
        Ok(PyErr::from_value(exc))
    };
    build().unwrap_or_else(|e| e)
}

/// An exception of class `module.class` carrying `error`'s message.
pub fn exception(
    py: Python<'_>,
    module: &str,
    class: &str,
    error: &dyn std::fmt::Display,
) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let cls = py.import(module)?.getattr(class)?;
        Ok(PyErr::from_value(cls.call1((error.to_string(),))?))
    };
    build().unwrap_or_else(|e| e)
}

/// An exception of class `class` of the `fracref.errors` family carrying `error`'s message.
pub fn fracref_error(py: Python<'_>, class: &str, error: &dyn std::fmt::Display) -> PyErr {
    exception(py, "fracref.errors", class, error)
}

pyo3::import_exception!(fracref.errors, InputError);

/// A `fracref.errors.InputError` with `message`: a bad argument the binding itself found (a
/// shape, an index, a missing pair), shown as one line like every other input error.
pub fn invalid(message: impl Into<String>) -> PyErr {
    InputError::new_err(message.into())
}

/// A `fracref.errors.InputError` carrying a core error's message (the input is at fault: the
/// typed errors of `field`, `sim`, ... say what to fix).
pub fn input_error(py: Python<'_>, error: &dyn std::fmt::Display) -> PyErr {
    fracref_error(py, "InputError", error)
}
