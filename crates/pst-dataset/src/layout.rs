//! What each number of a dataset means ([`Layout`]) and the `pst.dataset` metadata record.

use std::collections::BTreeMap;

use serde_json::value::RawValue;

use crate::error::{ReadError, WriteError};
use crate::{FORMAT_VERSION, POSE_CONVENTION};

/// The pose group of every pose in a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pose {
    /// Poses `x, y, theta` (rad), target points `x, y`.
    SE2,
    /// Poses `x, y, z, qw, qx, qy, qz` (Hamilton, scalar first), target points `x, y, z`.
    SE3,
}

impl Pose {
    /// `"SE2"` or `"SE3"`, as recorded.
    pub fn name(self) -> &'static str {
        match self {
            Pose::SE2 => "SE2",
            Pose::SE3 => "SE3",
        }
    }

    /// The pose group named `name`, if it is one.
    pub fn from_name(name: &str) -> Option<Pose> {
        match name {
            "SE2" => Some(Pose::SE2),
            "SE3" => Some(Pose::SE3),
            _ => None,
        }
    }

    /// The names of a pose's numbers (the schemas' titles).
    pub fn fields(self) -> &'static [&'static str] {
        match self {
            Pose::SE2 => &["x", "y", "theta"],
            Pose::SE3 => &["x", "y", "z", "qw", "qx", "qy", "qz"],
        }
    }

    /// The names of a target point's numbers.
    pub fn point_fields(self) -> &'static [&'static str] {
        match self {
            Pose::SE2 => &["x", "y"],
            Pose::SE3 => &["x", "y", "z"],
        }
    }

    /// Numbers per pose, `P`: 3 or 7.
    pub fn dim(self) -> usize {
        self.fields().len()
    }

    /// Numbers per target point, `Q`: 2 or 3.
    pub fn point_dim(self) -> usize {
        self.point_fields().len()
    }
}

/// What each number of a dataset's episodes means (`pst.data.dataset.Layout`).
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub pose: Pose,
    /// Names of the entities along `K`.
    pub entities: Vec<String>,
    /// Names of the target points along `F`.
    pub targets: Vec<String>,
    /// Names of the extra scalars along `E`; may be empty.
    pub extras: Vec<String>,
    /// Names of the action's `D_a` numbers; at least one.
    pub actions: Vec<String>,
    /// Names of an episode's `init` numbers.
    pub init: Vec<String>,
    /// Seconds between two steps (the control period).
    pub dt: f64,
}

impl Layout {
    /// The name groups, with the field name that error messages and the record use.
    pub(crate) fn groups(&self) -> [(&'static str, &'static str, &[String]); 5] {
        [
            ("entities", "entity", &self.entities),
            ("targets", "target", &self.targets),
            ("extras", "extra", &self.extras),
            ("actions", "action", &self.actions),
            ("init", "init", &self.init),
        ]
    }

    /// Refuses what `pst.data.dataset.Layout` refuses: empty or repeated names, no action
    /// name, a `dt` that is not a positive number of seconds.
    pub fn check(&self) -> Result<(), String> {
        for (field, _, names) in self.groups() {
            if names.iter().any(String::is_empty) {
                return Err(format!(
                    "layout.{field}: expected non-empty names, got {names:?}"
                ));
            }
            if (1..names.len()).any(|i| names[..i].contains(&names[i])) {
                return Err(format!(
                    "layout.{field}: names must be unique, got {names:?}"
                ));
            }
        }
        if self.actions.is_empty() {
            return Err("layout.actions: expected at least one action name".into());
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(format!(
                "layout.dt: expected a positive number of seconds, got {}",
                self.dt
            ));
        }
        Ok(())
    }

    /// Numbers per step in each of [`crate::Steps`]' fields: ee, entities, targets, extras,
    /// actions, rewards.
    pub fn step_widths(&self) -> [usize; 6] {
        let (p, q) = (self.pose.dim(), self.pose.point_dim());
        [
            p,
            self.entities.len() * p,
            self.targets.len() * q,
            self.extras.len(),
            self.actions.len(),
            1,
        ]
    }
}

/// The `pst.dataset` metadata record (`pst.data.dataset.DatasetMetadata`).
#[derive(Debug, Clone, PartialEq)]
pub struct Metadata {
    /// The task (`--env`) name the episodes come from.
    pub task: String,
    /// The task's parameters: a JSON object, as text (kept verbatim).
    pub params: String,
    /// The seed the episodes were collected with; `None` for human demonstrations.
    pub seed: Option<i64>,
    /// Who produced the actions, e.g. `scripted expert` or `teleop`.
    pub source: String,
    /// The pst version that wrote the file.
    pub pst_version: String,
    /// The dataset format's version; the writer writes only [`FORMAT_VERSION`].
    pub format_version: u32,
    pub layout: Layout,
}

