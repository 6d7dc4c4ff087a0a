//! A frame change whose result overflows float64 is refused, not returned as `-inf`/`nan`.
//!
//! Before (issue 11, defect 6), `se3_to_frame` with finite coordinates near 1e308 returned `-inf` and
//! `nan` silently (the difference p − t_f overflows). A result that overflows float64 is now
//! refused with `Fault::Overflow` at the entity that overflowed, in every frame change.

use pst_transforms::{se2, se3, Fault, TransformError};

type FrameFn = fn(&[f64], &[f64], usize, &mut [f64]) -> Result<(), TransformError>;

fn overflow_at(result: Result<(), TransformError>, arg: &str, entity: usize) {
    match result {
        Err(TransformError::Value {
            arg: a,
            row: 0,
            entity: Some(e),
            fault: Fault::Overflow,
        }) if a == arg && e == entity => {}
        other => panic!("expected an overflow of {arg} entity {entity}, got {other:?}"),
    }
}

#[test]
fn se3_frame_changes_refuse_a_result_that_overflows() {
    let frame = [1e308, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    // Entity 0 is fine; entity 1 lies 2e308 away from the frame's origin.
    let poses = [
        1e308, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1e308, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
    ];
    let mut out = [0.0; 14];
    overflow_at(se3::to_frame(&frame, &poses, 2, &mut out), "poses", 1);
    let points = [0.0, 0.0, 0.0, -1e308, 0.0, 0.0];
    let mut out = [0.0; 6];
    overflow_at(
        se3::points_to_frame(&frame, &points, 2, &mut out),
        "points",
        1,
    );
    let points = [0.0, 0.0, 0.0, 1e308, 0.0, 0.0];
    overflow_at(
        se3::points_from_frame(&frame, &points, 2, &mut out),
        "points",
        1,
    );
    // A rotation by 45° of (1.5e308, 1.5e308) overflows too, with no translation at all.
    let half = std::f64::consts::FRAC_PI_8.cos();
    let turn = [
        0.0,
        0.0,
        0.0,
        half,
        0.0,
        0.0,
        std::f64::consts::FRAC_PI_8.sin(),
    ];
    let vectors = [1.5e308, 1.5e308, 0.0];
    let mut out = [0.0; 3];
    overflow_at(
        se3::vectors_to_frame(&turn, &vectors, 1, &mut out),
        "vectors",
        0,
    );
}

#[test]
fn se2_frame_changes_refuse_a_result_that_overflows() {
    let frame = [1e308, 0.0, 0.0];
    let cases: [(FrameFn, &str, usize, &[f64]); 4] = [
        (se2::to_frame, "poses", 3, &[-1e308, 0.0, 0.0]),
        (se2::from_frame, "poses", 3, &[1e308, 0.0, 0.0]),
        (se2::points_to_frame, "points", 2, &[-1e308, 0.0]),
        (se2::points_from_frame, "points", 2, &[1e308, 0.0]),
    ];
    for (transform, arg, dim, entity) in cases {
        let mut out = vec![0.0; dim];
        overflow_at(transform(&frame, entity, 1, &mut out), arg, 0);
    }
}

#[test]
fn large_but_representable_results_still_pass() {
    let frame = [1e307, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let poses = [-1e307, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let mut out = [0.0; 7];
    se3::to_frame(&frame, &poses, 1, &mut out).unwrap();
    assert_eq!(out[0], -2e307);
}

#[test]
fn the_overflow_message_names_the_numpy_index() {
    let error = TransformError::Value {
        arg: "poses",
        row: 0,
        entity: Some(1),
        fault: Fault::Overflow,
    };
    assert_eq!(
        error.message(&[1]),
        "poses: finite input whose result overflows float64 (coordinates too large) at poses[0, 1]"
    );
}

/// Found by the fuzz layer of issue 11 (tests/test_native_fuzz.py):
/// `project_to_ball([1.257e149], 3.3e-263)` returned 0, not 3.3e-263, because the factor
/// lam / |p| = 2.6e-412 underflowed to 0. The point lands on the sphere, in its direction.
#[test]
fn a_tiny_ball_and_a_huge_point_project_onto_the_sphere_not_the_origin() {
    use pst_transforms::project::{project_point, project_to_ball};
    for (point, lam) in [
        (vec![1.2573022e149], 3.298640652479309e-263),
        (vec![1e308, -1e308], 1e-300),
        (vec![3e200, 4e200, 0.0], 5e-324),
    ] {
        let mut out = vec![0.0; point.len()];
        project_point(&point, lam, &mut out).unwrap();
        // Squares of such small values underflow: the norm is taken relative to the largest.
        let largest = out.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let norm = largest
            * out
                .iter()
                .map(|v| (v / largest).powi(2))
                .sum::<f64>()
                .sqrt();
        assert!(out.iter().any(|&v| v != 0.0), "{point:?} {lam}: {out:?}");
        assert!(
            (norm - lam).abs() <= lam * 1e-6 + 5e-324,
            "{point:?} {lam}: {out:?}"
        );
        for (o, p) in out.iter().zip(&point) {
            assert!(o.signum() == p.signum() || *o == 0.0, "{point:?}: {out:?}");
        }
        let mut batched = vec![0.0; point.len() * 2];
        let rows = [point.clone(), point.clone()].concat();
        project_to_ball(&rows, point.len(), lam, &mut batched).unwrap();
        assert_eq!(&batched[..point.len()], &out[..]);
    }
}
