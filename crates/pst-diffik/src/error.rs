//! Errors of bad input, and of a solve that did not converge; each message names the argument.

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DiffIkError {
    #[error("{name}: expected {expected}, got {got}")]
    Shape {
        name: &'static str,
        expected: String,
        got: String,
    },
    #[error("{name}: {reason}")]
    Value { name: &'static str, reason: String },
    /// Clarabel refused the problem or stopped before converging.
    #[error("diffik: {0}")]
    Solver(String),
    /// An error of row `row` of a batch.
    #[error("row {row}: {source}")]
    Row {
        row: usize,
        source: Box<DiffIkError>,
    },
}

impl DiffIkError {
    pub(crate) fn shape(
        name: &'static str,
        expected: impl Into<String>,
        got: impl Into<String>,
    ) -> Self {
        Self::Shape {
            name,
            expected: expected.into(),
            got: got.into(),
        }
    }

    pub(crate) fn value(name: &'static str, reason: impl Into<String>) -> Self {
        Self::Value {
            name,
            reason: reason.into(),
        }
    }

    pub(crate) fn at_row(self, row: usize) -> Self {
        Self::Row {
            row,
            source: Box::new(self),
        }
    }
}
