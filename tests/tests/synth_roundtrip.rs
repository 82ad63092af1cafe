//! Round trip: what `carp synth` writes, read back by the independent ingest readers, equals the
//! generator's own ground truth (ego poses, box counts per frame, tokens, scenes, tags, lane-graph
//! edges, lane geometry to the millimetre after WGS84 -> UTM), and the scenario index enumerates
//! exactly the devkit's candidates.

use carp_ingest::index::{ScenarioFilter, build_index};
use carp_ingest::log::read_log;
use carp_ingest::map::{discover_maps, read_map};

fn generate(dir: &std::path::Path, minutes: f64, location: &str) -> carp_synth::SynthReport {
    carp_synth::synth(&carp_synth::SynthOptions {
        out: dir.to_path_buf(),
        seed: 11,
        logs: 1,
        minutes_per_log: minutes,
        location: location.into(),
        agent_density: 1.0,
    })
    .expect("synth")
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

#[test]
fn log_reader_reproduces_generator_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let rep = generate(tmp.path(), 2.0, "us-nv-las-vegas-strip");
    let truth = &rep.truth[0];
    let log = read_log(&rep.db_paths[0]).expect("read_log");

    assert_eq!(log.meta.log_name, truth.log_name);
    assert_eq!(log.meta.map_name, "us-nv-las-vegas-strip");
    assert_eq!(log.frames.len(), truth.lidar_timestamps.len());
    for (i, f) in log.frames.iter().enumerate() {
        assert_eq!(f.token.0, truth.lidar_tokens[i], "token of frame {i}");
        assert_eq!(
            f.timestamp_us, truth.lidar_timestamps[i],
            "time of frame {i}"
        );
        let [x, y, h] = truth.ego[i];
        assert!(
            (f.ego.x - x).abs() < 1e-6 && (f.ego.y - y).abs() < 1e-6,
            "ego position of frame {i}: read ({}, {}), truth ({x}, {y})",
            f.ego.x,
            f.ego.y
        );
        assert!(angle_diff(f.ego.heading, h) < 1e-6, "heading of frame {i}");
        assert_eq!(
            log.boxes_of(i).len() as u32,
            truth.boxes_per_frame[i],
            "boxes of frame {i}"
        );
    }
    let names: Vec<&str> = log.scenes.iter().map(|s| s.name.as_str()).collect();
    let mut want: Vec<&str> = truth.scene_names.iter().map(|s| s.as_str()).collect();
    want.sort();
    assert_eq!(names, want, "scenes ordered by name");
    let mut tags: Vec<(usize, String)> = log
        .tags
        .iter()
        .map(|t| (t.frame as usize, t.kind.clone()))
        .collect();
    let mut want_tags = truth.tags.clone();
    tags.sort();
    want_tags.sort();
    assert_eq!(tags, want_tags, "scenario tags");
    // Tracks per category.
    for (cat, n) in &truth.tracks_per_category {
        let got = log
            .tracks
            .iter()
            .filter(|t| t.category.name() == cat)
            .count();
        assert_eq!(got, *n, "tracks of category {cat}");
    }
}

