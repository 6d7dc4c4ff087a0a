//! The λ-ball projection of T2 (the paper's proj): a point inside the ball of radius `lam`
//! around the origin stays, any other is scaled onto its surface.

use crate::batch::per_row;
use crate::error::{Fault, TransformError};
use crate::validate::{finite, radius};

/// Projects one point (any dimension) onto the `lam`-ball, writing `out` (same length):
/// unchanged if its norm is < `lam`, else scaled to norm `lam`. `lam` must be finite and > 0.
///
/// ```
/// use pst_transforms::project::project_point;
/// let mut out = [0.0; 2];
/// project_point(&[3.0, 4.0], 1.0, &mut out).unwrap();
/// assert!((out[0] - 0.6).abs() < 1e-15 && (out[1] - 0.8).abs() < 1e-15);
/// ```
#[inline(always)]
pub fn project_point(point: &[f64], lam: f64, out: &mut [f64]) -> Result<(), Fault> {
    finite(point)?;
    let scale = scale(point, lam);
    for (o, &p) in out.iter_mut().zip(point) {
        *o = p * scale;
    }
    Ok(())
}

/// The factor that brings `point` into the `lam`-ball: 1 inside, `lam / |point|` outside.
#[inline(always)]
fn scale(point: &[f64], lam: f64) -> f64 {
    // Below this (or past f64::MAX) the sum of squares has lost digits to underflow (overflow).
    const TINY: f64 = 1e-250;
    let norm2: f64 = point.iter().map(|p| p * p).sum();
    if norm2.is_finite() && norm2 > TINY {
        let norm = norm2.sqrt();
        return if norm < lam { 1.0 } else { lam / norm };
    }
    let largest = point.iter().fold(0.0_f64, |m, p| m.max(p.abs()));
    if largest == 0.0 {
        return 1.0;
    }
    let relative = point
        .iter()
        .map(|p| (p / largest).powi(2))
        .sum::<f64>()
        .sqrt();
    if largest * relative < lam {
        1.0
    } else {
        lam / largest / relative
    }
}

/// Projects `points` (rows of `d` values) onto the `lam`-ball; see [`project_point`].
pub fn project_to_ball(
    points: &[f64],
    d: usize,
    lam: f64,
    out: &mut [f64],
) -> Result<(), TransformError> {
    radius(lam)?;
    per_row("points", points, d, out, |p, o| project_point(p, lam, o))
}
