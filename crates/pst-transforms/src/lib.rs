//! Batched SE(2)/SE(3) frame changes and the λ-ball projection: the problem-space
//! transforms T1 (everything in the moving end-effector frame) and T2 (T1, then entity
//! positions projected onto a λ-ball around the end effector).
//!
//! Arrays are flat `f64` slices in row-major order with explicit row counts, so that numpy
//! buffers pass without copies. Conventions:
//! - SE(2) pose `x, y, theta`; output angles wrapped to (-π, π].
//! - SE(3) pose `x, y, z, qw, qx, qy, qz` (Hamilton, MuJoCo's order); output quaternions
//!   normalised with `qw >= 0`.
//! - `*_to_frame` measures world entities in a frame (pose p: position R_fᵀ(p − t_f),
//!   orientation R_fᵀR_p); `*_from_frame` is its inverse; `vectors_*` only rotate.
//!
//! Each facet has its file: [`se2`], [`se3`], [`project`], [`cloud`] (point clouds in P, T1
//! and T2); [`validate`] holds the checks
//! and [`error`] the one error type. Large batches run on rayon's pool.
//!
//! ```
//! let frame = [1.0, 0.0, std::f64::consts::FRAC_PI_2];
//! let poses = [1.0, 2.0, 0.0];
//! let mut out = [0.0; 3];
//! pst_transforms::se2::to_frame(&frame, &poses, 1, &mut out).unwrap();
//! assert!((out[0] - 2.0).abs() < 1e-15 && out[1].abs() < 1e-15);
//! ```

mod batch;
pub mod cloud;
pub mod error;
pub mod project;
pub mod se2;
pub mod se3;
pub mod validate;

pub use batch::PARALLEL_MIN_ROWS;
pub use error::{Fault, TransformError};
pub use validate::QUATERNION_NORM_TOLERANCE;
