//! DB → LogData → MCAP → LogData round trips (generated nuPlan-format data and a hand-built
//! log), partial exports, the index over `.mcap` files, and the recording convention's derived
//! tokens and scenes.

#[path = "common/mcapfix.rs"]
mod mcapfix;

use std::path::PathBuf;
use std::sync::OnceLock;

use carp_ingest::index::{ScenarioFilter, build_index, find_log_dbs, find_log_files};
use carp_ingest::log::{read_any, read_any_summary, read_log, read_log_summary};
use carp_ingest::map::read_map;
use carp_ingest::mcap::{ExportStats, export_log_mcap, read_mcap_log, read_mcap_log_with_stats};
use carp_synth::{SynthOptions, SynthReport, synth};
use mcapfix::*;

/// One generated log (2 minutes) shared by the tests.
fn data() -> &'static (tempfile::TempDir, SynthReport) {
    static D: OnceLock<(tempfile::TempDir, SynthReport)> = OnceLock::new();
    D.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let r = synth(&SynthOptions {
            out: dir.path().to_path_buf(),
            seed: 5,
            logs: 1,
            minutes_per_log: 2.0,
            location: "us-nv-las-vegas-strip".into(),
            agent_density: 1.0,
        })
        .unwrap();
        (dir, r)
    })
}

/// The generated log exported once (with its map) into a folder of its own.
fn exported() -> &'static (PathBuf, ExportStats) {
    static E: OnceLock<(PathBuf, ExportStats)> = OnceLock::new();
    E.get_or_init(|| {
        let (dir, r) = data();
        let log = read_log(&r.db_paths[0]).unwrap();
        let version = r.gpkg_path.parent().unwrap().file_name().unwrap();
        let map = read_map(
            &r.gpkg_path,
            "us-nv-las-vegas-strip",
            &version.to_string_lossy(),
        )
        .unwrap();
        let sub = dir.path().join("mcap_only");
        std::fs::create_dir_all(&sub).unwrap();
        let out = sub.join(format!("{}.mcap", log.meta.log_name));
        let stats = export_log_mcap(&log, Some(&map), 0..log.frames.len(), &out).unwrap();
        (out, stats)
    })
}

#[test]
fn generated_db_round_trips_through_mcap() {
    let (_, r) = data();
    let db = &r.db_paths[0];
    let log = read_log(db).unwrap();
    assert!(log.frames.len() >= 2000 && !log.boxes.is_empty() && !log.traffic_lights.is_empty());
    let (out, stats) = exported();
    let n = log.frames.len() as u64;
    for t in ["/ego/pose", "/tf", "/agents", "/objects", "/traffic_lights"] {
        assert_eq!(stats.per_topic[t], n, "{t}");
    }
    assert_eq!(stats.per_topic["/map"], 1);
    assert_eq!(stats.per_topic["/scenes"], log.scenes.len() as u64);
    let (back, rs) = read_mcap_log_with_stats(out).unwrap();
    assert_same_log(&log, &back);
    // visual topics are skipped and counted
    assert_eq!(rs.ignored_topics["/map"], 1);
    assert_eq!(rs.ignored_topics["/tf"], n);
    assert_eq!(rs.ignored_topics["/agents"], n);
    assert_eq!(rs.messages, stats.messages);
    // the summary path the index uses agrees with the DB's
    assert_same_summary(
        &read_any_summary(out).unwrap(),
        &read_log_summary(db).unwrap(),
    );
    assert_same_log(&read_any(out).unwrap(), &log);
}

