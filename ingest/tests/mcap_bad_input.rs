//! Bad MCAP input: truncated or corrupt files, unknown schemas, missing or out-of-order ego
//! messages and dangling references give typed errors naming file, topic and message index.

#[path = "common/mcapfix.rs"]
mod mcapfix;

use carp_ingest::IngestError;
use carp_ingest::mcap::{export_log_mcap, read_mcap_log, read_mcap_summary};
use mcapfix::*;

fn ego_chan() -> Chan<'static> {
    Chan {
        topic: "/ego/pose",
        schema: "carp.EgoState",
        encoding: "json",
    }
}

fn ego_msgs(offsets_us: &[i64]) -> Vec<(usize, u64, String)> {
    offsets_us
        .iter()
        .map(|o| {
            (
                0,
                ((T0 + o) * 1000) as u64,
                ego_state_json(T0 + o, 1.0, 2.0, 0.0),
            )
        })
        .collect()
}

/// (topic, index, message) of an `Mcap` error, after checking it names `path`.
fn mcap_err(e: IngestError, path: &std::path::Path) -> (String, Option<u64>, String) {
    match e {
        IngestError::Mcap {
            path: p,
            topic,
            index,
            message,
        } => {
            assert_eq!(p, path);
            (topic, index, message)
        }
        other => panic!("expected an Mcap error, got {other:?}"),
    }
}

#[test]
fn every_truncation_of_an_export_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.mcap");
    export_log_mcap(&small_log(), None, 0..6, &full).unwrap();
    let bytes = std::fs::read(&full).unwrap();
    let cut = dir.path().join("cut.mcap");
    for len in (0..bytes.len()).step_by(37).chain([bytes.len() - 1]) {
        std::fs::write(&cut, &bytes[..len]).unwrap();
        let e = read_mcap_log(&cut).expect_err("truncated file must fail");
        let (topic, _, message) = mcap_err(e, &cut);
        assert_eq!(topic, "", "len {len}");
        assert!(!message.is_empty());
    }
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let msg = read_mcap_log(&cut).unwrap_err().to_string();
    assert!(
        msg.contains("cut.mcap") && msg.contains("truncated"),
        "{msg}"
    );
}

#[test]
fn corrupt_byte_inside_a_chunk_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.mcap");
    export_log_mcap(&small_log(), None, 0..6, &p).unwrap();
    let mut b = std::fs::read(&p).unwrap();
    // flip bytes in the middle of the first chunk (located through the summary's chunk index)
    let summary = mcap::Summary::read(&b).unwrap().unwrap();
    let ci = &summary.chunk_indexes[0];
    let mid = (ci.chunk_start_offset + ci.chunk_length / 2) as usize;
    for x in &mut b[mid..mid + 16] {
        *x ^= 0x5a;
    }
    std::fs::write(&p, &b).unwrap();
    let (topic, index, message) = mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    assert_eq!((topic.as_str(), index), ("", Some(0)), "{message}");
}

#[test]
fn not_an_mcap_and_missing_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.mcap");
    std::fs::write(&p, b"SQLite format 3\0 definitely not mcap").unwrap();
    mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    let q = dir.path().join("missing.mcap");
    assert!(matches!(read_mcap_log(&q), Err(IngestError::Io { path, .. }) if path == q));
}

#[test]
fn unknown_schema_on_ego_topic_names_topic_and_index() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.mcap");
    let chans = [Chan {
        topic: "/ego/pose",
        schema: "acme.Odometry",
        encoding: "json",
    }];
    raw_mcap(&p, &chans, &ego_msgs(&[0, 50_000]), None);
    let (topic, index, message) = mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    assert_eq!((topic.as_str(), index), ("/ego/pose", Some(0)));
    assert!(message.contains("acme.Odometry"), "{message}");
    let shown = read_mcap_summary(&p).unwrap_err().to_string();
    assert!(
        shown.contains("x.mcap") && shown.contains("`/ego/pose` message 0"),
        "{shown}"
    );
}

#[test]
fn wrong_encoding_and_wrong_schema_on_objects() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.mcap");
    let chans = [
        ego_chan(),
        Chan {
            topic: "/objects",
            schema: "carp.TrackedObjects",
            encoding: "cdr",
        },
    ];
    let mut msgs = ego_msgs(&[0]);
    msgs.push((1, 0, "{}".into()));
    raw_mcap(&p, &chans, &msgs, None);
    let (topic, index, message) = mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    assert_eq!((topic.as_str(), index), ("/objects", Some(0)));
    assert!(message.contains("cdr"));
    let chans = [
        ego_chan(),
        Chan {
            topic: "/traffic_lights",
            schema: "carp.TrackedObjects",
            encoding: "json",
        },
    ];
    raw_mcap(&p, &chans, &msgs, None);
    let (topic, _, message) = mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    assert_eq!(topic, "/traffic_lights");
    assert!(
        message.contains("unknown schema `carp.TrackedObjects`"),
        "{message}"
    );
}

