//! Writing a dataset to MCAP bytes: checked input, shortest exact decimals, zstd chunks with
//! CRCs of the chunks, the data section and the summary.

use std::collections::BTreeMap;
use std::io::Cursor;

use mcap::records::{MessageHeader, Metadata as McapMetadata};
use mcap::{Compression, WriteOptions, Writer};

use crate::error::WriteError;
use crate::layout::is_json_object;
use crate::{
    schema, EpisodeInfo, Layout, Metadata, Steps, EPISODE_TOPIC, METADATA_NAME, PROFILE, STEP_TOPIC,
};

const STEP_FIELDS: [&str; 6] = ["ee", "entities", "targets", "extras", "actions", "rewards"];

/// The MCAP file of `episodes`, whose steps are `steps` laid end to end, described by
/// `metadata`. Everything is checked first: shapes against the layout, finiteness, `meta` and
/// `params` being JSON objects.
pub fn write(
    metadata: &Metadata,
    episodes: &[EpisodeInfo],
    steps: &Steps<&[f64]>,
) -> Result<Vec<u8>, WriteError> {
    let record = metadata.to_record(episodes.len())?;
    let layout = &metadata.layout;
    let n_steps = check(layout, episodes, steps)?;
    let fail = |e: mcap::McapError| WriteError(format!("MCAP writer: {e}"));

    let options = WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .profile(PROFILE)
        .library(format!("pst {}", metadata.pst_version));
    // About 60 bytes per step once compressed; a guess that saves most reallocations.
    let buffer = Cursor::new(Vec::with_capacity(4096 + n_steps * 64));
    let mut writer = Writer::with_options(buffer, options).map_err(fail)?;
    let none = BTreeMap::new();
    let step_schema = writer
        .add_schema("pst.Step", "jsonschema", &schema::step(layout))
        .map_err(fail)?;
    let step_channel = writer
        .add_channel(step_schema, STEP_TOPIC, "json", &none)
        .map_err(fail)?;
    let episode_schema = writer
        .add_schema("pst.Episode", "jsonschema", &schema::episode(layout))
        .map_err(fail)?;
    let episode_channel = writer
        .add_channel(episode_schema, EPISODE_TOPIC, "json", &none)
        .map_err(fail)?;

    let message = StepMessage::new(layout);
    let widths = layout.step_widths();
    let fields = [
        steps.ee,
        steps.entities,
        steps.targets,
        steps.extras,
        steps.actions,
        steps.rewards,
    ];
    // Log time of the k-th step of the file: k · dt on one clock, rounded as Python's round().
    let dt_ns = layout.dt * 1e9;
    let time = |tick: usize| (tick as f64 * dt_ns).round_ties_even() as u64;
    let sequence = |n: usize| {
        u32::try_from(n).map_err(|_| WriteError("more than 2^32 steps or episodes".into()))
    };
    // One message on `channel`, numbered `n` on it, logged at the file's `tick`-th step.
    let emit = |writer: &mut Writer<_>, channel: u16, n: usize, tick: usize, data: &[u8]| {
        let header = MessageHeader {
            channel_id: channel,
            sequence: sequence(n)?,
            log_time: time(tick),
            publish_time: time(tick),
        };
        writer.write_to_known_channel(&header, data).map_err(fail)
    };
    let mut data = Vec::with_capacity(512);
    let mut tick = 0;
    for (index, episode) in episodes.iter().enumerate() {
        for t in 0..episode.length {
            let values: [&[f64]; 6] =
                std::array::from_fn(|i| &fields[i][tick * widths[i]..(tick + 1) * widths[i]]);
            data.clear();
            message.write(&mut data, index, t, &values);
            emit(&mut writer, step_channel, tick, tick, &data)?;
            tick += 1;
        }
        data.clear();
        episode_message(&mut data, index, episode);
        emit(&mut writer, episode_channel, index, tick, &data)?;
    }
    writer
        .write_metadata(&McapMetadata {
            name: METADATA_NAME.into(),
            metadata: record,
        })
        .map_err(fail)?;
    writer.finish().map_err(fail)?;
    Ok(writer.into_inner().into_inner())
}

