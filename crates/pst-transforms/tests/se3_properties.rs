//! SE(3) group laws as property tests, and quaternions at the awkward places: near the
//! identity, at half turns (qw = 0) and with norms inside the accepted tolerance.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use pst_transforms::se3::{self, Frame3};
use pst_transforms::{Fault, TransformError};

/// A pose with a unit quaternion of either sign, drawn uniformly enough over rotations.
fn pose() -> impl Strategy<Value = [f64; 7]> {
    let q = prop::array::uniform4(-1.0..1.0f64).prop_filter("a quaternion far from zero", |q| {
        q.iter().map(|v| v * v).sum::<f64>() > 0.01
    });
    (prop::array::uniform3(-10.0..10.0f64), q).prop_map(|(t, q)| {
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        [t[0], t[1], t[2], q[0] / n, q[1] / n, q[2] / n, q[3] / n]
    })
}

/// Like [`pose`], with the quaternion's norm moved off 1 by up to 9e-4 (still accepted).
fn loose_pose() -> impl Strategy<Value = [f64; 7]> {
    (pose(), -9e-4..9e-4f64).prop_map(|(mut p, d)| {
        p[3..].iter_mut().for_each(|v| *v *= 1.0 + d);
        p
    })
}

fn isometry(p: &[f64; 7]) -> Isometry3<f64> {
    let q = UnitQuaternion::new_normalize(Quaternion::new(p[3], p[4], p[5], p[6]));
    Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), q)
}

/// Same rotation (q and -q alike) and position.
fn assert_pose_close(a: &[f64; 7], b: &[f64; 7], tol: f64) {
    let position = (0..3).all(|i| (a[i] - b[i]).abs() < tol);
    let norms =
        a[3..].iter().map(|v| v * v).sum::<f64>() * b[3..].iter().map(|v| v * v).sum::<f64>();
    let dot: f64 = (3..7).map(|i| a[i] * b[i]).sum();
    assert!(
        position && (dot.abs() / norms.sqrt() - 1.0).abs() < tol,
        "{a:?} vs {b:?}"
    );
}

fn assert_canonical(p: &[f64; 7]) {
    let norm = p[3..].iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(p[3] >= 0.0 && (norm - 1.0).abs() < 1e-14, "{p:?}");
}

proptest! {
    #[test]
    fn from_frame_inverts_to_frame(f in loose_pose(), p in loose_pose()) {
        let frame = Frame3::new(&f).unwrap();
        let there = frame.pose_to_frame(&p);
        let back = frame.pose_from_frame(&there);
        assert_pose_close(&back, &p, 1e-12);
        assert_canonical(&there);
        assert_canonical(&back);
        assert_pose_close(&frame.pose_to_frame(&frame.pose_from_frame(&p)), &p, 1e-12);
    }

    #[test]
    fn to_frame_is_equivariant_to_a_global_change_of_frame(f in pose(), p in pose(), g in pose()) {
        let global = Frame3::new(&g).unwrap();
        let (gf, gp) = (global.pose_from_frame(&f), global.pose_from_frame(&p));
        let moved = Frame3::new(&gf).unwrap().pose_to_frame(&gp);
        assert_pose_close(&moved, &Frame3::new(&f).unwrap().pose_to_frame(&p), 1e-11);
    }

    #[test]
    fn to_frame_agrees_with_nalgebra(f in loose_pose(), p in loose_pose()) {
        let expected = isometry(&f).inverse() * isometry(&p);
        let q = expected.rotation.quaternion();
        let t = expected.translation.vector;
        let want = [t.x, t.y, t.z, q.w, q.i, q.j, q.k];
        assert_pose_close(&Frame3::new(&f).unwrap().pose_to_frame(&p), &want, 1e-12);
    }

    #[test]
    fn points_move_like_pose_positions_and_vectors_only_rotate(f in pose(), p in pose()) {
        let frame = Frame3::new(&f).unwrap();
        let pose = frame.pose_to_frame(&p);
        let point = frame.point_to_frame(&[p[0], p[1], p[2]]);
        prop_assert_eq!(&point[..], &pose[..3]);
        let v = [p[0], p[1], p[2]];
        let rotated = frame.vector_to_frame(&v);
        let expected = isometry(&f).rotation.inverse() * Vector3::from(v);
        prop_assert!((0..3).all(|i| (rotated[i] - expected[i]).abs() < 1e-12));
        let back = frame.vector_from_frame(&rotated);
        prop_assert!((0..3).all(|i| (back[i] - v[i]).abs() < 1e-12));
        let back = frame.point_from_frame(&point);
        prop_assert!((0..3).all(|i| (back[i] - v[i]).abs() < 1e-12));
    }

    #[test]
    fn batched_functions_match_the_per_element_ones(
        rows in proptest::collection::vec((pose(), pose(), pose(), pose()), 0..12)
    ) {
        let frames: Vec<f64> = rows.iter().flat_map(|r| r.0).collect();
        let poses: Vec<f64> = rows.iter().flat_map(|r| [r.1, r.2, r.3].concat()).collect();
        let mut out = vec![0.0; poses.len()];
        se3::from_frame(&frames, &poses, 3, &mut out).unwrap();
        for (i, r) in rows.iter().enumerate() {
            let frame = Frame3::new(&r.0).unwrap();
            for (j, p) in [r.1, r.2, r.3].iter().enumerate() {
                let at = (i * 3 + j) * 7;
                prop_assert_eq!(&out[at..at + 7], &frame.pose_from_frame(p)[..]);
            }
        }
    }
}

