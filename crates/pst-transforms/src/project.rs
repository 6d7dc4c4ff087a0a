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
    match scale(point, lam)? {
        Scale::By(scale) => {
            for (o, &p) in out.iter_mut().zip(point) {
                *o = p * scale;
            }
        }
        Scale::Onto { largest, relative } => {
            for (o, &p) in out.iter_mut().zip(point) {
                *o = p / largest / relative * lam;
            }
        }
    }
    Ok(())
}

/// How a point is brought into the ball.
enum Scale {
    /// Multiplied by this factor: 1 inside, `lam / |point|` outside.
    By(f64),
    /// Outside, with a factor `lam / |point|` below the normal floats (a tiny `lam`, a huge
    /// point: it would round to 0 and put the point at the origin): the unit direction
    /// `point / largest / relative` times `lam`, where `|point| = largest * relative`.
    Onto { largest: f64, relative: f64 },
}

/// The way that brings `point` into the `lam`-ball.
#[inline(always)]
fn scale(point: &[f64], lam: f64) -> Result<Scale, Fault> {
    let norm2: f64 = point.iter().map(|p| p * p).sum();
    if (TINY..=f64::MAX).contains(&norm2) {
        // Branch-free: whether a point lies inside is data-dependent and mispredicts. Inside,
        // lam / norm > 1 and the point is multiplied by exactly 1.
        let norm = norm2.sqrt();
        let scale = (lam / norm).min(1.0);
        return Ok(if scale >= f64::MIN_POSITIVE {
            Scale::By(scale)
        } else {
            Scale::Onto {
                largest: norm,
                relative: 1.0,
            }
        });
    }
    finite(point)?;
    let largest = point.iter().fold(0.0_f64, |m, p| m.max(p.abs()));
    if largest == 0.0 {
        return Ok(Scale::By(1.0));
    }
    let relative = point
        .iter()
        .map(|p| (p / largest).powi(2))
        .sum::<f64>()
        .sqrt();
    Ok(if largest * relative < lam {
        Scale::By(1.0)
    } else if lam / largest / relative >= f64::MIN_POSITIVE {
        Scale::By(lam / largest / relative)
    } else {
        Scale::Onto { largest, relative }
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
            let scale = (lam / norm2.sqrt()).min(1.0);
            // A factor below the normal floats (tiny lam, huge point) loses the point's
            // direction to rounding: such a block is redone by project_point too.
            ordinary &= ((TINY..=f64::MAX).contains(&norm2) & (scale >= f64::MIN_POSITIVE))
                | (zero_inside & (norm2 == 0.0));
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
