//! The λ-ball projection of T2 (the paper's proj): a point inside the ball of radius `lam`
//! around the origin stays, any other is scaled onto its surface.

use crate::batch::{as_array, as_array_mut, per_block, per_row, rows};
use crate::error::{Fault, TransformError};
use crate::validate::{finite, radius};

/// Squared norms in `TINY..=f64::MAX` are exact to rounding and prove every value finite (a
/// NaN or an infinity would make the sum NaN or infinite), so the common case pays for no
/// separate check. Outside it, squares have under- or overflowed, or a value is bad.
const TINY: f64 = 1e-250;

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
    let scale = scale(point, lam)?;
    for (o, &p) in out.iter_mut().zip(point) {
        *o = p * scale;
    }
    Ok(())
}

/// The factor that brings `point` into the `lam`-ball: 1 inside, `lam / |point|` outside.
#[inline(always)]
fn scale(point: &[f64], lam: f64) -> Result<f64, Fault> {
    let norm2: f64 = point.iter().map(|p| p * p).sum();
    if (TINY..=f64::MAX).contains(&norm2) {
        // Branch-free: whether a point lies inside is data-dependent and mispredicts. Inside,
        // lam / norm > 1 and the point is multiplied by exactly 1.
        return Ok((lam / norm2.sqrt()).min(1.0));
    }
    finite(point)?;
    let largest = point.iter().fold(0.0_f64, |m, p| m.max(p.abs()));
    if largest == 0.0 {
        return Ok(1.0);
    }
    let relative = point
        .iter()
        .map(|p| (p / largest).powi(2))
        .sum::<f64>()
        .sqrt();
    Ok(if largest * relative < lam {
        1.0
    } else {
        lam / largest / relative
    })
}

/// Projects `points` (rows of `d` values) onto the `lam`-ball; see [`project_point`].
pub fn project_to_ball(
    points: &[f64],
    d: usize,
    lam: f64,
    out: &mut [f64],
) -> Result<(), TransformError> {
    radius(lam)?;
    match d {
        2 => per_block("points", points, d, out, fixed::<2>(lam)),
        3 => per_block("points", points, d, out, fixed::<3>(lam)),
        _ => per_row("points", points, d, out, |p, o| project_point(p, lam, o)),
    }
}

/// Projects a block of rows known to hold `D` values. A first pass without any early exit
/// (which the compiler can unroll and vectorise) serves blocks whose squared norms are all in
/// the range where they are exact and prove the values finite; any other block is redone row
/// by row with [`project_point`], which handles the extremes and names the first bad row.
fn fixed<const D: usize>(
    lam: f64,
) -> impl Fn(usize, &[f64], &mut [f64]) -> Result<(), TransformError> + Sync {
    // A zero sum of squares is exact for the zero point (common: the EE's own position in its
    // frame) and, if lam² is not tiny, an underflow still proves the point inside the ball.
    let zero_inside = lam * lam > TINY;
    move |first, input, out| {
        let mut ordinary = true;
        for (p, o) in input.chunks_exact(D).zip(out.chunks_exact_mut(D)) {
            let (p, o): (&[f64; D], &mut [f64; D]) = (as_array(p), as_array_mut(o));
            let norm2: f64 = p.iter().map(|v| v * v).sum();
            ordinary &= (TINY..=f64::MAX).contains(&norm2) | (zero_inside & (norm2 == 0.0));
            let scale = (lam / norm2.sqrt()).min(1.0);
            for (o, v) in o.iter_mut().zip(p) {
                *o = v * scale;
            }
        }
        if ordinary {
            return Ok(());
        }
        rows(
            "points",
            first,
            input,
            D,
            out,
            &|p: &[f64], o: &mut [f64]| project_point(p, lam, o),
        )
    }
}