#[test]
fn identity_frame_changes_nothing_but_the_quaternion_sign() {
    let frame = Frame3::new(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    let p = [1.0, -2.0, 3.0, -0.5, 0.5, -0.5, 0.5];
    assert_eq!(
        frame.pose_to_frame(&p),
        [1.0, -2.0, 3.0, 0.5, -0.5, 0.5, -0.5]
    );
}

#[test]
fn near_identity_frames_keep_full_precision() {
    let eps: f64 = 1e-9;
    let n = (1.0_f64 + eps * eps).sqrt();
    let f = [0.0, 0.0, 0.0, 1.0 / n, eps / n, 0.0, 0.0];
    let frame = Frame3::new(&f).unwrap();
    let p = frame.point_to_frame(&[0.0, 1.0, 0.0]);
    // A rotation by 2ε about x moves (0, 1, 0) to (0, cos 2ε, -sin 2ε) in the frame.
    assert!(
        (p[1] - 1.0).abs() < 1e-15 && (p[2] + 2.0 * eps).abs() < 1e-20,
        "{p:?}"
    );
    let q = frame.pose_to_frame(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    assert!((q[4] + eps).abs() < 1e-20, "{q:?}");
}

#[test]
fn half_turn_frames_flip_two_axes() {
    // 180° about z: qw = 0.
    let frame = Frame3::new(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).unwrap();
    let p = frame.point_to_frame(&[2.0, 1.0, 5.0]);
    assert!((p[0] + 1.0).abs() < 1e-15 && (p[1] + 1.0).abs() < 1e-15 && (p[2] - 5.0).abs() < 1e-15);
    // The pose of the frame itself is the identity; a pose turned a further 180° about z
    // measures as the identity too, whatever the sign of its quaternion.
    for sign in [1.0, -1.0] {
        let q = frame.pose_to_frame(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, sign]);
        assert_eq!(q, [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    }
    // A pose at a half turn about x seen from the identity keeps qw = 0 and a unit norm.
    let identity = Frame3::new(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    let q = identity.pose_to_frame(&[0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0]);
    assert_eq!(q[3], 0.0);
    assert_eq!(q[4].abs(), 1.0);
}

#[test]
fn a_quaternion_just_past_a_half_turn_is_flipped_to_qw_positive() {
    let identity = Frame3::new(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    let q = identity.pose_to_frame(&[0.0, 0.0, 0.0, -1e-9, 0.0, 0.0, 1.0]);
    assert!(q[3] > 0.0 && q[6] < 0.0, "{q:?}");
}

#[test]
fn quaternions_too_far_from_unit_are_refused_with_their_norm() {
    let bad = [0.0, 0.0, 0.0, 1.002, 0.0, 0.0, 0.0];
    match Frame3::new(&bad) {
        Err(Fault::QuaternionNorm(norm)) => assert!((norm - 1.002).abs() < 1e-12),
        other => panic!("{other:?}"),
    }
    let frames = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let mut out = [0.0; 7];
    let error =
        se3::to_frame(&frames, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1, &mut out).unwrap_err();
    assert_eq!(
        error,
        TransformError::Value {
            arg: "poses",
            row: 0,
            entity: Some(0),
            fault: Fault::QuaternionNorm(0.0)
        }
    );
}
