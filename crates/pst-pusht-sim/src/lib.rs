//! pst-pusht-sim: the paper's PushT (Chi et al.'s PushT, modified) on rapier2d, batched,
//! with a seeded scripted expert. Lengths in px, y growing downwards, angles in rad.
//!
//! - [`geometry`]: the world, the T and the PD constants;
//! - [`world`]: one world (quasi-static pushing, exact state setting);
//! - [`batch`]: [`PushTBatch`], N worlds stepped together into caller buffers;
//! - [`sampler`]: ID/OOD initial poses on the paper's tori;
//! - [`expert`]: the scripted pusher;
//! - [`sensor`]: a top-down depth sensor's point cloud of the T and the goal's outline.

pub mod batch;
pub mod error;
pub mod expert;
pub mod geometry;
pub mod rng;
pub mod sampler;
pub mod sensor;
pub mod world;

pub use batch::{ActionMode, PushTBatch, MAX_ENVS, OBS_DIM};
pub use error::SimError;
pub use expert::Expert;
pub use sampler::{fill_poses, sample_poses, Split};
pub use world::{PushTWorld, State};
