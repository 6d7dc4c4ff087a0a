//! Round trips (bit-exact), the golden file Python wrote, and damage of every kind refused.

use std::collections::BTreeMap;
use std::io::Cursor;

use mcap::records::{MessageHeader, Metadata as McapMetadata};
use pst_dataset::{
    read, write, Dataset, EpisodeInfo, Layout, Metadata, Pose, ReadError, Steps, FORMAT_VERSION,
};

fn names(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| s.to_string()).collect()
}

fn se2() -> Layout {
    Layout {
        pose: Pose::SE2,
        entities: names(&["block"]),
        targets: names(&["goal"]),
        extras: vec![],
        actions: names(&["x", "y"]),
        init: names(&["x", "y", "theta"]),
        dt: 0.1,
    }
}

fn se3() -> Layout {
    Layout {
        pose: Pose::SE3,
        entities: names(&["cube", "peg"]),
        targets: names(&["goal"]),
        extras: names(&["gripper"]),
        actions: names(&["x", "y", "z", "grip"]),
        init: names(&["x", "y"]),
        dt: 0.0125,
    }
}

fn metadata(layout: Layout) -> Metadata {
    Metadata {
        task: "t".into(),
        params: r#"{"r":[32,180],"big":123456789012345678901234567890}"#.into(),
        seed: Some(5),
        source: "test".into(),
        pst_version: "0.1.0".into(),
        format_version: FORMAT_VERSION,
        layout,
    }
}

/// A small xorshift generator: values over many binades, signs, -0.0 and subnormals.
struct Bits(u64);

impl Bits {
    fn next(&mut self) -> f64 {
        loop {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            let v = f64::from_bits(self.0);
            if v.is_finite() {
                return v;
            }
        }
    }

    fn vec(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.next()).collect()
    }
}

fn dataset(layout: Layout, lengths: &[usize]) -> Dataset {
    let mut bits = Bits(0x9E37_79B9_7F4A_7C15);
    let n: usize = lengths.iter().sum();
    let [ee, entities, targets, extras, actions, rewards] = layout.step_widths();
    let mut steps = Steps {
        ee: bits.vec(n * ee),
        entities: bits.vec(n * entities),
        targets: bits.vec(n * targets),
        extras: bits.vec(n * extras),
        actions: bits.vec(n * actions),
        rewards: bits.vec(n * rewards),
    };
    if n > 0 {
        steps.ee[0] = -0.0;
        steps.ee[1] = 5e-324;
        steps.ee[2] = f64::MAX;
    }
    let episodes = lengths
        .iter()
        .enumerate()
        .map(|(i, &length)| EpisodeInfo {
            length,
            init: bits.vec(layout.init.len()),
            success: i % 2 == 0,
            meta: format!(r#"{{"expert_seed":{i},"note":"ü","z":1,"a":[1.5]}}"#),
        })
        .collect();
    Dataset {
        metadata: metadata(layout),
        episodes,
        steps,
    }
}

fn written(data: &Dataset) -> Vec<u8> {
    write(&data.metadata, &data.episodes, &data.steps.as_slices()).expect("writes")
}

fn assert_bit_exact(a: &Dataset, b: &Dataset) {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let (sa, sb) = (&a.steps, &b.steps);
    for (x, y) in [
        (&sa.ee, &sb.ee),
        (&sa.entities, &sb.entities),
        (&sa.targets, &sb.targets),
        (&sa.extras, &sb.extras),
        (&sa.actions, &sb.actions),
        (&sa.rewards, &sb.rewards),
    ] {
        assert_eq!(bits(x), bits(y));
    }
    for (x, y) in a.episodes.iter().zip(&b.episodes) {
        assert_eq!(bits(&x.init), bits(&y.init));
    }
    assert_eq!(a, b);
}

#[test]
fn round_trip_is_bit_exact() {
    for layout in [se2(), se3()] {
        let data = dataset(layout, &[1, 7, 30, 300]);
        let back = read(&written(&data)).expect("reads");
        assert_bit_exact(&data, &back);
    }
}

#[test]
fn empty_groups_and_no_episodes_round_trip() {
    let mut bare = se3();
    (bare.entities, bare.targets, bare.extras) = (vec![], vec![], vec![]);
    for (layout, lengths) in [(bare, vec![1, 4]), (se2(), vec![])] {
        let mut data = dataset(layout, &lengths);
        data.metadata.seed = None;
        assert_eq!(read(&written(&data)).expect("reads"), data);
    }
}

#[test]
fn writing_is_deterministic() {
    let data = dataset(se2(), &[3, 5]);
    assert_eq!(written(&data), written(&data));
}

#[test]
fn golden_file_written_by_python_reads_and_rewrites() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/fixtures/golden-pusht.mcap"
    );
    let golden = read(&std::fs::read(path).expect("golden file")).expect("reads");
    let meta = &golden.metadata;
    assert_eq!(
        (meta.task.as_str(), meta.layout.pose),
        ("rust-pusht", Pose::SE2)
    );
    assert_eq!(meta.layout.entities, names(&["block"]));
    assert!(!golden.episodes.is_empty());
    let n: usize = golden.episodes.iter().map(|e| e.length).sum();
    assert_eq!(golden.steps.ee.len(), n * 3);
    assert_bit_exact(&golden, &read(&written(&golden)).expect("reads"));
}

