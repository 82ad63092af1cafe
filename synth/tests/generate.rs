//! End-to-end tests of the generator: schema of the log DB against nuplan-format §1.3, GPKG
//! structure against §2.3, determinism, and physical sanity of what was simulated.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::OnceLock;

use carp_synth::{SynthOptions, SynthReport, synth};
use rusqlite::Connection;

/// One shared small data set (1 log × 1 minute) so the suite stays fast.
fn data() -> &'static (tempfile::TempDir, SynthReport) {
    static D: OnceLock<(tempfile::TempDir, SynthReport)> = OnceLock::new();
    D.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let r = synth(&SynthOptions {
            out: dir.path().to_path_buf(),
            seed: 11,
            logs: 1,
            minutes_per_log: 1.0,
            location: "us-nv-las-vegas-strip".into(),
            agent_density: 1.0,
        })
        .unwrap();
        (dir, r)
    })
}

fn columns(conn: &Connection, table: &str) -> Vec<(String, String, bool, bool)> {
    let mut st = conn
        .prepare(&format!("PRAGMA table_info(\"{table}\")"))
        .unwrap();
    st.query_map([], |r| {
        Ok((
            r.get::<_, String>(1)?,
            r.get::<_, String>(2)?,
            r.get::<_, i64>(3)? != 0,
            r.get::<_, i64>(5)? != 0,
        ))
    })
    .unwrap()
    .map(|r| r.unwrap())
    .collect()
}

/// The 12 tables and their columns, copied from nuplan-format §1.3 (name, declared type,
/// NOT NULL, primary key). `BLOB(8)` in the doc is the 8-byte convention of a plain BLOB.
/// (column, declared type, NOT NULL, primary key).
type Col = (&'static str, &'static str, bool, bool);

