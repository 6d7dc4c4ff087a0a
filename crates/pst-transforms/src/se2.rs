//! SE(2): poses `x, y, theta` (any length unit, radians), points and free vectors `x, y`.
//!
//! The batched functions take `frame` as `n` rows of 3 values and the entities as `n * k`
//! rows (the `k` entities of frame row 0, then those of row 1, ...), and write `out` in the
//! entities' layout. They check every value and return the error of the first bad row; a
//! result that overflows float64 (finite coordinates near ±1.8e308) is refused too, never
//! returned as an infinity or a NaN.

use std::f64::consts::{PI, TAU};

use nalgebra::{Isometry2, Vector2};

use crate::batch::per_frame;
use crate::error::{Fault, TransformError};
use crate::validate::{finite, no_overflow};

/// Wraps an angle (radians) to (-π, π].
///
/// ```
/// use std::f64::consts::PI;
/// use pst_transforms::se2::wrap_angle;
/// assert_eq!(wrap_angle(-PI), PI);
/// assert_eq!(wrap_angle(PI), PI);
/// assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
/// ```
#[inline(always)]
pub fn wrap_angle(angle: f64) -> f64 {
    if angle.abs() < 3.0 * PI {
        // Branch-free for the common case (a difference or sum of wrapped angles), where a
        // branch on the range would mispredict; a ± 2π is exact here (Sterbenz's lemma).
        let turns = f64::from(u8::from(angle > PI)) - f64::from(u8::from(angle <= -PI));
        return angle - TAU * turns;
    }
    let r = angle.rem_euclid(TAU);
    if r > PI {
        r - TAU
    } else {
        r
    }
}

/// A checked SE(2) frame with its rotation precomputed, to apply to many entities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame2 {
    x: f64,
    y: f64,
    theta: f64,
    cos: f64,
    sin: f64,
}

impl Frame2 {
    /// The frame of the pose `x, y, theta`; refuses non-finite values.
    #[inline(always)]
    pub fn new(pose: &[f64; 3]) -> Result<Self, Fault> {
        finite(pose)?;
        let [x, y, theta] = *pose;
        let (sin, cos) = theta.sin_cos();
        Ok(Self {
            x,
            y,
            theta,
            cos,
            sin,
        })
    }

    /// The same frame as a nalgebra isometry (world from frame).
    pub fn isometry(&self) -> Isometry2<f64> {
        Isometry2::new(Vector2::new(self.x, self.y), self.theta)
    }

    /// A world pose measured in this frame: position R_fᵀ(p − t_f), angle θ_p − θ_f wrapped.
    #[inline(always)]
    pub fn pose_to_frame(&self, pose: &[f64; 3]) -> [f64; 3] {
        let [x, y] = self.point_to_frame(&[pose[0], pose[1]]);
        [x, y, wrap_angle(pose[2] - self.theta)]
    }

    /// A pose measured in this frame, back in the world: the inverse of [`Self::pose_to_frame`].
    #[inline(always)]
    pub fn pose_from_frame(&self, pose: &[f64; 3]) -> [f64; 3] {
        let [x, y] = self.point_from_frame(&[pose[0], pose[1]]);
        [x, y, wrap_angle(self.theta + pose[2])]
    }

    /// A world point measured in this frame: R_fᵀ(p − t_f).
    #[inline(always)]
    pub fn point_to_frame(&self, point: &[f64; 2]) -> [f64; 2] {
        self.vector_to_frame(&[point[0] - self.x, point[1] - self.y])
    }

    /// A point measured in this frame, back in the world: t_f + R_f p.
    #[inline(always)]
    pub fn point_from_frame(&self, point: &[f64; 2]) -> [f64; 2] {
        let [x, y] = self.vector_from_frame(point);
        [self.x + x, self.y + y]
    }

    /// A world free vector (offset, velocity) in this frame's axes: R_fᵀ v.
    #[inline(always)]
    pub fn vector_to_frame(&self, vector: &[f64; 2]) -> [f64; 2] {
        let [x, y] = *vector;
        [self.cos * x + self.sin * y, -self.sin * x + self.cos * y]
    }

    /// A free vector in this frame's axes, back in the world's: R_f v.
    #[inline(always)]
    pub fn vector_from_frame(&self, vector: &[f64; 2]) -> [f64; 2] {
        let [x, y] = *vector;
        [self.cos * x - self.sin * y, self.sin * x + self.cos * y]
    }
}

macro_rules! batched {
    ($(#[$doc:meta])* $name:ident, $arg:literal, $dim:literal, $method:ident) => {
        $(#[$doc])*
        pub fn $name(frame: &[f64], entities: &[f64], k: usize, out: &mut [f64]) -> Result<(), TransformError> {
            per_frame::<3, $dim, _, _, _>(frame, $arg, entities, k, out, Frame2::new, |f, e, o| {
                finite(e)?;
                *o = f.$method(e);
                no_overflow(o)
            })
        }
    };
}

batched!(
    /// Poses `(n * k, 3)` measured in their row's frame `(n, 3)`; see [`Frame2::pose_to_frame`].
    to_frame, "poses", 3, pose_to_frame
);
batched!(
    /// The inverse of [`to_frame`]; see [`Frame2::pose_from_frame`].
    from_frame, "poses", 3, pose_from_frame
);
batched!(
    /// Points `(n * k, 2)` measured in their row's frame `(n, 3)`.
    points_to_frame, "points", 2, point_to_frame
);
batched!(
    /// The inverse of [`points_to_frame`].
    points_from_frame, "points", 2, point_from_frame
);
batched!(
    /// Free vectors `(n * k, 2)` rotated into their row's frame `(n, 3)`.
    vectors_to_frame, "vectors", 2, vector_to_frame
);
batched!(
    /// The inverse of [`vectors_to_frame`].
    vectors_from_frame, "vectors", 2, vector_from_frame
);
