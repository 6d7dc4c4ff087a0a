//! A top-down depth sensor over the table, as a point cloud: what it returns of the T (its
//! visible top face) and of the goal's outline (the circle of the success distance around the
//! target, marked on the table), each point with its class.
//!
//! A cloud has `n_points` slots of [`CLOUD_CHANNELS`] values `x, y, class, mask` (world px;
//! class [`CLASS_T`] or [`CLASS_GOAL`]; mask 1 for a point, 0 for an empty slot, whose values are
//! all 0). The first `n_points - n_goal` slots sample the T, the last `n_goal` the outline,
//! `n_goal = round(goal_fraction * n_points)`. Each point is drawn from the row's seed alone:
//! the T's points uniformly over its area in the body frame, placed at the T's pose; the
//! outline's uniformly over its angle. The sensor then adds isotropic Gaussian noise of standard
//! deviation `noise` px to every point, loses each point with probability `dropout`, and loses
//! the outline's points that the T covers (it lies on the table, the T on top of it). The same
//! seed and scene give the same cloud, bit for bit.

use rayon::prelude::*;

use crate::error::SimError;
use crate::geometry::{distance_to_t, rotate, KEYPOINT, SUCCESS_DISTANCE, T_BOXES};
use crate::rng::{mix, SplitMix64};

/// Values per slot: `x, y, class, mask`.
pub const CLOUD_CHANNELS: usize = 4;
/// The class channel of a point of the T.
pub const CLASS_T: f64 = 1.0;
/// The class channel of a point of the goal's outline.
pub const CLASS_GOAL: f64 = 0.0;
/// Radius of the goal's outline, px: the success distance around the target.
pub const GOAL_RADIUS: f64 = SUCCESS_DISTANCE;

/// The sensor's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    /// Slots per cloud (>= 1).
    pub n_points: usize,
    /// Share of the slots that sample the goal's outline, in [0, 1].
    pub goal_fraction: f64,
    /// Standard deviation of the Gaussian noise on each coordinate, px (>= 0).
    pub noise: f64,
    /// Probability that a point is lost, in [0, 1).
    pub dropout: f64,
}

impl Sensor {
    /// Refuses parameters no sensor has, naming the first bad one.
    pub fn check(&self) -> Result<(), SimError> {
        let bad = |name, reason: String| Err(SimError::Value { name, reason });
        if self.n_points == 0 {
            return bad("n_points", "expected >= 1 points per cloud, got 0".into());
        }
        if !(0.0..=1.0).contains(&self.goal_fraction) {
            return bad(
                "goal_fraction",
                format!("expected in [0, 1], got {}", self.goal_fraction),
            );
        }
        if !(self.noise.is_finite() && self.noise >= 0.0) {
            return bad(
                "noise",
                format!("expected a finite std >= 0 px, got {}", self.noise),
            );
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad(
                "dropout",
                format!("expected a probability in [0, 1), got {}", self.dropout),
            );
        }
        Ok(())
    }

    /// Slots of the goal's outline (the last ones of a cloud).
    pub fn n_goal(&self) -> usize {
        ((self.goal_fraction * self.n_points as f64).round() as usize).min(self.n_points)
    }
}

/// A seed per row of `rows` (rows of `m` values): `seed` mixed with every value's bits, so that
/// the same scene (and the same `seed`) always gives the same cloud and any change of it another.
pub fn row_seeds(rows: &[f64], m: usize, seed: u64) -> Vec<u64> {
    if m == 0 {
        return Vec::new();
    }
    rows.chunks_exact(m)
        .map(|row| {
            row.iter().fold(mix(seed ^ 0x5053_545f_434c_4f55), |h, v| {
                // +0.0 and -0.0 are one scene.
                let bits = if *v == 0.0 { 0 } else { v.to_bits() };
                mix(h ^ bits)
            })
        })
        .collect()
}

