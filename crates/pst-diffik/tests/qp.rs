//! The QP on a Cartesian robot whose Jacobian is known exactly: joints 0..3 move the site along
//! x, y, z (J = [I; 0]), so the site's position is q and its orientation stays the identity.

use pst_diffik::{DiffIk, DiffIkError};

const IDENTITY: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

fn cartesian(v_max: f64) -> DiffIk {
    DiffIk::new(
        vec![-0.5; 3],
        vec![0.5; 3],
        vec![v_max; 3],
        0.05,
        [1.0, 1.0, 1.0, 0.0, 0.0, 0.0],
        1e-4,
        1e-6,
    )
    .unwrap()
}

fn jac3() -> Vec<f64> {
    let mut j = vec![0.0; 18];
    for i in 0..3 {
        j[i * 3 + i] = 1.0;
    }
    j
}

fn pose(p: &[f64]) -> Vec<f64> {
    p.iter().copied().chain(IDENTITY).collect()
}

/// Runs `steps` control steps towards `target` from `q`; returns the final q and the largest step.
fn track(ik: &DiffIk, mut q: Vec<f64>, target: &[f64], steps: usize) -> (Vec<f64>, f64) {
    let mut largest: f64 = 0.0;
    for _ in 0..steps {
        let dq = ik
            .solve(&jac3(), &pose(&q), &pose(target), &q, &[0.0; 3])
            .unwrap();
        for (qi, d) in q.iter_mut().zip(&dq) {
            *qi += d;
            largest = largest.max(d.abs());
        }
    }
    (q, largest)
}

#[test]
fn reachable_target_is_tracked() {
    let ik = cartesian(1.0);
    let (q, _) = track(&ik, vec![0.0; 3], &[0.2, -0.1, 0.3], 40);
    for (a, b) in q.iter().zip([0.2, -0.1, 0.3]) {
        assert!((a - b).abs() < 1e-4, "{q:?}");
    }
}

#[test]
fn steps_respect_the_speed_limit() {
    let ik = cartesian(1.0);
    let (_, largest) = track(&ik, vec![0.0; 3], &[0.4, 0.0, 0.0], 3);
    assert!(largest <= 1.0 * 0.05 + 1e-12, "largest step {largest}");
    assert!(
        largest > 0.049,
        "the step should saturate the speed limit, got {largest}"
    );
}

#[test]
fn target_beyond_the_joint_range_stops_on_the_limit() {
    let ik = cartesian(1.0);
    let (q, _) = track(&ik, vec![0.0; 3], &[2.0, -2.0, 0.0], 40);
    assert!(q[0] <= 0.5 && q[0] > 0.5 - 1e-6, "{q:?}");
    assert!(q[1] >= -0.5 && q[1] < -0.5 + 1e-6, "{q:?}");
}

#[test]
fn a_joint_past_its_limit_moves_back_at_most_at_the_speed_limit() {
    let ik = cartesian(1.0);
    let q = vec![0.7, 0.0, 0.0];
    let dq = ik
        .solve(&jac3(), &pose(&q), &pose(&q), &q, &[0.0; 3])
        .unwrap();
    assert!((dq[0] + 0.05).abs() < 1e-9, "{dq:?}");
}

#[test]
fn posture_resolves_redundancy() {
    // Joints 0 and 1 both move the site along x: the pose task fixes only their sum.
    let mut jac = vec![0.0; 6 * 4];
    jac[0] = 1.0;
    jac[1] = 1.0;
    jac[4 + 2] = 1.0;
    jac[8 + 3] = 1.0;
    let ik = DiffIk::new(
        vec![-1.0; 4],
        vec![1.0; 4],
        vec![10.0; 4],
        0.05,
        [1.0, 1.0, 1.0, 0.0, 0.0, 0.0],
        1e-3,
        1e-9,
    )
    .unwrap();
    let mut q = vec![0.0; 4];
    let posture = [0.3, -0.3, 0.0, 0.0];
    for _ in 0..2000 {
        let site = pose(&[q[0] + q[1], q[2], q[3]]);
        let dq = ik
            .solve(&jac, &site, &pose(&[0.1, 0.0, 0.0]), &q, &posture)
            .unwrap();
        q.iter_mut().zip(&dq).for_each(|(a, d)| *a += d);
    }
    assert!((q[0] + q[1] - 0.1).abs() < 1e-3, "{q:?}");
    assert!(
        (q[0] - q[1] - 0.6).abs() < 0.05,
        "posture not reached: {q:?}"
    );
}

