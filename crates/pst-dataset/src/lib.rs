//! pst datasets: MCAP files of structured world-frame episodes, read and written in Rust.
//!
//! The format (docs/DATASETS.md) is the one `pst.data.dataset` has always written: chunked,
//! zstd-compressed MCAP with profile `pst`; one JSON message per env step on `/pst/step`
//! (schema `pst.Step`), one per episode on `/pst/episode` (schema `pst.Episode`), JSON Schemas
//! generated from the dataset's [`Layout`], and a `pst.dataset` metadata record. Foxglove and
//! the `mcap` packages read these files without pst.
//!
//! Guarantees:
//! - **Exact.** Floats are written as the shortest decimal that parses back to the same
//!   float64 (`ryu`) and parsed with correct rounding (`serde_json`'s `float_roundtrip`), so
//!   every bit survives a round trip, `-0.0` and subnormals included.
//! - **Damage is detected.** [`read()`] checks the MCAP magic at both ends, the data section,
//!   summary and chunk CRCs, the profile, the channels' encodings and schemas, every message
//!   against the layout, and the episode/step bookkeeping; any failure is a [`ReadError`]
//!   saying what is wrong.
//! - **Checked before writing.** [`write()`] refuses inconsistent input with a [`WriteError`]
//!   before producing any byte.
//!
//! Reading decompresses and decodes chunks in parallel (rayon).

mod error;
mod layout;
mod read;
mod schema;
mod write;

pub use error::{ReadError, WriteError};
pub use layout::{Layout, Metadata, Pose};
pub use read::read;
pub use write::write;

/// The dataset format this crate writes and the newest it reads.
pub const FORMAT_VERSION: u32 = 1;
/// The MCAP header's profile.
pub const PROFILE: &str = "pst";
/// The metadata record holding [`Metadata`].
pub const METADATA_NAME: &str = "pst.dataset";
/// The channel of step messages.
pub const STEP_TOPIC: &str = "/pst/step";
/// The channel of episode messages.
pub const EPISODE_TOPIC: &str = "/pst/episode";
/// How poses are laid out, recorded for human readers.
pub const POSE_CONVENTION: &str =
    "SE(2): x, y, theta (rad); SE(3): x, y, z, qw, qx, qy, qz (Hamilton, scalar first)";

/// What is known of one episode besides its steps.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeInfo {
    /// Number of steps, at least 1.
    pub length: usize,
    /// `(D_init,)` the initial object pose the episode was reset to.
    pub init: Vec<f64>,
    /// Whether the task was solved by the end.
    pub success: bool,
    /// Free-form per-episode facts: a JSON object, as text (kept verbatim, so integers of any
    /// size and key order survive).
    pub meta: String,
}

/// The steps of all episodes, laid end to end (`N` = the sum of the episodes' lengths), each
/// field row-major: `ee (N, P)`, `entities (N, K, P)`, `targets (N, F, Q)`, `extras (N, E)`,
/// `actions (N, D_a)`, `rewards (N,)`, with `P`/`Q` the layout's pose/point sizes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Steps<V = Vec<f64>> {
    pub ee: V,
    pub entities: V,
    pub targets: V,
    pub extras: V,
    pub actions: V,
    pub rewards: V,
}

impl Steps {
    /// The same steps, borrowed (what [`write()`] takes).
    pub fn as_slices(&self) -> Steps<&[f64]> {
        Steps {
            ee: &self.ee,
            entities: &self.entities,
            targets: &self.targets,
            extras: &self.extras,
            actions: &self.actions,
            rewards: &self.rewards,
        }
    }
}

/// A dataset read back from a file: its metadata, its episodes in recorded order, their steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub metadata: Metadata,
    pub episodes: Vec<EpisodeInfo>,
    pub steps: Steps,
}