fn is_content(result: Result<Dataset, ReadError>, needle: &str) {
    match result {
        Err(ReadError::Content(m)) => assert!(m.contains(needle), "{m:?} lacks {needle:?}"),
        other => panic!("expected a content error with {needle:?}, got {other:?}"),
    }
}

#[test]
fn truncation_and_flipped_bytes_are_detected() {
    let data = written(&dataset(se2(), &[50, 50, 50]));
    for keep in (0..data.len()).step_by(97).chain([data.len() - 1]) {
        assert!(
            read(&data[..keep]).is_err(),
            "read a file cut at {keep} of {}",
            data.len()
        );
    }
    for at in (8..data.len() - 8).step_by(89) {
        let mut damaged = data.clone();
        damaged[at] ^= 0x5A;
        assert!(
            read(&damaged).is_err(),
            "read a file with byte {at} flipped"
        );
    }
    let mut longer = data.clone();
    longer.push(0);
    assert!(matches!(read(&longer), Err(ReadError::Corrupt(_))));
    assert_eq!(read(b"not an mcap at all"), Err(ReadError::NotMcap));
    assert!(matches!(
        read(&data[..data.len() / 2]),
        Err(ReadError::Truncated(_))
    ));
}

/// An MCAP file of the given step and episode messages (JSON text), written by hand.
fn custom(
    profile: &str,
    step_encoding: &str,
    record: Option<BTreeMap<String, String>>,
    steps: &[&str],
    episodes: &[&str],
) -> Vec<u8> {
    custom_with(
        mcap::WriteOptions::new(),
        profile,
        step_encoding,
        record,
        steps,
        episodes,
    )
}

