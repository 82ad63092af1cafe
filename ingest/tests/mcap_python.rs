//! Independent reader: `scripts/check_mcap.py` reads our exports with the official Python
//! `mcap` package and checks schemas and messages. Fails when python3 or `mcap` is missing
//! (scripts/test.sh installs it).

#[path = "common/mcapfix.rs"]
mod mcapfix;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use carp_ingest::log::Pose2;
use carp_ingest::map::{Lane, LaneConnector, MapModel};
use carp_ingest::mcap::McapLogWriter;
use mcapfix::*;

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/check_mcap.py")
}

fn run_check(file: &Path) -> (bool, String, String) {
    let out = Command::new("python3")
        .arg(script())
        .arg(file)
        .output()
        .expect("python3 is required for the independent MCAP check");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn tiny_map() -> MapModel {
    let mut m = MapModel {
        location: "us-nv-las-vegas-strip".into(),
        version: "9.15.1915".into(),
        epsg: 32611,
        lanes: vec![Lane {
            fid: 1,
            centerline: vec![[664_700.0, 3_999_406.0], [664_800.0, 3_999_406.0]],
            left_boundary: vec![[664_700.0, 3_999_408.0], [664_800.0, 3_999_408.0]],
            right_boundary: vec![[664_700.0, 3_999_404.0], [664_800.0, 3_999_404.0]],
            ..Default::default()
        }],
        connectors: vec![LaneConnector {
            fid: 100,
            centerline: vec![[664_800.0, 3_999_406.0], [664_820.0, 3_999_404.0]],
            has_traffic_light: true,
            ..Default::default()
        }],
        ..Default::default()
    };
    m.rebuild_lookups();
    m
}

#[test]
fn python_mcap_reads_every_message_of_an_export() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("export.mcap");
    let log = small_log();
    let mut w = McapLogWriter::create(&p).unwrap();
    w.write_log(&log, Some(&tiny_map()), 0..6).unwrap();
    let stamps: Vec<i64> = log.frames.iter().map(|f| f.timestamp_us).collect();
    let plans: Vec<Vec<Pose2>> = (0..6)
        .map(|i| {
            (0..8)
                .map(|k| Pose2 {
                    x: 664_700.0 + k as f64,
                    y: 3_999_400.0,
                    heading: 0.1 * i as f64,
                })
                .collect()
        })
        .collect();
    w.write_trajectory_topic("/plan", &stamps, &plans).unwrap();
    w.write_trajectory_topic("/ground_truth", &stamps[..2], &plans[..2])
        .unwrap();
    let metrics: BTreeMap<String, f64> = [
        ("progress".to_string(), 0.75),
        ("collision".to_string(), 0.0),
    ]
    .into();
    w.write_metrics(stamps[5], "scenario-x", &metrics).unwrap();
    assert!(
        w.write_trajectory_topic("/routes", &stamps, &plans[..1])
            .is_err()
    );
    let stats = w.finish().unwrap();
    let (ok, stdout, stderr) = run_check(&p);
    assert!(ok, "check_mcap.py failed:\n{stderr}\n{stdout}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["messages"], stats.messages);
    let per: BTreeMap<String, u64> = serde_json::from_value(v["per_topic"].clone()).unwrap();
    assert_eq!(per, stats.per_topic);
    // hand-counted: 6 frames × (tf, ego, agents, objects, lights), light markers on the 4
    // changes of the light set (frames 0, 1, 4, 5), map once, 2 scenes, 2 tag frames,
    // 6 + 2 trajectories, 1 metrics record
    assert_eq!(stats.messages, 6 * 5 + 4 + 1 + 2 + 2 + 8 + 1);
    assert_eq!(per["/plan"], 6);
    assert_eq!(per["/traffic_lights/markers"], 4);
}

#[test]
fn python_check_rejects_a_message_without_required_fields() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.mcap");
    let chans = [Chan {
        topic: "/ego/pose",
        schema: "foxglove.PoseInFrame",
        encoding: "json",
    }];
    // no `pose` field
    let m = format!(r#"{{"timestamp":{},"frame_id":"map"}}"#, stamp_json(T0));
    raw_mcap(&p, &chans, &[(0, (T0 * 1000) as u64, m)], None);
    let (ok, _, stderr) = run_check(&p);
    assert!(!ok);
    assert!(stderr.contains("missing required ['pose']"), "{stderr}");
    // wrong schema name on a well-known topic
    let chans = [Chan {
        topic: "/tf",
        schema: "foxglove.PoseInFrame",
        encoding: "json",
    }];
    let m = format!(
        r#"{{"timestamp":{},"frame_id":"map","pose":{{}}}}"#,
        stamp_json(T0)
    );
    raw_mcap(&p, &chans, &[(0, (T0 * 1000) as u64, m)], None);
    let (ok, _, stderr) = run_check(&p);
    assert!(!ok);
    assert!(
        stderr.contains("expected ('foxglove.FrameTransform',)"),
        "{stderr}"
    );
}
