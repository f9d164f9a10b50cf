//! Bindings of `fracref_core::field`: one Python class, `Field`, holding any separation field.

use std::sync::Arc;

use fracref_core::field::{SeparationField, Uniform};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::convert::{points, rows_to_py};

/// A separation field ψ (and the strength s behind it), sampled in Rust. Other bindings (refine)
/// take it as an argument and sample it without the GIL.
#[pyclass(name = "Field", module = "fracref._core", frozen)]
#[derive(Clone)]
pub struct PyField {
    /// The field.
    pub inner: Arc<dyn SeparationField>,
    /// A short human-readable description (`repr`).
    pub label: String,
}

#[pymethods]
impl PyField {
    /// A constant field ψ = s = `strength` (no stress proxy).
    #[staticmethod]
    fn uniform(strength: f64) -> PyResult<Self> {
        if !(strength > 0.0 && strength <= 1.0) {
            return Err(PyValueError::new_err(format!(
                "strength = {strength}: a uniform strength must be in (0, 1]"
            )));
        }
        Ok(PyField {
            inner: Arc::new(Uniform { strength }),
            label: format!("uniform({strength})"),
        })
    }

    /// ψ and ∇ψ at `points` (n × 3): returns `(psi (n,), grad (n, 3))`.
    fn sample<'py>(
        &self,
        py: Python<'py>,
        points_in: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, numpy::PyArray2<f64>>)> {
        let x = points("points", &points_in)?;
        let field = self.inner.clone();
        let (psi, grad): (Vec<f64>, Vec<[f64; 3]>) =
            py.detach(|| x.iter().map(|&p| field.sample(p)).unzip());
        Ok((psi.into_pyarray(py), rows_to_py(py, &grad)))
    }

    /// The strength s at `points` (n × 3).
    fn strength<'py>(
        &self,
        py: Python<'py>,
        points_in: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = points("points", &points_in)?;
        let field = self.inner.clone();
        let s: Vec<f64> = py.detach(|| x.iter().map(|&p| field.strength(p)).collect());
        Ok(s.into_pyarray(py))
    }

    fn __repr__(&self) -> String {
        format!("Field({})", self.label)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyField>()?;
    Ok(())
}