#[test]
fn missing_ego_topic_and_empty_ego_topic() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.mcap");
    let chans = [Chan {
        topic: "/objects",
        schema: "carp.TrackedObjects",
        encoding: "json",
    }];
    raw_mcap(
        &p,
        &chans,
        &[(
            0,
            0,
            r#"{"timestamp":{"sec":0,"nsec":0},"objects":[]}"#.into(),
        )],
        None,
    );
    let (topic, index, message) = mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    assert_eq!((topic.as_str(), index), ("/ego/pose", None));
    assert!(message.contains("missing"), "{message}");
    raw_mcap(&p, &[ego_chan()], &[], None);
    let (_, _, message) = mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    assert!(message.contains("no messages"), "{message}");
}

#[test]
fn out_of_order_and_duplicate_ego_timestamps() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.mcap");
    raw_mcap(
        &p,
        &[ego_chan()],
        &ego_msgs(&[0, 50_000, 150_000, 100_000]),
        None,
    );
    let (topic, index, message) = mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    assert_eq!((topic.as_str(), index), ("/ego/pose", Some(3)));
    assert!(message.contains("not after"), "{message}");
    raw_mcap(&p, &[ego_chan()], &ego_msgs(&[0, 0]), None);
    let (_, index, _) = mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    assert_eq!(index, Some(1));
}

#[test]
fn bad_messages_name_their_index() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.mcap");
    let chans = [
        ego_chan(),
        Chan {
            topic: "/objects",
            schema: "carp.TrackedObjects",
            encoding: "json",
        },
    ];
    let obj = |us: i64, class: &str| {
        format!(
            r#"{{"timestamp":{},"objects":[{{"id":"a","class":"{class}","x":0,"y":0,"yaw":0,"vx":0,"vy":0,"length":1,"width":1,"height":1}}]}}"#,
            stamp_json(us)
        )
    };
    // object stamp between two ego stamps
    let mut msgs = ego_msgs(&[0, 50_000]);
    msgs.push((1, 0, obj(T0, "vehicle")));
    msgs.push((1, 0, obj(T0 + 25_000, "vehicle")));
    raw_mcap(&p, &chans, &msgs, None);
    let (topic, index, message) = mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    assert_eq!((topic.as_str(), index), ("/objects", Some(1)));
    assert!(message.contains("matches no `/ego/pose`"), "{message}");
    // unknown class
    let mut msgs = ego_msgs(&[0]);
    msgs.push((1, 0, obj(T0, "truck")));
    raw_mcap(&p, &chans, &msgs, None);
    let (_, index, message) = mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    assert_eq!(index, Some(0));
    assert!(
        message.contains("class") && message.contains("truck"),
        "{message}"
    );
    // malformed JSON on the ego topic (missing `vx`)
    let mut msgs = ego_msgs(&[0]);
    msgs.push((
        0,
        1,
        format!(
            r#"{{"timestamp":{},"x":1,"y":2,"heading":0}}"#,
            stamp_json(T0 + 50_000)
        ),
    ));
    raw_mcap(&p, &[ego_chan()], &msgs, None);
    let (topic, index, message) = mcap_err(read_mcap_log(&p).unwrap_err(), &p);
    assert_eq!((topic.as_str(), index), ("/ego/pose", Some(1)));
    assert!(message.contains("vx"), "{message}");
    // bad hex token in the metadata record
    raw_mcap(
        &p,
        &[ego_chan()],
        &ego_msgs(&[0]),
        Some(&[("log_token", "zz")]),
    );
    let e = read_mcap_log(&p).unwrap_err().to_string();
    assert!(e.contains("log_token"), "{e}");
}

#[test]
fn pose_in_frame_without_extension_uses_quaternion_yaw() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.mcap");
    let chans = [Chan {
        topic: "/ego/pose",
        schema: "foxglove.PoseInFrame",
        encoding: "json",
    }];
    // yaw 0.5 rad: q = (0, 0, sin 0.25, cos 0.25)
    let (s, c) = (0.25f64.sin(), 0.25f64.cos());
    let m = format!(
        r#"{{"timestamp":{},"frame_id":"map","pose":{{"position":{{"x":3.5,"y":-1,"z":0}},"orientation":{{"x":0,"y":0,"z":{s},"w":{c}}}}}}}"#,
        stamp_json(T0)
    );
    raw_mcap(&p, &chans, &[(0, (T0 * 1000) as u64, m)], None);
    let log = read_mcap_log(&p).unwrap();
    assert_eq!(log.frames.len(), 1);
    close(log.frames[0].ego.heading, 0.5, "heading");
    assert_eq!((log.frames[0].ego.x, log.frames[0].ego.vx), (3.5, 0.0));
}