/// One standard normal variate (Box-Muller; one of the pair).
fn normal(rng: &mut SplitMix64) -> f64 {
    let u = 1.0 - rng.uniform(); // (0, 1]: the logarithm is finite
    let v = rng.uniform();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// A point uniform over the T's area, body frame relative to the keypoint.
fn t_point(rng: &mut SplitMix64) -> [f64; 2] {
    let areas = T_BOXES.map(|(_, h)| 4.0 * h[0] * h[1]);
    let pick = rng.uniform() * (areas[0] + areas[1]);
    let (c, h) = if pick < areas[0] {
        T_BOXES[0]
    } else {
        T_BOXES[1]
    };
    let x = c[0] + rng.range(-h[0], h[0]);
    let y = c[1] + rng.range(-h[1], h[1]);
    [x - KEYPOINT[0], y - KEYPOINT[1]]
}

/// Fills one cloud (`n_points * CLOUD_CHANNELS` values) of the T at the keypoint pose `block`
/// (`x, y, theta`) and the goal outline around `target`.
pub fn fill_cloud(sensor: &Sensor, block: [f64; 3], target: [f64; 2], seed: u64, out: &mut [f64]) {
    let mut rng = SplitMix64::new(seed);
    let n_goal = sensor.n_goal();
    let n_t = sensor.n_points - n_goal;
    for (slot, o) in out.chunks_exact_mut(CLOUD_CHANNELS).enumerate() {
        let (mut p, class) = if slot < n_t {
            let b = rotate(t_point(&mut rng), block[2]);
            ([block[0] + b[0], block[1] + b[1]], CLASS_T)
        } else {
            let a = rng.range(0.0, std::f64::consts::TAU);
            let (s, c) = a.sin_cos();
            (
                [target[0] + GOAL_RADIUS * c, target[1] + GOAL_RADIUS * s],
                CLASS_GOAL,
            )
        };
        // Every point draws its noise and its dropout, whatever the parameters: a cloud's
        // sample positions do not depend on the noise level or the dropout.
        let (nx, ny) = (normal(&mut rng), normal(&mut rng));
        let lost = rng.uniform() < sensor.dropout;
        let covered = class == CLASS_GOAL && distance_to_t(p, block) < 0.0;
        if lost || covered {
            o.fill(0.0);
            continue;
        }
        p[0] += sensor.noise * nx;
        p[1] += sensor.noise * ny;
        o.copy_from_slice(&[p[0], p[1], class, 1.0]);
    }
}

/// Clouds of `rows` scenes: `blocks` (`rows * 3`, keypoint poses), `targets` (`rows * 2`),
/// `seeds` (`rows`), into `out` (`rows * n_points * CLOUD_CHANNELS`).
pub fn sensor_clouds(
    sensor: &Sensor,
    blocks: &[f64],
    targets: &[f64],
    seeds: &[u64],
    out: &mut [f64],
) -> Result<(), SimError> {
    sensor.check()?;
    let rows = seeds.len();
    let row_len = sensor.n_points * CLOUD_CHANNELS;
    for (name, got, per) in [
        ("blocks", blocks.len(), 3),
        ("targets", targets.len(), 2),
        ("out", out.len(), row_len),
    ] {
        if got != rows * per {
            return Err(SimError::Shape {
                name,
                expected: format!("{rows} rows of {per}"),
                got: format!("{got} values"),
            });
        }
    }
    for (name, values, per) in [("blocks", blocks, 3), ("targets", targets, 2)] {
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(SimError::Value {
                name,
                reason: format!("non-finite value at row {}", i / per),
            });
        }
    }
    let fill = |(i, o): (usize, &mut [f64])| {
        let b = [blocks[3 * i], blocks[3 * i + 1], blocks[3 * i + 2]];
        fill_cloud(sensor, b, [targets[2 * i], targets[2 * i + 1]], seeds[i], o);
    };
    if rows * sensor.n_points < 1 << 14 {
        out.chunks_exact_mut(row_len).enumerate().for_each(fill);
    } else {
        out.par_chunks_exact_mut(row_len).enumerate().for_each(fill);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SENSOR: Sensor = Sensor {
        n_points: 64,
        goal_fraction: 0.25,
        noise: 0.0,
        dropout: 0.0,
    };

    fn cloud(sensor: &Sensor, block: [f64; 3], seed: u64) -> Vec<f64> {
        let mut out = vec![f64::NAN; sensor.n_points * CLOUD_CHANNELS];
        sensor_clouds(sensor, &block, &[750.0, 750.0], &[seed], &mut out).unwrap();
        out
    }

    #[test]
    fn noiseless_points_lie_on_the_t_and_the_outline() {
        let block = [600.0, 900.0, 0.7];
        let out = cloud(&SENSOR, block, 3);
        for (slot, p) in out.chunks_exact(CLOUD_CHANNELS).enumerate() {
            assert_eq!(
                p[3], 1.0,
                "slot {slot}: the T is far from the goal, nothing is covered"
            );
            if slot < 48 {
                assert_eq!(p[2], CLASS_T);
                assert!(distance_to_t([p[0], p[1]], block) <= 1e-9, "{p:?}");
            } else {
                assert_eq!(p[2], CLASS_GOAL);
                let r = ((p[0] - 750.0).powi(2) + (p[1] - 750.0).powi(2)).sqrt();
                assert!((r - GOAL_RADIUS).abs() < 1e-9, "{r}");
            }
        }
    }

    #[test]
    fn the_t_covers_the_outline_under_it() {
        // The keypoint on the target: the stem covers most of the outline.
        let out = cloud(&SENSOR, [750.0, 750.0, 0.0], 1);
        let goal = &out[48 * CLOUD_CHANNELS..];
        let lost = goal
            .chunks_exact(CLOUD_CHANNELS)
            .filter(|p| p[3] == 0.0)
            .count();
        assert!(lost > 0);
        for p in goal.chunks_exact(CLOUD_CHANNELS).filter(|p| p[3] == 0.0) {
            assert_eq!(p, [0.0; 4]);
        }
    }

    #[test]
    fn same_seed_same_cloud_and_noise_moves_the_same_samples() {
        let block = [500.0, 500.0, -1.0];
        assert_eq!(cloud(&SENSOR, block, 9), cloud(&SENSOR, block, 9));
        assert_ne!(cloud(&SENSOR, block, 9), cloud(&SENSOR, block, 10));
        let noisy = Sensor {
            noise: 2.0,
            ..SENSOR
        };
        let (a, b) = (cloud(&SENSOR, block, 9), cloud(&noisy, block, 9));
        let mean_shift: f64 = a
            .chunks_exact(4)
            .zip(b.chunks_exact(4))
            .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
            .sum::<f64>()
            / 64.0;
        // E|N(0, 2² I)| = 2 √(π/2) ≈ 2.5 px.
        assert!(mean_shift > 1.5 && mean_shift < 3.5, "{mean_shift}");
    }

    #[test]
    fn dropout_loses_its_share_of_points() {
        let lossy = Sensor {
            n_points: 4000,
            dropout: 0.3,
            ..SENSOR
        };
        let out = cloud(&lossy, [300.0, 300.0, 0.0], 5);
        let lost = out.chunks_exact(4).filter(|p| p[3] == 0.0).count() as f64 / 4000.0;
        assert!((lost - 0.3).abs() < 0.03, "{lost}");
    }

    #[test]
    fn row_seeds_change_with_any_value() {
        let a = row_seeds(&[1.0, 2.0, 3.0, 1.0, 2.0, 3.0, 1.0, 2.0, 3.5], 3, 0);
        assert_eq!(a[0], a[1]);
        assert_ne!(a[0], a[2]);
        assert_ne!(row_seeds(&[1.0, 2.0, 3.0], 3, 1)[0], a[0]);
        assert_eq!(row_seeds(&[0.0], 1, 0), row_seeds(&[-0.0], 1, 0));
    }

    #[test]
    fn bad_parameters_and_scenes_are_named() {
        let one = Sensor {
            n_points: 1,
            ..SENSOR
        };
        let bad_sensors = [
            (
                Sensor {
                    n_points: 0,
                    ..SENSOR
                },
                "n_points:",
            ),
            (
                Sensor {
                    dropout: 1.0,
                    ..one
                },
                "dropout:",
            ),
            (
                Sensor {
                    noise: f64::NAN,
                    ..one
                },
                "noise:",
            ),
        ];
        for (sensor, name) in bad_sensors {
            let mut out = vec![0.0; 4 * sensor.n_points];
            let err = sensor_clouds(&sensor, &[0.0; 3], &[0.0; 2], &[0], &mut out).unwrap_err();
            assert!(err.to_string().starts_with(name), "{err}");
        }
        let mut out = vec![0.0; 4];
        let err =
            sensor_clouds(&one, &[0.0, f64::NAN, 0.0], &[0.0; 2], &[0], &mut out).unwrap_err();
        assert_eq!(err.to_string(), "blocks: non-finite value at row 0");
        let err = sensor_clouds(&one, &[0.0; 2], &[0.0; 2], &[0], &mut out).unwrap_err();
        assert!(
            err.to_string().starts_with("blocks: expected 1 rows of 3"),
            "{err}"
        );
    }
}
