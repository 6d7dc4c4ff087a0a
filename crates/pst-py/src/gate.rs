//! The one gate every call into Rust passes.

use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// Runs `work` with the GIL released. A domain error (bad input) becomes `ValueError`
/// with the error's message; a panic becomes `RuntimeError` instead of aborting Python.
pub fn gate<T, E, F>(py: Python<'_>, work: F) -> PyResult<T>
where
    T: Send,
    E: std::fmt::Display + Send,
    F: FnOnce() -> Result<T, E> + Send,
{
    match py.detach(|| catch_unwind(AssertUnwindSafe(work))) {
        Ok(Ok(value)) => Ok(value),
        Ok(Err(error)) => Err(PyValueError::new_err(error.to_string())),
        Err(panic) => {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(PyRuntimeError::new_err(format!(
                "pst internal error (please report it): {message}"
            )))
        }
    }
}
