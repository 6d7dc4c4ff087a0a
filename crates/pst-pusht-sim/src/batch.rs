//! `PushTBatch`: N independent worlds stepped together (rayon over envs), writing into
//! caller-provided buffers. One world per env, so a batch gives bit-identical trajectories to
//! the same envs stepped alone, with any number of threads.

use rayon::prelude::*;

use crate::error::{try_vec, SimError};
use crate::geometry::{
    distance_to_t, rotate, AGENT_RADIUS, KEYPOINT, TARGET, T_OUTLINE, WORLD_SIZE,
};
use crate::world::{PushTWorld, State};

/// Length of an observation: agent x, agent y, keypoint x, keypoint y, θ.
pub const OBS_DIM: usize = 5;

/// How an action commands the agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActionMode {
    /// The commanded position, px (Chi et al.).
    Absolute,
    /// An offset from the agent's current position, px.
    Delta,
}

/// The most envs one batch holds. Each env is a rapier world of its own (about 28 kB on the
/// heap), so 65,536 envs already take ~2 GB, while the largest batch pst itself makes (the
/// evaluation set, 500 starts) is far smaller: a larger count is a mistake, refused early.
pub const MAX_ENVS: usize = 1 << 16;

/// A bound on the heap one env's rapier world takes, bytes (measured: 28 kB after the first
/// step, 20,000 envs). `PushTBatch::new` reserves this much per env, and frees it, before
/// building any world: rapier's own allocations abort the process when memory runs out, while
/// a failed reservation is an error the caller sees.
pub const WORLD_HEAP_BYTES: usize = 64 * 1024;

/// The lowest and highest commanded coordinate: the disc fits between the walls, px.
pub const COMMAND_RANGE: (f64, f64) = (AGENT_RADIUS, WORLD_SIZE - AGENT_RADIUS);

/// N PushT envs.
pub struct PushTBatch {
    worlds: Vec<PushTWorld>,
    initial_distance: Vec<f64>,
    mode: ActionMode,
    exec: Exec,
}

/// One env's world and action with its observation and reward slots.
type EnvSlot<'a> = (
    (&'a mut PushTWorld, &'a [f64; 2]),
    (&'a mut [f64; OBS_DIM], &'a mut f64),
);

enum Exec {
    Serial,
    Global,
    Pool(rayon::ThreadPool),
}

impl PushTBatch {
    /// `num_envs` envs, each with the agent at the target and the T at the first ID pose
    /// until reset. `num_threads`: 1 steps in the calling thread; `None` uses rayon's global
    /// pool; `Some(n)` a pool of its own of `n` threads.
    pub fn new(
        num_envs: usize,
        mode: ActionMode,
        num_threads: Option<usize>,
    ) -> Result<Self, SimError> {
        if num_envs == 0 || num_envs > MAX_ENVS {
            return Err(SimError::Value {
                name: "num_envs",
                reason: format!("must be in [1, {MAX_ENVS}], got {num_envs}"),
            });
        }
        let exec = match num_threads {
            Some(0) => {
                return Err(SimError::Value {
                    name: "num_threads",
                    reason: "must be at least 1".into(),
                })
            }
            Some(1) => Exec::Serial,
            None => Exec::Global,
            Some(n) => Exec::Pool(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .map_err(|e| SimError::Value {
                        name: "num_threads",
                        reason: e.to_string(),
                    })?,
            ),
        };
        let start = crate::sampler::sample_poses(crate::sampler::Split::Id, 1, 0)[0];
        let state = State::at_rest(TARGET, start);
        // Reserved and released again: proof that the worlds' heap fits (see WORLD_HEAP_BYTES).
        drop(try_vec::<u8>(
            "num_envs",
            num_envs * WORLD_HEAP_BYTES,
            &format!("{num_envs} physics worlds"),
        )?);
        let mut worlds = try_vec("num_envs", num_envs, "the envs")?;
        worlds.extend((0..num_envs).map(|_| PushTWorld::new(state)));
        let mut initial_distance = try_vec("num_envs", num_envs, "the envs")?;
        initial_distance.resize(num_envs, keypoint_distance(&start));
        Ok(Self {
            worlds,
            initial_distance,
            mode,
            exec,
        })
    }

    pub fn num_envs(&self) -> usize {
        self.worlds.len()
    }

    pub fn action_mode(&self) -> ActionMode {
        self.mode
    }

    /// Resets env `indices[i]` to the agent at rest at the target and the T at keypoint pose
    /// `poses[i]` (px, rad). Checks everything before changing anything.
    pub fn reset(&mut self, indices: &[usize], poses: &[[f64; 3]]) -> Result<(), SimError> {
        if indices.len() != poses.len() {
            return Err(SimError::Shape {
                name: "poses",
                expected: format!("({}, 3) for {} indices", indices.len(), indices.len()),
                got: format!("({}, 3)", poses.len()),
            });
        }
        for &i in indices {
            if i >= self.worlds.len() {
                return Err(SimError::Value {
                    name: "indices",
                    reason: format!("index {i} out of range for {} envs", self.worlds.len()),
                });
            }
        }
        for pose in poses {
            check_pose(pose)?;
        }
        for (&i, pose) in indices.iter().zip(poses) {
            self.worlds[i].set_state(State::at_rest(TARGET, *pose));
            self.initial_distance[i] = keypoint_distance(pose);
        }
        Ok(())
    }