/// Whether `text` is one JSON object.
pub(crate) fn is_json_object(text: &str) -> bool {
    serde_json::from_str::<&RawValue>(text).is_ok() && text.trim_start().starts_with('{')
}

fn names_json(names: &[String]) -> String {
    serde_json::to_string(names).expect("a list of strings serialises")
}

impl Metadata {
    /// The record's string map, for a file of `n_episodes` episodes.
    pub(crate) fn to_record(
        &self,
        n_episodes: usize,
    ) -> Result<BTreeMap<String, String>, WriteError> {
        self.layout.check().map_err(WriteError)?;
        if self.format_version != FORMAT_VERSION {
            return Err(WriteError(format!(
                "format_version: this pst writes version {FORMAT_VERSION}, got {}",
                self.format_version
            )));
        }
        if !is_json_object(&self.params) {
            return Err(WriteError(format!(
                "params: expected a JSON object, got {:?}",
                self.params
            )));
        }
        let seed = self.seed.map_or("null".to_string(), |s| s.to_string());
        let mut record = BTreeMap::from([
            (
                "format_version".to_string(),
                self.format_version.to_string(),
            ),
            ("task".to_string(), self.task.clone()),
            ("params".to_string(), self.params.clone()),
            ("seed".to_string(), seed),
            ("source".to_string(), self.source.clone()),
            ("pst_version".to_string(), self.pst_version.clone()),
            ("n_episodes".to_string(), n_episodes.to_string()),
            ("pose".to_string(), self.layout.pose.name().to_string()),
            ("pose_convention".to_string(), POSE_CONVENTION.to_string()),
            (
                "dt".to_string(),
                ryu::Buffer::new().format_finite(self.layout.dt).to_string(),
            ),
        ]);
        for (_, key, names) in self.layout.groups() {
            record.insert(format!("{key}_names"), names_json(names));
        }
        Ok(record)
    }

    /// The metadata in `record`, and the number of episodes it announces.
    pub(crate) fn from_record(
        record: &BTreeMap<String, String>,
    ) -> Result<(Metadata, usize), ReadError> {
        let get = |key: &str| {
            record.get(key).ok_or_else(|| {
                ReadError::Content(format!("metadata record 'pst.dataset' has no key {key:?}"))
            })
        };
        let bad = |key: &str, expected: &str| {
            ReadError::Content(format!(
                "metadata record 'pst.dataset': {key} is not {expected}: {:?}",
                record[key]
            ))
        };
        let format_version: u32 = get("format_version")?
            .parse()
            .map_err(|_| bad("format_version", "an integer"))?;
        if format_version > FORMAT_VERSION {
            return Err(ReadError::Newer(format_version));
        }
        let names = |key: &str| -> Result<Vec<String>, ReadError> {
            let key = format!("{key}_names");
            serde_json::from_str(get(&key)?).map_err(|_| bad(&key, "a JSON list of names"))
        };
        let layout = Layout {
            pose: Pose::from_name(get("pose")?).ok_or_else(|| bad("pose", "SE2 or SE3"))?,
            entities: names("entity")?,
            targets: names("target")?,
            extras: names("extra")?,
            actions: names("action")?,
            init: names("init")?,
            dt: get("dt")?.parse().map_err(|_| bad("dt", "a number"))?,
        };
        layout
            .check()
            .map_err(|e| ReadError::Content(format!("metadata record 'pst.dataset': {e}")))?;
        let params = get("params")?;
        if !is_json_object(params) {
            return Err(bad("params", "a JSON object"));
        }
        let seed = match get("seed")?.trim() {
            "null" => None,
            text => Some(
                text.parse()
                    .map_err(|_| bad("seed", "a JSON integer or null"))?,
            ),
        };
        let n_episodes = get("n_episodes")?
            .parse()
            .map_err(|_| bad("n_episodes", "an integer"))?;
        let metadata = Metadata {
            task: get("task")?.clone(),
            params: params.clone(),
            seed,
            source: get("source")?.clone(),
            pst_version: get("pst_version")?.clone(),
            format_version,
            layout,
        };
        Ok((metadata, n_episodes))
    }
}