#[test]
fn batch_matches_single_solves() {
    let ik = cartesian(1.0);
    let qs = [vec![0.0, 0.1, 0.2], vec![-0.3, 0.2, 0.0]];
    let targets = [[0.1, 0.1, 0.1], [0.0, 0.0, 0.0]];
    let (mut jac, mut site, mut target, mut q) = (vec![], vec![], vec![], vec![]);
    for (qi, t) in qs.iter().zip(&targets) {
        jac.extend(jac3());
        site.extend(pose(qi));
        target.extend(pose(t));
        q.extend(qi);
    }
    let mut out = vec![0.0; 6];
    ik.solve_batch(&jac, &site, &target, &q, &[0.0; 3], &mut out)
        .unwrap();
    for (i, (qi, t)) in qs.iter().zip(&targets).enumerate() {
        let single = ik
            .solve(&jac3(), &pose(qi), &pose(t), qi, &[0.0; 3])
            .unwrap();
        assert_eq!(&out[i * 3..i * 3 + 3], &single[..]);
    }
}

#[test]
fn bad_inputs_name_the_argument() {
    let ik = cartesian(1.0);
    let q = [0.0; 3];
    let err = ik
        .solve(&jac3()[..17], &pose(&q), &pose(&q), &q, &[0.0; 3])
        .unwrap_err();
    assert!(
        matches!(err, DiffIkError::Shape { name: "jac", .. }),
        "{err}"
    );
    let err = ik
        .solve(
            &jac3(),
            &pose(&[f64::NAN, 0.0, 0.0]),
            &pose(&q),
            &q,
            &[0.0; 3],
        )
        .unwrap_err();
    assert!(err.to_string().starts_with("site: non-finite"), "{err}");
    let err = DiffIk::new(vec![0.0], vec![0.0], vec![1.0], 0.05, [1.0; 6], 0.0, 1e-6).unwrap_err();
    assert!(err.to_string().starts_with("q_min: joint 0"), "{err}");
    let mut out = vec![0.0; 6];
    let jac: Vec<f64> = jac3().into_iter().chain(jac3()).collect();
    let sites: Vec<f64> = pose(&q)
        .into_iter()
        .chain([0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0])
        .collect();
    let err = ik
        .solve_batch(&jac, &sites, &sites, &[0.0; 6], &[0.0; 3], &mut out)
        .unwrap_err();
    assert!(
        err.to_string().starts_with("row 1: site: quaternion"),
        "{err}"
    );
}

/// With no limit active, the QP's step is the closed-form minimiser
/// `(JᵀWJ + (w_post + μ) I)⁻¹ (JᵀWe + w_post (q_post − q))`, here for a dense, badly
/// conditioned 6-joint Jacobian and a 1 cm error (the case a loose solver tolerance gets wrong).
#[test]
fn unconstrained_step_is_the_closed_form_minimiser() {
    use nalgebra::{DMatrix, DVector};
    let n = 6;
    let jac: Vec<f64> = vec![
        0.0, 0.183, -0.038, 0.0, 0.022, 0.0, //
        0.301, 0.0, 0.0, -0.065, 0.0, 0.0, //
        0.0, -0.301, -0.513, 0.0, -0.219, 0.0, //
        0.0, 0.0, 0.0, 0.98, 0.0, 0.995, //
        0.0, 1.0, 1.0, 0.0, 1.0, 0.0, //
        1.0, 0.0, 0.0, -0.199, 0.0, 0.1,
    ];
    let weights = [1.0, 1.0, 1.0, 0.1, 0.1, 0.1];
    let (w_post, mu) = (1e-4, 1e-5);
    let ik = DiffIk::new(
        vec![-3.0; n],
        vec![3.0; n],
        vec![10.0; n],
        0.1,
        weights,
        w_post,
        mu,
    )
    .unwrap();
    let q = vec![0.0, -0.96, 1.16, 0.0, -0.3, 0.0];
    let posture = vec![0.1, -0.9, 1.0, 0.1, -0.2, 0.1];
    let site = [0.3, 0.0, 0.31, 1.0, 0.0, 0.0, 0.0];
    let target = [0.31, 0.0, 0.31, 1.0, 0.0, 0.0, 0.0];
    let dq = ik.solve(&jac, &site, &target, &q, &posture).unwrap();

    let j = DMatrix::from_row_slice(6, n, &jac);
    let w = DMatrix::from_diagonal(&DVector::from_row_slice(&weights));
    let e = DVector::from_row_slice(&[0.01, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let h = j.transpose() * &w * &j + DMatrix::identity(n, n) * (w_post + mu);
    let g = j.transpose() * &w * e
        + (DVector::from_row_slice(&posture) - DVector::from_row_slice(&q)) * w_post;
    let expected = h.lu().solve(&g).unwrap();
    for i in 0..n {
        assert!(
            (dq[i] - expected[i]).abs() < 1e-6,
            "joint {i}: {dq:?} vs {expected}"
        );
    }
}
