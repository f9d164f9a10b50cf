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

pyo3::import_exception!(fracref.errors, InputError);
pyo3::import_exception!(fracref.errors, FracrefError);
pyo3::import_exception!(fracref.assemble.assemble, AssembleError);
pyo3::import_exception!(fracref.assemble.assemble, DegenerateCrackError);

/// A `fracref.errors.InputError` with `message`: a bad argument the binding itself found (a
/// shape, an index, a missing pair), shown as one line like every other input error.
pub fn invalid(message: impl Into<String>) -> PyErr {
    InputError::new_err(message.into())
}

/// A `fracref.errors.InputError` carrying a core error's message (the input is at fault: the
/// typed errors of `field`, `sim`, ... say what to fix).
pub fn input_error(error: impl std::fmt::Display) -> PyErr {
    invalid(error.to_string())
}
