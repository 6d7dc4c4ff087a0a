//! Point clouds in the problem spaces: P keeps the world frame, T1 measures every point in the
//! end-effector frame, T2 then brings the cloud to the λ-ball around the end effector, either by
//! *projecting* every point beyond λ onto the sphere (as T2 does to entity positions) or by
//! *cropping* (dropping) those points.
//!
//! A cloud is `rows` rows of `points` slots of `channels` values: the slot's coordinates
//! (`dim` = 2 or 3 values), then pass-through channels (a class), then its mask, 1 for a point
//! and 0 for an empty slot. Empty slots carry no information; on output they are all zeros
//! (mask included). A crop keeps the slots inside the ball in their order, packed to the front,
//! and pads the row with empty slots to its fixed size: the result depends on the input alone.
//!
//! ```
//! use pst_transforms::cloud::{cloud_to_space, Ball, CloudShape};
//! // One row, two points (x, y, class, mask); the frame at (1, 0) turned by 90°.
//! let cloud = [1.0, 2.0, 1.0, 1.0, 5.0, 0.0, 0.0, 1.0];
//! let shape = CloudShape { rows: 1, points: 2, channels: 4, dim: 2 };
//! let frame = [1.0, 0.0, std::f64::consts::FRAC_PI_2];
//! let mut out = [0.0; 8];
//! cloud_to_space(&cloud, shape, Some(&frame), Some(Ball::Crop(3.0)), &mut out).unwrap();
//! // (1, 2) is (2, 0) in the frame and stays; (5, 0) is 4 away and is dropped.
//! assert!((out[0] - 2.0).abs() < 1e-12 && out[1].abs() < 1e-12);
//! assert_eq!(&out[2..], &[1.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
//! ```

use rayon::prelude::*;

use crate::error::{shape_string, Fault, TransformError};
use crate::project::project_point;
use crate::se2::Frame2;
use crate::se3::Frame3;
use crate::validate::{finite, no_overflow, radius};

/// Rows per parallel task: a row holds many points, so fewer rows than the point transforms'.
const CHUNK_ROWS: usize = 64;
/// Batches of fewer values than this stay on the calling thread.
const PARALLEL_MIN_VALUES: usize = 1 << 16;

/// What T2 does to the points beyond λ (the radius, in the cloud's length unit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ball {
    /// Scaled onto the sphere of radius λ (the paper's projection).
    Project(f64),
    /// Dropped: the row's remaining points packed to the front, empty slots after them.
    Crop(f64),
}

impl Ball {
    fn lam(self) -> f64 {
        match self {
            Ball::Project(lam) | Ball::Crop(lam) => lam,
        }
    }
}

/// The layout of a batch of clouds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CloudShape {
    /// Clouds in the batch (B).
    pub rows: usize,
    /// Slots per cloud (N >= 1).
    pub points: usize,
    /// Values per slot (C >= dim + 1): coordinates, pass-through channels, mask.
    pub channels: usize,
    /// Coordinates per point: 2 (SE(2) frames) or 3 (SE(3) frames).
    pub dim: usize,
}

impl CloudShape {
    /// Refuses a layout no cloud can have, naming `cloud`.
    pub fn check(&self) -> Result<(), TransformError> {
        let shape = || shape_string(&[self.rows, self.points, self.channels]);
        if self.dim != 2 && self.dim != 3 {
            return Err(TransformError::Shape {
                arg: "cloud",
                expected: "points of 2 or 3 coordinates".to_string(),
                got: format!("{} coordinates", self.dim),
            });
        }
        if self.points == 0 || self.channels < self.dim + 1 {
            return Err(TransformError::Shape {
                arg: "cloud",
                expected: format!(
                    "(B, N >= 1, C >= {}): {} coordinates, any class channels, a mask",
                    self.dim + 1,
                    self.dim
                ),
                got: shape(),
            });
        }
        Ok(())
    }