#[test]
fn map_reader_reproduces_lane_graph_and_geometry() {
    for location in ["us-nv-las-vegas-strip", "sg-one-north"] {
        let tmp = tempfile::tempdir().unwrap();
        let rep = generate(tmp.path(), 0.2, location);
        let mt = &rep.map_truth;
        let maps = discover_maps(&tmp.path().join("maps")).unwrap();
        assert_eq!(maps.len(), 1);
        let m = read_map(&maps[0].gpkg, &maps[0].location, &maps[0].version).unwrap();
        assert_eq!(m.epsg, mt.epsg, "{location}: projected CRS");

        // Lane graph: lane -> connector -> lane edges with the devkit's direction semantics.
        let mut edges: Vec<(i64, i64, i64)> = m
            .connectors
            .iter()
            .map(|c| (c.exit_lane_fid, c.fid, c.entry_lane_fid))
            .collect();
        edges.sort();
        assert_eq!(edges, mt.connector_edges, "{location}: connector edges");
        let mut succ: Vec<(i64, i64)> = m
            .lanes
            .iter()
            .flat_map(|l| {
                l.outgoing
                    .iter()
                    .map(|c| (l.fid, m.connector(*c).unwrap().entry_lane_fid))
                    .collect::<Vec<_>>()
            })
            .collect();
        succ.sort();
        succ.dedup();
        assert_eq!(succ, mt.lane_successor_edges, "{location}: lane successors");
        // Incoming is the mirror of outgoing.
        for l in &m.lanes {
            for c in &l.incoming {
                assert_eq!(m.connector(*c).unwrap().entry_lane_fid, l.fid);
            }
        }
        let mut sig: Vec<i64> = m
            .connectors
            .iter()
            .filter(|c| c.has_traffic_light)
            .map(|c| c.fid)
            .collect();
        sig.sort();
        assert_eq!(
            sig, mt.signalised_connectors,
            "{location}: signalised connectors"
        );
        // Each signalised connector names its stop lines (`traffic_light_stop_line_fids`), and
        // every one is a `stop_polygons` row; unsignalised connectors name none.
        for c in &m.connectors {
            assert_eq!(
                c.has_traffic_light,
                !c.stop_line_fids.is_empty(),
                "connector {}",
                c.fid
            );
            for f in &c.stop_line_fids {
                assert!(
                    m.polygons
                        .iter()
                        .any(|p| p.kind == carp_ingest::map::PolygonKind::StopLine && p.fid == *f),
                    "{location}: connector {} names stop line {f}, which is not a stop polygon",
                    c.fid
                );
            }
        }
        let mut rbs: Vec<i64> = m.roadblocks.iter().map(|r| r.fid).collect();
        rbs.sort();
        assert_eq!(rbs, mt.roadblocks);

        // Geometry: every truth vertex within 1 mm after the GPKG's WGS84 -> UTM projection.
        let mut checked = 0;
        for (fid, pts) in &mt.utm_points {
            let lane = m.lane(*fid).expect("lane of truth points");
            assert_eq!(lane.centerline.len(), pts.len(), "lane {fid} vertex count");
            for (a, b) in lane.centerline.iter().zip(pts) {
                let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
                assert!(d < 1e-3, "{location}: lane {fid} vertex off by {d} m");
                checked += 1;
            }
        }
        assert!(checked > 100, "too few vertices checked: {checked}");
    }
}

#[test]
fn index_drops_first_and_last_two_scenes_and_spaces_samples() {
    let tmp = tempfile::tempdir().unwrap();
    let rep = generate(tmp.path(), 2.0, "us-ma-boston");
    let log = read_log(&rep.db_paths[0]).unwrap();
    let idx = build_index(&rep.db_paths, &ScenarioFilter::default(), 10);
    assert!(idx.skipped.is_empty(), "{:?}", idx.skipped);
    // Independent enumeration from the truth: scenes by name, drop 2 + 2, every 10th row.
    let n_scenes = log.scenes.len();
    assert!(n_scenes >= 5, "need at least 5 scenes, got {n_scenes}");
    let expected: Vec<String> = log
        .frames
        .iter()
        .enumerate()
        .filter(|(i, f)| {
            (f.scene as usize) >= 2 && (f.scene as usize) < n_scenes - 2 && i % 10 == 0
        })
        .map(|(_, f)| f.token.hex())
        .collect();
    let got: Vec<String> = idx.rows.iter().map(|r| r.token.clone()).collect();
    assert_eq!(got, expected);
    // Type = alphabetically last tag of the frame, or unknown.
    for r in &idx.rows {
        let fi = log
            .frames
            .iter()
            .position(|f| f.token.hex() == r.token)
            .unwrap();
        let want = log
            .tags
            .iter()
            .filter(|t| t.frame as usize == fi)
            .map(|t| t.kind.as_str())
            .max()
            .unwrap_or("unknown");
        assert_eq!(r.scenario_type, want, "type of {}", r.token);
        assert_eq!(r.location, "us-ma-boston");
    }
}
