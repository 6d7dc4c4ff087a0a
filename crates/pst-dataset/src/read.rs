//! Reading a dataset from MCAP bytes: one linear pass over the file's records (checking the
//! magic, the data section and summary CRCs), then each chunk decompressed and its messages
//! decoded, chunks in parallel, then the episode/step bookkeeping.

use std::collections::BTreeMap;

use mcap::records::{op, Channel, ChunkHeader, Record, SchemaHeader};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use rayon::prelude::*;

use crate::error::ReadError;
use crate::{
    Dataset, EpisodeInfo, Metadata, Steps, EPISODE_TOPIC, METADATA_NAME, PROFILE, STEP_TOPIC,
};

mod decode;

/// The pst dataset in the MCAP file `data`. Every CRC, the profile, the channels' encodings and
/// schema names, every message against the layout and the episode/step bookkeeping are
/// checked; the first problem found is the error.
pub fn read(data: &[u8]) -> Result<Dataset, ReadError> {
    let file = scan(data)?;
    let (metadata, n_episodes) = match file.metadata.as_slice() {
        [record] => Metadata::from_record(record)?,
        [] => {
            let missing = format!("no {METADATA_NAME:?} metadata record");
            return Err(ReadError::NotDataset(missing));
        }
        _ => {
            let twice = format!("two {METADATA_NAME:?} metadata records");
            return Err(ReadError::Content(twice));
        }
    };
    let layout = &metadata.layout;
    // The summary repeats every schema and channel, so that each chunk decodes on its own
    // while it is fresh from the decompressor; a message whose channel only an earlier chunk
    // defines waits for all of them.
    let mut topics = Topics::default();
    for schema in file.schemas {
        topics.add_schema(schema)?;
    }
    for channel in file.channels {
        topics.add_channel(channel)?;
    }
    let chunks: Vec<decode::Chunk> = file
        .chunks
        .into_par_iter()
        .map(|raw| decode::chunk(&decompress(raw)?, &topics, layout))
        .collect::<Result<_, _>>()?;
    for chunk in &chunks {
        for schema in &chunk.schemas {
            topics.add_schema(schema.clone())?;
        }
        for channel in &chunk.channels {
            topics.add_channel(channel.clone())?;
        }
    }
    let late = decode::late(&chunks, &topics, layout)?;
    let messages = chunks.iter().map(|c| &c.messages).chain([&late]);
    let (episodes, steps) = assemble(&metadata, n_episodes, messages)?;
    Ok(Dataset {
        metadata,
        episodes,
        steps,
    })
}

/// What the linear pass finds: the metadata records, the chunks (still compressed), and the
/// schemas and channels the summary repeats.
struct Scanned {
    metadata: Vec<BTreeMap<String, String>>,
    chunks: Vec<(ChunkHeader, Vec<u8>)>,
    schemas: Vec<SchemaHeader>,
    channels: Vec<Channel>,
}

fn scan(data: &[u8]) -> Result<Scanned, ReadError> {
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(data.len()),
    );
    let mut rest = data;
    let mut scanned = Scanned {
        metadata: Vec::new(),
        chunks: Vec::new(),
        schemas: Vec::new(),
        channels: Vec::new(),
    };
    // Schemas, channels and messages outside chunks, framed as the records of one more
    // (uncompressed) chunk, so that one path decodes them.
    let mut loose = Vec::new();
    let (mut seen_header, mut in_summary) = (false, false);
    while let Some(event) = reader.next_event() {
        let event = event.map_err(|e| match e {
            mcap::McapError::BadMagic if seen_header => {
                ReadError::Corrupt("no MCAP magic at its end".into())
            }
            e => e.into(),
        })?;
        let (opcode, body) = match event {
            LinearReadEvent::ReadRequest(n) => {
                let n = n.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        if !seen_header && opcode != op::HEADER {
            return Err(ReadError::NotDataset(
                "the file does not begin with an MCAP header".into(),
            ));
        }
        match opcode {
            op::DATA_END => in_summary = true,
            op::SCHEMA | op::CHANNEL if in_summary => match mcap::parse_record(opcode, body)? {
                Record::Schema { header, .. } => scanned.schemas.push(header),
                Record::Channel(channel) => scanned.channels.push(channel),
                _ => unreachable!("parse_record keeps the opcode's record type"),
            },
            // The rest of the summary (indexes, statistics) is for seeking readers.
            _ if in_summary => {}
            op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                loose.push(opcode);
                loose.extend_from_slice(&(body.len() as u64).to_le_bytes());
                loose.extend_from_slice(body);
            }
            _ => match mcap::parse_record(opcode, body)? {
                Record::Header(header) => {
                    if header.profile != PROFILE {
                        return Err(ReadError::NotDataset(format!(
                            "MCAP profile {:?}, expected {PROFILE:?}",
                            header.profile
                        )));
                    }
                    seen_header = true;
                }
                Record::Chunk { header, data } => scanned.chunks.push((header, data.into_owned())),
                Record::Metadata(m) if m.name == METADATA_NAME => scanned.metadata.push(m.metadata),
                _ => {}
            },
        }
    }
    if !loose.is_empty() {
        let header = ChunkHeader {
            message_start_time: 0,
            message_end_time: 0,
            uncompressed_size: loose.len() as u64,
            uncompressed_crc: 0,
            compression: String::new(),
            compressed_size: loose.len() as u64,
        };
        scanned.chunks.push((header, loose));
    }
    Ok(scanned)
}