fn custom_with(
    options: mcap::WriteOptions,
    profile: &str,
    step_encoding: &str,
    record: Option<BTreeMap<String, String>>,
    steps: &[&str],
    episodes: &[&str],
) -> Vec<u8> {
    let options = options.profile(profile);
    let mut w = mcap::Writer::with_options(Cursor::new(Vec::new()), options).unwrap();
    let none = BTreeMap::new();
    let s = w.add_schema("pst.Step", "jsonschema", b"{}").unwrap();
    let step = w.add_channel(s, "/pst/step", step_encoding, &none).unwrap();
    let s = w.add_schema("pst.Episode", "jsonschema", b"{}").unwrap();
    let episode = w.add_channel(s, "/pst/episode", "json", &none).unwrap();
    for (channel, messages) in [(step, steps), (episode, episodes)] {
        for (i, m) in messages.iter().enumerate() {
            let h = MessageHeader {
                channel_id: channel,
                sequence: i as u32,
                log_time: 0,
                publish_time: 0,
            };
            w.write_to_known_channel(&h, m.as_bytes()).unwrap();
        }
    }
    if let Some(metadata) = record {
        w.write_metadata(&McapMetadata {
            name: "pst.dataset".into(),
            metadata,
        })
        .unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

fn record(n_episodes: usize) -> BTreeMap<String, String> {
    // The record of a real file, so that only what a test changes differs.
    let data = read(&written(&dataset(se2(), &[2]))).unwrap();
    let mut record = BTreeMap::new();
    let m = &data.metadata;
    for (k, v) in [
        ("format_version", "1"),
        ("task", &m.task),
        ("params", "{}"),
        ("seed", "0"),
        ("source", "x"),
        ("pst_version", "0"),
        ("pose", "SE2"),
        ("pose_convention", ""),
        ("dt", "0.1"),
        ("entity_names", r#"["block"]"#),
        ("target_names", r#"["goal"]"#),
        ("extra_names", "[]"),
        ("action_names", r#"["x","y"]"#),
        ("init_names", r#"["x","y","theta"]"#),
    ] {
        record.insert(k.to_string(), v.to_string());
    }
    record.insert("n_episodes".into(), n_episodes.to_string());
    record
}

const STEP0: &str = r#"{"episode":0,"step":0,"ee":[1,2,3],"entities":{"block":[4,5,6]},"targets":{"goal":[7,8]},"extras":{},"action":[9,10],"reward":-1.5}"#;
const STEP1: &str = r#"{"episode":0,"step":1,"ee":[1,2,3],"entities":{"block":[4,5,6]},"targets":{"goal":[7,8]},"extras":{},"action":[9,10],"reward":-1.5}"#;
const EPISODE0: &str = r#"{"episode":0,"length":2,"init":[1,2,3],"success":true,"meta":{}}"#;

#[test]
fn a_hand_written_file_reads_and_its_damage_is_named() {
    let ok = read(&custom(
        "pst",
        "json",
        Some(record(1)),
        &[STEP1, STEP0],
        &[EPISODE0],
    ))
    .unwrap();
    assert_eq!(ok.steps.ee, [1.0, 2.0, 3.0, 1.0, 2.0, 3.0]);
    assert_eq!(ok.steps.rewards, [-1.5, -1.5]);

    let one = |step: &str| {
        read(&custom(
            "pst",
            "json",
            Some(record(1)),
            &[STEP0, step],
            &[EPISODE0],
        ))
    };
    is_content(
        read(&custom(
            "pst",
            "json",
            Some(record(1)),
            &[STEP0],
            &[EPISODE0],
        )),
        "episode 0: expected steps 0..1, found 1",
    );
    is_content(one(STEP0), "two messages of step 0");
    // One edit of step 1 each, and what the error must say.
    for (from, to, expected) in [
        ("\"step\":1", "\"step\":2", "step 2 is past its length 2"),
        ("[1,2,3]", "[1,2]", "ee: an array of 3 numbers"),
        ("[9,10]", "[9,10,11]", "action: more than 2 numbers"),
        ("block", "blok", "entities: unknown name \"blok\""),
        ("{\"goal\":[7,8]}", "{}", "targets: no \"goal\""),
        (",\"reward\":-1.5", "", "missing field `reward`"),
        ("-1.5", "\"x\"", "message 1 on /pst/step"),
    ] {
        is_content(one(&STEP1.replace(from, to)), expected);
    }
    is_content(one(&STEP1[..50]), "not a valid pst.Step message");
    is_content(one(&STEP1.replace("-1.5", "1e999")), "/pst/step");

    let episodes = |e: &[&str]| read(&custom("pst", "json", Some(record(1)), &[STEP0, STEP1], e));
    is_content(episodes(&[]), "expected episode records 0..0, found 0");
    is_content(
        episodes(&[EPISODE0, EPISODE0]),
        "two episode records of episode 0",
    );
    is_content(
        episodes(&[&EPISODE0.replace("[1,2,3]", "[1]")]),
        "1 init numbers",
    );
    is_content(
        episodes(&[&EPISODE0.replace("{}", "[]")]),
        "meta: expected a JSON object",
    );
    is_content(
        episodes(&[&EPISODE0.replace(",\"meta\":{}", "")]),
        "missing field `meta`",
    );
}

#[test]
fn other_files_are_not_datasets() {
    let not = |r: Result<Dataset, ReadError>, needle: &str| match r {
        Err(ReadError::NotDataset(m)) => assert!(m.contains(needle), "{m:?} lacks {needle:?}"),
        other => panic!("expected not-a-dataset with {needle:?}, got {other:?}"),
    };
    not(
        read(&custom("ros2", "json", Some(record(0)), &[], &[])),
        "MCAP profile \"ros2\"",
    );
    not(
        read(&custom("pst", "json", None, &[], &[])),
        "no \"pst.dataset\" metadata record",
    );
    not(
        read(&custom("pst", "protobuf", Some(record(0)), &[], &[])),
        "channel /pst/step: expected JSON messages",
    );

    let mut newer = record(0);
    newer.insert("format_version".into(), (FORMAT_VERSION + 1).to_string());
    assert_eq!(
        read(&custom("pst", "json", Some(newer), &[], &[])),
        Err(ReadError::Newer(FORMAT_VERSION + 1))
    );
    let mut bad = record(0);
    bad.insert("entity_names".into(), r#"["a","a"]"#.into());
    is_content(
        read(&custom("pst", "json", Some(bad), &[], &[])),
        "layout.entities: names must be unique",
    );
    let mut bad = record(0);
    bad.remove("dt");
    is_content(
        read(&custom("pst", "json", Some(bad), &[], &[])),
        "no key \"dt\"",
    );
}

#[test]
fn bad_input_is_refused_before_writing() {
    let data = dataset(se2(), &[3, 4]);
    let refused = |d: &Dataset| {
        write(&d.metadata, &d.episodes, &d.steps.as_slices())
            .unwrap_err()
            .0
    };
    let mut d = data.clone();
    d.steps.actions.pop();
    assert!(refused(&d).contains("steps.actions: expected 7 steps × 2 = 14 numbers, got 13"));
    let mut d = data.clone();
    d.steps.rewards[5] = f64::NAN;
    assert!(refused(&d).contains("steps.rewards: contains non-finite values (step 5"));
    let mut d = data.clone();
    d.episodes[1].init.pop();
    assert!(refused(&d).contains("episodes[1].init: expected 3 numbers"));
    let mut d = data.clone();
    d.episodes[1].meta = "[1]".into();
    assert!(refused(&d).contains("episodes[1].meta: expected a JSON object"));
    let mut d = data.clone();
    d.metadata.params = "{".into();
    assert!(refused(&d).contains("params: expected a JSON object"));
    let mut d = data.clone();
    d.metadata.layout.dt = 0.0;
    assert!(refused(&d).contains("layout.dt"));
    let mut d = data;
    d.episodes[0].length = 0;
    assert!(refused(&d).contains("episodes[0]: an episode needs at least one step"));
}

#[test]
fn channels_that_only_an_earlier_chunk_defines_are_followed() {
    // No summary, and chunks of one message: the channels are in the first chunk alone.
    let options = mcap::WriteOptions::new()
        .emit_summary_records(false)
        .chunk_size(Some(1));
    let data = custom_with(
        options,
        "pst",
        "json",
        Some(record(1)),
        &[STEP1, STEP0],
        &[EPISODE0],
    );
    let back = read(&data).unwrap();
    assert_eq!(back.steps.ee, [1.0, 2.0, 3.0, 1.0, 2.0, 3.0]);
    assert_eq!(back.episodes.len(), 1);
    let options = mcap::WriteOptions::new()
        .emit_summary_records(false)
        .chunk_size(Some(1));
    let garbled = STEP1.replace("[1,2,3]", "[1,2]");
    let data = custom_with(
        options,
        "pst",
        "json",
        Some(record(1)),
        &[STEP0, &garbled],
        &[EPISODE0],
    );
    is_content(read(&data), "message 1 on /pst/step");
}
