//! One PushT world: the state of record in f64 and a rapier2d world that resolves contacts.
//!
//! Each physics step (substep, 10 ms) first applies the PD law to the agent's velocity and
//! zeroes the T's velocity (quasi-static pushing: the T keeps no momentum between substeps,
//! as pymunk's `damping = 0` gives in Chi et al.'s env). Then, if the disc swept by the agent
//! over the substep is provably clear of the T and of the walls (by more than rapier's
//! contact prediction distance), no contact can arise, the T stays put and the agent moves
//! by `v dt`; otherwise the substep is a full rapier step (f32), with CCD on the agent.

use rapier2d::math::{Pose, Vector};
use rapier2d::parry::query;
use rapier2d::parry::shape::{Capsule, Cuboid};
use rapier2d::prelude::*;

use crate::geometry::{
    keypoint_from_origin, origin_from_keypoint, rotate, wrap_angle, AGENT_RADIUS, DT, KP, KV,
    SUBSTEPS, T_AREA, T_BOXES, T_MASS, T_OUTLINE, T_REACH, WORLD_SIZE,
};

/// Mass of the agent disc. Heavier than the T (mass 1) so that it pushes the T much as Chi et
/// al.'s kinematic agent does (the T takes ~90% of the agent's normal velocity in a substep),
/// yet finite, so that a T pinned against a wall stops the agent.
pub const AGENT_MASS: f64 = 10.0;
/// Solver iterations added while the T is near a wall: the chain agent–T–wall with a mass
/// ratio of 10 needs them to converge (4 leave the agent sinking into a pinned T).
const PINNED_EXTRA_ITERATIONS: usize = 60;
/// Thickness of the walls outside the world square, px.
const WALL_THICKNESS: f32 = 200.0;
/// Rapier length unit: our lengths are px, objects are ~100 px.
const LENGTH_UNIT: f32 = 100.0;
/// Natural frequency of the soft contacts, Hz.
const CONTACT_HZ: f32 = 120.0;
/// Clearance beyond which a substep cannot create a contact, px: above rapier's prediction
/// distance (0.02 length units = 2 px) plus f32 rounding of positions near 1500 px.
const CLEARANCE: f64 = 4.0;

/// The state of one env, px and rad: agent position and velocity, T keypoint pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    pub agent: [f64; 2],
    pub agent_velocity: [f64; 2],
    /// Keypoint x, keypoint y, θ in (-π, π].
    pub block: [f64; 3],
}

impl State {
    /// The agent at rest at `agent`, the T at keypoint pose `block`.
    pub fn at_rest(agent: [f64; 2], block: [f64; 3]) -> Self {
        Self {
            agent,
            agent_velocity: [0.0; 2],
            block: [block[0], block[1], wrap_angle(block[2])],
        }
    }
}

struct Contacts {
    world: PhysicsWorld,
    agent: RigidBodyHandle,
    block: RigidBodyHandle,
}

impl Contacts {
    fn new(state: &State) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        let ip = &mut world.integration_parameters;
        ip.dt = DT as f32;
        ip.length_unit = LENGTH_UNIT;
        // The T is at rest at the start of every substep: impulses of the last substep are
        // no guess for this one, and without warm starting a substep depends only on the state.
        ip.warmstart_coefficient = 0.0;
        ip.contact_recycling = false;
        // Stiffer contacts than rapier's default (30 Hz, 60 Hz against fixed bodies): under the
        // full PD force a pinned T would otherwise let the disc sink ~3 px into it.
        ip.contact_softness.natural_frequency = CONTACT_HZ;
        ip.static_contact_softness.natural_frequency = 2.0 * CONTACT_HZ;

        let size = WORLD_SIZE as f32;
        let half = size / 2.0;
        let t = WALL_THICKNESS / 2.0;
        let walls = world.bodies.insert(RigidBodyBuilder::fixed());
        for (x, y, hx, hy) in [
            (half, -t, half + WALL_THICKNESS, t),
            (half, size + t, half + WALL_THICKNESS, t),
            (-t, half, t, half + WALL_THICKNESS),
            (size + t, half, t, half + WALL_THICKNESS),
        ] {
            let wall = ColliderBuilder::cuboid(hx, hy)
                .translation(Vector::new(x, y))
                .friction(0.0)
                .restitution(0.0);
            world
                .colliders
                .insert_with_parent(wall, walls, &mut world.bodies);
        }

        let block = world.bodies.insert(
            RigidBodyBuilder::dynamic()
                .can_sleep(false)
                .linear_damping(0.0)
                .angular_damping(0.0),
        );
        let density = (T_MASS / T_AREA) as f32;
        for (c, h) in T_BOXES {
            let part = ColliderBuilder::cuboid(h[0] as f32, h[1] as f32)
                .translation(Vector::new(c[0] as f32, c[1] as f32))
                .density(density)
                .friction(0.0)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .restitution(0.0);
            world
                .colliders
                .insert_with_parent(part, block, &mut world.bodies);
        }

        let r = AGENT_RADIUS as f32;
        let agent = world.bodies.insert(
            RigidBodyBuilder::dynamic()
                .can_sleep(false)
                .lock_rotations()
                .ccd_enabled(true)
                .linear_damping(0.0),
        );
        let disc_area = std::f32::consts::PI * r * r;
        let disc = ColliderBuilder::ball(r)
            .density(AGENT_MASS as f32 / disc_area)
            .friction(0.0)
            .friction_combine_rule(CoefficientCombineRule::Min)
            .restitution(0.0);
        world
            .colliders
            .insert_with_parent(disc, agent, &mut world.bodies);