/// A chunk's records, decompressed and checked against its CRC.
fn decompress((header, data): (ChunkHeader, Vec<u8>)) -> Result<Vec<u8>, ReadError> {
    let size = usize::try_from(header.uncompressed_size)
        .map_err(|_| ReadError::Corrupt("a chunk larger than memory".into()))?;
    let records = match header.compression.as_str() {
        "" => data,
        "zstd" => {
            let mut out = Vec::new();
            out.try_reserve_exact(size).map_err(|_| {
                ReadError::Corrupt(format!("a chunk of {size} bytes, more than free memory"))
            })?;
            zstd::bulk::Decompressor::new()
                .and_then(|mut z| z.decompress_to_buffer(&data, &mut out))
                .map_err(|e| ReadError::Corrupt(format!("a chunk does not decompress ({e})")))?;
            out
        }
        other => {
            return Err(ReadError::Content(format!(
                "chunk compression {other:?}: pst reads zstd or uncompressed chunks"
            )))
        }
    };
    if records.len() != size {
        return Err(ReadError::Corrupt(format!(
            "a chunk holds {} bytes, its header says {size}",
            records.len()
        )));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(&records) != header.uncompressed_crc {
        return Err(ReadError::Corrupt("chunk CRC mismatch".into()));
    }
    Ok(records)
}

/// The `(opcode, body)` of each record in a chunk's records.
pub(crate) fn records_of(mut buf: &[u8]) -> impl Iterator<Item = Result<(u8, &[u8]), ReadError>> {
    std::iter::from_fn(move || {
        if buf.is_empty() {
            return None;
        }
        let ends = || ReadError::Corrupt("a chunk ends inside a record".into());
        let Some((&opcode, rest)) = buf.split_first().filter(|(_, r)| r.len() >= 8) else {
            buf = &[];
            return Some(Err(ends()));
        };
        let len = u64::from_le_bytes(rest[..8].try_into().expect("8 bytes"));
        let rest = &rest[8..];
        match usize::try_from(len).ok().filter(|&l| l <= rest.len()) {
            Some(len) => {
                buf = &rest[len..];
                Some(Ok((opcode, &rest[..len])))
            }
            None => {
                buf = &[];
                Some(Err(ends()))
            }
        }
    })
}

/// What the messages of a channel id are, as far as the records read so far say.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Topic {
    /// No channel record with this id yet.
    Unknown,
    /// Another topic than pst's, whose messages are skipped.
    Other,
    Step,
    Episode,
}

/// The schemas and channels seen, and the topic of each channel id.
#[derive(Clone)]
pub(crate) struct Topics {
    by_id: Vec<Topic>,
    schemas: BTreeMap<u16, SchemaHeader>,
    channels: BTreeMap<u16, Channel>,
}

impl Default for Topics {
    fn default() -> Self {
        Topics {
            by_id: vec![Topic::Unknown; 1 << 16],
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
        }
    }
}

impl Topics {
    pub(crate) fn add_schema(&mut self, schema: SchemaHeader) -> Result<(), ReadError> {
        match self.schemas.get(&schema.id) {
            Some(known) if *known != schema => Err(ReadError::Corrupt(format!(
                "two different schemas with id {}",
                schema.id
            ))),
            Some(_) => Ok(()),
            None => {
                self.schemas.insert(schema.id, schema);
                Ok(())
            }
        }
    }

    /// Adds a channel; one of `/pst/step` or `/pst/episode` must carry JSON with the JSON
    /// schema of its name.
    pub(crate) fn add_channel(&mut self, channel: Channel) -> Result<(), ReadError> {
        match self.channels.get(&channel.id) {
            Some(known) if *known != channel => {
                return Err(ReadError::Corrupt(format!(
                    "two different channels with id {}",
                    channel.id
                )))
            }
            Some(_) => return Ok(()),
            None => {}
        }
        let (topic, name) = match channel.topic.as_str() {
            STEP_TOPIC => (Topic::Step, "pst.Step"),
            EPISODE_TOPIC => (Topic::Episode, "pst.Episode"),
            _ => (Topic::Other, ""),
        };
        if topic != Topic::Other {
            let schema = self.schemas.get(&channel.schema_id);
            let schema_ok = schema.is_some_and(|s| s.name == name && s.encoding == "jsonschema");
            if channel.message_encoding != "json" || !schema_ok {
                let described = schema.map_or("no schema".to_string(), |s| {
                    format!("schema {:?} ({:?})", s.name, s.encoding)
                });
                return Err(ReadError::NotDataset(format!(
                    "channel {}: expected JSON messages with the JSON schema {name:?}, got {:?} messages with {described}",
                    channel.topic, channel.message_encoding
                )));
            }
        }
        self.by_id[channel.id as usize] = topic;
        self.channels.insert(channel.id, channel);
        Ok(())
    }

