//! The batch drivers: parallel batches give the serial results bit for bit, and every
//! error names the first bad row whichever chunk it lies in.

use pst_transforms::project::project_to_ball;
use pst_transforms::se2::Frame2;
use pst_transforms::se3::{self, Frame3};
use pst_transforms::{se2, Fault, TransformError, PARALLEL_MIN_ROWS};

mod common;

use common::noise;

fn se3_rows(rows: usize, seed: u64) -> Vec<f64> {
    let mut r = noise(seed);
    (0..rows)
        .flat_map(|_| {
            let q = [r(), r(), r(), r() + 2.0];
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            [
                5.0 * r(),
                5.0 * r(),
                5.0 * r(),
                q[0] / n,
                q[1] / n,
                q[2] / n,
                q[3] / n,
            ]
        })
        .collect()
}

const K: usize = 3;
const LARGE: usize = 3 * PARALLEL_MIN_ROWS + 17;

#[test]
fn large_se3_batches_equal_the_per_element_results() {
    let frames = se3_rows(LARGE, 1);
    let poses = se3_rows(LARGE * K, 2);
    let mut out = vec![0.0; poses.len()];
    se3::to_frame(&frames, &poses, K, &mut out).unwrap();
    for (n, f) in frames.chunks_exact(7).enumerate() {
        let frame = Frame3::new(f.try_into().unwrap()).unwrap();
        for k in 0..K {
            let at = (n * K + k) * 7;
            let expected = frame.pose_to_frame(poses[at..at + 7].try_into().unwrap());
            assert_eq!(&out[at..at + 7], &expected[..], "row {n}, entity {k}");
        }
    }
}

#[test]
fn large_se2_point_batches_equal_the_per_element_results() {
    let mut r = noise(3);
    let frames: Vec<f64> = (0..LARGE * 3).map(|_| 4.0 * r()).collect();
    let points: Vec<f64> = (0..LARGE * K * 2).map(|_| 4.0 * r()).collect();
    let mut out = vec![0.0; points.len()];
    se2::points_from_frame(&frames, &points, K, &mut out).unwrap();
    for (n, f) in frames.chunks_exact(3).enumerate() {
        let frame = Frame2::new(f.try_into().unwrap()).unwrap();
        for k in 0..K {
            let at = (n * K + k) * 2;
            let expected = frame.point_from_frame(points[at..at + 2].try_into().unwrap());
            assert_eq!(&out[at..at + 2], &expected[..]);
        }
    }
}

#[test]
fn the_first_bad_row_is_reported_across_parallel_chunks() {
    let frames = se3_rows(LARGE, 4);
    let mut poses = se3_rows(LARGE * K, 5);
    let late = (LARGE - 3) * K + 1;
    let early = (PARALLEL_MIN_ROWS + 5) * K + 2;
    poses[late * 7] = f64::NAN;
    poses[early * 7 + 4] = 3.0;
    let mut out = vec![0.0; poses.len()];
    let error = se3::to_frame(&frames, &poses, K, &mut out).unwrap_err();
    match error {
        TransformError::Value {
            arg: "poses",
            row,
            entity: Some(2),
            fault: Fault::QuaternionNorm(_),
        } => {
            assert_eq!(row, PARALLEL_MIN_ROWS + 5)
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_bad_frame_is_reported_before_the_entities_of_its_row() {
    let mut frames = se3_rows(4, 6);
    let mut poses = se3_rows(4 * K, 7);
    frames[2 * 7 + 1] = f64::INFINITY;
    poses[(2 * K) * 7] = f64::NAN;
    let mut out = vec![0.0; poses.len()];
    let error =
        se3::points_to_frame(&frames, &poses[..4 * K * 3], K, &mut out[..4 * K * 3]).unwrap_err();
    assert_eq!(
        error,
        TransformError::Value {
            arg: "frame",
            row: 2,
            entity: None,
            fault: Fault::NonFinite
        }
    );
}

#[test]
fn frames_are_checked_even_without_entities() {
    let mut frames = se3_rows(LARGE, 8);
    frames[(LARGE - 1) * 7 + 3] = 0.5;
    let error = se3::to_frame(&frames, &[], 0, &mut []).unwrap_err();
    assert!(matches!(error, TransformError::Value { arg: "frame", row, .. } if row == LARGE - 1));
}

#[test]
fn large_projections_report_the_first_bad_point() {
    let mut r = noise(9);
    let mut points: Vec<f64> = (0..LARGE * 3).map(|_| r()).collect();
    points[(LARGE - 2) * 3] = f64::NAN;
    points[(2 * PARALLEL_MIN_ROWS + 1) * 3 + 2] = f64::INFINITY;
    let mut out = vec![0.0; points.len()];
    let error = project_to_ball(&points, 3, 0.5, &mut out).unwrap_err();
    assert_eq!(
        error,
        TransformError::Value {
            arg: "points",
            row: 2 * PARALLEL_MIN_ROWS + 1,
            entity: None,
            fault: Fault::NonFinite
        }
    );
}

#[test]
fn slices_that_do_not_fit_the_row_counts_are_refused() {
    let mut out = [0.0; 14];
    let frame = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    assert!(matches!(
        se3::to_frame(&frame[..6], &[], 0, &mut []),
        Err(TransformError::Length { arg: "frame", .. })
    ));
    assert!(matches!(
        se3::to_frame(&frame, &[0.0; 14], 1, &mut out),
        Err(TransformError::Length { arg: "poses", .. })
    ));
    assert!(matches!(
        se3::to_frame(&frame, &[0.0; 14], 2, &mut out[..7]),
        Err(TransformError::Length { arg: "out", .. })
    ));
    assert!(matches!(
        se3::to_frame(&frame, &[0.0; 14], usize::MAX, &mut out),
        Err(TransformError::Length { arg: "poses", .. })
    ));
}

#[test]
fn few_frames_with_many_entities_each_split_and_agree() {
    let (rows, k) = (3, 3 * PARALLEL_MIN_ROWS);
    let frames = se3_rows(rows, 10);
    let mut points: Vec<f64> = se3_rows(rows * k, 11)
        .chunks_exact(7)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    let mut out = vec![0.0; points.len()];
    se3::points_from_frame(&frames, &points, k, &mut out).unwrap();
    for (n, f) in frames.chunks_exact(7).enumerate() {
        let frame = Frame3::new(f.try_into().unwrap()).unwrap();
        for j in (0..k).step_by(997) {
            let at = (n * k + j) * 3;
            assert_eq!(
                &out[at..at + 3],
                &frame.point_from_frame(points[at..at + 3].try_into().unwrap())[..]
            );
        }
    }
    points[(2 * k + 5) * 3] = f64::NAN;
    points[(k + 6000) * 3] = f64::NAN;
    points[(k + 7) * 3 + 1] = f64::INFINITY;
    let error = se3::points_from_frame(&frames, &points, k, &mut out).unwrap_err();
    assert_eq!(
        error,
        TransformError::Value {
            arg: "points",
            row: 1,
            entity: Some(7),
            fault: Fault::NonFinite
        }
    );
}