    fn row_len(&self) -> usize {
        self.points * self.channels
    }
}

/// A checked frame of either group.
enum Frame {
    Two(Frame2),
    Three(Frame3),
}

impl Frame {
    fn new(pose: &[f64]) -> Result<Self, Fault> {
        match pose.len() {
            3 => Frame2::new(pose.try_into().expect("3 values")).map(Frame::Two),
            _ => Frame3::new(pose.try_into().expect("7 values")).map(Frame::Three),
        }
    }

    fn apply(&self, point: &mut [f64]) {
        match self {
            Frame::Two(f) => {
                let p = f.point_to_frame(&[point[0], point[1]]);
                point.copy_from_slice(&p);
            }
            Frame::Three(f) => {
                let p = f.point_to_frame(&[point[0], point[1], point[2]]);
                point.copy_from_slice(&p);
            }
        }
    }
}

/// Maps a batch of world-frame clouds into a problem space, writing `out` (the cloud's layout).
///
/// `frame`: the end effector's pose per row, `rows * 3` (SE(2), for `dim` 2) or `rows * 7`
/// (SE(3), for `dim` 3) values; None keeps the world frame (P). `ball`: T2's λ-ball, applied
/// after the frame change; None leaves the points where they are (P, T1).
///
/// Refuses a layout without points or mask, a non-finite value, a mask other than 0 or 1, a bad
/// frame or λ, naming the argument and the first bad row (and slot).
pub fn cloud_to_space(
    cloud: &[f64],
    shape: CloudShape,
    frame: Option<&[f64]>,
    ball: Option<Ball>,
    out: &mut [f64],
) -> Result<(), TransformError> {
    shape.check()?;
    let row_len = shape.row_len();
    let expected = shape.rows.saturating_mul(row_len);
    for (arg, got) in [("cloud", cloud.len()), ("out", out.len())] {
        if got != expected {
            return Err(TransformError::Length {
                arg,
                expected: expected.to_string(),
                got,
            });
        }
    }
    let pose_dim = if shape.dim == 2 { 3 } else { 7 };
    if let Some(frame) = frame {
        if frame.len() != shape.rows.saturating_mul(pose_dim) {
            return Err(TransformError::Length {
                arg: "frame",
                expected: format!("{} rows of {pose_dim}", shape.rows),
                got: frame.len(),
            });
        }
    }
    if let Some(ball) = ball {
        radius(ball.lam())?;
    }
    let run = |first: usize, cloud: &[f64], out: &mut [f64]| -> Result<(), TransformError> {
        for (i, (c, o)) in cloud
            .chunks_exact(row_len)
            .zip(out.chunks_exact_mut(row_len))
            .enumerate()
        {
            let row = first + i;
            let f = match frame {
                Some(frame) => Some(
                    Frame::new(&frame[row * pose_dim..(row + 1) * pose_dim]).map_err(|fault| {
                        TransformError::Value {
                            arg: "frame",
                            row,
                            entity: None,
                            fault,
                        }
                    })?,
                ),
                None => None,
            };
            map_row(c, shape, f.as_ref(), ball, o).map_err(|(slot, fault)| {
                TransformError::Value {
                    arg: "cloud",
                    row,
                    entity: Some(slot),
                    fault,
                }
            })?;
        }
        Ok(())
    };
    if expected < PARALLEL_MIN_VALUES {
        return run(0, cloud, out);
    }
    let chunk = CHUNK_ROWS * row_len;
    let results: Vec<Result<(), TransformError>> = cloud
        .par_chunks(chunk)
        .zip(out.par_chunks_mut(chunk))
        .enumerate()
        .map(|(k, (c, o))| run(k * CHUNK_ROWS, c, o))
        .collect();
    // The first bad chunk holds the first bad row.
    results.into_iter().collect()
}

