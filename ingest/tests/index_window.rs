//! The devkit's scenario-window filters on constructed data, each with a hand-computed
//! expectation: window cutting, future-trajectory sampling, ego displacement, start / stop
//! speed edges, token-set fractions, and the whole path through `build_index` with the
//! per-step counts.

#[path = "common/logdb.rs"]
mod logdb;

use std::collections::HashSet;

use carp_ingest::index::window::{
    ExtractionInfo, ego_displacement, future_offsets, speed_edges, tokens_in_set_pass, window_rows,
};
use carp_ingest::index::{FilterStep, ScenarioFilter, build_index};
use carp_ingest::log::EgoState;
use logdb::{Db, grid_ts, kind, tok};

fn ts_20hz(n: u32) -> Vec<i64> {
    (0..n).map(grid_ts).collect()
}

#[test]
fn default_window_is_20_s_from_the_anchor_inclusive() {
    let ts = ts_20hz(1000);
    let rows = window_rows(&ts, 100, Some(&ExtractionInfo::default()));
    // 20 s at 20 Hz from row 100: rows 100..=500.
    assert_eq!(rows, (100..=500).collect::<Vec<_>>());
    // Near the log end the window stops at the last row.
    assert_eq!(
        window_rows(&ts, 900, Some(&ExtractionInfo::default())),
        (900..1000).collect::<Vec<_>>()
    );
}

#[test]
fn mapped_window_has_offset_duration_and_subsampling() {
    let ts = ts_20hz(1000);
    let info = ExtractionInfo {
        duration_s: 15.0,
        offset_s: -3.0,
        subsample_ratio: 0.5,
    };
    // start = row 100 − 3 s = row 40, end = row 40 + 15 s = row 340, every 2nd row.
    let rows = window_rows(&ts, 100, Some(&info));
    assert_eq!(rows, (40..=340).step_by(2).collect::<Vec<_>>());
    // expand_scenarios: the anchor alone.
    assert_eq!(window_rows(&ts, 100, None), vec![100]);
}

#[test]
fn future_offsets_follow_sample_indices_with_time_horizon() {
    // 20 s: 400 samples at 0.05 s → offsets 1..=400 (the anchor row itself is not sampled).
    assert_eq!(
        future_offsets(0, 20_000_000, 1.0).unwrap(),
        (1..=400).collect::<Vec<_>>()
    );
    // Ratio 0.5: int(20 / 0.1) = 200 samples over 401 intervals → step 2: 2, 4, .., 400.
    assert_eq!(
        future_offsets(0, 20_000_000, 0.5).unwrap(),
        (2..=400).step_by(2).collect::<Vec<_>>()
    );
    // 0.06 s: one sample, num_intervals 2 → step 2 → [2].
    assert_eq!(future_offsets(0, 60_000, 1.0).unwrap(), vec![2]);
    // 50 000 µs · 1e-6 = 0.049999…, truncated to 49 999 µs: below 0.05 s, the devkit raises
    // (checked with the devkit's TimeDuration and sample_indices_with_time_horizon).
    assert!(future_offsets(0, 50_000, 1.0).is_err());
    // A zero-length window (expanded scenario): the devkit raises.
    assert!(future_offsets(7, 7, 1.0).is_err());
    // At nuPlan-sized timestamps a 19.95 s window loses a sample to rounding in the devkit's
    // float seconds: 398 offsets, not 399 (the devkit's own result for these timestamps).
    let t = 1_600_000_000_000_000;
    assert_eq!(future_offsets(t, t + 19_950_000, 1.0).unwrap().len(), 398);
    assert_eq!(future_offsets(t, t + 20_000_000, 1.0).unwrap().len(), 400);
}

fn ego(x: f64, y: f64, heading: f64) -> EgoState {
    EgoState {
        x,
        y,
        heading,
        ..Default::default()
    }
}

