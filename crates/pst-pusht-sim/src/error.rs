//! Errors of bad input; each message names the argument and what was expected.

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SimError {
    #[error("{name}: expected {expected}, got {got}")]
    Shape {
        name: &'static str,
        expected: String,
        got: String,
    },
    #[error("{name}: {reason}")]
    Value { name: &'static str, reason: String },
    /// Memory that a size from the caller needs could not be reserved.
    #[error("{name}: cannot allocate {bytes} bytes for {what}")]
    Alloc {
        name: &'static str,
        bytes: usize,
        what: String,
    },
}

/// `Vec::with_capacity(n)`, but an allocation failure is an error naming `name`, not an abort.
pub(crate) fn try_vec<T>(name: &'static str, n: usize, what: &str) -> Result<Vec<T>, SimError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| SimError::Alloc {
        name,
        bytes: n.saturating_mul(std::mem::size_of::<T>()),
        what: what.to_string(),
    })?;
    Ok(v)
}
