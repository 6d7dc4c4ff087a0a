//! A scripted pusher for PushT: a pure function of the observation and of per-env
//! parameters drawn from a seed.
//!
//! With zero friction a face of the T can only be pushed along its normal, and the T then
//! moves its centre of mass (the keypoint) along that normal while turning by the torque of
//! the contact's lateral offset. Every step the expert, in the T's frame:
//! 1. picks the push direction `u` among the four faces whose normal line can pass near the
//!    centre of mass (bar top, stem end, the two stem sides under the bar) that best aligns
//!    with the direction from the keypoint to the target (keeping the face it is already
//!    behind while that one still aligns well, so it does not dither between faces);
//! 2. sets the contact's lateral offset `e = -K φ`, φ the signed angle from `u` to the
//!    desired direction, so that the torque turns `u` towards the target;
//! 3. if the disc is behind that face, pushes: commands a point `lead` ahead along `u`
//!    (shorter near the target) while sliding towards the offset `e`;
//!    otherwise goes to a point `standoff` behind the contact, straight when the way is clear
//!    of the T, else around it on a circle.
//!
//! Near the target (within a per-episode stop distance) it steps back from the T. Per env, the seed
//! draws the lead, gains, standoff, margins, stop distance and a noise level; the noise of a
//! step is a hash of the seed and the observation, so `act` stays a pure function.

use crate::batch::OBS_DIM;
use crate::geometry::{distance_to_t, rotate, wrap_angle, AGENT_RADIUS, KEYPOINT, TARGET, T_REACH};
use crate::rng::{mix, SplitMix64};

struct Face {
    /// Push direction, body frame.
    u: [f64; 2],
    /// Distance from the keypoint, against `u`, of the disc's centre in contact, px.
    lane: f64,
    /// Allowed lateral offsets of the contact along `w = rot90(u)`, px.
    e: (f64, f64),
}

const STEM_END: f64 = 120.0 - KEYPOINT[1];

const FACES: [Face; 4] = [
    Face {
        u: [0.0, 1.0],
        lane: KEYPOINT[1] + AGENT_RADIUS,
        e: (-50.0, 50.0),
    },
    Face {
        u: [0.0, -1.0],
        lane: STEM_END + AGENT_RADIUS,
        e: (-12.0, 12.0),
    },
    // Stem sides: the disc sits under the bar, whose underside is 10.7 px above the keypoint.
    Face {
        u: [1.0, 0.0],
        lane: 15.0 + AGENT_RADIUS,
        e: (9.0, 70.0),
    },
    Face {
        u: [-1.0, 0.0],
        lane: 15.0 + AGENT_RADIUS,
        e: (-70.0, -9.0),
    },
];

/// One episode's style, drawn from the seed.
#[derive(Clone, Debug)]
struct Params {
    lead_max: f64,
    lead_gain: f64,
    steer_gain: f64,
    standoff: f64,
    nav_margin: f64,
    lane_tolerance: f64,
    stop_distance: f64,
    keep_cos: f64,
    bias: f64,
    noise: f64,
    seed: u64,
}

impl Params {
    fn draw(seed: u64) -> Self {
        let mut r = SplitMix64::new(seed);
        Self {
            lead_max: r.range(18.0, 35.0),
            lead_gain: r.range(0.4, 0.8),
            steer_gain: r.range(40.0, 80.0),
            standoff: r.range(10.0, 22.0),
            nav_margin: r.range(10.0, 20.0),
            lane_tolerance: r.range(5.0, 8.0),
            stop_distance: r.range(4.0, 9.0),
            keep_cos: r.range(0.3, 0.6),
            bias: r.range(-2.0, 2.0),
            noise: r.range(0.0, 1.5),
            seed: r.next_u64(),
        }
    }
}

/// The scripted expert for `num_envs` envs; env `i`'s parameters come from `(seed, i)`.
pub struct Expert {
    params: Vec<Params>,
}

impl Expert {
    /// The expert of `num_envs` envs; an error if their parameters cannot be allocated.
    pub fn new(num_envs: usize, seed: u64) -> Result<Self, crate::SimError> {
        let mut params =
            crate::error::try_vec("num_envs", num_envs, "the expert's per-env parameters")?;
        params
            .extend((0..num_envs as u64).map(|i| Params::draw(mix(seed ^ mix(i.wrapping_add(1))))));
        Ok(Self { params })
    }

    pub fn num_envs(&self) -> usize {
        self.params.len()
    }