const DOC_TABLES: &[(&str, &[Col])] = &[
    (
        "log",
        &[
            ("token", "BLOB", true, true),
            ("vehicle_name", "VARCHAR(64)", false, false),
            ("date", "VARCHAR(64)", false, false),
            ("timestamp", "INTEGER", false, false),
            ("logfile", "VARCHAR(64)", false, false),
            ("location", "VARCHAR(64)", false, false),
            ("map_version", "VARCHAR(64)", false, false),
        ],
    ),
    (
        "ego_pose",
        &[
            ("token", "BLOB", true, true),
            ("timestamp", "INTEGER", false, false),
            ("x", "FLOAT", false, false),
            ("y", "FLOAT", false, false),
            ("z", "FLOAT", false, false),
            ("qw", "FLOAT", false, false),
            ("qx", "FLOAT", false, false),
            ("qy", "FLOAT", false, false),
            ("qz", "FLOAT", false, false),
            ("vx", "FLOAT", false, false),
            ("vy", "FLOAT", false, false),
            ("vz", "FLOAT", false, false),
            ("acceleration_x", "FLOAT", false, false),
            ("acceleration_y", "FLOAT", false, false),
            ("acceleration_z", "FLOAT", false, false),
            ("angular_rate_x", "FLOAT", false, false),
            ("angular_rate_y", "FLOAT", false, false),
            ("angular_rate_z", "FLOAT", false, false),
            ("epsg", "INTEGER", false, false),
            ("log_token", "BLOB", true, false),
        ],
    ),
    (
        "lidar",
        &[
            ("token", "BLOB", true, true),
            ("log_token", "BLOB", true, false),
            ("channel", "VARCHAR(64)", false, false),
            ("model", "VARCHAR(64)", false, false),
            ("translation", "BLOB", false, false),
            ("rotation", "BLOB", false, false),
        ],
    ),
    (
        "lidar_pc",
        &[
            ("token", "BLOB", true, true),
            ("next_token", "BLOB", false, false),
            ("prev_token", "BLOB", false, false),
            ("ego_pose_token", "BLOB", true, false),
            ("lidar_token", "BLOB", true, false),
            ("scene_token", "BLOB", true, false),
            ("filename", "VARCHAR(128)", false, false),
            ("timestamp", "INTEGER", false, false),
        ],
    ),
    (
        "lidar_box",
        &[
            ("token", "BLOB", true, true),
            ("lidar_pc_token", "BLOB", true, false),
            ("track_token", "BLOB", false, false),
            ("next_token", "BLOB", false, false),
            ("prev_token", "BLOB", false, false),
            ("x", "FLOAT", false, false),
            ("y", "FLOAT", false, false),
            ("z", "FLOAT", false, false),
            ("width", "FLOAT", false, false),
            ("length", "FLOAT", false, false),
            ("height", "FLOAT", false, false),
            ("vx", "FLOAT", false, false),
            ("vy", "FLOAT", false, false),
            ("vz", "FLOAT", false, false),
            ("yaw", "FLOAT", false, false),
            ("confidence", "FLOAT", false, false),
        ],
    ),
    (
        "track",
        &[
            ("token", "BLOB", true, true),
            ("category_token", "BLOB", true, false),
            ("width", "FLOAT", false, false),
            ("length", "FLOAT", false, false),
            ("height", "FLOAT", false, false),
        ],
    ),
    (
        "category",
        &[
            ("token", "BLOB", true, true),
            ("name", "VARCHAR(64)", false, false),
            ("description", "TEXT", false, false),
        ],
    ),
    (
        "scene",
        &[
            ("token", "BLOB", true, true),
            ("log_token", "BLOB", true, false),
            ("name", "TEXT", false, false),
            ("goal_ego_pose_token", "BLOB", false, false),
            ("roadblock_ids", "TEXT", false, false),
        ],
    ),
    (
        "scenario_tag",
        &[
            ("token", "BLOB", true, true),
            ("lidar_pc_token", "BLOB", true, false),
            ("type", "TEXT", false, false),
            ("agent_track_token", "BLOB", false, false),
        ],
    ),
    (
        "traffic_light_status",
        &[
            ("token", "BLOB", true, true),
            ("lidar_pc_token", "BLOB", true, false),
            ("lane_connector_id", "INTEGER", false, false),
            ("status", "VARCHAR(8)", false, false),
        ],
    ),
    (
        "camera",
        &[
            ("token", "BLOB", true, true),
            ("log_token", "BLOB", true, false),
            ("channel", "VARCHAR(64)", false, false),
            ("model", "VARCHAR(64)", false, false),
            ("translation", "BLOB", false, false),
            ("rotation", "BLOB", false, false),
            ("intrinsic", "BLOB", false, false),
            ("distortion", "BLOB", false, false),
            ("width", "INTEGER", false, false),
            ("height", "INTEGER", false, false),
        ],
    ),
    (
        "image",
        &[
            ("token", "BLOB", true, true),
            ("next_token", "BLOB", false, false),
            ("prev_token", "BLOB", false, false),
            ("ego_pose_token", "BLOB", true, false),
            ("camera_token", "BLOB", true, false),
            ("filename_jpg", "VARCHAR(128)", false, false),
            ("timestamp", "INTEGER", false, false),
        ],
    ),
];

#[test]
fn log_db_schema_matches_the_format_doc() {
    let (_, r) = data();
    let conn = Connection::open(&r.db_paths[0]).unwrap();
    let mut tables: Vec<String> = conn
        .prepare("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    tables.sort();
    let mut want: Vec<String> = DOC_TABLES.iter().map(|t| t.0.to_string()).collect();
    want.sort();
    assert_eq!(tables, want, "exactly the 12 tables of §1.3");
    for (table, cols) in DOC_TABLES {
        let got = columns(&conn, table);
        let want: Vec<(String, String, bool, bool)> = cols
            .iter()
            .map(|c| (c.0.to_string(), c.1.to_string(), c.2, c.3))
            .collect();
        assert_eq!(got, want, "table {table}");
    }
    // tokens are 8-byte blobs, timestamps integers
    let (ty, len): (String, i64) = conn
        .query_row(
            "SELECT typeof(token), length(token) FROM lidar_pc LIMIT 1",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .unwrap();
    assert_eq!((ty.as_str(), len), ("blob", 8));
    let ty: String = conn
        .query_row("SELECT typeof(timestamp) FROM ego_pose LIMIT 1", [], |r| {
            r.get(0)
        })
        .unwrap();
    assert_eq!(ty, "integer");
    let names: Vec<String> = conn
        .prepare("SELECT name FROM category ORDER BY name")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "barrier",
            "bicycle",
            "czone_sign",
            "generic_object",
            "pedestrian",
            "traffic_cone",
            "vehicle"
        ]
    );
}