/// One cloud: checks, moves and crops or projects its slots; the error is `(slot, fault)`.
/// P, T1 and the projection keep every point in its slot; a crop packs the kept ones.
fn map_row(
    cloud: &[f64],
    shape: CloudShape,
    frame: Option<&Frame>,
    ball: Option<Ball>,
    out: &mut [f64],
) -> Result<(), (usize, Fault)> {
    let (c, d) = (shape.channels, shape.dim);
    let pack = matches!(ball, Some(Ball::Crop(_)));
    out.fill(0.0);
    let mut kept = 0;
    for (slot, point) in cloud.chunks_exact(c).enumerate() {
        finite(point).map_err(|f| (slot, f))?;
        let mask = point[c - 1];
        if mask != 0.0 && mask != 1.0 {
            return Err((slot, Fault::Mask(mask)));
        }
        if mask == 0.0 {
            continue;
        }
        let mut p = [0.0; 3];
        p[..d].copy_from_slice(&point[..d]);
        if let Some(frame) = frame {
            frame.apply(&mut p[..d]);
            no_overflow(&p[..d]).map_err(|f| (slot, f))?;
        }
        match ball {
            Some(Ball::Project(lam)) => {
                let q = p;
                project_point(&q[..d], lam, &mut p[..d]).map_err(|f| (slot, f))?;
            }
            // Inside the ball, its surface included (where the projection leaves a point), it stays.
            Some(Ball::Crop(lam)) if p[..d].iter().map(|v| v * v).sum::<f64>() > lam * lam => {
                continue
            }
            _ => {}
        }
        let dest = if pack { kept } else { slot };
        let o = &mut out[dest * c..(dest + 1) * c];
        o[..d].copy_from_slice(&p[..d]);
        o[d..].copy_from_slice(&point[d..]);
        kept += 1;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape(rows: usize, points: usize) -> CloudShape {
        CloudShape {
            rows,
            points,
            channels: 4,
            dim: 2,
        }
    }

    fn map(cloud: &[f64], points: usize, frame: Option<&[f64]>, ball: Option<Ball>) -> Vec<f64> {
        let mut out = vec![f64::NAN; cloud.len()];
        let rows = cloud.len() / (points * 4);
        cloud_to_space(cloud, shape(rows, points), frame, ball, &mut out).unwrap();
        out
    }

    #[test]
    fn world_frame_keeps_points_and_zeroes_empty_slots() {
        let cloud = [1.0, 2.0, 1.0, 1.0, 7.0, 7.0, 1.0, 0.0, 3.0, 4.0, 0.0, 1.0];
        let out = map(&cloud, 3, None, None);
        assert_eq!(
            out,
            [1.0, 2.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 3.0, 4.0, 0.0, 1.0]
        );
    }

    #[test]
    fn frame_change_and_projection_by_hand() {
        // The EE at (10, 0) turned by 90°: the world point (10, 3) is (3, 0) in its frame,
        // the world point (10, -20) is (-20, 0), projected onto the 5-ball: (-5, 0).
        let frame = [10.0, 0.0, std::f64::consts::FRAC_PI_2];
        let cloud = [10.0, 3.0, 1.0, 1.0, 10.0, -20.0, 0.0, 1.0];
        let t1 = map(&cloud, 2, Some(&frame), None);
        let t2 = map(&cloud, 2, Some(&frame), Some(Ball::Project(5.0)));
        for (got, want) in [
            (&t1, [3.0, 0.0, 1.0, 1.0, -20.0, 0.0, 0.0, 1.0]),
            (&t2, [3.0, 0.0, 1.0, 1.0, -5.0, 0.0, 0.0, 1.0]),
        ] {
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() < 1e-12, "{got:?}");
            }
        }
    }

    #[test]
    fn crop_packs_the_kept_points_and_pads() {
        let cloud = [
            9.0, 0.0, 1.0, 1.0, // beyond 5: dropped
            0.0, 0.0, 0.0, 0.0, // empty
            1.0, 1.0, 0.0, 1.0, // kept
            0.0, 5.0, 1.0, 1.0, // on the sphere: kept
        ];
        let out = map(&cloud, 4, None, Some(Ball::Crop(5.0)));
        let mut want = [0.0; 16];
        want[..8].copy_from_slice(&[1.0, 1.0, 0.0, 1.0, 0.0, 5.0, 1.0, 1.0]);
        assert_eq!(out, want);
    }

    #[test]
    fn large_batches_match_the_serial_path() {
        let rows = 2000;
        let points = 16;
        let mut cloud = Vec::new();
        let mut frame = Vec::new();
        for r in 0..rows {
            for p in 0..points {
                let v = (r * points + p) as f64;
                cloud.extend([
                    v.sin() * 50.0,
                    v.cos() * 30.0,
                    (p % 2) as f64,
                    ((r + p) % 3 != 0) as u8 as f64,
                ]);
            }
            frame.extend([(r as f64).cos(), (r as f64).sin(), r as f64 * 0.01]);
        }
        let whole = map(&cloud, points, Some(&frame), Some(Ball::Crop(20.0)));
        assert!(cloud.len() >= PARALLEL_MIN_VALUES);
        for r in [0, 777, rows - 1] {
            let span = r * points * 4..(r + 1) * points * 4;
            let one = map(
                &cloud[span.clone()],
                points,
                Some(&frame[r * 3..r * 3 + 3]),
                Some(Ball::Crop(20.0)),
            );
            assert_eq!(&whole[span], &one[..]);
        }
    }

    #[test]
    fn bad_input_names_the_argument_and_the_slot() {
        let mut out = [0.0; 8];
        let nan = [1.0, f64::NAN, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        let err = cloud_to_space(&nan, shape(1, 2), None, None, &mut out).unwrap_err();
        assert_eq!(
            err.to_string(),
            "cloud: non-finite value at row 0, entity 0"
        );
        let mask = [1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.5];
        let err = cloud_to_space(&mask, shape(1, 2), None, None, &mut out).unwrap_err();
        assert!(
            err.to_string().starts_with("cloud: mask 0.5 is not 0 or 1"),
            "{err}"
        );
        let err = cloud_to_space(&[], shape(1, 0), None, None, &mut []).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("cloud: expected shape (B, N >= 1"),
            "{err}"
        );
        let ok = [0.0; 8];
        let err =
            cloud_to_space(&ok, shape(1, 2), None, Some(Ball::Crop(0.0)), &mut out).unwrap_err();
        assert_eq!(err, TransformError::Lambda(0.0));
        let err = cloud_to_space(
            &ok,
            shape(1, 2),
            Some(&[0.0, f64::NAN, 0.0]),
            None,
            &mut out,
        )
        .unwrap_err();
        assert_eq!(err.to_string(), "frame: non-finite value at row 0");
        let err = cloud_to_space(&ok, shape(1, 2), Some(&[0.0; 2]), None, &mut out).unwrap_err();
        assert!(matches!(err, TransformError::Length { arg: "frame", .. }));
    }

    #[test]
    fn se3_frames_move_three_dimensional_points() {
        // A frame at (0, 0, 1) turned 90° about z: the world point (0, 2, 1) is (2, 0, 0) in it.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let frame = [0.0, 0.0, 1.0, h, 0.0, 0.0, h];
        let cloud = [0.0, 2.0, 1.0, 1.0];
        let mut out = [0.0; 4];
        let shape = CloudShape {
            rows: 1,
            points: 1,
            channels: 4,
            dim: 3,
        };
        cloud_to_space(&cloud, shape, Some(&frame), None, &mut out).unwrap();
        assert!(
            (out[0] - 2.0).abs() < 1e-12 && out[1].abs() < 1e-12 && out[2].abs() < 1e-12,
            "{out:?}"
        );
        assert_eq!(out[3], 1.0);
    }
}
