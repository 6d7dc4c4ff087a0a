//! Decoding the records of one chunk: its schemas and channels, and its pst messages against
//! the layout, steps straight into rows of floats (no intermediate JSON values, every length
//! and name checked).

use std::fmt;

use mcap::records::{op, Channel, MessageHeader, Record, SchemaHeader};
use serde::de::{self, DeserializeSeed, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serde::Deserialize;
use serde_json::value::RawValue;

use super::{records_of, Topic, Topics};
use crate::error::ReadError;
use crate::{EpisodeInfo, Layout, EPISODE_TOPIC, STEP_TOPIC};

/// The pst messages of one chunk, in the chunk's order.
#[derive(Default)]
pub(crate) struct Messages {
    /// `(episode, step)` of each step message.
    pub steps: Vec<(u64, u64)>,
    /// The step messages' numbers, one row each: ee, entities, targets, extras, action, reward.
    pub rows: Vec<f64>,
    /// `(episode, its record)` of each episode message.
    pub episodes: Vec<(u64, EpisodeInfo)>,
}

/// What one chunk holds: its pst messages, the schemas and channels it defines, and the
/// messages of channels it does not know (defined in an earlier chunk only).
#[derive(Default)]
pub(crate) struct Chunk {
    pub messages: Messages,
    pub schemas: Vec<SchemaHeader>,
    pub channels: Vec<Channel>,
    late: Vec<(MessageHeader, Vec<u8>)>,
}

/// Decodes the decompressed `records` of a chunk, knowing the channels in `known`.
pub(crate) fn chunk(records: &[u8], known: &Topics, layout: &Layout) -> Result<Chunk, ReadError> {
    let mut topics = known.clone();
    let mut out = Chunk::default();
    let mut seen = Vec::new();
    for record in records_of(records) {
        let (opcode, body) = record?;
        if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
            continue;
        }
        match mcap::parse_record(opcode, body)? {
            Record::Schema { header, .. } => {
                topics.add_schema(header.clone())?;
                out.schemas.push(header);
            }
            Record::Channel(channel) => {
                topics.add_channel(channel.clone())?;
                out.channels.push(channel);
            }
            Record::Message { header, data } => match topics.get(header.channel_id) {
                Topic::Unknown => out.late.push((header, data.into_owned())),
                topic => message(&header, &data, topic, layout, &mut out.messages, &mut seen)?,
            },
            _ => unreachable!("parse_record keeps the opcode's record type"),
        }
    }
    Ok(out)
}

/// The messages the chunks held back, decoded now that `topics` has every channel.
pub(crate) fn late(
    chunks: &[Chunk],
    topics: &Topics,
    layout: &Layout,
) -> Result<Messages, ReadError> {
    let mut out = Messages::default();
    let mut seen = Vec::new();
    for (header, data) in chunks.iter().flat_map(|c| &c.late) {
        message(
            header,
            data,
            topics.get(header.channel_id),
            layout,
            &mut out,
            &mut seen,
        )?;
    }
    Ok(out)
}

/// Decodes one message of channel topic `topic` into `out` (nothing for another topic's).
fn message(
    header: &MessageHeader,
    data: &[u8],
    topic: Topic,
    layout: &Layout,
    out: &mut Messages,
    seen: &mut Vec<bool>,
) -> Result<(), ReadError> {
    let garbled = |topic: &str, schema: &str, e: serde_json::Error| {
        ReadError::Content(format!(
            "message {} on {topic} (log time {} ns) is not a valid {schema} message: {e}",
            header.sequence, header.log_time,
        ))
    };
    match topic {
        Topic::Step => {
            let widths = layout.step_widths();
            let start = out.rows.len();
            out.rows.resize(start + widths.iter().sum::<usize>(), 0.0);
            let step = StepSeed {
                layout,
                widths,
                row: &mut out.rows[start..],
                seen,
            };
            let mut json = serde_json::Deserializer::from_slice(data);
            let ids = step
                .deserialize(&mut json)
                .and_then(|ids| json.end().map(|()| ids))
                .map_err(|e| garbled(STEP_TOPIC, "pst.Step", e))?;
            out.steps.push(ids);
        }
        Topic::Episode => {
            let record: EpisodeRecord = serde_json::from_slice(data)
                .map_err(|e| garbled(EPISODE_TOPIC, "pst.Episode", e))?;
            let meta = record.meta.get();
            if !meta.starts_with('{') {
                let e = de::Error::custom(format!("meta: expected a JSON object, got {meta}"));
                return Err(garbled(EPISODE_TOPIC, "pst.Episode", e));
            }
            let info = EpisodeInfo {
                length: usize::try_from(record.length).unwrap_or(usize::MAX),
                init: record.init,
                success: record.success,
                meta: meta.to_string(),
            };
            out.episodes.push((record.episode, info));
        }
        Topic::Other | Topic::Unknown => {}
    }
    Ok(())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EpisodeRecord<'a> {
    episode: u64,
    length: u64,
    init: Vec<f64>,
    success: bool,
    #[serde(borrow)]
    meta: &'a RawValue,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(field_identifier, rename_all = "lowercase")]
enum Field {
    Episode,
    Step,
    Ee,
    Entities,
    Targets,
    Extras,
    Action,
    Reward,
}

const FIELDS: [&str; 8] = [
    "episode", "step", "ee", "entities", "targets", "extras", "action", "reward",
];

/// A `pst.Step` message, its numbers written into `row`; yields `(episode, step)`.
struct StepSeed<'a> {
    layout: &'a Layout,
    widths: [usize; 6],
    row: &'a mut [f64],
    /// Scratch for the names seen in an object, kept to spare an allocation per message.
    seen: &'a mut Vec<bool>,
}

