//! SE(3): poses `x, y, z, qw, qx, qy, qz` (any length unit; a unit quaternion in Hamilton's
//! convention, MuJoCo's order), points and free vectors `x, y, z`.
//!
//! Output quaternions are normalised with `qw >= 0`. Input quaternions whose norm is off 1
//! by more than [`crate::QUATERNION_NORM_TOLERANCE`] are refused; others are normalised.
//! The batched functions take `frame` as `n` rows of 7 values and the entities as `n * k`
//! rows (the `k` entities of frame row 0, then those of row 1, ...), and write `out` in the
//! entities' layout. They check every value and return the error of the first bad row; a
//! result that overflows float64 (finite coordinates near ±1.8e308) is refused too, never
//! returned as an infinity or a NaN.

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::batch::per_frame;
use crate::error::{Fault, TransformError};
use crate::validate::{finite, no_overflow, unit_quaternion};

/// `q / norm` as `w, x, y, z`, with the sign that makes `w >= 0`.
#[inline(always)]
fn canonical(q: &Quaternion<f64>, norm: f64) -> [f64; 4] {
    let scale = q.w.signum() / norm;
    [q.w * scale, q.i * scale, q.j * scale, q.k * scale]
}

#[inline(always)]
fn quaternion(pose: &[f64; 7]) -> Quaternion<f64> {
    Quaternion::new(pose[3], pose[4], pose[5], pose[6])
}

/// A pose from a position and the product `orientation` of the frame's unit quaternion with
/// the quaternion of `entity`: the product's norm is the entity quaternion's, already at hand
/// (and common with the check), so no second norm is taken.
#[inline(always)]
fn pose(position: Vector3<f64>, orientation: &Quaternion<f64>, entity: &[f64; 7]) -> [f64; 7] {
    let [w, x, y, z] = canonical(orientation, quaternion(entity).norm());
    [position.x, position.y, position.z, w, x, y, z]
}

/// Refuses a pose with a non-finite value or a quaternion too far from unit norm.
#[inline(always)]
pub fn check_pose(pose: &[f64; 7]) -> Result<(), Fault> {
    finite(&pose[..3])?;
    // A NaN or an infinity in the quaternion fails the norm check too: only then is it named.
    unit_quaternion(quaternion(pose).norm_squared()).map_err(|fault| match finite(&pose[3..]) {
        Ok(()) => fault,
        Err(non_finite) => non_finite,
    })
}

/// A checked SE(3) frame with its rotation precomputed, to apply to many entities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame3 {
    translation: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    matrix: Matrix3<f64>,
}

impl Frame3 {
    /// The frame of the pose `x, y, z, qw, qx, qy, qz`; see [`check_pose`].
    #[inline(always)]
    pub fn new(pose: &[f64; 7]) -> Result<Self, Fault> {
        check_pose(pose)?;
        let rotation = UnitQuaternion::new_normalize(quaternion(pose));
        Ok(Self {
            translation: Vector3::new(pose[0], pose[1], pose[2]),
            rotation,
            matrix: rotation.to_rotation_matrix().into_inner(),
        })
    }

    /// The same frame as a nalgebra isometry (world from frame).
    pub fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.translation), self.rotation)
    }

    /// A world pose measured in this frame: position R_fᵀ(p − t_f), orientation q_f* ⊗ q_p.
    /// The pose's quaternion need not be exactly unit (see [`check_pose`]).
    #[inline(always)]
    pub fn pose_to_frame(&self, pose: &[f64; 7]) -> [f64; 7] {
        let position = Vector3::new(pose[0], pose[1], pose[2]) - self.translation;
        let orientation = self.rotation.conjugate().into_inner() * quaternion(pose);
        self::pose(self.matrix.tr_mul(&position), &orientation, pose)
    }

    /// A pose measured in this frame, back in the world: the inverse of [`Self::pose_to_frame`].
    #[inline(always)]
    pub fn pose_from_frame(&self, pose: &[f64; 7]) -> [f64; 7] {
        let position = Vector3::new(pose[0], pose[1], pose[2]);
        let orientation = self.rotation.into_inner() * quaternion(pose);
        self::pose(
            self.translation + self.matrix * position,
            &orientation,
            pose,
        )
    }

    /// A world point measured in this frame: R_fᵀ(p − t_f).
    #[inline(always)]
    pub fn point_to_frame(&self, point: &[f64; 3]) -> [f64; 3] {
        let offset = Vector3::from(*point) - self.translation;
        self.matrix.tr_mul(&offset).into()
    }

    /// A point measured in this frame, back in the world: t_f + R_f p.
    #[inline(always)]
    pub fn point_from_frame(&self, point: &[f64; 3]) -> [f64; 3] {
        (self.translation + self.matrix * Vector3::from(*point)).into()
    }

    /// A world free vector (offset, velocity) in this frame's axes: R_fᵀ v.
    #[inline(always)]
    pub fn vector_to_frame(&self, vector: &[f64; 3]) -> [f64; 3] {
        self.matrix.tr_mul(&Vector3::from(*vector)).into()
    }

    /// A free vector in this frame's axes, back in the world's: R_f v.
    #[inline(always)]
    pub fn vector_from_frame(&self, vector: &[f64; 3]) -> [f64; 3] {
        (self.matrix * Vector3::from(*vector)).into()
    }
}

macro_rules! batched {
    ($(#[$doc:meta])* $name:ident, $arg:literal, $dim:literal, $check:expr, $method:ident) => {
        $(#[$doc])*
        pub fn $name(frame: &[f64], entities: &[f64], k: usize, out: &mut [f64]) -> Result<(), TransformError> {
            per_frame::<7, $dim, _, _, _>(frame, $arg, entities, k, out, Frame3::new, |f, e, o| {
                $check(e)?;
                *o = f.$method(e);
                no_overflow(o)
            })
        }
    };
}

batched!(
    /// Poses `(n * k, 7)` measured in their row's frame `(n, 7)`; see [`Frame3::pose_to_frame`].
    to_frame, "poses", 7, check_pose, pose_to_frame
);
batched!(
    /// The inverse of [`to_frame`]; see [`Frame3::pose_from_frame`].
    from_frame, "poses", 7, check_pose, pose_from_frame
);
batched!(
    /// Points `(n * k, 3)` measured in their row's frame `(n, 7)`.
    points_to_frame, "points", 3, finite, point_to_frame
);
batched!(
    /// The inverse of [`points_to_frame`].
    points_from_frame, "points", 3, finite, point_from_frame
);
batched!(
    /// Free vectors `(n * k, 3)` rotated into their row's frame `(n, 7)`.
    vectors_to_frame, "vectors", 3, finite, vector_to_frame
);
batched!(
    /// The inverse of [`vectors_to_frame`].
    vectors_from_frame, "vectors", 3, finite, vector_from_frame
);