        let mut contacts = Self {
            world,
            agent,
            block,
        };
        contacts.load(state);
        contacts
    }

    fn load(&mut self, state: &State) {
        let o = origin_from_keypoint([state.block[0], state.block[1]], state.block[2]);
        let block = &mut self.world.bodies[self.block];
        block.set_position(
            Pose::new(Vector::new(o[0] as f32, o[1] as f32), state.block[2] as f32),
            true,
        );
        block.set_linvel(Vector::ZERO, true);
        block.set_angvel(0.0, true);
        let near_wall = T_OUTLINE.iter().any(|v| {
            let p = rotate(*v, state.block[2]);
            [o[0] + p[0], o[1] + p[1]]
                .iter()
                .any(|c| !(CLEARANCE..=WORLD_SIZE - CLEARANCE).contains(c))
        });
        block.set_additional_solver_iterations(if near_wall {
            PINNED_EXTRA_ITERATIONS
        } else {
            0
        });
        let agent = &mut self.world.bodies[self.agent];
        agent.set_translation(
            Vector::new(state.agent[0] as f32, state.agent[1] as f32),
            true,
        );
        agent.set_linvel(
            Vector::new(
                state.agent_velocity[0] as f32,
                state.agent_velocity[1] as f32,
            ),
            true,
        );
    }

    fn step(&mut self, state: &mut State) {
        self.load(state);
        self.world.step();
        let agent = &self.world.bodies[self.agent];
        let (p, v) = (agent.translation(), agent.linvel());
        state.agent = [p.x as f64, p.y as f64];
        state.agent_velocity = [v.x as f64, v.y as f64];
        let block = &self.world.bodies[self.block];
        let (o, theta) = (block.translation(), block.rotation().angle() as f64);
        let k = keypoint_from_origin([o.x as f64, o.y as f64], theta);
        state.block = [k[0], k[1], wrap_angle(theta)];
    }
}

/// One PushT world.
pub struct PushTWorld {
    state: State,
    contacts: Contacts,
    rapier_substeps: u64,
}

impl PushTWorld {
    /// A world in `state` (the T's angle is wrapped to (-π, π]).
    pub fn new(state: State) -> Self {
        let state = State {
            block: [state.block[0], state.block[1], wrap_angle(state.block[2])],
            ..state
        };
        Self {
            contacts: Contacts::new(&state),
            state,
            rapier_substeps: 0,
        }
    }

    /// Puts the world exactly in `state`; what happens next depends on `state` alone.
    pub fn set_state(&mut self, state: State) {
        *self = Self::new(state);
    }

    pub fn state(&self) -> &State {
        &self.state
    }

    /// Substeps so far that needed a full rapier step (for profiling; resets with the state).
    pub fn rapier_substeps(&self) -> u64 {
        self.rapier_substeps
    }

    /// One env step (10 substeps) towards the commanded position `target` (px, already
    /// clamped to where the disc fits inside the walls).
    pub fn step(&mut self, target: [f64; 2]) {
        for _ in 0..SUBSTEPS {
            let s = &mut self.state;
            for ((v, x), a) in s.agent_velocity.iter_mut().zip(s.agent).zip(target) {
                *v += (KP * (a - x) - KV * *v) * DT;
            }
            let next = [
                s.agent[0] + s.agent_velocity[0] * DT,
                s.agent[1] + s.agent_velocity[1] * DT,
            ];
            if swept_disc_is_clear(s.agent, next, &s.block) {
                s.agent = next;
            } else {
                self.contacts.step(s);
                self.rapier_substeps += 1;
            }
        }
    }
}

/// Whether the agent disc moving from `from` to `to` stays farther than [`CLEARANCE`] from
/// the walls and from the T at keypoint pose `block`.
fn swept_disc_is_clear(from: [f64; 2], to: [f64; 2], block: &[f64; 3]) -> bool {
    let lo = AGENT_RADIUS + CLEARANCE;
    let hi = WORLD_SIZE - lo;
    // The box is convex: the segment is inside when both ends are.
    if [from, to]
        .iter()
        .any(|p| p.iter().any(|&c| !(lo..=hi).contains(&c)))
    {
        return false;
    }
    let reach = T_REACH + AGENT_RADIUS + CLEARANCE;
    if segment_point_distance(from, to, [block[0], block[1]]) > reach {
        return true;
    }
    let origin = origin_from_keypoint([block[0], block[1]], block[2]);
    let capsule = Capsule::new(
        Vector::new(from[0] as f32, from[1] as f32),
        Vector::new(to[0] as f32, to[1] as f32),
        AGENT_RADIUS as f32,
    );
    T_BOXES.iter().all(|(c, h)| {
        let centre = rotate(*c, block[2]);
        let pose = Pose::new(
            Vector::new(
                (origin[0] + centre[0]) as f32,
                (origin[1] + centre[1]) as f32,
            ),
            block[2] as f32,
        );
        let cuboid = Cuboid::new(Vector::new(h[0] as f32, h[1] as f32));
        let d =
            query::distance(&Pose::IDENTITY, &capsule, &pose, &cuboid).map_or(0.0, |d| d.distance);
        f64::from(d) > CLEARANCE
    })
}

fn segment_point_distance(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 {
        ((ap[0] * ab[0] + ap[1] * ab[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    (d[0] * d[0] + d[1] * d[1]).sqrt()
}