    /// Writes every env's observation into `obs` (`N` rows).
    pub fn observe(&self, obs: &mut [[f64; OBS_DIM]]) -> Result<(), SimError> {
        self.check_rows("obs", obs.len(), OBS_DIM)?;
        for (w, o) in self.worlds.iter().zip(obs.iter_mut()) {
            *o = observation(w.state());
        }
        Ok(())
    }

    /// Keypoint distance to the target at the last reset of each env, px.
    pub fn initial_distance(&self) -> &[f64] {
        &self.initial_distance
    }

    /// The state of env `i`.
    pub fn state(&self, i: usize) -> &State {
        self.worlds[i].state()
    }

    /// Steps every env by one env step with `actions` (`N` rows, px; clamped to
    /// [`COMMAND_RANGE`] after adding the agent's position in `Delta` mode), then writes the
    /// observations and rewards (minus the keypoint's distance to the target, px).
    pub fn step(
        &mut self,
        actions: &[[f64; 2]],
        obs: &mut [[f64; OBS_DIM]],
        reward: &mut [f64],
    ) -> Result<(), SimError> {
        self.check_rows("actions", actions.len(), 2)?;
        self.check_rows("obs", obs.len(), OBS_DIM)?;
        self.check_rows("reward", reward.len(), 1)?;
        if let Some(i) = actions
            .iter()
            .position(|a| !a.iter().all(|v| v.is_finite()))
        {
            return Err(SimError::Value {
                name: "actions",
                reason: format!("row {i} is not finite: {:?}", actions[i]),
            });
        }
        let mode = self.mode;
        let work = |((w, a), (o, r)): EnvSlot<'_>| {
            let agent = w.state().agent;
            let command = match mode {
                ActionMode::Absolute => *a,
                ActionMode::Delta => [agent[0] + a[0], agent[1] + a[1]],
            };
            let (lo, hi) = COMMAND_RANGE;
            w.step([command[0].clamp(lo, hi), command[1].clamp(lo, hi)]);
            *o = observation(w.state());
            *r = -keypoint_distance(&w.state().block);
        };
        let worlds = &mut self.worlds;
        let parallel =
            |worlds: &mut Vec<PushTWorld>, obs: &mut [[f64; OBS_DIM]], reward: &mut [f64]| {
                worlds
                    .par_iter_mut()
                    .zip(actions.par_iter())
                    .zip(obs.par_iter_mut().zip(reward.par_iter_mut()))
                    .for_each(work)
            };
        match &self.exec {
            Exec::Serial => worlds
                .iter_mut()
                .zip(actions)
                .zip(obs.iter_mut().zip(reward.iter_mut()))
                .for_each(work),
            Exec::Global => parallel(worlds, obs, reward),
            Exec::Pool(pool) => pool.install(|| parallel(worlds, obs, reward)),
        }
        Ok(())
    }

    fn check_rows(&self, name: &'static str, rows: usize, cols: usize) -> Result<(), SimError> {
        if rows != self.worlds.len() {
            let shape = |n: usize| {
                if cols == 1 {
                    format!("({n},)")
                } else {
                    format!("({n}, {cols})")
                }
            };
            return Err(SimError::Shape {
                name,
                expected: shape(self.worlds.len()),
                got: shape(rows),
            });
        }
        Ok(())
    }
}

/// `[agent_x, agent_y, keypoint_x, keypoint_y, θ]`.
pub fn observation(s: &State) -> [f64; OBS_DIM] {
    [s.agent[0], s.agent[1], s.block[0], s.block[1], s.block[2]]
}

/// Distance of a keypoint pose's position from the target, px.
pub fn keypoint_distance(pose: &[f64; 3]) -> f64 {
    (pose[0] - TARGET[0]).hypot(pose[1] - TARGET[1])
}

/// A reset pose must be finite, hold the whole T inside the walls and clear the agent's
/// start disc.
pub fn check_pose(pose: &[f64; 3]) -> Result<(), SimError> {
    if !pose.iter().all(|v| v.is_finite()) {
        return Err(SimError::Value {
            name: "block_pose",
            reason: format!("not finite: {pose:?}"),
        });
    }
    let inside = T_OUTLINE.iter().all(|v| {
        let p = rotate([v[0] - KEYPOINT[0], v[1] - KEYPOINT[1]], pose[2]);
        [pose[0] + p[0], pose[1] + p[1]]
            .iter()
            .all(|&c| (0.0..=WORLD_SIZE).contains(&c))
    });
    if !inside {
        return Err(SimError::Value {
            name: "block_pose",
            reason: format!("{pose:?} puts part of the T outside the walls [0, {WORLD_SIZE}]²"),
        });
    }
    if distance_to_t(TARGET, *pose) < AGENT_RADIUS {
        return Err(SimError::Value {
            name: "block_pose",
            reason: format!("{pose:?} overlaps the agent's start disc at the target {TARGET:?}"),
        });
    }
    Ok(())
}