#[test]
fn displacement_is_summed_centre_distance_along_the_future() {
    // Heading 0, x = i: centres at i + 1.461, one metre apart; offsets 1, 2, 3 → 2 m.
    let line: Vec<EgoState> = (0..10).map(|i| ego(i as f64, 0.0, 0.0)).collect();
    let d = ego_displacement(&line, 0, &[1, 2, 3]);
    assert!((d - 2.0).abs() < 1e-12, "{d}");
    // A turn: row 1 at (1, 0) heading π/2 → centre (1, 1.461); row 2 at (1, 1) → (1, 2.461).
    // Row 0 is not part of the future trajectory; offset 5 is past the log end (ignored).
    let h = std::f64::consts::FRAC_PI_2;
    let turn = vec![ego(0.0, 0.0, 0.0), ego(1.0, 0.0, h), ego(1.0, 1.0, h)];
    let d = ego_displacement(&turn, 0, &[1, 2, 5]);
    assert!((d - 1.0).abs() < 1e-12, "{d}");
    // One sample: no pair, no distance.
    assert_eq!(ego_displacement(&turn, 0, &[1]), 0.0);
}

#[test]
fn speed_edges_rise_fall_and_ignore_noise() {
    // 0 → 3 m/s across 2: rising only.
    assert_eq!(speed_edges(0.0, [0.5, 1.0, 3.0], 2.0, 0.1), (true, false));
    // 1.95 → 2.02 crosses 2 by a change of 0.07 ≤ 0.1: noise.
    assert_eq!(speed_edges(1.95, [2.02], 2.0, 0.1), (false, false));
    // 5 → 3 → 0.4 to at most 0.5: falling only.
    assert_eq!(speed_edges(5.0, [3.0, 0.4], 0.5, 0.1), (false, true));
    // 0 → 3 → 0 across 1: both.
    assert_eq!(speed_edges(0.0, [3.0, 0.0], 1.0, 0.1), (true, true));
    // Falling is inclusive of the threshold, rising exclusive.
    assert_eq!(speed_edges(2.0, [1.0], 1.0, 0.1), (false, true));
    assert_eq!(speed_edges(0.0, [1.0], 1.0, 0.1), (false, false));
}

fn set(items: &[&str]) -> HashSet<String> {
    items.iter().map(|s| s.to_string()).collect()
}

#[test]
fn token_fraction_is_strict_and_one_means_equal_sets() {
    let s = set(&["a", "b", "c"]);
    assert!(tokens_in_set_pass(["a", "b", "c", "x"], &s, 0.5)); // 3/4 > 0.5
    assert!(!tokens_in_set_pass(["a", "b", "x", "y"], &s, 0.5)); // 2/4 is not > 0.5
    assert!(tokens_in_set_pass(["a", "x", "y", "z"], &s, 0.0)); // 1/4 > 0
    // Threshold 1: the devkit compares sets for equality, so a window inside the set fails.
    assert!(!tokens_in_set_pass(["a", "b"], &s, 1.0));
    assert!(tokens_in_set_pass(["c", "b", "a", "a"], &s, 1.0));
}