    /// Absolute commanded positions (px) for observations `obs` (`N` rows).
    pub fn act(
        &self,
        obs: &[[f64; OBS_DIM]],
        actions: &mut [[f64; 2]],
    ) -> Result<(), crate::SimError> {
        for (name, rows) in [("obs", obs.len()), ("actions", actions.len())] {
            if rows != self.params.len() {
                return Err(crate::SimError::Shape {
                    name,
                    expected: format!(
                        "({}, {})",
                        self.params.len(),
                        if name == "obs" { OBS_DIM } else { 2 }
                    ),
                    got: format!("({rows}, ..)"),
                });
            }
        }
        if let Some(i) = obs.iter().position(|o| !o.iter().all(|v| v.is_finite())) {
            return Err(crate::SimError::Value {
                name: "obs",
                reason: format!("row {i} is not finite"),
            });
        }
        for ((p, o), a) in self.params.iter().zip(obs).zip(actions.iter_mut()) {
            *a = act_one(p, o);
        }
        Ok(())
    }
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

fn act_one(p: &Params, o: &[f64; OBS_DIM]) -> [f64; 2] {
    let agent = [o[0], o[1]];
    let (key, theta) = ([o[2], o[3]], o[4]);
    let to_target = [TARGET[0] - key[0], TARGET[1] - key[1]];
    let dist = norm(to_target);
    if dist < p.stop_distance {
        // Done: step back from the T, so that nothing touches it any more.
        let away = [agent[0] - key[0], agent[1] - key[1]];
        let scale = (T_REACH + AGENT_RADIUS + p.standoff) / norm(away).max(1e-9);
        return [key[0] + away[0] * scale, key[1] + away[1] * scale];
    }
    let desired = rotate([to_target[0] / dist, to_target[1] / dist], -theta);
    let body = rotate([agent[0] - key[0], agent[1] - key[1]], -theta);

    let lateral = |f: &Face| dot(body, [-f.u[1], f.u[0]]);
    let behind = |f: &Face| {
        let s = dot(body, f.u) + f.lane;
        let l = lateral(f);
        s >= -p.standoff - 10.0
            && s <= 2.0
            && l >= f.e.0 - p.lane_tolerance
            && l <= f.e.1 + p.lane_tolerance
    };
    let face = best(
        FACES
            .iter()
            .filter(|f| behind(f) && dot(f.u, desired) > p.keep_cos),
        desired,
    )
    .or_else(|| best(FACES.iter(), desired))
    .expect("four faces");

    let w = [-face.u[1], face.u[0]];
    let phi = cross(face.u, desired).atan2(dot(face.u, desired));
    let e = (-p.steer_gain * phi + p.bias).clamp(face.e.0, face.e.1);

    let command = if behind(face) {
        let lead = (p.lead_gain * dist).clamp(4.0, p.lead_max);
        let slide = e - lateral(face);
        [
            body[0] + face.u[0] * lead + w[0] * slide,
            body[1] + face.u[1] * lead + w[1] * slide,
        ]
    } else {
        let back = face.lane + p.standoff;
        let goal = [-face.u[0] * back + w[0] * e, -face.u[1] * back + w[1] * e];
        navigate(p, body, goal)
    };
    let world = rotate(command, theta);
    let h = mix(p.seed ^ o.iter().fold(0u64, |acc, v| mix(acc ^ v.to_bits())));
    let jitter = |bits: u64| p.noise * ((bits >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0);
    [
        key[0] + world[0] + jitter(h),
        key[1] + world[1] + jitter(mix(h)),
    ]
}

fn best<'a>(faces: impl Iterator<Item = &'a Face>, desired: [f64; 2]) -> Option<&'a Face> {
    faces.max_by(|a, b| dot(a.u, desired).total_cmp(&dot(b.u, desired)))
}

/// Where to command, in the T's frame (keypoint at the origin), to bring the disc from
/// `from` to `goal` without touching the T.
fn navigate(p: &Params, from: [f64; 2], goal: [f64; 2]) -> [f64; 2] {
    let clearance = AGENT_RADIUS + 3.0;
    let steps = (norm([goal[0] - from[0], goal[1] - from[1]]) / 4.0)
        .ceil()
        .max(1.0) as usize;
    let clear = (0..=steps).all(|i| {
        let t = i as f64 / steps as f64;
        let q = [
            from[0] + t * (goal[0] - from[0]),
            from[1] + t * (goal[1] - from[1]),
        ];
        distance_to_t([q[0], q[1]], [0.0, 0.0, 0.0]) > clearance
    });
    if clear {
        return goal;
    }
    let radius = T_REACH + AGENT_RADIUS + p.nav_margin;
    let r = norm(from);
    let alpha = from[1].atan2(from[0]);
    if r < radius - 10.0 {
        let out = radius + 10.0;
        return [out * alpha.cos(), out * alpha.sin()];
    }
    let turn = wrap_angle(goal[1].atan2(goal[0]) - alpha).clamp(-0.6, 0.6);
    let next = alpha + turn;
    [(radius + 5.0) * next.cos(), (radius + 5.0) * next.sin()]
}
