//! The pose error the QP's task term drives to zero.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::DiffIkError;

/// Largest accepted deviation of a quaternion's norm from 1 (pst.transforms' tolerance).
const QUAT_TOL: f64 = 1e-3;

fn unit_quat(name: &'static str, pose: &[f64]) -> Result<UnitQuaternion<f64>, DiffIkError> {
    let q = Quaternion::new(pose[3], pose[4], pose[5], pose[6]);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUAT_TOL {
        return Err(DiffIkError::value(
            name,
            format!("quaternion has norm {norm:.6}, expected 1"),
        ));
    }
    Ok(UnitQuaternion::new_normalize(q))
}

/// `(6,)` error from `site` to `target` (poses `x, y, z, qw, qx, qy, qz`): the position
/// difference, then the rotation vector (world frame, radians, angle in [0, π]) of
/// `target ⊗ site⁻¹`, the rotation `mj_jacSite`'s rotational rows map joint steps to.
pub(crate) fn pose_error(site: &[f64], target: &[f64]) -> Result<[f64; 6], DiffIkError> {
    let qs = unit_quat("site", site)?;
    let qt = unit_quat("target", target)?;
    let rot: Vector3<f64> = (qt * qs.inverse()).scaled_axis();
    Ok([
        target[0] - site[0],
        target[1] - site[1],
        target[2] - site[2],
        rot[0],
        rot[1],
        rot[2],
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_of_a_quarter_turn_about_z_is_pi_over_two_about_z() {
        let site = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let target = [0.1, 0.0, -0.2, h, 0.0, 0.0, h];
        let e = pose_error(&site, &target).unwrap();
        let expected = [0.1, 0.0, -0.2, 0.0, 0.0, std::f64::consts::FRAC_PI_2];
        for (a, b) in e.iter().zip(expected) {
            assert!((a - b).abs() < 1e-12, "{e:?}");
        }
    }

    #[test]
    fn non_unit_quaternion_is_refused_by_name() {
        let site = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let target = [0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0];
        let err = pose_error(&site, &target).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("target: quaternion has norm 0.5"),
            "{err}"
        );
    }
}
