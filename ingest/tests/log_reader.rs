//! Reading known values back from hand-built nuPlan log DBs.

#[path = "common/logdb.rs"]
mod logdb;

use carp_ingest::log::{Category, read_log, read_log_summary, read_log_with_stats};
use carp_ingest::map::TrafficLightStatus;
use logdb::{Db, kind};

const LOG_FILE: &str = "2021.05.12.22.00.38_veh-35_01008_01518.db";

/// Quaternion with yaw 1.0, pitch 0.02, roll 0.03 (ZYX composition qz·qy·qx), computed in Python.
const Q_PITCH_ROLL: [f64; 4] = [
    0.8775118718126681,
    0.008368950489406921,
    0.015965445963015707,
    0.47921600560784205,
];
/// pyquaternion yaw of Q_PITCH_ROLL: atan2(2(wz − xy), 1 − 2(y² + z²)) in Python `math`.
/// (The textbook `+xy` form gives 1.0 exactly, so this value pins the minus sign.)
const YAW_PITCH_ROLL: f64 = 0.9997110443999235;
/// pyquaternion yaw of the unnormalised (0.9, 0.1, 0.2, 0.3), normalised first, in Python
/// `math` (the `+xy` form would give 0.6989996140390012).
const YAW_UNNORMALISED: f64 = 0.6270706625890183;

fn build(dir: &std::path::Path) -> Db {
    let db = Db::create(dir, LOG_FILE, 8, "us-ma-boston.gpkg");
    // Scenes inserted out of name order.
    db.scene(1, "scene-b", Some(100), "1 2,3");
    db.scene(0, "scene-a", None, "  7 ,, 8 ");
    db.pose(
        0,
        1_000_007,
        [664_700.25, 3_999_400.5],
        [0.9, 0.1, 0.2, 0.3],
        [3.0, -0.25],
        [0.5, 0.125],
        0.0625,
    );
    db.pose(
        1,
        2_000_013,
        [664_701.0, 3_999_401.0],
        Q_PITCH_ROLL,
        [1.0, 0.0],
        [0.0, 0.0],
        0.0,
    );
    db.pose(
        2,
        2_999_990,
        [664_702.0, 3_999_402.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0],
        [0.0, 0.0],
        0.0,
    );
    let h = 0.25_f64; // goal heading 0.5
    db.pose(
        100,
        9_000_000,
        [10.0, 20.0],
        [h.cos(), 0.0, 0.0, h.sin()],
        [0.0, 0.0],
        [0.0, 0.0],
        0.0,
    );
    // lidar_pcs inserted out of time order; their poses' timestamps differ from theirs.
    db.pc(2, 3_000_000, 1, 2);
    db.pc(0, 1_000_000, 0, 0);
    db.pc(1, 2_000_000, 0, 1);
    db.track(5, 0, [2.0, 4.5, 1.6]); // vehicle
    db.track(3, 2, [0.7, 0.7, 1.8]); // pedestrian
    db.track(9, 3, [0.3, 0.3, 0.8]); // traffic_cone
    db.bbox(0, 0, Some(5), 1.5, 2.5, 0.3);
    db.bbox(1, 0, Some(3), -4.0, 6.0, -1.0);
    db.bbox(2, 1, Some(3), -4.1, 6.1, -1.0);
    db.bbox(3, 1, Some(9), 8.0, 8.0, 0.0);
    db.bbox(4, 1, None, 0.0, 0.0, 0.0);
    db.light(0, 1, 200, "red");
    db.light(1, 1, 100, "green");
    db.light(2, 0, 300, "flashing");
    db.light(3, 2, 100, "yellow");
    db.tag(0, 1, "stationary");
    db.tag(1, 1, "changing_lane");
    db.tag(2, 0, "on_intersection");
    db
}

#[test]
fn log_row_scenes_and_goals() {
    let dir = tempfile::tempdir().unwrap();
    let db = build(dir.path());
    let log = read_log(&db.path).unwrap();
    assert_eq!(log.meta.log_name, "2021.05.12.22.00.38_veh-35_01008_01518");
    assert_eq!(log.meta.map_name, "us-ma-boston");
    assert_eq!(log.meta.location, "las_vegas");
    assert_eq!(log.meta.vehicle_name, "veh-35");
    assert_eq!(log.meta.timestamp_us, 1_620_858_198_000_000);
    assert_eq!(log.meta.token.0, db.t(kind::LOG, 0));
    // Ordered by name, not insertion.
    let names: Vec<_> = log.scenes.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["scene-a", "scene-b"]);
    assert_eq!(log.scenes[0].roadblock_ids, [7, 8]);
    assert_eq!(log.scenes[1].roadblock_ids, [1, 2, 3]);
    assert_eq!(log.scenes[0].goal, None);
    let g = log.scenes[1].goal.unwrap();
    assert_eq!((g.x, g.y), (10.0, 20.0));
    assert!((g.heading - 0.5).abs() < 1e-12);
}