#[test]
fn index_over_mcap_matches_index_over_db() {
    let (_, r) = data();
    let db = &r.db_paths[0];
    let (out, _) = exported();
    let sub = out.parent().unwrap();
    assert!(find_log_dbs(sub).unwrap().is_empty());
    assert_eq!(find_log_files(sub).unwrap(), vec![out.clone()]);
    let f = ScenarioFilter::default();
    let a = build_index(std::slice::from_ref(db), &f, 20);
    let b = build_index(std::slice::from_ref(out), &f, 20);
    assert!(b.skipped.is_empty(), "{:?}", b.skipped);
    assert!(!a.rows.is_empty());
    assert_eq!(a.lidar_pc_rows, b.lidar_pc_rows);
    let strip = |rows: Vec<carp_ingest::index::IndexRow>| {
        rows.into_iter()
            .map(|mut x| {
                x.db_path.clear();
                x
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(a.rows), strip(b.rows));
}

#[test]
fn hand_built_log_round_trips_exactly_and_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let log = small_log();
    let (p, q) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    let s = export_log_mcap(&log, None, 0..6, &p).unwrap();
    export_log_mcap(&log, None, 0..6, &q).unwrap();
    assert_eq!(std::fs::read(&p).unwrap(), std::fs::read(&q).unwrap());
    assert_eq!(s.bytes, std::fs::metadata(&p).unwrap().len());
    // 6 × (tf, ego, agents, objects, lights) + 2 scenes + 2 tag frames; no map topics.
    assert_eq!(s.messages, 6 * 5 + 2 + 2);
    let back = read_mcap_log(&p).unwrap();
    assert_same_log(&log, &back);
    // track with token 01.. first appears in frame 1 after aa.. and cc.. (frame 0): index 2
    assert_eq!(back.tracks[2].token, tok(0x01));
    assert_eq!(
        back.tracks[0].width, 2.0,
        "track size, not the wider box of frame 1"
    );
}

#[test]
fn partial_export_reads_back_the_frame_slice() {
    let dir = tempfile::tempdir().unwrap();
    let log = small_log();
    let p = dir.path().join("part.mcap");
    export_log_mcap(&log, None, 2..5, &p).unwrap();
    let back = read_mcap_log(&p).unwrap();
    assert_eq!(back.frames, log.frames[2..5].to_vec());
    assert_eq!(back.scenes.len(), 2);
    // slice frame 0 (= frame 2) holds aa, cc and 01: renumbered by token order 01, aa, cc
    let toks: Vec<_> = back.tracks.iter().map(|t| t.token.clone()).collect();
    assert_eq!(toks, vec![tok(0x01), tok(0xaa), tok(0xcc)]);
    assert_eq!(back.boxes.len(), 3 + 1 + 1);
    assert_eq!(back.traffic_lights.len(), 1);
    assert_eq!(
        back.traffic_lights[0].frame, 2,
        "light of frame 4 is frame 2 of the slice"
    );
    assert!(back.tags.is_empty());
    assert!(export_log_mcap(&log, None, 4..9, &p).is_err());
    assert!(export_log_mcap(&log, None, 3..3, &p).is_err());
}

#[test]
fn recording_without_tokens_gets_derived_tokens_and_20s_scenes() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("fleet-rec.mcap");
    let chans = [
        Chan {
            topic: "/ego/pose",
            schema: "carp.EgoState",
            encoding: "json",
        },
        Chan {
            topic: "/objects",
            schema: "carp.TrackedObjects",
            encoding: "json",
        },
        Chan {
            topic: "/camera",
            schema: "",
            encoding: "cdr",
        },
    ];
    // frames at 0 s, 10 s, 19.95 s, 20 s, 45 s after T0 → derived scenes 0, 0, 0, 1, 2
    let offs = [0i64, 10_000_000, 19_950_000, 20_000_000, 45_000_000];
    let mut msgs: Vec<(usize, u64, String)> = offs
        .iter()
        .map(|o| {
            (
                0,
                ((T0 + o) * 1000) as u64,
                ego_state_json(T0 + o, 1.0, 2.0, 0.5),
            )
        })
        .collect();
    let obj = format!(
        r#"{{"timestamp":{},"objects":[
        {{"id":"car-7","class":"vehicle","x":1,"y":2,"yaw":0,"vx":0,"vy":0,"length":4,"width":2,"height":1.5}},
        {{"id":"0a0b","class":"bicycle","x":3,"y":4,"yaw":0,"vx":0,"vy":0,"length":2,"width":1,"height":1.5}}]}}"#,
        stamp_json(T0 + 10_000_000)
    );
    msgs.push((1, 0, obj));
    msgs.push((2, 5, "binary".into()));
    raw_mcap(&p, &chans, &msgs, Some(&[("map_name", "us-ma-boston")]));
    let (log, stats) = read_mcap_log_with_stats(&p).unwrap();
    assert_eq!(stats.ignored_topics.get("/camera"), Some(&1));
    assert_eq!(
        log.meta.log_name, "fleet-rec",
        "file stem when metadata has no log_name"
    );
    assert_eq!(log.meta.map_name, "us-ma-boston");
    assert_eq!(log.meta.timestamp_us, T0);
    let h = |s: &str| blake3::hash(s.as_bytes()).as_bytes()[..8].to_vec();
    assert_eq!(log.meta.token.0, h("log:fleet-rec"));
    assert_eq!(
        log.frames[1].token.0,
        h(&format!("fleet-rec:{}", T0 + 10_000_000))
    );
    let scenes: Vec<u32> = log.frames.iter().map(|f| f.scene).collect();
    assert_eq!(scenes, vec![0, 0, 0, 1, 2]);
    assert_eq!(log.scenes[2].name, "fleet-rec-scene-000002");
    assert_eq!(log.scenes[1].token.0, h("scene:fleet-rec:1"));
    // hex ids are tokens, others are hashed; tracks ordered by token within the frame
    let mut want = vec![vec![0x0a, 0x0b], h("track:car-7")];
    want.sort();
    let got: Vec<_> = log.tracks.iter().map(|t| t.token.0.clone()).collect();
    assert_eq!(got, want);
    assert_eq!(log.boxes_of(1).len(), 2);
    assert!(log.boxes_of(0).is_empty());
    assert_eq!(log.frames[0].ego.vx, 1.5);
}
