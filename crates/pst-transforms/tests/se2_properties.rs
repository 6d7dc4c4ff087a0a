//! SE(2) group laws as property tests, and the angle wrapping at its edges.

use std::f64::consts::{PI, TAU};

use nalgebra::{Isometry2, Vector2};
use proptest::prelude::*;
use pst_transforms::se2::{self, wrap_angle, Frame2};

fn pose() -> impl Strategy<Value = [f64; 3]> {
    (-10.0..10.0, -10.0..10.0, -10.0..10.0).prop_map(|(x, y, t)| [x, y, t])
}

fn angle_gap(a: f64, b: f64) -> f64 {
    wrap_angle(a - b).abs()
}

fn assert_pose_close(a: &[f64; 3], b: &[f64; 3], tol: f64) {
    assert!(
        (a[0] - b[0]).abs() < tol && (a[1] - b[1]).abs() < tol,
        "{a:?} vs {b:?}"
    );
    assert!(angle_gap(a[2], b[2]) < tol, "{a:?} vs {b:?}");
}

fn in_range(angle: f64) -> bool {
    angle > -PI && angle <= PI
}

proptest! {
    #[test]
    fn from_frame_inverts_to_frame(f in pose(), p in pose()) {
        let frame = Frame2::new(&f).unwrap();
        let there = frame.pose_to_frame(&p);
        assert_pose_close(&frame.pose_from_frame(&there), &p, 1e-12);
        assert_pose_close(&frame.pose_to_frame(&frame.pose_from_frame(&p)), &p, 1e-12);
        prop_assert!(in_range(there[2]) && in_range(frame.pose_from_frame(&p)[2]));
    }

    #[test]
    fn to_frame_is_equivariant_to_a_global_change_of_frame(f in pose(), p in pose(), g in pose()) {
        let global = Frame2::new(&g).unwrap();
        let (gf, gp) = (global.pose_from_frame(&f), global.pose_from_frame(&p));
        let moved = Frame2::new(&gf).unwrap().pose_to_frame(&gp);
        assert_pose_close(&moved, &Frame2::new(&f).unwrap().pose_to_frame(&p), 1e-11);
    }

    #[test]
    fn to_frame_agrees_with_nalgebra(f in pose(), p in pose()) {
        let frame = Frame2::new(&f).unwrap();
        let expected = frame.isometry().inverse() * Isometry2::new(Vector2::new(p[0], p[1]), p[2]);
        let got = frame.pose_to_frame(&p);
        let want = [expected.translation.x, expected.translation.y, expected.rotation.angle()];
        assert_pose_close(&got, &want, 1e-12);
    }

    #[test]
    fn points_move_like_pose_positions_and_vectors_ignore_translation(f in pose(), p in pose()) {
        let frame = Frame2::new(&f).unwrap();
        let pose = frame.pose_to_frame(&p);
        prop_assert_eq!(frame.point_to_frame(&[p[0], p[1]]), [pose[0], pose[1]]);
        let moved = Frame2::new(&[f[0] + 3.0, f[1] - 2.0, f[2]]).unwrap();
        let v = [p[0], p[1]];
        prop_assert_eq!(moved.vector_to_frame(&v), frame.vector_to_frame(&v));
        let back = frame.vector_from_frame(&frame.vector_to_frame(&v));
        prop_assert!((back[0] - v[0]).abs() < 1e-12 && (back[1] - v[1]).abs() < 1e-12);
    }

    #[test]
    fn wrap_angle_lands_in_range_and_moves_by_whole_turns(a in -1e4..1e4f64) {
        let w = wrap_angle(a);
        prop_assert!(in_range(w));
        let turns = (a - w) / TAU;
        prop_assert!((turns - turns.round()).abs() < 1e-9);
    }

    #[test]
    fn batched_functions_match_the_per_element_ones(
        rows in proptest::collection::vec((pose(), pose(), pose()), 0..20)
    ) {
        let frames: Vec<f64> = rows.iter().flat_map(|(f, _, _)| *f).collect();
        let poses: Vec<f64> = rows.iter().flat_map(|(_, a, b)| a.iter().chain(b).copied().collect::<Vec<_>>()).collect();
        let mut out = vec![0.0; poses.len()];
        se2::to_frame(&frames, &poses, 2, &mut out).unwrap();
        for (i, (f, a, b)) in rows.iter().enumerate() {
            let frame = Frame2::new(f).unwrap();
            prop_assert_eq!(&out[i * 6..i * 6 + 3], &frame.pose_to_frame(a)[..]);
            prop_assert_eq!(&out[i * 6 + 3..i * 6 + 6], &frame.pose_to_frame(b)[..]);
        }
    }
}

#[test]
fn wrap_angle_at_the_edges() {
    assert_eq!(wrap_angle(PI), PI);
    assert_eq!(wrap_angle(-PI), PI);
    assert_eq!(wrap_angle(0.0), 0.0);
    assert_eq!(wrap_angle(TAU), 0.0);
    assert_eq!(wrap_angle(-TAU), 0.0);
    assert_eq!(wrap_angle(3.0 * PI), PI);
    assert_eq!(wrap_angle(-3.0 * PI), PI);
    let just_past = PI + 1e-12;
    assert!((wrap_angle(just_past) - (just_past - TAU)).abs() < 1e-15);
    assert!(wrap_angle(just_past) < 0.0);
    let just_below = -PI + 1e-12;
    assert_eq!(wrap_angle(just_below), just_below);
}

#[test]
fn angles_differing_by_half_a_turn_measure_pi() {
    let frame = Frame2::new(&[0.0, 0.0, PI / 2.0]).unwrap();
    assert_eq!(frame.pose_to_frame(&[0.0, 0.0, -PI / 2.0])[2], PI);
    let frame = Frame2::new(&[0.0, 0.0, -PI / 2.0]).unwrap();
    assert_eq!(frame.pose_to_frame(&[0.0, 0.0, PI / 2.0])[2], PI);
}

#[test]
fn a_quarter_turn_frame_sees_the_world_x_axis_as_minus_y() {
    let frame = Frame2::new(&[1.0, 1.0, PI / 2.0]).unwrap();
    let p = frame.point_to_frame(&[2.0, 1.0]);
    assert!(p[0].abs() < 1e-15 && (p[1] + 1.0).abs() < 1e-15, "{p:?}");
}