/// The number of steps, once every length, shape and value is known to be writable.
fn check(
    layout: &Layout,
    episodes: &[EpisodeInfo],
    steps: &Steps<&[f64]>,
) -> Result<usize, WriteError> {
    for (i, episode) in episodes.iter().enumerate() {
        if episode.length == 0 {
            return Err(WriteError(format!(
                "episodes[{i}]: an episode needs at least one step"
            )));
        }
        if episode.init.len() != layout.init.len() {
            return Err(WriteError(format!(
                "episodes[{i}].init: expected {} numbers (D_init), got {}",
                layout.init.len(),
                episode.init.len()
            )));
        }
        if episode.init.iter().any(|v| !v.is_finite()) {
            return Err(WriteError(format!(
                "episodes[{i}].init: contains non-finite values"
            )));
        }
        if !is_json_object(&episode.meta) {
            return Err(WriteError(format!(
                "episodes[{i}].meta: expected a JSON object, got {:?}",
                episode.meta
            )));
        }
    }
    let n_steps: usize = episodes.iter().map(|e| e.length).sum();
    let fields = [
        steps.ee,
        steps.entities,
        steps.targets,
        steps.extras,
        steps.actions,
        steps.rewards,
    ];
    for ((name, values), width) in STEP_FIELDS.iter().zip(fields).zip(layout.step_widths()) {
        if values.len() != n_steps * width {
            return Err(WriteError(format!(
                "steps.{name}: expected {n_steps} steps × {width} = {} numbers, got {}",
                n_steps * width,
                values.len()
            )));
        }
        if let Some(at) = values.iter().position(|v| !v.is_finite()) {
            return Err(WriteError(format!(
                "steps.{name}: contains non-finite values (step {} of the file)",
                at / width
            )));
        }
    }
    Ok(n_steps)
}

/// Writes `/pst/step` messages of one layout, with its keys escaped once.
struct StepMessage {
    entities: Vec<String>,
    targets: Vec<String>,
    extras: Vec<String>,
    pose: usize,
    point: usize,
}

/// `"name":`, JSON-escaped.
fn key(name: &str) -> String {
    serde_json::to_string(name).expect("a string serialises") + ":"
}

fn push_number(out: &mut Vec<u8>, value: f64) {
    // Shortest decimal that parses back to the same float64 (values were checked finite).
    out.extend_from_slice(ryu::Buffer::new().format_finite(value).as_bytes());
}

fn push_array(out: &mut Vec<u8>, values: &[f64]) {
    out.push(b'[');
    for (i, &v) in values.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        push_number(out, v);
    }
    out.push(b']');
}

/// `{"a":[...],"b":[...]}` of `keys` and consecutive groups of `width` values, or of single
/// numbers when `width` is `None`.
fn push_named(out: &mut Vec<u8>, keys: &[String], values: &[f64], width: Option<usize>) {
    out.push(b'{');
    for (i, key) in keys.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        out.extend_from_slice(key.as_bytes());
        match width {
            Some(w) => push_array(out, &values[i * w..(i + 1) * w]),
            None => push_number(out, values[i]),
        }
    }
    out.push(b'}');
}

fn push_int(out: &mut Vec<u8>, value: usize) {
    out.extend_from_slice(itoa::Buffer::new().format(value).as_bytes());
}

impl StepMessage {
    fn new(layout: &Layout) -> Self {
        let keys = |names: &[String]| names.iter().map(|n| key(n)).collect();
        StepMessage {
            entities: keys(&layout.entities),
            targets: keys(&layout.targets),
            extras: keys(&layout.extras),
            pose: layout.pose.dim(),
            point: layout.pose.point_dim(),
        }
    }

    /// Appends step `step` of episode `episode`; `values` are its ee, entities, targets,
    /// extras, action and reward.
    fn write(&self, out: &mut Vec<u8>, episode: usize, step: usize, values: &[&[f64]; 6]) {
        out.extend_from_slice(b"{\"episode\":");
        push_int(out, episode);
        out.extend_from_slice(b",\"step\":");
        push_int(out, step);
        out.extend_from_slice(b",\"ee\":");
        push_array(out, values[0]);
        out.extend_from_slice(b",\"entities\":");
        push_named(out, &self.entities, values[1], Some(self.pose));
        out.extend_from_slice(b",\"targets\":");
        push_named(out, &self.targets, values[2], Some(self.point));
        out.extend_from_slice(b",\"extras\":");
        push_named(out, &self.extras, values[3], None);
        out.extend_from_slice(b",\"action\":");
        push_array(out, values[4]);
        out.extend_from_slice(b",\"reward\":");
        push_number(out, values[5][0]);
        out.push(b'}');
    }
}

/// Appends the `/pst/episode` message of episode `index`.
fn episode_message(out: &mut Vec<u8>, index: usize, episode: &EpisodeInfo) {
    out.extend_from_slice(b"{\"episode\":");
    push_int(out, index);
    out.extend_from_slice(b",\"length\":");
    push_int(out, episode.length);
    out.extend_from_slice(b",\"init\":");
    push_array(out, &episode.init);
    out.extend_from_slice(if episode.success {
        b",\"success\":true,\"meta\":"
    } else {
        b",\"success\":false,\"meta\":"
    });
    out.extend_from_slice(episode.meta.as_bytes());
    out.push(b'}');
}
