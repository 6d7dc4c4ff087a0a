//! Checks of shapes and values, shared by every transform.

use crate::error::{shape_string, Fault, TransformError};

/// How far a quaternion's norm may be from 1 before it is refused rather than normalised.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Checks `frame (..., frame_dim)` against entities `(..., K, entity_dim)` with the same
/// leading dims, and returns `K`. `entity_arg` names the entities in the message.
pub fn entity_shape(
    frame: &[usize],
    frame_dim: usize,
    entity_arg: &'static str,
    entities: &[usize],
    entity_dim: usize,
) -> Result<usize, TransformError> {
    let leading = match frame.split_last() {
        Some((&last, leading)) if last == frame_dim => leading,
        _ => {
            return Err(TransformError::Shape {
                arg: "frame",
                expected: format!("(..., {frame_dim})"),
                got: shape_string(frame),
            })
        }
    };
    match entities {
        [lead @ .., k, dim] if lead == leading && *dim == entity_dim => Ok(*k),
        _ => Err(TransformError::Shape {
            arg: entity_arg,
            expected: format!(
                "(..., K, {entity_dim}) with the leading dims of frame {}",
                shape_string(leading)
            ),
            got: shape_string(entities),
        }),
    }
}

/// Checks points `(..., D)` (at least one dim) and returns `D`.
pub fn point_shape(arg: &'static str, points: &[usize]) -> Result<usize, TransformError> {
    points.last().copied().ok_or_else(|| TransformError::Shape {
        arg,
        expected: "(..., D)".to_string(),
        got: shape_string(points),
    })
}

/// Checks a projection radius: finite and > 0.
pub fn radius(lam: f64) -> Result<(), TransformError> {
    if lam.is_finite() && lam > 0.0 {
        Ok(())
    } else {
        Err(TransformError::Lambda(lam))
    }
}

/// Refuses a row holding a NaN or an infinity.
#[inline(always)]
pub fn finite(values: &[f64]) -> Result<(), Fault> {
    // x * 0 is 0 for every finite x and NaN for NaN and ±inf: one branch per row, not one per
    // value, and no overflow (unlike a plain sum).
    if values.iter().fold(0.0, |acc, &x| acc + x * 0.0) == 0.0 {
        Ok(())
    } else {
        Err(Fault::NonFinite)
    }
}

/// Refuses a result row that came out non-finite from finite input: overflow, never silent.
#[inline(always)]
pub fn no_overflow(values: &[f64]) -> Result<(), Fault> {
    finite(values).map_err(|_| Fault::Overflow)
}

/// Refuses a quaternion, given its squared norm, whose norm is off 1 by more than
/// [`QUATERNION_NORM_TOLERANCE`]. The squared norm spares a square root per row.
#[inline(always)]
pub fn unit_quaternion(norm2: f64) -> Result<(), Fault> {
    const LO: f64 = (1.0 - QUATERNION_NORM_TOLERANCE) * (1.0 - QUATERNION_NORM_TOLERANCE);
    const HI: f64 = (1.0 + QUATERNION_NORM_TOLERANCE) * (1.0 + QUATERNION_NORM_TOLERANCE);
    if (LO..=HI).contains(&norm2) {
        Ok(())
    } else {
        Err(Fault::QuaternionNorm(norm2.sqrt()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entity_shape_accepts_matching_leading_dims() {
        assert_eq!(
            entity_shape(&[10, 5, 7], 7, "poses", &[10, 5, 4, 7], 7),
            Ok(4)
        );
        assert_eq!(entity_shape(&[7], 7, "poses", &[0, 7], 7), Ok(0));
        assert_eq!(entity_shape(&[0, 3], 3, "points", &[0, 2, 2], 2), Ok(2));
    }

    #[test]
    fn entity_shape_names_the_argument_and_the_expected_shape() {
        let error = entity_shape(&[1000, 7], 7, "poses", &[1000, 4, 6], 7).unwrap_err();
        assert_eq!(
            error.to_string(),
            "poses: expected shape (..., K, 7) with the leading dims of frame (1000,), got (1000, 4, 6)"
        );
        let error = entity_shape(&[1000, 6], 7, "poses", &[1000, 4, 7], 7).unwrap_err();
        assert_eq!(
            error.to_string(),
            "frame: expected shape (..., 7), got (1000, 6)"
        );
        let error = entity_shape(&[], 3, "points", &[2], 2).unwrap_err();
        assert_eq!(error.to_string(), "frame: expected shape (..., 3), got ()");
        for bad in [&[3, 4, 7][..], &[5, 7], &[2, 4, 7, 7]] {
            let error = entity_shape(&[2, 7], 7, "poses", bad, 7).unwrap_err();
            assert!(
                matches!(error, TransformError::Shape { arg: "poses", .. }),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn finite_catches_nan_and_both_infinities() {
        assert_eq!(finite(&[0.0, -1e300, 1e300]), Ok(()));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(finite(&[1.0, bad, 2.0]), Err(Fault::NonFinite));
        }
    }

    #[test]
    fn quaternion_norm_tolerance_is_one_thousandth() {
        assert!(unit_quaternion(1.0009 * 1.0009).is_ok());
        assert!(unit_quaternion(0.9991 * 0.9991).is_ok());
        assert!(unit_quaternion(1.0011 * 1.0011).is_err());
        assert!(unit_quaternion(0.9989 * 0.9989).is_err());
        assert!(unit_quaternion(f64::NAN).is_err());
        assert!(unit_quaternion(0.0).is_err());
    }

    #[test]
    fn radius_must_be_finite_and_positive() {
        assert!(radius(0.1).is_ok());
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(radius(bad).is_err(), "{bad}");
        }
    }
}
