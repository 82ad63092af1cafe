//! Scenario index over fixture logs: scene trimming, types, spacing, selection filters, and a
//! batch with bad logs.

#[path = "common/logdb.rs"]
mod logdb;

use std::path::PathBuf;

use carp_ingest::index::{ScenarioFilter, build_index, find_log_dbs};
use logdb::{Db, grid_log, grid_ts, kind, tok};

/// 7 scenes × 4 frames: kept scenes are 2, 3, 4 → frames 8..=19. Tags: pc 9 has
/// `stationary` + `changing_lane`, pc 10 `behind_bike`, pc 2 (a dropped scene) `stationary`.
fn tagged_log(dir: &std::path::Path, name: &str) -> Db {
    let db = grid_log(dir, name, 7, 4);
    db.tag(0, 9, "stationary");
    db.tag(1, 9, "changing_lane");
    db.tag(2, 10, "behind_bike");
    db.tag(3, 2, "stationary");
    db
}

fn pc_hex(i: u32) -> String {
    hex::encode(tok(8, kind::PC, i))
}

#[test]
fn first_and_last_two_scenes_are_dropped_and_max_tag_wins() {
    let dir = tempfile::tempdir().unwrap();
    let db = tagged_log(dir.path(), "log-a.db");
    let r = build_index(
        std::slice::from_ref(&db.path),
        &ScenarioFilter::default(),
        1,
    );
    assert!(r.skipped.is_empty());
    assert_eq!(r.lidar_pc_rows, 28);
    let tokens: Vec<_> = r.rows.iter().map(|x| x.token.clone()).collect();
    assert_eq!(tokens, (8..20).map(pc_hex).collect::<Vec<_>>());
    let types: Vec<_> = r.rows.iter().map(|x| x.scenario_type.as_str()).collect();
    let mut expected = vec!["unknown"; 12];
    expected[1] = "stationary"; // pc 9: MAX(changing_lane, stationary)
    expected[2] = "behind_bike"; // pc 10
    assert_eq!(types, expected);
    let first = &r.rows[0];
    assert_eq!(first.log_name, "log-a");
    assert_eq!(first.location, "us-nv-las-vegas-strip");
    assert_eq!(first.db_path, db.path.to_string_lossy());
    assert_eq!(first.timestamp_us, grid_ts(8));
    assert_eq!(first.scene_name, "scene-002");
    assert_eq!(first.roadblock_ids, [2]);
    assert_eq!(r.rows[11].scene_name, "scene-004");
}

#[test]
fn type_filter_applies_before_max() {
    let dir = tempfile::tempdir().unwrap();
    let db = tagged_log(dir.path(), "log-a.db");
    let f = ScenarioFilter {
        scenario_types: Some(vec!["changing_lane".into(), "behind_bike".into()]),
        ..Default::default()
    };
    let r = build_index(std::slice::from_ref(&db.path), &f, 1);
    let got: Vec<_> = r
        .rows
        .iter()
        .map(|x| (x.token.clone(), x.scenario_type.as_str()))
        .collect();
    // pc 9's `changing_lane` is no longer hidden behind `stationary`; untagged pcs are dropped.
    assert_eq!(
        got,
        [(pc_hex(9), "changing_lane"), (pc_hex(10), "behind_bike")]
    );
}

#[test]
fn spacing_counts_rows_from_the_log_start() {
    let dir = tempfile::tempdir().unwrap();
    let db = tagged_log(dir.path(), "log-a.db");
    let tokens = |spacing| {
        build_index(
            std::slice::from_ref(&db.path),
            &ScenarioFilter::default(),
            spacing,
        )
        .rows
        .into_iter()
        .map(|x| x.token)
        .collect::<Vec<_>>()
    };
    // Rows 8..=19 that are multiples of the spacing.
    assert_eq!(tokens(5), [pc_hex(10), pc_hex(15)]);
    assert_eq!(tokens(3), [pc_hex(9), pc_hex(12), pc_hex(15), pc_hex(18)]);
    assert_eq!(tokens(0).len(), 12, "spacing 0 behaves as 1");
}

#[test]
fn fewer_than_five_scenes_give_no_candidates() {
    let dir = tempfile::tempdir().unwrap();
    let db = grid_log(dir.path(), "short.db", 4, 3);
    let r = build_index(
        std::slice::from_ref(&db.path),
        &ScenarioFilter::default(),
        1,
    );
    assert!(r.rows.is_empty());
    assert_eq!(r.lidar_pc_rows, 12);
}

#[test]
fn remove_invalid_goals_drops_scenes_without_goal() {
    let dir = tempfile::tempdir().unwrap();
    let db = tagged_log(dir.path(), "log-a.db");
    // scene 3 (frames 12..=15): NULL goal; scene 4: dangling goal.
    db.conn
        .execute(
            "UPDATE scene SET goal_ego_pose_token = NULL WHERE token = ?1",
            [db.t(kind::SCENE, 3)],
        )
        .unwrap();
    db.conn
        .execute(
            "UPDATE scene SET goal_ego_pose_token = ?1 WHERE token = ?2",
            [db.t(kind::POSE, 9999), db.t(kind::SCENE, 4)],
        )
        .unwrap();
    let f = ScenarioFilter {
        remove_invalid_goals: true,
        ..Default::default()
    };
    let r = build_index(std::slice::from_ref(&db.path), &f, 1);
    let tokens: Vec<_> = r.rows.iter().map(|x| x.token.clone()).collect();
    assert_eq!(tokens, (8..12).map(pc_hex).collect::<Vec<_>>());
    let all = build_index(
        std::slice::from_ref(&db.path),
        &ScenarioFilter::default(),
        1,
    );
    assert_eq!(all.rows.len(), 12);
}