impl<'de> DeserializeSeed<'de> for StepSeed<'_> {
    type Value = (u64, u64);

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for StepSeed<'_> {
    type Value = (u64, u64);

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a pst.Step object")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let layout = self.layout;
        let (pose, point) = (layout.pose.dim(), layout.pose.point_dim());
        let [ee, entities, targets, extras, action, _] = self.widths;
        let (ee_row, rest) = self.row.split_at_mut(ee);
        let (entities_row, rest) = rest.split_at_mut(entities);
        let (targets_row, rest) = rest.split_at_mut(targets);
        let (extras_row, rest) = rest.split_at_mut(extras);
        let (action_row, reward_row) = rest.split_at_mut(action);
        let mut have = [false; 8];
        let (mut episode, mut step) = (0, 0);
        while let Some(field) = map.next_key::<Field>()? {
            if std::mem::replace(&mut have[field as usize], true) {
                return Err(de::Error::duplicate_field(FIELDS[field as usize]));
            }
            match field {
                Field::Episode => episode = map.next_value()?,
                Field::Step => step = map.next_value()?,
                Field::Ee => map.next_value_seed(Numbers {
                    what: "ee",
                    out: &mut *ee_row,
                })?,
                Field::Entities => map.next_value_seed(Named {
                    what: "entities",
                    names: &layout.entities,
                    width: Some(pose),
                    out: &mut *entities_row,
                    seen: &mut *self.seen,
                })?,
                Field::Targets => map.next_value_seed(Named {
                    what: "targets",
                    names: &layout.targets,
                    width: Some(point),
                    out: &mut *targets_row,
                    seen: &mut *self.seen,
                })?,
                Field::Extras => map.next_value_seed(Named {
                    what: "extras",
                    names: &layout.extras,
                    width: None,
                    out: &mut *extras_row,
                    seen: &mut *self.seen,
                })?,
                Field::Action => map.next_value_seed(Numbers {
                    what: "action",
                    out: &mut *action_row,
                })?,
                Field::Reward => reward_row[0] = map.next_value()?,
            }
        }
        if let Some(missing) = have.iter().position(|h| !h) {
            return Err(de::Error::missing_field(FIELDS[missing]));
        }
        Ok((episode, step))
    }
}

/// A JSON array of exactly `out.len()` numbers, written into `out`.
struct Numbers<'a> {
    what: &'static str,
    out: &'a mut [f64],
}

impl<'de> DeserializeSeed<'de> for Numbers<'_> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
        deserializer.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for Numbers<'_> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{}: an array of {} numbers", self.what, self.out.len())
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let n = self.out.len();
        for i in 0..n {
            match seq.next_element()? {
                Some(value) => self.out[i] = value,
                None => return Err(de::Error::invalid_length(i, &self)),
            }
        }
        if seq.next_element::<IgnoredAny>()?.is_some() {
            return Err(de::Error::custom(format!(
                "{}: more than {n} numbers",
                self.what
            )));
        }
        Ok(())
    }
}

/// A JSON object with exactly the keys `names`, each an array of `width` numbers (or one
/// number when `width` is `None`), written into `out` in the order of `names`.
struct Named<'a> {
    what: &'static str,
    names: &'a [String],
    width: Option<usize>,
    out: &'a mut [f64],
    seen: &'a mut Vec<bool>,
}

impl<'de> DeserializeSeed<'de> for Named<'_> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
        deserializer.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for Named<'_> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{}: an object with the keys {:?}", self.what, self.names)
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        self.seen.clear();
        self.seen.resize(self.names.len(), false);
        while let Some(i) = map.next_key_seed(NameIndex {
            what: self.what,
            names: self.names,
        })? {
            if std::mem::replace(&mut self.seen[i], true) {
                return Err(de::Error::custom(format!(
                    "{}: {:?} twice",
                    self.what, self.names[i]
                )));
            }
            match self.width {
                Some(w) => map.next_value_seed(Numbers {
                    what: self.what,
                    out: &mut self.out[i * w..(i + 1) * w],
                })?,
                None => self.out[i] = map.next_value()?,
            }
        }
        if let Some(missing) = self.seen.iter().position(|s| !s) {
            return Err(de::Error::custom(format!(
                "{}: no {:?} (the layout names {:?})",
                self.what, self.names[missing], self.names
            )));
        }
        Ok(())
    }
}

/// A key of a [`Named`] object, as its index in `names`.
struct NameIndex<'a> {
    what: &'static str,
    names: &'a [String],
}

impl<'de> DeserializeSeed<'de> for NameIndex<'_> {
    type Value = usize;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<usize, D::Error> {
        deserializer.deserialize_str(self)
    }
}

impl<'de> Visitor<'de> for NameIndex<'_> {
    type Value = usize;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{}: one of the names {:?}", self.what, self.names)
    }

    fn visit_str<E: de::Error>(self, key: &str) -> Result<usize, E> {
        self.names.iter().position(|n| n == key).ok_or_else(|| {
            E::custom(format!(
                "{}: unknown name {key:?} (the layout names {:?})",
                self.what, self.names
            ))
        })
    }
}