#[test]
fn lidar_links_to_nearest_but_unequal_ego_pose_and_chains_close() {
    let (_, r) = data();
    let conn = Connection::open(&r.db_paths[0]).unwrap();
    let mut st = conn
        .prepare("SELECT l.timestamp, e.timestamp, (SELECT MIN(ABS(e2.timestamp - l.timestamp)) FROM ego_pose e2) FROM lidar_pc l JOIN ego_pose e ON e.token = l.ego_pose_token ORDER BY l.timestamp LIMIT 200")
        .unwrap();
    let rows: Vec<(i64, i64, i64)> = st
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(rows.len(), 200);
    for (tl, te, best) in &rows {
        assert_ne!(tl, te);
        assert_eq!((tl - te).abs(), *best, "linked pose is the nearest");
    }
    // 20 Hz lidar, ~100 Hz ego poses
    let n_pc: i64 = conn
        .query_row("SELECT COUNT(*) FROM lidar_pc", [], |r| r.get(0))
        .unwrap();
    let n_pose: i64 = conn
        .query_row("SELECT COUNT(*) FROM ego_pose", [], |r| r.get(0))
        .unwrap();
    assert_eq!(n_pc, 1200);
    assert!((n_pose - 5 * n_pc).abs() <= 5, "{n_pose}");
    let span: i64 = conn
        .query_row(
            "SELECT MAX(timestamp) - MIN(timestamp) FROM lidar_pc",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert!((span - 1199 * 50_000).abs() < 1_000, "{span}");
    // exactly one start and one end of the lidar_pc chain; box chains end in NULL
    let ends: (i64, i64) = conn
        .query_row(
            "SELECT SUM(next_token IS NULL), SUM(prev_token IS NULL) FROM lidar_pc",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .unwrap();
    assert_eq!(ends, (1, 1));
    let (tracks, heads, tails): (i64, i64, i64) = conn
        .query_row("SELECT (SELECT COUNT(DISTINCT track_token) FROM lidar_box), SUM(prev_token IS NULL), SUM(next_token IS NULL) FROM lidar_box", [], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
        .unwrap();
    assert_eq!(heads, tracks);
    assert_eq!(tails, tracks);
    // next of a box belongs to the same track
    let bad: i64 = conn
        .query_row("SELECT COUNT(*) FROM lidar_box a JOIN lidar_box b ON b.token = a.next_token WHERE a.track_token != b.track_token", [], |r| r.get(0))
        .unwrap();
    assert_eq!(bad, 0);
    // quaternion: unit, yaw-only, and the stored yaw matches the truth
    let (qw, qz, x, y): (f64, f64, f64, f64) = conn
        .query_row("SELECT e.qw, e.qz, e.x, e.y FROM lidar_pc l JOIN ego_pose e ON e.token = l.ego_pose_token ORDER BY l.timestamp LIMIT 1", [], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .unwrap();
    assert!((qw * qw + qz * qz - 1.0).abs() < 1e-12);
    let yaw = (2.0 * qw * qz).atan2(1.0 - 2.0 * qz * qz);
    let t = &r.truth[0].ego[0];
    assert!((x - t[0]).abs() < 1e-9 && (y - t[1]).abs() < 1e-9);
    assert!(
        ((yaw - t[2] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI)
            .abs()
            < 1e-9
    );
}

#[test]
fn scenes_goals_routes_and_tags() {
    let (_, r) = data();
    let conn = Connection::open(&r.db_paths[0]).unwrap();
    let t = &r.truth[0];
    // scene names sort in time order
    let mut st = conn
        .prepare("SELECT s.name, MIN(l.timestamp), s.goal_ego_pose_token IS NOT NULL, s.roadblock_ids, (SELECT timestamp FROM ego_pose WHERE token = s.goal_ego_pose_token) FROM scene s JOIN lidar_pc l ON l.scene_token = s.token GROUP BY s.token ORDER BY s.name")
        .unwrap();
    let rows: Vec<(String, i64, bool, String, i64)> = st
        .query_map([], |r| {
            Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
        })
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(rows.len(), 3, "60 s = three 20 s scenes");
    assert_eq!(
        rows.iter().map(|r| r.0.clone()).collect::<Vec<_>>(),
        t.scene_names
    );
    for w in rows.windows(2) {
        assert!(w[0].1 < w[1].1);
    }
    let rb: std::collections::BTreeSet<i64> = r
        .map_truth
        .roadblocks
        .iter()
        .chain(&r.map_truth.roadblock_connectors)
        .copied()
        .collect();
    for row in &rows {
        assert!(row.2, "goal present");
        assert!(row.4 > row.1, "goal ahead of the scene start");
        let ids: Vec<i64> = row.3.split(' ').map(|s| s.parse().unwrap()).collect();
        assert!(!ids.is_empty());
        assert!(ids.iter().all(|i| rb.contains(i)), "{}", row.3);
    }
    // tags are from the devkit list and counted in the DB as the truth says
    let n: i64 = conn
        .query_row("SELECT COUNT(*) FROM scenario_tag", [], |r| r.get(0))
        .unwrap();
    assert_eq!(n as usize, t.tags.len());
    let mut st = conn
        .prepare("SELECT DISTINCT type FROM scenario_tag")
        .unwrap();
    let types: Vec<String> = st
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert!(types.len() >= 5, "{types:?}");
    for ty in &types {
        assert!(
            carp_synth::names::SCENARIO_TYPES.contains(&ty.as_str()),
            "{ty}"
        );
    }
}

#[test]
fn physical_sanity_and_density() {
    let (_, r) = data();
    let t = &r.truth[0];
    let conn = Connection::open(&r.db_paths[0]).unwrap();
    // ego speed from consecutive linked poses stays below 25 m/s and matches vx roughly
    for w in t.ego.windows(2) {
        let v = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) / 0.05;
        assert!(v < 25.0, "{v}");
    }
    assert!(t.boxes_per_frame.iter().all(|&b| b > 0));
    // the 100 Hz pose stream is kinematically consistent: displacement over 10 ms matches the
    // mean body-frame speed, and the heading follows the direction of travel when moving
    let poses: Vec<(i64, f64, f64, f64, f64, f64)> = conn
        .prepare("SELECT timestamp, x, y, qw, qz, vx FROM ego_pose ORDER BY timestamp")
        .unwrap()
        .query_map([], |r| {
            Ok((
                r.get(0)?,
                r.get(1)?,
                r.get(2)?,
                r.get(3)?,
                r.get(4)?,
                r.get(5)?,
            ))
        })
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    for w in poses.windows(2) {
        let (a, b) = (w[0], w[1]);
        assert_eq!(b.0 - a.0, 10_000, "100 Hz");
        let d = (b.1 - a.1).hypot(b.2 - a.2);
        let v = d / 0.01;
        assert!(
            (v - 0.5 * (a.5 + b.5)).abs() < 0.3,
            "speed {v} vs vx {} {}",
            a.5,
            b.5
        );
        if d > 0.05 {
            let travel = (b.2 - a.2).atan2(b.1 - a.1);
            let yaw = (2.0 * a.3 * a.4).atan2(1.0 - 2.0 * a.4 * a.4);
            let diff = (travel - yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(diff.abs() < 0.1, "heading {yaw} vs travel {travel}");
        }
    }
    let cats: BTreeMap<String, usize> = t.tracks_per_category.iter().cloned().collect();
    assert!(cats["pedestrian"] > 0 && cats["vehicle"] > 0);
    // traffic lights cycle through all three colours on one connector
    let fid: i64 = r.map_truth.signalised_connectors[0];
    let mut st = conn
        .prepare("SELECT t.status FROM traffic_light_status t JOIN lidar_pc l ON l.token = t.lidar_pc_token WHERE t.lane_connector_id = ?1 ORDER BY l.timestamp")
        .unwrap();
    let seq: Vec<String> = st
        .query_map([fid], |r| r.get(0))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(seq.len(), 1200);
    let mut changes: Vec<(String, String)> = vec![];
    for w in seq.windows(2) {
        if w[0] != w[1] {
            changes.push((w[0].clone(), w[1].clone()));
        }
    }
    assert!(!changes.is_empty());
    for c in &changes {
        assert!(
            matches!(
                (c.0.as_str(), c.1.as_str()),
                ("green", "yellow") | ("yellow", "red") | ("red", "green")
            ),
            "{c:?}"
        );
    }
    // every signalised connector has a row in every frame
    let rows: i64 = conn
        .query_row("SELECT COUNT(*) FROM traffic_light_status", [], |r| {
            r.get(0)
        })
        .unwrap();
    assert_eq!(
        rows as usize,
        1200 * r.map_truth.signalised_connectors.len()
    );
    // nuPlan density: >= 50 agents (vehicles, pedestrians, bicycles) within 80 m of the ego
    // while the ego is within 40 m of the 4-way intersection's centre (local origin)
    let o = r.map_truth.origin_utm;
    let mut st = conn
        .prepare("SELECT l.timestamp, e.x, e.y, COUNT(b.token) FROM lidar_pc l JOIN ego_pose e ON e.token = l.ego_pose_token JOIN lidar_box b ON b.lidar_pc_token = l.token JOIN track t ON t.token = b.track_token JOIN category c ON c.token = t.category_token WHERE c.name IN ('vehicle','pedestrian','bicycle') AND (b.x - e.x) * (b.x - e.x) + (b.y - e.y) * (b.y - e.y) < 6400.0 GROUP BY l.token")
        .unwrap();
    let counts: Vec<i64> = st
        .query_map([], |r| {
            Ok((
                r.get::<_, f64>(1)?,
                r.get::<_, f64>(2)?,
                r.get::<_, i64>(3)?,
            ))
        })
        .unwrap()
        .map(|r| r.unwrap())
        .filter(|(x, y, _)| (x - o[0]).hypot(y - o[1]) < 40.0)
        .map(|r| r.2)
        .collect();
    assert!(
        !counts.is_empty(),
        "the ego passes the intersection in the first minute"
    );
    let mean = counts.iter().sum::<i64>() as f64 / counts.len() as f64;
    assert!(mean >= 50.0, "mean agents near the intersection {mean}");
}

#[test]
fn gpkg_structure_matches_the_format_doc() {
    let (_, r) = data();
    let conn = Connection::open(&r.gpkg_path).unwrap();
    let app: i64 = conn
        .query_row("PRAGMA application_id", [], |r| r.get(0))
        .unwrap();
    assert_eq!(app, 0x4750_4B47, "'GPKG'");
    // srs rows: the mandatory -1 and 0, WGS84 and the UTM zone
    let srs: Vec<i64> = conn
        .prepare("SELECT srs_id FROM gpkg_spatial_ref_sys ORDER BY srs_id")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(srs, [-1, 0, 4326, 32611]);
    let pcs: String = conn
        .query_row(
            "SELECT value FROM meta WHERE key = 'projectedCoordSystem'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(pcs, "EPSG:32611");
    // §2.3 layers and columns (besides fid, geom), written out from the doc table
    let doc: &[(&str, &str, &str)] = &[
        (
            "lanes_polygons",
            "POLYGON",
            "lane_group_fid, lane_fid, lane_index, creator_id, name, road_type_fid, lane_type_fid, width, left_offset, right_offset, min_speed, max_speed, stops, left_boundary_fid, right_boundary_fid, speed_limit_mps, left_has_reflectors, right_has_reflectors, from_edge_fid, to_edge_fid",
        ),
        (
            "lane_groups_polygons",
            "POLYGON",
            "creator_id, left_boundary_fid, right_boundary_fid, from_edge_fid, to_edge_fid",
        ),
        (
            "lane_connectors",
            "LINESTRING",
            "exit_lane_group_fid, exit_lane_fid, entry_lane_group_fid, entry_lane_fid, lane_group_connector_fid, intersection_fid, turn_type_fid, bulb_fids, traffic_light_stop_line_fids, overlap, creator_id, reflector_side_fid, left_has_reflectors, right_has_reflectors, speed_limit_mps",
        ),
        (
            "gen_lane_connectors_scaled_width_polygons",
            "POLYGON",
            "baseline_path_fid, lane_connector_fid, from_edge_fid, to_edge_fid, left_boundary_fid, right_boundary_fid",
        ),
        (
            "lane_group_connectors",
            "POLYGON",
            "intersection_fid, from_lane_group_fid, to_lane_group_fid, creator_id, from_edge_fid, to_edge_fid, left_boundary_fid, right_boundary_fid",
        ),
        (
            "baseline_paths",
            "LINESTRING",
            "path_type_fid, creator_id, lane_fid, lane_connector_fid, dubins_node_fids",
        ),
        (
            "boundaries",
            "LINESTRING",
            "boundary_segment_fids, has_reflectors, boundary_type_fid, creator_id",
        ),
        (
            "stop_polygons",
            "POLYGON",
            "stop_polygon_type_fid, lane_group_fid, lane_fids, lane_connector_fids, traffic_light_fids, crosswalk_fids, precedence_area_fids, creator_id",
        ),
        (
            "intersections",
            "POLYGON",
            "creator_id, intersection_type_fid, is_mini",
        ),
        (
            "crosswalks",
            "POLYGON",
            "intersection_fids, lane_fids, creator_id, is_marked",
        ),
        ("walkways", "POLYGON", "creator_id"),
        ("carpark_areas", "POLYGON", "heading, creator_id"),
        ("generic_drivable_areas", "POLYGON", "creator_id"),
        ("road_segments", "POLYGON", "lane_group_fids"),
        ("traffic_lights", "POINT", "ori_mean_yaw"),
        ("dubins_nodes", "POINT", "radius, heading, creator_id"),
    ];
    let gc: Vec<(String, String, String, i64)> = conn
        .prepare("SELECT table_name, column_name, geometry_type_name, srs_id FROM gpkg_geometry_columns ORDER BY table_name")
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(gc.len(), 16);
    for (layer, geom, cols) in doc {
        let got: Vec<String> = columns(&conn, layer).into_iter().map(|c| c.0).collect();
        let mut want = vec!["fid".to_string(), "geom".to_string()];
        want.extend(cols.split(", ").map(String::from));
        assert_eq!(got, want, "{layer}");
        assert!(
            gc.contains(&(layer.to_string(), "geom".into(), geom.to_string(), 4326)),
            "{layer}"
        );
        let n: i64 = conn
            .query_row(&format!("SELECT COUNT(*) FROM {layer}"), [], |r| r.get(0))
            .unwrap();
        assert!(n > 0, "{layer} is empty");
        let dt: String = conn
            .query_row(
                "SELECT data_type FROM gpkg_contents WHERE table_name = ?1",
                [layer],
                |r| r.get(0),
            )
            .unwrap();
        assert_eq!(dt, "features");
    }
    // one geometry blob by hand: GP, version 0, flags 0x03 (LE, xy envelope), srs 4326,
    // envelope minx<=maxx, then WKB little-endian POLYGON (3) with one closed ring
    let blob: Vec<u8> = conn
        .query_row(
            "SELECT geom FROM lanes_polygons ORDER BY fid LIMIT 1",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(&blob[0..4], &[b'G', b'P', 0, 3]);
    assert_eq!(i32::from_le_bytes(blob[4..8].try_into().unwrap()), 4326);
    let f = |k: usize| f64::from_le_bytes(blob[8 + 8 * k..16 + 8 * k].try_into().unwrap());
    let (minx, maxx, miny, maxy) = (f(0), f(1), f(2), f(3));
    assert!(minx <= maxx && miny <= maxy);
    assert!(
        (-116.0..-114.0).contains(&minx) && (35.5..36.6).contains(&miny),
        "Las Vegas lon/lat"
    );
    assert_eq!(blob[40], 1);
    assert_eq!(u32::from_le_bytes(blob[41..45].try_into().unwrap()), 3);
    assert_eq!(u32::from_le_bytes(blob[45..49].try_into().unwrap()), 1);
    let npts = u32::from_le_bytes(blob[49..53].try_into().unwrap()) as usize;
    assert_eq!(blob.len(), 53 + npts * 16);
    assert_eq!(
        &blob[53..69],
        &blob[53 + (npts - 1) * 16..53 + npts * 16],
        "ring closed"
    );
    // lanes: fid == lane_fid; connectors follow exit -> entry as the truth says
    let bad: i64 = conn
        .query_row(
            "SELECT COUNT(*) FROM lanes_polygons WHERE fid != lane_fid",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(bad, 0);
    let edges: Vec<(i64, i64, i64)> = conn
        .prepare("SELECT exit_lane_fid, fid, entry_lane_fid FROM lane_connectors ORDER BY exit_lane_fid, fid, entry_lane_fid")
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(edges, r.map_truth.connector_edges);
    let sig: i64 = conn
        .query_row(
            "SELECT COUNT(*) FROM lane_connectors WHERE traffic_light_stop_line_fids != ''",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(sig as usize, r.map_truth.signalised_connectors.len());
    // lane baselines decode to the generator's UTM vertices after the WGS84 round trip
    let zone = carp_ingest::proj::UtmZone::from_epsg(32611).unwrap();
    let mut st = conn
        .prepare(
            "SELECT lane_fid, geom FROM baseline_paths WHERE lane_fid IS NOT NULL ORDER BY fid",
        )
        .unwrap();
    let lines: Vec<(i64, Vec<u8>)> = st
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(lines.len(), r.map_truth.utm_points.len());
    for (fid, blob) in &lines {
        assert_eq!(
            u32::from_le_bytes(blob[41..45].try_into().unwrap()),
            2,
            "LINESTRING"
        );
        let n = u32::from_le_bytes(blob[45..49].try_into().unwrap()) as usize;
        let truth = &r
            .map_truth
            .utm_points
            .iter()
            .find(|p| p.0 == *fid)
            .unwrap()
            .1;
        assert_eq!(n, truth.len());
        for (k, t) in truth.iter().enumerate() {
            let o = 49 + 16 * k;
            let lon = f64::from_le_bytes(blob[o..o + 8].try_into().unwrap());
            let lat = f64::from_le_bytes(blob[o + 8..o + 16].try_into().unwrap());
            let (x, y) = carp_ingest::proj::wgs84_to_utm(lon, lat, zone);
            assert!(
                (x - t[0]).abs() < 1e-3 && (y - t[1]).abs() < 1e-3,
                "lane {fid} vertex {k}"
            );
        }
    }
    // versions json
    let json: serde_json::Value = serde_json::from_slice(
        &std::fs::read(
            r.gpkg_path
                .parent()
                .unwrap()
                .parent()
                .unwrap()
                .parent()
                .unwrap()
                .join("nuplan-maps-v1.0.json"),
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(json["us-nv-las-vegas-strip"]["version"], "9.15.1915");
}

fn hash_dir(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = vec![];
    for sub in ["data", "maps"] {
        let mut stack = vec![dir.join(sub)];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    out.push((
                        p.strip_prefix(dir).unwrap().display().to_string(),
                        std::fs::read(&p).unwrap(),
                    ));
                }
            }
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_same_bytes_other_seed_differs() {
    let run = |seed: u64| {
        let dir = tempfile::tempdir().unwrap();
        synth(&SynthOptions {
            out: dir.path().to_path_buf(),
            seed,
            logs: 2,
            minutes_per_log: 0.1,
            location: "sg-one-north".into(),
            agent_density: 0.5,
        })
        .unwrap();
        let h = hash_dir(dir.path());
        (dir, h)
    };
    let (_a, ha) = run(3);
    let (_b, hb) = run(3);
    let (_c, hc) = run(4);
    assert_eq!(ha.len(), 4, "2 DBs, 1 gpkg, 1 json");
    assert_eq!(ha, hb);
    let dbs = |h: &[(String, Vec<u8>)]| {
        h.iter()
            .filter(|x| x.0.ends_with(".db"))
            .map(|x| x.1.clone())
            .collect::<Vec<_>>()
    };
    assert_ne!(dbs(&ha), dbs(&hc));
    assert!(!ha.iter().any(|x| x.0.ends_with(".tmp")));
}

#[test]
fn bad_options_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let e = synth(&SynthOptions {
        out: dir.path().into(),
        location: "mars".into(),
        ..Default::default()
    })
    .unwrap_err();
    assert!(e.to_string().contains("mars"));
    let e = synth(&SynthOptions {
        out: dir.path().into(),
        minutes_per_log: 0.0,
        ..Default::default()
    })
    .unwrap_err();
    assert!(e.to_string().contains("minutes_per_log"));
}