#[test]
fn log_map_and_token_filters() {
    let dir = tempfile::tempdir().unwrap();
    let a = tagged_log(dir.path(), "log-a.db");
    let b = Db::create(dir.path(), "log-b.db", 8, "us-ma-boston");
    for s in 0..5 {
        b.scene(s, &format!("s{s}"), None, "");
        b.pose(
            s,
            grid_ts(s),
            [0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0],
            [0.0, 0.0],
            0.0,
        );
        b.pc(s, grid_ts(s), s, s);
    }
    let dbs = vec![a.path.clone(), b.path.clone()];
    let all = build_index(&dbs, &ScenarioFilter::default(), 1);
    assert_eq!(all.rows.len(), 13); // 12 from a + pc 2 of b (scene s2)
    let only = |f: ScenarioFilter| {
        let r = build_index(&dbs, &f, 1);
        let mut logs: Vec<_> = r.rows.iter().map(|x| x.log_name.clone()).collect();
        logs.dedup();
        (logs, r.rows.len(), r.lidar_pc_rows)
    };
    let f = ScenarioFilter {
        log_names: Some(vec!["log-b".into()]),
        ..Default::default()
    };
    assert_eq!(
        only(f),
        (vec!["log-b".to_string()], 1, 5),
        "log-a is not even read"
    );
    let f = ScenarioFilter {
        map_names: Some(vec!["us-nv-las-vegas-strip".into()]),
        ..Default::default()
    };
    assert_eq!(only(f), (vec!["log-a".to_string()], 12, 33));
    let f = ScenarioFilter {
        scenario_tokens: Some(vec![pc_hex(11).to_uppercase(), pc_hex(2)]),
        ..Default::default()
    };
    let r = build_index(&dbs, &f, 1);
    let got: Vec<_> = r
        .rows
        .iter()
        .map(|x| (x.log_name.as_str(), x.token.clone()))
        .collect();
    assert_eq!(got, [("log-a", pc_hex(11)), ("log-b", pc_hex(2))]);
}

#[test]
fn bad_logs_are_skipped_with_reasons_and_good_ones_indexed() {
    let dir = tempfile::tempdir().unwrap();
    let a = tagged_log(dir.path(), "log-a.db");
    let c = tagged_log(dir.path(), "log-c.db");
    let garbage = dir.path().join("log-b.db");
    std::fs::write(&garbage, vec![0x5au8; 8192]).unwrap();
    let broken = tagged_log(dir.path(), "log-d.db");
    broken
        .conn
        .execute_batch("DROP TABLE scenario_tag")
        .unwrap();
    let dbs = vec![
        a.path.clone(),
        garbage.clone(),
        c.path.clone(),
        broken.path.clone(),
    ];
    let r = build_index(&dbs, &ScenarioFilter::default(), 1);
    let logs: Vec<_> = r.rows.iter().map(|x| x.log_name.as_str()).collect();
    assert_eq!(logs.len(), 24);
    assert!(logs[..12].iter().all(|l| *l == "log-a") && logs[12..].iter().all(|l| *l == "log-c"));
    assert_eq!(r.lidar_pc_rows, 56);
    let skipped: Vec<_> = r
        .skipped
        .iter()
        .map(|s| (s.path.clone(), s.reason_code.as_str()))
        .collect();
    assert_eq!(
        skipped,
        [(garbage, "sqlite"), (broken.path.clone(), "missing_table")]
    );
    assert!(
        r.skipped[1].message.contains("scenario_tag"),
        "{}",
        r.skipped[1].message
    );
    assert!(
        r.skipped[0].message.contains("log-b.db"),
        "{}",
        r.skipped[0].message
    );
}

#[test]
fn output_order_does_not_depend_on_input_order() {
    let dir = tempfile::tempdir().unwrap();
    let a = tagged_log(dir.path(), "log-a.db");
    let b = tagged_log(dir.path(), "log-b.db");
    let f = ScenarioFilter::default();
    let r1 = build_index(&[a.path.clone(), b.path.clone()], &f, 2);
    let r2 = build_index(&[b.path.clone(), a.path.clone()], &f, 2);
    assert_eq!(r1.rows, r2.rows);
    assert_eq!(r1.rows[0].log_name, "log-a");
    assert_eq!(r1.rows.len(), 12);
}

#[test]
fn find_log_dbs_accepts_flat_and_split_layouts() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for p in [
        "z.db",
        "a.db",
        "notes.txt",
        "splits/mini/c.db",
        "splits/trainval/b.db",
        "trainval/e.db",
        "sensor_blobs/log/x.db",
        "splits/mini/deeper/too/far.db",
    ] {
        let p = d.join(p);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, b"").unwrap();
    }
    let got: Vec<PathBuf> = find_log_dbs(d)
        .unwrap()
        .into_iter()
        .map(|p| p.strip_prefix(d).unwrap().to_path_buf())
        .collect();
    let want: Vec<PathBuf> = [
        "a.db",
        "splits/mini/c.db",
        "splits/trainval/b.db",
        "trainval/e.db",
        "z.db",
    ]
    .iter()
    .map(PathBuf::from)
    .collect();
    assert_eq!(got, want);
    assert!(find_log_dbs(&d.join("missing")).is_err());
}
