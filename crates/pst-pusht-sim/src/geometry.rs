//! The fixed geometry of the task, in px, y growing downwards as in Chi et al.'s env.
//!
//! A body-frame point `p` of the T lies at `origin + R(θ) p` in the world, with
//! `R(θ) = [[cos θ, -sin θ], [sin θ, cos θ]]` acting on `(x, y)` (so on screen, where y
//! points down, a growing θ turns the T clockwise, as in pymunk).

/// Side of the square world, px. Walls lie just outside `[0, WORLD_SIZE]²`.
pub const WORLD_SIZE: f64 = 1500.0;
/// The target of the keypoint: the world centre, px.
pub const TARGET: [f64; 2] = [750.0, 750.0];
/// Agent disc radius, px.
pub const AGENT_RADIUS: f64 = 15.0;
/// Success when the keypoint is at most this far from the target, px.
pub const SUCCESS_DISTANCE: f64 = 20.0;

/// PD gain on position, 1/s² (Chi et al.'s k_p).
pub const KP: f64 = 100.0;
/// PD gain on velocity, 1/s (Chi et al.'s k_v).
pub const KV: f64 = 20.0;
/// Physics step, s (100 Hz).
pub const DT: f64 = 0.01;
/// Physics steps per env step (10 Hz control).
pub const SUBSTEPS: usize = 10;

/// The T's two rectangles in the body frame, as (centre, half extents), px. The body origin
/// is the middle of the bar's outer edge, as in Chi et al.'s env.
pub const T_BOXES: [([f64; 2], [f64; 2]); 2] = [
    ([0.0, 15.0], [60.0, 15.0]), // bar: (-60, 0) .. (60, 30)
    ([0.0, 75.0], [15.0, 45.0]), // stem: (-15, 30) .. (15, 120)
];
/// The T's outline, counter-clockwise in (x, y) coordinates, px (body frame).
pub const T_OUTLINE: [[f64; 2]; 8] = [
    [-60.0, 0.0],
    [60.0, 0.0],
    [60.0, 30.0],
    [15.0, 30.0],
    [15.0, 120.0],
    [-15.0, 120.0],
    [-15.0, 30.0],
    [-60.0, 30.0],
];
/// Area of the T, px².
pub const T_AREA: f64 = 120.0 * 30.0 + 30.0 * 90.0;
/// Mass of the T (uniform density), as in Chi et al.
pub const T_MASS: f64 = 1.0;
/// The keypoint: the T's area centroid, which is also its centre of mass (body frame, px).
pub const KEYPOINT: [f64; 2] = [0.0, (120.0 * 30.0 * 15.0 + 30.0 * 90.0 * 75.0) / T_AREA];
/// Radius of the smallest disc about the keypoint that holds the T, px (reached at the
/// stem's far corners).
pub const T_REACH: f64 = 80.7;

/// Wraps an angle to (-π, π].
pub fn wrap_angle(theta: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut t = theta.rem_euclid(two_pi);
    if t > std::f64::consts::PI {
        t -= two_pi;
    }
    t
}

/// Rotates `v` by `theta` (rad).
#[inline]
pub fn rotate(v: [f64; 2], theta: f64) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// Body origin of a T whose keypoint is at `keypoint` with angle `theta`.
pub fn origin_from_keypoint(keypoint: [f64; 2], theta: f64) -> [f64; 2] {
    let k = rotate(KEYPOINT, theta);
    [keypoint[0] - k[0], keypoint[1] - k[1]]
}

/// Keypoint of a T whose body origin is at `origin` with angle `theta`.
pub fn keypoint_from_origin(origin: [f64; 2], theta: f64) -> [f64; 2] {
    let k = rotate(KEYPOINT, theta);
    [origin[0] + k[0], origin[1] + k[1]]
}

/// Distance from point `p` (world) to the T with keypoint pose `(kx, ky, θ)`; negative inside.
pub fn distance_to_t(p: [f64; 2], pose: [f64; 3]) -> f64 {
    let rel = [p[0] - pose[0], p[1] - pose[1]];
    let b = rotate(rel, -pose[2]);
    let b = [b[0] + KEYPOINT[0], b[1] + KEYPOINT[1]];
    T_BOXES
        .iter()
        .map(|(c, h)| box_distance(b, *c, *h))
        .fold(f64::INFINITY, f64::min)
}

/// Signed distance from `p` to an axis-aligned box (centre `c`, half extents `h`).
fn box_distance(p: [f64; 2], c: [f64; 2], h: [f64; 2]) -> f64 {
    let dx = (p[0] - c[0]).abs() - h[0];
    let dy = (p[1] - c[1]).abs() - h[1];
    let outside = (dx.max(0.0).powi(2) + dy.max(0.0).powi(2)).sqrt();
    outside + dx.max(dy).min(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keypoint_is_the_area_centroid() {
        assert!((KEYPOINT[1] - 40.714_285_714).abs() < 1e-6);
    }

    #[test]
    fn reach_holds_every_vertex() {
        let far = T_OUTLINE
            .iter()
            .map(|v| ((v[0] - KEYPOINT[0]).powi(2) + (v[1] - KEYPOINT[1]).powi(2)).sqrt())
            .fold(0.0, f64::max);
        assert!(far <= T_REACH && far > T_REACH - 0.01, "{far}");
    }

    #[test]
    fn origin_and_keypoint_round_trip() {
        for &theta in &[0.0, 1.0, -2.5, 3.1] {
            let o = origin_from_keypoint([700.0, 800.0], theta);
            let k = keypoint_from_origin(o, theta);
            assert!((k[0] - 700.0).abs() < 1e-9 && (k[1] - 800.0).abs() < 1e-9);
        }
    }

    #[test]
    fn wrap_angle_is_half_open() {
        assert_eq!(wrap_angle(std::f64::consts::PI), std::f64::consts::PI);
        assert_eq!(wrap_angle(-std::f64::consts::PI), std::f64::consts::PI);
        assert!((wrap_angle(7.0) - (7.0 - 2.0 * std::f64::consts::PI)).abs() < 1e-12);
    }

    #[test]
    fn distance_to_t_inside_and_outside() {
        let pose = [750.0, 750.0, 0.0];
        assert!(distance_to_t([750.0, 750.0], pose) < 0.0);
        // 100 px straight above the bar's top edge (which is 40.7 px above the keypoint).
        let d = distance_to_t([750.0, 750.0 - KEYPOINT[1] - 100.0], pose);
        assert!((d - 100.0).abs() < 1e-9, "{d}");
    }
}
