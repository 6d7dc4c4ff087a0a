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
}