/// 7 scenes × 20 rows at 20 Hz (rows 40..=99 are candidates). The ego stands still, then from
/// row 70 to row 90 moves 0.5 m per row at 10 m/s, then stands still again.
fn motion_log(dir: &std::path::Path) -> Db {
    let db = Db::create(dir, "motion.db", 8, "us-nv-las-vegas-strip");
    db.conn.execute_batch("BEGIN").unwrap();
    for s in 0..7 {
        db.scene(s, &format!("scene-{s:03}"), Some(0), &format!("{s}"));
    }
    for i in 0..140u32 {
        let x = 0.5 * (i.clamp(70, 90) - 70) as f64;
        let v = if (70..=90).contains(&i) { 10.0 } else { 0.0 };
        db.pose(
            i,
            grid_ts(i),
            [x, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [v, 0.0],
            [0.0, 0.0],
            0.0,
        );
        db.pc(i, grid_ts(i), i / 20, i);
    }
    db.conn.execute_batch("COMMIT").unwrap();
    db
}

fn pc_hex(i: u32) -> String {
    hex::encode(tok(8, kind::PC, i))
}

fn tokens(r: &carp_ingest::index::IndexReport) -> Vec<String> {
    r.rows.iter().map(|x| x.token.clone()).collect()
}

fn steps(list: &[(&str, usize)]) -> Vec<FilterStep> {
    list.iter()
        .map(|(n, k)| FilterStep {
            name: n.to_string(),
            kept: *k,
        })
        .collect()
}

#[test]
fn ego_filters_through_build_index() {
    let dir = tempfile::tempdir().unwrap();
    let db = motion_log(dir.path());
    let dbs = std::slice::from_ref(&db.path);
    // Displacement from anchor a: the moving pairs among rows a+1.. are those ending in
    // max(a+1, 71)..=90 → 90 − max(a+1, 70) pairs of 0.5 m; ≥ 4.9 m needs 10 pairs → a ≤ 79.
    let f = ScenarioFilter {
        ego_displacement_minimum_m: Some(4.9),
        ..Default::default()
    };
    let r = build_index(dbs, &f, 1);
    assert!(r.skipped.is_empty(), "{:?}", r.skipped);
    assert_eq!(tokens(&r), (40..=79).map(pc_hex).collect::<Vec<_>>());
    assert_eq!(r.counts.candidates, 60);
    assert_eq!(r.counts.after_spacing, 60);
    assert_eq!(r.counts.steps, steps(&[("ego_displacement_minimum_m", 40)]));
    // Spacing 2: even rows 40..=98 (30), of which 40, 42, .., 78 (20) move enough.
    let r = build_index(dbs, &f, 2);
    assert_eq!(r.counts.candidates, 60);
    assert_eq!(r.counts.after_spacing, 30);
    assert_eq!(r.counts.steps, steps(&[("ego_displacement_minimum_m", 20)]));

    // Starts above 5 m/s: only anchors before row 70 see the speed rise (from 0 to 10).
    let f = ScenarioFilter {
        ego_start_speed_threshold: Some(5.0),
        ..Default::default()
    };
    let r = build_index(dbs, &f, 1);
    assert_eq!(tokens(&r), (40..70).map(pc_hex).collect::<Vec<_>>());
    // Stops to 0.5 m/s: anchors up to row 90 see the fall from 10 to 0 at row 91.
    let f = ScenarioFilter {
        ego_stop_speed_threshold: Some(0.5),
        ..Default::default()
    };
    let r = build_index(dbs, &f, 1);
    assert_eq!(tokens(&r), (40..=90).map(pc_hex).collect::<Vec<_>>());
    // Both, with the count after each step in the devkit's order.
    let f = ScenarioFilter {
        ego_start_speed_threshold: Some(5.0),
        ego_stop_speed_threshold: Some(0.5),
        num_scenarios_per_type: Some(50),
        ..Default::default()
    };
    let r = build_index(dbs, &f, 1);
    // per type (all `unknown`): 60 // 50 = 1 → first 50 (rows 40..=89); starts: 40..=69 (30);
    // stops: all of those (30).
    assert_eq!(
        r.counts.steps,
        steps(&[
            ("num_scenarios_per_type", 50),
            ("ego_start_speed_threshold", 30),
            ("ego_stop_speed_threshold", 30),
        ])
    );
}

#[test]
fn token_set_filter_through_build_index() {
    let dir = tempfile::tempdir().unwrap();
    let db = motion_log(dir.path());
    let dbs = std::slice::from_ref(&db.path);
    // The 20 s window of anchor a covers rows a..=139 (the log ends first). With rows 0..=109
    // in the set, (110 − a) / (140 − a) > 0.5 ⇔ a < 80.
    let f = ScenarioFilter {
        token_set_path: Some("set.json".into()),
        fraction_in_token_set_threshold: Some(0.5),
        token_set: Some((0..110).map(pc_hex).collect()),
        ..Default::default()
    };
    let r = build_index(dbs, &f, 1);
    assert_eq!(tokens(&r), (40..80).map(pc_hex).collect::<Vec<_>>());
    // Threshold 1 = equal sets: rows 60..=139 are exactly the window of anchor 60.
    let f = ScenarioFilter {
        token_set_path: Some("set.json".into()),
        fraction_in_token_set_threshold: Some(1.0),
        token_set: Some((60..140).map(pc_hex).collect()),
        ..Default::default()
    };
    let r = build_index(dbs, &f, 1);
    assert_eq!(tokens(&r), vec![pc_hex(60)]);
    // Expanded scenarios are the anchor alone: with rows 50..=59 in the set, exactly those.
    let f = ScenarioFilter {
        expand_scenarios: true,
        token_set_path: Some("set.json".into()),
        fraction_in_token_set_threshold: Some(0.0),
        token_set: Some((50..60).map(pc_hex).collect()),
        ..Default::default()
    };
    let r = build_index(dbs, &f, 1);
    assert_eq!(tokens(&r), (50..60).map(pc_hex).collect::<Vec<_>>());
}
