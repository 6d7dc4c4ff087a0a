//! The one error type of the crate: what was wrong, with which argument, and where.

use std::fmt;

/// What is wrong with one row of input values.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Fault {
    /// A NaN or an infinity.
    #[error("non-finite value")]
    NonFinite,
    /// A quaternion whose norm is further than [`crate::QUATERNION_NORM_TOLERANCE`] from 1.
    #[error("quaternion norm {0} is off 1 by more than 1e-3")]
    QuaternionNorm(f64),
    /// Finite input whose result does not fit a float64: a difference or a rotation of
    /// coordinates near ±1.8e308 (`f64::MAX`) came out infinite or NaN.
    #[error("finite input whose result overflows float64 (coordinates too large)")]
    Overflow,
    /// A point cloud's mask value other than 0 (an empty slot) or 1 (a point).
    #[error("mask {0} is not 0 or 1")]
    Mask(f64),
}

/// Why a batched transform refused its input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransformError {
    /// An array of the wrong shape; `expected` and `got` are written like Python tuples.
    #[error("{arg}: expected shape {expected}, got {got}")]
    Shape {
        arg: &'static str,
        expected: String,
        got: String,
    },
    /// A flat slice whose length does not fit the row counts (a caller's bug in the slice API).
    #[error("{arg}: expected {expected} values, got {got}")]
    Length {
        arg: &'static str,
        expected: String,
        got: usize,
    },
    /// A bad value. `row` is the flat index over the leading (batch) dims, `entity` the index
    /// along the entity axis `K` where the argument has one.
    #[error("{arg}: {fault} at {}", Location { arg, row: *row, entity: *entity, leading: None })]
    Value {
        arg: &'static str,
        row: usize,
        entity: Option<usize>,
        fault: Fault,
    },
    /// A projection radius that is not a finite number > 0.
    #[error("lam: expected a finite value > 0, got {0}")]
    Lambda(f64),
}

impl TransformError {
    /// The message, with a bad value's location written as a numpy index into the argument,
    /// e.g. `poses: non-finite value at poses[3, 0, 2]`, given the leading (batch) shape
    /// that the flat `row` counts over.
    pub fn message(&self, leading: &[usize]) -> String {
        match self {
            TransformError::Value {
                arg,
                row,
                entity,
                fault,
            } => format!(
                "{arg}: {fault} at {}",
                Location {
                    arg,
                    row: *row,
                    entity: *entity,
                    leading: Some(leading),
                }
            ),
            other => other.to_string(),
        }
    }
}

struct Location<'a> {
    arg: &'a str,
    row: usize,
    entity: Option<usize>,
    /// The argument's leading shape, where known; else the flat row is named.
    leading: Option<&'a [usize]>,
}

impl fmt::Display for Location<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let leading = match self.leading {
            Some(leading) if self.row < leading.iter().product() => leading,
            _ => {
                return match self.entity {
                    Some(k) => write!(f, "row {}, entity {k}", self.row),
                    None => write!(f, "row {}", self.row),
                }
            }
        };
        let mut index = vec![0; leading.len()];
        let mut rest = self.row;
        for (slot, &dim) in index.iter_mut().zip(leading).rev() {
            *slot = rest % dim;
            rest /= dim;
        }
        index.extend(self.entity);
        if index.is_empty() {
            return write!(f, "{}", self.arg);
        }
        let parts: Vec<String> = index.iter().map(usize::to_string).collect();
        write!(f, "{}[{}]", self.arg, parts.join(", "))
    }
}

/// Writes a shape as Python writes a tuple: `()`, `(4,)`, `(10, 4, 7)`.
pub fn shape_string(shape: &[usize]) -> String {
    match shape {
        [] => "()".to_string(),
        [one] => format!("({one},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(usize::to_string).collect();
            format!("({})", parts.join(", "))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_are_written_as_python_tuples() {
        assert_eq!(shape_string(&[]), "()");
        assert_eq!(shape_string(&[4]), "(4,)");
        assert_eq!(shape_string(&[10, 4, 7]), "(10, 4, 7)");
    }

    #[test]
    fn value_errors_name_the_numpy_index() {
        let error = TransformError::Value {
            arg: "poses",
            row: 7,
            entity: Some(2),
            fault: Fault::NonFinite,
        };
        assert_eq!(
            error.to_string(),
            "poses: non-finite value at row 7, entity 2"
        );
        assert_eq!(
            error.message(&[2, 5]),
            "poses: non-finite value at poses[1, 2, 2]"
        );
        let frame = TransformError::Value {
            arg: "frame",
            row: 0,
            entity: None,
            fault: Fault::QuaternionNorm(2.0),
        };
        assert_eq!(
            frame.message(&[1]),
            "frame: quaternion norm 2 is off 1 by more than 1e-3 at frame[0]"
        );
        assert_eq!(
            frame.message(&[]),
            "frame: quaternion norm 2 is off 1 by more than 1e-3 at frame"
        );
        let single = TransformError::Value {
            arg: "points",
            row: 0,
            entity: Some(3),
            fault: Fault::NonFinite,
        };
        assert_eq!(single.message(&[]), "points: non-finite value at points[3]");
    }
}
