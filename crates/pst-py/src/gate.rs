//! The one gate every call into Rust passes, and the fallible allocation of its outputs.

use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::npyffi::{self, npy_intp, PY_ARRAY_API};
use numpy::{Element, PyArrayDescrMethods, PyArrayDyn};
use pst_diffik::DiffIkError;
use pst_pusht_sim::SimError;
use pst_transforms::error::shape_string;
use pst_transforms::TransformError;
use pyo3::exceptions::{PyMemoryError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// An error of bad input, or of memory that a size from the caller needs.
pub trait Refusal: std::fmt::Display {
    /// Whether it is an allocation failure (`MemoryError`) rather than bad input (`ValueError`).
    fn is_memory(&self) -> bool {
        false
    }

    /// The Python exception of the refusal: `MemoryError` or `ValueError`, with its message,
    /// unless the domain has its own class.
    fn exception(&self) -> PyErr {
        if self.is_memory() {
            PyMemoryError::new_err(self.to_string())
        } else {
            PyValueError::new_err(self.to_string())
        }
    }
}

impl Refusal for TransformError {}

impl Refusal for DiffIkError {}

impl Refusal for SimError {
    fn is_memory(&self) -> bool {
        matches!(self, SimError::Alloc { .. })
    }
}

/// A refusal raised inside the bindings themselves (a copy that cannot be allocated).
#[derive(Debug)]
pub enum Failure {
    Value(String),
    Memory(String),
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Value(m) | Failure::Memory(m) => f.write_str(m),
        }
    }
}

impl Refusal for Failure {
    fn is_memory(&self) -> bool {
        matches!(self, Failure::Memory(_))
    }
}

/// The Python exception of a refusal (see [`Refusal::exception`]).
pub fn refused(error: impl Refusal) -> PyErr {
    error.exception()
}

/// Runs `work` with the GIL released. A domain error becomes its [`Refusal::exception`] (bad
/// input `ValueError`, an allocation failure `MemoryError`); a panic becomes `RuntimeError`
/// instead of aborting Python.
pub fn gate<T, E, F>(py: Python<'_>, work: F) -> PyResult<T>
where
    T: Send,
    E: Refusal + Send,
    F: FnOnce() -> Result<T, E> + Send,
{
    match py.detach(|| catch_unwind(AssertUnwindSafe(work))) {
        Ok(Ok(value)) => Ok(value),
        Ok(Err(error)) => Err(refused(error)),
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

/// A new, uninitialised C-ordered array of `shape`, or `MemoryError` naming `arg` (the input
/// the size comes from) and `purpose` when numpy cannot allocate it. (rust-numpy's
/// constructors panic on numpy's NULL, which surfaced as a `PanicException` that
/// `except Exception` does not catch.)
///
/// # Safety
/// The caller must write every element before the array is read.
pub unsafe fn empty_array<'py, T: Element>(
    py: Python<'py>,
    shape: &[usize],
    arg: &str,
    purpose: &str,
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let bytes = shape
        .iter()
        .try_fold(std::mem::size_of::<T>(), |a, &d| a.checked_mul(d))
        .filter(|&b| b <= isize::MAX as usize);
    let refuse = |size: String| {
        PyMemoryError::new_err(format!(
            "{arg}: cannot allocate {size} for {purpose} of shape {}",
            shape_string(shape)
        ))
    };
    let Some(bytes) = bytes else {
        return Err(refuse("more than isize::MAX bytes".to_string()));
    };
    let mut dims: Vec<npy_intp> = shape.iter().map(|&d| d as npy_intp).collect();
    // SAFETY: the arguments are those rust-numpy passes for a new C-ordered array (numpy steals
    // the dtype reference); every dim fits npy_intp since their product in bytes fits isize.
    let ptr = unsafe {
        PY_ARRAY_API.PyArray_NewFromDescr(
            py,
            npyffi::get_type_object(py, npyffi::NpyTypes::PyArray_Type),
            T::get_dtype(py).into_dtype_ptr(),
            dims.len() as std::os::raw::c_int,
            dims.as_mut_ptr(),
            std::ptr::null_mut(),
            std::ptr::null_mut(),
            0,
            std::ptr::null_mut(),
        )
    };
    // SAFETY: an owned reference or NULL with numpy's exception set.
    let array = unsafe { Bound::from_owned_ptr_or_err(py, ptr) }.map_err(|err| {
        if err.is_instance_of::<PyMemoryError>(py) {
            refuse(format!("{bytes} bytes"))
        } else {
            err
        }
    })?;
    // SAFETY: numpy returned an ndarray of dtype T.
    Ok(unsafe { array.cast_into_unchecked() })
}