    pub(crate) fn get(&self, channel: u16) -> Topic {
        self.by_id[channel as usize]
    }
}

/// The episodes in index order and their steps in place, once every episode has exactly one
/// record and steps `0..length`, each exactly once.
fn assemble<'a>(
    metadata: &Metadata,
    n_episodes: usize,
    decoded: impl Iterator<Item = &'a decode::Messages> + Clone,
) -> Result<(Vec<EpisodeInfo>, Steps), ReadError> {
    let layout = &metadata.layout;
    let content = |m: String| Err(ReadError::Content(m));
    let mut slots: Vec<Option<EpisodeInfo>> = vec![None; n_episodes];
    for (index, info) in decoded.clone().flat_map(|d| &d.episodes) {
        let Some(slot) = usize::try_from(*index).ok().and_then(|i| slots.get_mut(i)) else {
            return content(format!(
                "an episode record of episode {index}, but the metadata says {n_episodes} episodes"
            ));
        };
        if slot.replace(info.clone()).is_some() {
            return content(format!("two episode records of episode {index}"));
        }
        if info.init.len() != layout.init.len() || info.length == 0 {
            return content(format!(
                "episode {index}: its record has {} init numbers and length {}, expected {} (D_init) and at least 1",
                info.init.len(),
                info.length,
                layout.init.len()
            ));
        }
    }
    let found = slots.iter().filter(|s| s.is_some()).count();
    if found != n_episodes {
        return content(format!(
            "expected episode records 0..{}, found {found}",
            n_episodes as i64 - 1
        ));
    }
    let episodes: Vec<EpisodeInfo> = slots.into_iter().flatten().collect();
    let mut offsets = Vec::with_capacity(n_episodes + 1);
    offsets.push(0usize);
    for e in &episodes {
        offsets.push(offsets.last().expect("not empty") + e.length);
    }
    let n_steps = *offsets.last().expect("not empty");

    let widths = layout.step_widths();
    let alloc = |w: usize| -> Result<Vec<f64>, ReadError> {
        let mut v = Vec::new();
        v.try_reserve_exact(n_steps * w)
            .map_err(|_| ReadError::Content(format!("{n_steps} steps do not fit in memory")))?;
        v.resize(n_steps * w, 0.0);
        Ok(v)
    };
    let mut fields: Vec<Vec<f64>> = widths.iter().map(|&w| alloc(w)).collect::<Result<_, _>>()?;
    let mut filled = vec![false; n_steps];
    let row_width: usize = widths.iter().sum();
    for messages in decoded {
        for (k, &(episode, step)) in messages.steps.iter().enumerate() {
            let Some(e) = usize::try_from(episode).ok().filter(|&e| e < n_episodes) else {
                return content(format!(
                    "a step of episode {episode}, but the metadata says {n_episodes} episodes"
                ));
            };
            let length = episodes[e].length;
            let Some(t) = usize::try_from(step).ok().filter(|&t| t < length) else {
                return content(format!(
                    "episode {e}: step {step} is past its length {length}"
                ));
            };
            let at = offsets[e] + t;
            if std::mem::replace(&mut filled[at], true) {
                return content(format!("episode {e}: two messages of step {t}"));
            }
            let mut row = &messages.rows[k * row_width..(k + 1) * row_width];
            for (field, &w) in fields.iter_mut().zip(&widths) {
                field[at * w..(at + 1) * w].copy_from_slice(&row[..w]);
                row = &row[w..];
            }
        }
    }
    if let Some(at) = filled.iter().position(|f| !f) {
        let e = offsets.partition_point(|&o| o <= at) - 1;
        let found = filled[offsets[e]..offsets[e + 1]]
            .iter()
            .filter(|f| **f)
            .count();
        return content(format!(
            "episode {e}: expected steps 0..{}, found {found}",
            episodes[e].length - 1
        ));
    }
    let [ee, entities, targets, extras, actions, rewards]: [Vec<f64>; 6] =
        fields.try_into().expect("six fields");
    Ok((
        episodes,
        Steps {
            ee,
            entities,
            targets,
            extras,
            actions,
            rewards,
        },
    ))
}
