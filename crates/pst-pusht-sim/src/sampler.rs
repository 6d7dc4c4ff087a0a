//! Initial T poses: keypoint on a torus (annulus) around the target, θ uniform.

use crate::geometry::{distance_to_t, wrap_angle, AGENT_RADIUS, TARGET};
use crate::rng::SplitMix64;

/// In-distribution keypoint radii from the target, px (the paper's appendix).
pub const ID_RADII: (f64, f64) = (32.0, 180.0);
/// Out-of-distribution keypoint radii, px.
pub const OOD_RADII: (f64, f64) = (180.0, 534.0);
/// A sampled T keeps at least this gap to the agent's start disc (at the target), px.
pub const START_GAP: f64 = 5.0;

/// Which torus a start is drawn from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    Id,
    Ood,
}

impl Split {
    pub fn radii(self) -> (f64, f64) {
        match self {
            Split::Id => ID_RADII,
            Split::Ood => OOD_RADII,
        }
    }
}

/// `n` keypoint poses `(x, y, θ)`, px and rad, θ in (-π, π]: the keypoint uniform in area on
/// the split's annulus, θ uniform; a pose whose T comes closer than [`START_GAP`] to the agent's
/// start disc is drawn again. The same `(split, n, seed)` always gives the same poses.
pub fn sample_poses(split: Split, n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut poses = vec![[0.0; 3]; n];
    fill_poses(split, seed, &mut poses);
    poses
}

/// Writes `out.len()` poses of [`sample_poses`] into a buffer the caller owns (and so can
/// allocate fallibly): `out` holds exactly `sample_poses(split, out.len(), seed)`.
pub fn fill_poses(split: Split, seed: u64, out: &mut [[f64; 3]]) {
    let (r0, r1) = split.radii();
    let mut rng = SplitMix64::new(seed);
    let mut filled = 0;
    while filled < out.len() {
        let r = rng.range(r0 * r0, r1 * r1).sqrt();
        let phi = rng.range(0.0, 2.0 * std::f64::consts::PI);
        let theta = wrap_angle(rng.range(0.0, 2.0 * std::f64::consts::PI));
        let pose = [TARGET[0] + r * phi.cos(), TARGET[1] + r * phi.sin(), theta];
        if distance_to_t(TARGET, pose) >= AGENT_RADIUS + START_GAP {
            out[filled] = pose;
            filled += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_lie_on_their_torus_clear_of_the_agent() {
        for split in [Split::Id, Split::Ood] {
            let (r0, r1) = split.radii();
            for p in sample_poses(split, 500, 7) {
                let r = (p[0] - TARGET[0]).hypot(p[1] - TARGET[1]);
                assert!(r >= r0 && r <= r1, "{r}");
                assert!(p[2] > -std::f64::consts::PI && p[2] <= std::f64::consts::PI);
                assert!(distance_to_t(TARGET, p) >= AGENT_RADIUS + START_GAP);
            }
        }
    }

    #[test]
    fn same_seed_same_poses_other_seed_other_poses() {
        assert_eq!(
            sample_poses(Split::Id, 10, 3),
            sample_poses(Split::Id, 10, 3)
        );
        assert_ne!(
            sample_poses(Split::Id, 10, 3),
            sample_poses(Split::Id, 10, 4)
        );
    }

    #[test]
    fn fill_poses_writes_the_same_poses_as_sample_poses() {
        let mut out = [[0.0; 3]; 10];
        fill_poses(Split::Ood, 5, &mut out);
        assert_eq!(out.to_vec(), sample_poses(Split::Ood, 10, 5));
    }

    #[test]
    fn uniform_in_area() {
        // Half of the annulus' area lies inside sqrt((r0² + r1²) / 2); no OOD pose comes
        // near the agent, so none is drawn again.
        let poses = sample_poses(Split::Ood, 4000, 11);
        let (o0, o1) = OOD_RADII;
        let omid = ((o0 * o0 + o1 * o1) / 2.0).sqrt();
        let inner = poses
            .iter()
            .filter(|p| (p[0] - TARGET[0]).hypot(p[1] - TARGET[1]) < omid)
            .count();
        let frac = inner as f64 / poses.len() as f64;
        assert!((frac - 0.5).abs() < 0.03, "{frac}");
    }
}
