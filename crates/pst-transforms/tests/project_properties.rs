//! The λ-ball projection: inside points stay, outside ones land on the sphere, twice is once.

use proptest::prelude::*;
use pst_transforms::project::{project_point, project_to_ball};
use pst_transforms::{Fault, TransformError};

fn norm(p: &[f64]) -> f64 {
    p.iter().map(|v| v * v).sum::<f64>().sqrt()
}

fn project(p: &[f64], lam: f64) -> Vec<f64> {
    let mut out = vec![0.0; p.len()];
    project_point(p, lam, &mut out).unwrap();
    out
}

proptest! {
    #[test]
    fn projection_never_leaves_the_ball_and_keeps_the_direction(
        p in prop::collection::vec(-100.0..100.0f64, 1..6), lam in 1e-3..50.0f64
    ) {
        let q = project(&p, lam);
        prop_assert!(norm(&q) <= lam * (1.0 + 1e-15));
        if norm(&p) < lam {
            prop_assert_eq!(&q, &p);
        } else {
            prop_assert!((norm(&q) - lam).abs() <= lam * 1e-15);
            let cos = p.iter().zip(&q).map(|(a, b)| a * b).sum::<f64>() / (norm(&p) * norm(&q));
            prop_assert!((cos - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn projection_is_idempotent(p in prop::collection::vec(-100.0..100.0f64, 1..6), lam in 1e-3..50.0f64) {
        let once = project(&p, lam);
        let twice = project(&once, lam);
        prop_assert!(once.iter().zip(&twice).all(|(a, b)| (a - b).abs() <= 1e-15 * lam));
    }

    #[test]
    fn batched_projection_matches_the_per_point_one(
        points in prop::collection::vec(prop::array::uniform3(-5.0..5.0f64), 0..50), lam in 0.1..4.0f64
    ) {
        let flat: Vec<f64> = points.concat();
        let mut out = vec![0.0; flat.len()];
        project_to_ball(&flat, 3, lam, &mut out).unwrap();
        for (i, p) in points.iter().enumerate() {
            prop_assert_eq!(&out[3 * i..3 * i + 3], &project(p, lam)[..]);
        }
    }
}

#[test]
fn points_on_the_sphere_and_at_the_origin() {
    assert_eq!(project(&[0.0, 0.0], 1.0), vec![0.0, 0.0]);
    assert_eq!(project(&[3.0, 4.0], 5.0), vec![3.0, 4.0]);
    assert_eq!(project(&[-7.0], 2.0), vec![-2.0]);
}

#[test]
fn huge_points_whose_squares_overflow_still_land_on_the_sphere() {
    let q = project(&[3e200, -4e200], 1.0);
    assert!(
        (q[0] - 0.6).abs() < 1e-15 && (q[1] + 0.8).abs() < 1e-15,
        "{q:?}"
    );
    let q = project(&[f64::MAX, f64::MAX], 2.0);
    assert!((q[0] - 2f64.sqrt()).abs() < 1e-15, "{q:?}");
}

#[test]
fn tiny_points_whose_squares_underflow_are_measured_exactly() {
    assert_eq!(project(&[3e-200, 4e-200], 1e-199), vec![3e-200, 4e-200]);
    let q = project(&[3e-200, 4e-200], 1e-201);
    assert!(
        (q[0] - 6e-202).abs() < 1e-216 && (q[1] - 8e-202).abs() < 1e-216,
        "{q:?}"
    );
}

#[test]
fn bad_radius_and_values_are_refused() {
    let mut out = [0.0; 2];
    for lam in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            project_to_ball(&[1.0, 1.0], 2, lam, &mut out),
            Err(TransformError::Lambda(_))
        ));
    }
    let mut out = [0.0; 6];
    let error = project_to_ball(
        &[1.0, 1.0, 1.0, f64::NEG_INFINITY, 0.0, 0.0],
        2,
        1.0,
        &mut out,
    )
    .unwrap_err();
    assert_eq!(
        error,
        TransformError::Value {
            arg: "points",
            row: 1,
            entity: None,
            fault: Fault::NonFinite
        }
    );
}

#[test]
fn batches_with_zero_and_underflowing_points_match_the_per_point_projection() {
    for lam in [1.0, 1e-171, 1e-130] {
        let mut points = vec![0.0; 3 * 5000];
        points[3] = 2.0;
        points[7] = 1e-170;
        points[3 * 4999 + 2] = -3e-164;
        let mut out = vec![f64::NAN; points.len()];
        project_to_ball(&points, 3, lam, &mut out).unwrap();
        for (p, o) in points.chunks_exact(3).zip(out.chunks_exact(3)) {
            assert_eq!(o, &project(p, lam)[..], "lam {lam}, point {p:?}");
        }
    }
    let mut out = [0.0; 3];
    project_point(&[1e-170, 0.0, 0.0], 1e-171, &mut out).unwrap();
    assert!((out[0] - 1e-171).abs() < 1e-186, "{out:?}");
}

#[test]
fn zero_dimensional_points_project_to_nothing() {
    assert_eq!(project_to_ball(&[], 0, 1.0, &mut []), Ok(()));
}