#[test]
fn frames_use_lidar_pc_time_and_linked_ego_pose() {
    let dir = tempfile::tempdir().unwrap();
    let db = build(dir.path());
    let log = read_log(&db.path).unwrap();
    let ts: Vec<_> = log.frames.iter().map(|f| f.timestamp_us).collect();
    assert_eq!(ts, [1_000_000, 2_000_000, 3_000_000]);
    let tokens: Vec<_> = log.frames.iter().map(|f| f.token.0.clone()).collect();
    assert_eq!(
        tokens,
        [db.t(kind::PC, 0), db.t(kind::PC, 1), db.t(kind::PC, 2)]
    );
    assert_eq!(
        log.frames.iter().map(|f| f.scene).collect::<Vec<_>>(),
        [0, 0, 1]
    );
    let e = log.frames[0].ego;
    assert_eq!((e.x, e.y), (664_700.25, 3_999_400.5));
    assert_eq!(
        (e.vx, e.vy, e.ax, e.ay, e.yaw_rate),
        (3.0, -0.25, 0.5, 0.125, 0.0625)
    );
    assert!(
        (e.heading - YAW_UNNORMALISED).abs() < 1e-12,
        "{}",
        e.heading
    );
    let h1 = log.frames[1].ego.heading;
    assert!((h1 - YAW_PITCH_ROLL).abs() < 1e-12, "{h1}");
    assert!((h1 - 1.0).abs() > 2e-4, "must not be the textbook +xy form");
    // q = (0, 0, 0, 1): atan2(0, -1) = +π, inside (-π, π].
    assert_eq!(log.frames[2].ego.heading, std::f64::consts::PI);
}

#[test]
fn boxes_tracks_categories_lights_and_tags() {
    let dir = tempfile::tempdir().unwrap();
    let db = build(dir.path());
    let (log, stats) = read_log_with_stats(&db.path).unwrap();
    assert_eq!(stats.boxes_without_track, 1);
    assert_eq!(log.boxes.len(), 4);
    let counts: Vec<_> = (0..3).map(|i| log.boxes_of(i).len()).collect();
    assert_eq!(counts, [2, 2, 0]);
    // Tracks by first appearance in boxes sorted by (frame, track token): 3, 5, then 9.
    let tracks: Vec<_> = log
        .tracks
        .iter()
        .map(|t| (t.token.0.clone(), t.category))
        .collect();
    assert_eq!(
        tracks,
        [
            (db.t(kind::TRACK, 3), Category::Pedestrian),
            (db.t(kind::TRACK, 5), Category::Vehicle),
            (db.t(kind::TRACK, 9), Category::TrafficCone),
        ]
    );
    assert_eq!((log.tracks[0].width, log.tracks[0].height), (0.7, 1.8));
    let f0 = log.boxes_of(0);
    assert_eq!(
        (f0[0].track, f0[0].x, f0[0].y, f0[0].yaw),
        (0, -4.0, 6.0, -1.0)
    );
    let b = f0[1];
    assert_eq!((b.track, b.x, b.y, b.yaw), (1, 1.5, 2.5, 0.3));
    assert_eq!(
        (b.vx, b.vy, b.width, b.length, b.height),
        (1.5, -0.5, 2.0, 4.5, 1.6)
    );
    let f1: Vec<_> = log.boxes_of(1).iter().map(|b| (b.track, b.x)).collect();
    assert_eq!(f1, [(0, -4.1), (2, 8.0)]);
    // Lights sorted by (frame, fid), text mapped like the devkit.
    let lights: Vec<_> = log
        .traffic_lights
        .iter()
        .map(|l| (l.frame, l.connector_fid, l.status))
        .collect();
    assert_eq!(
        lights,
        [
            (0, 300, TrafficLightStatus::Unknown),
            (1, 100, TrafficLightStatus::Green),
            (1, 200, TrafficLightStatus::Red),
            (2, 100, TrafficLightStatus::Yellow),
        ]
    );
    assert_eq!(log.lights_of(1).len(), 2);
    let tags: Vec<_> = log
        .tags
        .iter()
        .map(|t| (t.frame, t.kind.as_str()))
        .collect();
    assert_eq!(
        tags,
        [
            (0, "on_intersection"),
            (1, "changing_lane"),
            (1, "stationary")
        ]
    );
}

#[test]
fn summary_matches_full_read() {
    let dir = tempfile::tempdir().unwrap();
    let db = build(dir.path());
    let log = read_log(&db.path).unwrap();
    let s = read_log_summary(&db.path).unwrap();
    assert_eq!(s.meta, log.meta);
    assert_eq!(s.scenes, log.scenes);
    assert_eq!(s.tags, log.tags);
    let a: Vec<_> = s
        .frames
        .iter()
        .map(|f| (f.token.clone(), f.timestamp_us, f.scene))
        .collect();
    let b: Vec<_> = log
        .frames
        .iter()
        .map(|f| (f.token.clone(), f.timestamp_us, f.scene))
        .collect();
    assert_eq!(a, b);
}

#[test]
fn four_byte_tokens_are_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let db = Db::create(dir.path(), "short.db", 4, "sg-one-north");
    db.scene(0, "s", Some(0), "");
    db.pose(
        0,
        5,
        [1.0, 2.0],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0],
        [0.0, 0.0],
        0.0,
    );
    db.pc(0x0a0b0c, 5, 0, 0);
    db.track(1, 1, [0.5, 1.5, 1.2]);
    db.bbox(0, 0x0a0b0c, Some(1), 0.0, 0.0, 0.0);
    let log = read_log(&db.path).unwrap();
    assert_eq!(log.frames[0].token.hex(), "040a0b0c");
    assert_eq!(log.tracks[0].category, Category::Bicycle);
    assert_eq!(log.boxes_of(0).len(), 1);
    assert!(log.scenes[0].roadblock_ids.is_empty());
}
