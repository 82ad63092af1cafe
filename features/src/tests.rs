//! Scenario tests on tiny constructed scenes; expected values are worked out by hand in the
//! comments.

use std::f64::consts::{FRAC_PI_2, PI};

use carp_ingest::log::{Category, EgoState, LogData};
use carp_ingest::map::TrafficLightStatus;
use carp_ingest::mappack::{ElementKind, MapPack};

use crate::geom::{polyline_dist, ring_dist};
use crate::sample::{FUT_CH, NO_ELEMENT, POSE_CH};
use crate::testkit::{LogBuilder, ORIGIN, PackBuilder, arc, straight_ego};
use crate::{FeatureConfig, FeatureError, LogContext, MapIndex, Sample, compute_sample};

fn run(
    log: &LogData,
    pack: &MapPack,
    frame: usize,
    cfg: &FeatureConfig,
) -> Result<Sample, FeatureError> {
    let ctx = LogContext::new(log);
    let index = MapIndex::new(pack);
    compute_sample(&ctx, frame, "unknown", pack, &index, cfg)
}

fn close(a: f32, b: f64, tol: f64) -> bool {
    (a as f64 - b).abs() <= tol
}

/// Lane A (−100,0)->(100,0) followed by lane B (100,0)->(300,0); roadblocks 10, 11.
fn straight_pack() -> (MapPack, u32, u32) {
    let mut b = PackBuilder::new("kit-town");
    let a = b.lane(1, 10, &[[-100.0, 0.0], [100.0, 0.0]]);
    let bb = b.lane(2, 11, &[[100.0, 0.0], [300.0, 0.0]]);
    b.link(a, bb);
    (b.build(), a, bb)
}

#[test]
fn straight_road_routes_history_and_modes() {
    let (pack, a, b) = straight_pack();
    // 10 m/s along +x from x = −20: at frame 40 (2 s) the ego is at x = 0.
    let log = LogBuilder::new("straight", 201, straight_ego([-20.0, 0.0], 0.0, 10.0))
        .route(&[10, 11])
        .build();
    let cfg = FeatureConfig::default();
    let s = run(&log, &pack, 40, &cfg).unwrap();
    assert_eq!(s.id.token, "0000000000000028");
    assert_eq!(s.id.log_name, "straight");
    assert_eq!(s.id.location, "kit-town");
    assert_eq!(s.id.timestamp_us, 1_600_000_000_000_000 + 40 * 50_000);
    assert!(s.id.anchor[0].abs() < 1e-6 && s.id.anchor[1].abs() < 1e-6);
    // History: row 40 − 2(20 − i) → x = −(20 − i) m, all valid, velocity (10, 0).
    assert!(s.ego_history_valid.iter().all(|&v| v));
    for i in 0..21 {
        let o = i * POSE_CH;
        assert!(
            close(s.ego_history[o], -(20.0 - i as f64), 1e-4),
            "history {i}"
        );
        assert!(close(s.ego_history[o + 1], 0.0, 1e-6));
        assert!(close(s.ego_history[o + 3], 10.0, 1e-6));
        assert!(close(s.ego_history[o + 4], 0.0, 1e-6));
    }
    // Future: rows 60, 80, ..., 200 → x = 10, 20, ..., 80; 10 Hz: x = 1, 2, ..., 80.
    assert!(s.ego_future_valid.iter().all(|&v| v));
    for k in 0..8 {
        assert!(close(s.ego_future[k * FUT_CH], 10.0 * (k + 1) as f64, 1e-4));
    }
    assert!(s.ego_future_eval_valid.iter().all(|&v| v));
    assert!(close(s.ego_future_eval[79 * FUT_CH], 80.0, 1e-4));
    assert!(close(s.ego_future_eval[9 * FUT_CH], 10.0, 1e-4));
    // One route A -> B, points x = 1.5 k.
    assert_eq!(s.routes_valid, vec![true, false, false, false, false]);
    assert_eq!(&s.route_element_ids[..3], &[a, b, NO_ELEMENT]);
    assert!(s.routes_point_valid[..80].iter().all(|&v| v));
    for k in 0..80 {
        assert!(
            close(s.routes[k * FUT_CH], 1.5 * k as f64, 1e-3),
            "route point {k}"
        );
        assert!(close(s.routes[k * FUT_CH + 1], 0.0, 1e-4));
        assert!(close(s.routes[k * FUT_CH + 2], 0.0, 1e-6));
    }
    // 10 m/s × 8 s = 80 m → floor(80 / 120 × 12) = 8; lateral 0; combined 0·12 + 8.
    assert_eq!((s.mode_lat, s.mode_lon, s.mode), (0, 8, 8));
    // Map: both lanes within 80 m, A (distance 0) before B (distance 100 > 80: cut).
    assert_eq!(s.map_lane_ids[0], a);
    assert_eq!(s.map_lane_ids[1], NO_ELEMENT);
    assert!(s.map_lane_on_route[0]);
    assert_eq!(s.map_lane_traffic_light[0], 3);
    // KNN map: only lane A is selected, index 0; the rest padding.
    for t in 0..8 {
        assert_eq!(s.knn_map[t * cfg.knn_map], 0);
        assert_eq!(s.knn_map[t * cfg.knn_map + 1], u16::MAX);
        assert!(
            s.knn_agents[t * cfg.knn_agents..(t + 1) * cfg.knn_agents]
                .iter()
                .all(|&k| k == u16::MAX)
        );
    }
    // Shapes.
    assert_eq!(s.agents_history.len(), 48 * 21 * POSE_CH);
    assert_eq!(s.routes.len(), 5 * 80 * FUT_CH);
    assert_eq!(s.route_element_ids.len(), 5 * 16);
    assert_eq!(s.knn_agents.len(), 8 * 24);
    assert_eq!(s.knn_map.len(), 8 * 40);
    assert_eq!(s.map_polygon_ids, vec![NO_ELEMENT; 16]);
}

#[test]
fn body_velocity_is_rotated_into_the_anchor_frame() {
    // Ego heading +y, moving 4 m/s forward and 1 m/s to its left (body frame): in the location
    // frame that is (−1, 4); the anchor frame has the same heading, so (4, 1) again. A history
    // frame with heading 0 (facing +x) and body velocity (4, 1) moves (4, 1) in the location
    // frame = (1, −4) in the anchor frame (rotate by −π/2).
    let (pack, _, _) = straight_pack();
    let log = LogBuilder::new("vel", 50, |i| EgoState {
        x: 0.0,
        y: 0.0,
        heading: if i == 40 { FRAC_PI_2 } else { 0.0 },
        vx: 4.0,
        vy: 1.0,
        ..EgoState::default()
    })
    .build();
    let s = run(&log, &pack, 40, &FeatureConfig::default()).unwrap();
    let present = 20 * POSE_CH;
    assert!(close(s.ego_history[present + 2], 0.0, 1e-6));
    assert!(close(s.ego_history[present + 3], 4.0, 1e-6));
    assert!(close(s.ego_history[present + 4], 1.0, 1e-6));
    let past = 19 * POSE_CH;
    assert!(close(s.ego_history[past + 2], -FRAC_PI_2, 1e-6));
    assert!(close(s.ego_history[past + 3], 1.0, 1e-6));
    assert!(close(s.ego_history[past + 4], -4.0, 1e-6));
}

#[test]
fn lane_change_assigns_the_neighbour_route() {
    // Lanes A (y = 0) and C (y = 3.5, left of A), both (−100..300); the ego drives 10 m/s on A
    // and drifts left linearly to y = 3.5 over the 8 s future.
    let mut pb = PackBuilder::new("kit-town");
    let a = pb.lane(1, 10, &[[-100.0, 0.0], [300.0, 0.0]]);
    let c = pb.lane(2, 10, &[[-100.0, 3.5], [300.0, 3.5]]);
    pb.neighbors(c, a);
    let pack = pb.build();
    let log = LogBuilder::new("lc", 201, |i| {
        let mut e = straight_ego([-20.0, 0.0], 0.0, 10.0)(i);
        if i > 40 {
            e.y = 3.5 * (i - 40) as f64 / 160.0;
        }
        e
    })
    .build();
    let cfg = FeatureConfig::default();
    let s = run(&log, &pack, 40, &cfg).unwrap();
    // Route 0 = A (offset 0), route 1 = C (offset 3.5, lane change).
    assert_eq!(s.routes_valid, vec![true, true, false, false, false]);
    assert_eq!(s.route_element_ids[0], a);
    assert_eq!(s.route_element_ids[16], c);
    assert!(close(s.routes[80 * FUT_CH + 1], 3.5, 1e-4));
    // Endpoint (80, 3.5) lies on C: lateral 1, progress 80 → 8, combined 1·12 + 8 = 20.
    assert_eq!((s.mode_lat, s.mode_lon, s.mode), (1, 8, 20));
}

/// Lane A (−150,0)->(0,0); left-turn connector K (quarter circle of radius 10 around (0,10))
/// into lane D (10,10)->(10,200); straight connector S (0,0)->(20,0) into lane E (20,0)->(200,0).
fn intersection_pack() -> (MapPack, [u32; 5]) {
    let mut pb = PackBuilder::new("kit-town");
    let a = pb.lane(1, 10, &[[-150.0, 0.0], [0.0, 0.0]]);
    let d = pb.lane(2, 11, &[[10.0, 10.0], [10.0, 200.0]]);
    let e = pb.lane(3, 12, &[[20.0, 0.0], [200.0, 0.0]]);
    let mut turn = arc([0.0, 10.0], 10.0, -FRAC_PI_2, 0.0, 20);
    // Exact joints (cos(−π/2) is 6e-17, not 0), so K and S tie exactly at their first point.
    turn[0] = [0.0, 0.0];
    turn[19] = [10.0, 10.0];
    let k = pb.connector(100, 20, &turn, true);
    let s = pb.connector(101, 21, &[[0.0, 0.0], [20.0, 0.0]], true);
    pb.link(a, k);
    pb.link(k, d);
    pb.link(a, s);
    pb.link(s, e);
    (pb.build(), [a, d, e, k, s])
}

/// Position after `d` metres along A (from x = −5), K, D.
fn left_turn_path(d: f64) -> (f64, f64, f64) {
    let q = 10.0 * FRAC_PI_2;
    if d <= 5.0 {
        (-5.0 + d, 0.0, 0.0)
    } else if d <= 5.0 + q {
        let a = -FRAC_PI_2 + (d - 5.0) / 10.0;
        (10.0 * a.cos(), 10.0 + 10.0 * a.sin(), a + FRAC_PI_2)
    } else {
        (10.0, 10.0 + d - 5.0 - q, FRAC_PI_2)
    }
}

#[test]
fn left_turn_route_through_a_connector_with_its_light() {
    let (pack, [a, d, e, k, st]) = intersection_pack();
    // 5.5 m/s along the left-turn path, starting 5 m before the intersection at frame 40.
    let log = {
        let mut lb = LogBuilder::new("turn", 201, |i| {
            let dd = 5.5 * (i as f64 - 40.0) * 0.05;
            let (x, y, h) = if dd < 0.0 {
                (-5.0 + dd, 0.0, 0.0)
            } else {
                left_turn_path(dd)
            };
            EgoState {
                x,
                y,
                heading: h,
                vx: 5.5,
                ..EgoState::default()
            }
        })
        .route(&[10, 20, 11]);
        lb.light(40, 100, TrafficLightStatus::Red);
        lb.light(41, 101, TrafficLightStatus::Green);
        lb.build()
    };
    let cfg = FeatureConfig::default();
    let s = run(&log, &pack, 40, &cfg).unwrap();
    // Two routes; the one following the scene route (A, K, D) is first.
    assert_eq!(s.routes_valid, vec![true, true, false, false, false]);
    assert_eq!(&s.route_element_ids[..4], &[a, k, d, NO_ELEMENT]);
    assert_eq!(&s.route_element_ids[16..20], &[a, st, e, NO_ELEMENT]);
    // Route point 20 is 30 m along: 5 m on A, the connector's 19 chords
    // (19 · 2 · 10 · sin(π/76) = 15.70364 m), then 9.29636 m up D: location (10, 19.29636)
    // = anchor (15, 19.29636) since the anchor is at (−5, 0) facing +x.
    let chord = 19.0 * 2.0 * 10.0 * (PI / 76.0).sin();
    let o = 20 * FUT_CH;
    assert!(close(s.routes[o], 15.0, 1e-3), "{}", s.routes[o]);
    assert!(
        close(s.routes[o + 1], 30.0 - 5.0 - chord + 10.0, 1e-3),
        "{}",
        s.routes[o + 1]
    );
    assert!(close(s.routes[o + 2], FRAC_PI_2, 1e-4));
    // Endpoint after 44 m: on D at y = 10 + 44 − 5 − 15.708 = 33.29 → lateral 0; progress on
    // the chord route ≈ 44 − 0.004 → floor(4.39) = 4.
    assert_eq!((s.mode_lat, s.mode_lon, s.mode), (0, 4, 4));
    // Map selection by distance from (−5,0): A 0 m, K and S 5 m (tie → by id: K=3 < S=4),
    // D 15 m, E 25 m.
    assert_eq!(&s.map_lane_ids[..6], &[a, k, st, d, e, NO_ELEMENT]);
    // K's light is red at frame 40; S only has a row at frame 41 → unknown; lanes unknown.
    assert_eq!(&s.map_lane_traffic_light[..5], &[3, 2, 3, 3, 3]);
    assert_eq!(&s.map_lane_on_route[..5], &[true, true, false, true, false]);
}

#[test]
fn dead_end_keeps_the_short_route_with_masks() {
    let mut pb = PackBuilder::new("kit-town");
    let a = pb.lane(1, 10, &[[-50.0, 0.0], [30.0, 0.0]]);
    let pack = pb.build();
    let log = LogBuilder::new("dead", 100, straight_ego([0.0, 0.0], 0.0, 0.0)).build();
    let s = run(&log, &pack, 50, &FeatureConfig::default()).unwrap();
    assert!(s.routes_valid[0]);
    assert!(!s.routes_valid[1]);
    assert_eq!(s.route_element_ids[0], a);
    // 30 m ahead at 1.5 m spacing: points 0, 1.5, ..., 30 → 21 valid, 59 invalid (zeros).
    let valid = s.routes_point_valid[..80].iter().filter(|&&v| v).count();
    assert_eq!(valid, 21);
    assert!(s.routes_point_valid[..21].iter().all(|&v| v));
    assert!(close(s.routes[20 * FUT_CH], 30.0, 1e-3));
    assert_eq!(s.routes[21 * FUT_CH], 0.0);
    // The log ends at row 99: future rows 70, 90 exist, 110.. do not.
    assert_eq!(
        s.ego_future_valid,
        vec![true, true, false, false, false, false, false, false]
    );
    assert_eq!(s.ego_future_eval_valid.iter().filter(|&&v| v).count(), 24);
    // Standing still: lateral 0, progress 0 → lon 0.
    assert_eq!((s.mode_lat, s.mode_lon, s.mode), (0, 0, 0));
}

#[test]
fn ego_off_map_or_past_the_map_edge_has_no_route() {
    let mut pb = PackBuilder::new("kit-town");
    pb.lane(1, 10, &[[-50.0, 0.0], [30.0, 0.0]]);
    let pack = pb.build();
    let cfg = FeatureConfig::default();
    // Off the map: 50 m beside the lane, moving 2 m/s → 16 m along the GT path → lon 1.
    let off = LogBuilder::new("off", 200, straight_ego([0.0, 50.0], 0.0, 2.0)).build();
    let s = run(&off, &pack, 20, &cfg).unwrap();
    assert!(s.routes_valid.iter().all(|&v| !v));
    assert!(s.route_element_ids.iter().all(|&v| v == NO_ELEMENT));
    assert_eq!((s.mode_lat, s.mode_lon, s.mode), (-1, 1, -1));
    // 1 m past the end of the dead-end lane (within the start radius) is not on it.
    let edge = LogBuilder::new("edge", 200, straight_ego([31.0, 0.0], 0.0, 0.0)).build();
    let s = run(&edge, &pack, 20, &cfg).unwrap();
    assert!(s.routes_valid.iter().all(|&v| !v));
    assert_eq!(s.mode_lat, -1);
    // Facing against the lane (heading π) is not on it either.
    let wrong = LogBuilder::new("wrong", 200, straight_ego([0.0, 0.0], PI, 0.0)).build();
    let s = run(&wrong, &pack, 20, &cfg).unwrap();
    assert_eq!(s.mode_lat, -1);
}

#[test]
fn agents_sorted_cut_by_radius_with_history_masks() {
    let (pack, _, _) = straight_pack();
    // Ego still at the origin facing +y (heading π/2) so the anchor frame is rotated.
    let mut lb = LogBuilder::new("agents", 100, straight_ego([0.0, 0.0], FRAC_PI_2, 0.0));
    // Track 0: vehicle 10 m east, present from frame 6; moving north 2 m/s.
    let t0 = lb.track(Category::Vehicle, 4.5, 2.0, |f| {
        (f >= 6).then_some([10.0, 0.0, FRAC_PI_2, 0.0, 2.0])
    });
    // Track 1: pedestrian 5 m north.
    let t1 = lb.track(Category::Pedestrian, 0.5, 0.5, |_| {
        Some([0.0, 5.0, 0.0, 1.0, 0.0])
    });
    // Track 2: bicycle 10 m west (tie with track 0 → after it).
    let _t2 = lb.track(Category::Bicycle, 1.8, 0.6, |_| {
        Some([-10.0, 0.0, 0.0, 0.0, 0.0])
    });
    // Track 3: vehicle 85 m away (outside 80 m).
    let _t3 = lb.track(Category::Vehicle, 4.5, 2.0, |_| {
        Some([85.0, 0.0, 0.0, 0.0, 0.0])
    });
    // Track 4: traffic cone 3 m south (static, not an agent).
    let _t4 = lb.track(Category::TrafficCone, 0.3, 0.3, |_| {
        Some([0.0, -3.0, 0.0, 0.0, 0.0])
    });
    let log = lb.build();
    let cfg = FeatureConfig {
        num_agents: 2,
        knn_agents: 2,
        ..FeatureConfig::default()
    };
    let s = run(&log, &pack, 10, &cfg).unwrap();
    let _ = (t0, t1);
    // Slot 0: pedestrian (5 m) at anchor (5, 0); slot 1: vehicle (10 m, track 0 < track 2)
    // at anchor (0, −10) (east = the ego's right), velocity north (0,2) → anchor (2, 0),
    // heading π/2 − π/2 = 0.
    assert_eq!(s.agents_category, vec![1, 0]);
    assert_eq!(s.agents_size, vec![0.5, 0.5, 4.5, 2.0]);
    let h = 21;
    let p0 = 20 * POSE_CH;
    assert!(close(s.agents_history[p0], 5.0, 1e-4) && close(s.agents_history[p0 + 1], 0.0, 1e-4));
    // Pedestrian velocity (1, 0) east → anchor (0, −1); heading 0 − π/2.
    assert!(close(s.agents_history[p0 + 2], -FRAC_PI_2, 1e-6));
    assert!(
        close(s.agents_history[p0 + 3], 0.0, 1e-6) && close(s.agents_history[p0 + 4], -1.0, 1e-6)
    );
    let p1 = (h + 20) * POSE_CH;
    assert!(close(s.agents_history[p1], 0.0, 1e-4) && close(s.agents_history[p1 + 1], -10.0, 1e-4));
    assert!(close(s.agents_history[p1 + 2], 0.0, 1e-6));
    assert!(
        close(s.agents_history[p1 + 3], 2.0, 1e-6) && close(s.agents_history[p1 + 4], 0.0, 1e-6)
    );
    // Anchor frame 10: history rows 10 − 2(20 − i) ≥ 0 → i ≥ 15 (6 valid) for the pedestrian;
    // the vehicle exists from frame 6 → i ≥ 18 (3 valid).
    let ped: Vec<bool> = s.agents_history_valid[..h].to_vec();
    assert_eq!(ped.iter().filter(|&&v| v).count(), 6);
    assert!(ped[15..].iter().all(|&v| v) && !ped[14]);
    let veh = &s.agents_history_valid[h..2 * h];
    assert_eq!(veh.iter().filter(|&&v| v).count(), 3);
    assert!(veh[18..].iter().all(|&v| v) && !veh[17]);
    // Ego history masks at the log start too.
    assert_eq!(s.ego_history_valid.iter().filter(|&&v| v).count(), 6);
    assert!(!s.ego_history_valid[14] && s.ego_history_valid[15]);
    // Futures: rows 30, 50, 70, 90 exist (log of 100 frames), 110+ do not.
    assert_eq!(
        &s.agents_future_valid[..8],
        &[true, true, true, true, false, false, false, false]
    );
    // Static: the cone at anchor (−3, 0).
    assert!(s.static_valid[0]);
    assert!(!s.static_valid[1]);
    assert_eq!(s.static_category[0], 3);
    assert!(close(s.static_objects[0], -3.0, 1e-4) && close(s.static_objects[1], 0.0, 1e-4));
    assert_eq!(&s.static_objects[3..5], &[0.3, 0.3]);
    // KNN agents: the ego stands still; pedestrian (5 m) then vehicle (10 m) at every valid
    // step; steps 4.. have no ground truth → padding.
    assert_eq!(&s.knn_agents[..2], &[0, 1]);
    assert_eq!(&s.knn_agents[6..8], &[0, 1]);
    assert_eq!(&s.knn_agents[8..10], &[u16::MAX, u16::MAX]);
}

#[test]
fn knn_agents_use_future_positions_and_last_known() {
    let (pack, _, _) = straight_pack();
    // Ego drives 10 m/s along +x from x = 0 at frame 0 (anchor frame 0).
    let mut lb = LogBuilder::new("knn", 201, straight_ego([0.0, 0.0], 0.0, 10.0));
    // Track 0: parked 30 m ahead, disappears after frame 20.
    lb.track(Category::Vehicle, 4.0, 2.0, |f| {
        (f <= 20).then_some([30.0, 2.0, 0.0, 0.0, 0.0])
    });
    // Track 1: 5 m behind the ego, keeps pace at 10 m/s.
    lb.track(Category::Vehicle, 4.0, 2.0, |f| {
        Some([-5.0 + 0.5 * f as f64, -2.0, 0.0, 10.0, 0.0])
    });
    let log = lb.build();
    let cfg = FeatureConfig::default();
    let s = run(&log, &pack, 0, &cfg).unwrap();
    // Slot 0 = track 1 (5.4 m), slot 1 = track 0 (30.1 m).
    assert_eq!(s.agents_category[..2], [0, 0]);
    assert!(close(s.agents_history[20 * POSE_CH], -5.0, 1e-4));
    // Step 0 (t = 1 s, ego x = 10): track 0 at 30 (20 m) vs track 1 at 5 (5.4 m) → [0, 1].
    // Step 2 (t = 3 s, ego x = 30): track 0 has no future → last known (30, 2): 2 m, track 1
    // at (25, −2): 6.4 m → [1, 0].
    let ka = cfg.knn_agents;
    assert_eq!(&s.knn_agents[..3], &[0, 1, u16::MAX]);
    assert_eq!(&s.knn_agents[2 * ka..2 * ka + 2], &[1, 0]);
    // Step 7 (ego x = 80): track 0 last known (30, 2) 50 m, track 1 (75, −2) 5.4 m → [0, 1].
    assert_eq!(&s.knn_agents[7 * ka..7 * ka + 2], &[0, 1]);
}

#[test]
fn polygons_are_selected_by_distance_and_containment() {
    let mut pb = PackBuilder::new("kit-town");
    let lane = pb.lane(1, 10, &[[-100.0, 0.0], [100.0, 0.0]]);
    // A big intersection containing the ego (edges 40 m away), a crosswalk 12 m ahead and a
    // walkway 90 m away (outside 80 m).
    let inter = pb.polygon(
        ElementKind::Intersection,
        5,
        &[[-40.0, -40.0], [40.0, -40.0], [40.0, 40.0], [-40.0, 40.0]],
    );
    let cross = pb.polygon(
        ElementKind::Crosswalk,
        6,
        &[[12.0, -5.0], [15.0, -5.0], [15.0, 5.0], [12.0, 5.0]],
    );
    let _walk = pb.polygon(
        ElementKind::Walkway,
        7,
        &[[90.0, 50.0], [95.0, 50.0], [95.0, 55.0]],
    );
    let pack = pb.build();
    let index = MapIndex::new(&pack);
    let hits = index.polygons_within([0.0, 0.0], 80.0);
    assert_eq!(hits, vec![(0.0, inter), (12.0, cross)]);
    // 10 m south of the lane: the lane is 10 m away, nearest of one.
    assert_eq!(index.nearest_lanes([5.0, -10.0], 3), vec![(10.0, lane)]);
    assert!(index.lanes_within([5.0, -10.0], 9.9).is_empty());
    let log = LogBuilder::new("poly", 40, straight_ego([0.0, 0.0], 0.0, 1.0)).build();
    let cfg = FeatureConfig::default();
    let s = run(&log, &pack, 0, &cfg).unwrap();
    assert_eq!(&s.map_polygon_ids[..3], &[inter, cross, NO_ELEMENT]);
    // KNN map at step 0 (ego at x = 1): lane 0 m (index 0), intersection 0 m (index 64 + 0),
    // crosswalk 11 m (64 + 1).
    assert_eq!(&s.knn_map[..4], &[0, 64, 65, u16::MAX]);
}

#[test]
fn errors_name_the_log_and_token() {
    let (pack, _, _) = straight_pack();
    let log = LogBuilder::new("bad", 30, |i| EgoState {
        x: if i == 5 { f64::NAN } else { 0.0 },
        ..EgoState::default()
    })
    .build();
    let cfg = FeatureConfig::default();
    match run(&log, &pack, 30, &cfg) {
        Err(FeatureError::FrameOutOfRange { log, frame, len }) => {
            assert_eq!((log.as_str(), frame, len), ("bad", 30, 30));
        }
        other => panic!("expected out of range, got {other:?}"),
    }
    // Frame 9's history reaches row 5 (9 − 2·2) which holds a NaN.
    match run(&log, &pack, 9, &cfg) {
        Err(FeatureError::NonFinite { log, token, what }) => {
            assert_eq!(log, "bad");
            assert_eq!(token, "0000000000000009");
            assert!(what.contains("row 5"), "{what}");
        }
        other => panic!("expected non-finite, got {other:?}"),
    }
    // Frame 4 never touches row 5 (history rows 0, 2, 4; 10 Hz future rows 6, 8, ...);
    // frame 3's 10 Hz future (rows 5, 7, ...) does.
    assert!(run(&log, &pack, 4, &cfg).is_ok());
    assert!(matches!(
        run(&log, &pack, 3, &cfg),
        Err(FeatureError::NonFinite { .. })
    ));
    let bad_cfg = FeatureConfig {
        num_routes: 0,
        ..cfg
    };
    assert!(matches!(
        run(&log, &pack, 4, &bad_cfg),
        Err(FeatureError::Config(_))
    ));
}

mod invariance {
    use super::*;
    use crate::frame::{rotate, wrap_angle};
    use proptest::prelude::*;

    /// A scene without exact distance ties: two parallel lanes, a successor, a left-turn
    /// connector, a crosswalk, five moving agents and a cone; the ego drifts left.
    fn scene() -> (MapPack, LogData) {
        let mut pb = PackBuilder::new("kit-town");
        let a = pb.lane(1, 10, &[[-100.0, 0.0], [100.0, 0.0]]);
        let b = pb.lane(2, 11, &[[100.0, 0.0], [300.0, 0.0]]);
        let c = pb.lane(3, 10, &[[-100.0, 3.5], [300.0, 3.5]]);
        let d = pb.lane(4, 12, &[[110.0, 10.0], [110.0, 200.0]]);
        let mut turn = arc([100.0, 10.0], 10.0, -FRAC_PI_2, 0.0, 20);
        turn[0] = [100.0, 0.0];
        turn[19] = [110.0, 10.0];
        let k = pb.connector(100, 20, &turn, true);
        pb.link(a, b);
        pb.link(a, k);
        pb.link(k, d);
        pb.neighbors(c, a);
        pb.polygon(
            ElementKind::Crosswalk,
            6,
            &[[20.0, -5.0], [23.0, -5.0], [23.0, 9.0], [20.0, 9.0]],
        );
        let pack = pb.build();
        let mut lb = LogBuilder::new("inv", 220, |i| {
            let t = i as f64 * 0.05;
            EgoState {
                x: -30.3 + 8.0 * t,
                y: 0.4 + 0.02 * 8.0 * t,
                heading: 0.02,
                vx: 8.0,
                vy: 0.3,
                ..EgoState::default()
            }
        })
        .route(&[10, 20, 12]);
        for (j, (x0, y0, vx, vy)) in [
            (5.0, 3.5, 9.0, 0.0),
            (-25.0, -3.2, 7.0, 0.5),
            (40.0, 7.0, -3.0, 0.0),
            (12.0, -9.0, 0.0, 1.5),
            (-60.0, 0.0, 11.0, 0.0),
        ]
        .into_iter()
        .enumerate()
        {
            let start = 3 * j;
            lb.track(Category::Vehicle, 4.5, 2.0, move |f| {
                let t = f as f64 * 0.05;
                (f >= start).then_some([x0 + vx * t, y0 + vy * t, vy.atan2(vx.max(0.1)), vx, vy])
            });
        }
        lb.track(Category::TrafficCone, 0.4, 0.4, |_| {
            Some([2.0, -2.5, 0.3, 0.0, 0.0])
        });
        lb.light(40, 100, TrafficLightStatus::Green);
        (pack, lb.build())
    }

    /// The scene rotated by `th` about the location origin and shifted by `t`.
    fn transformed(pack: &MapPack, log: &LogData, th: f64, t: [f64; 2]) -> (MapPack, LogData) {
        let tp = |p: [f64; 2]| {
            let r = rotate(p, th);
            [r[0] + t[0], r[1] + t[1]]
        };
        let tp32 = |p: &mut [f32; 2]| {
            let q = tp([p[0] as f64, p[1] as f64]);
            *p = [q[0] as f32, q[1] as f32];
        };
        let mut pack = pack.clone();
        for e in &mut pack.elements {
            e.center
                .iter_mut()
                .chain(e.left.iter_mut())
                .chain(e.right.iter_mut())
                .for_each(tp32);
        }
        let mut log = log.clone();
        let tu = |x: &mut f64, y: &mut f64| {
            let q = tp([*x - ORIGIN[0], *y - ORIGIN[1]]);
            *x = q[0] + ORIGIN[0];
            *y = q[1] + ORIGIN[1];
        };
        for f in &mut log.frames {
            tu(&mut f.ego.x, &mut f.ego.y);
            f.ego.heading = wrap_angle(f.ego.heading + th);
        }
        for b in &mut log.boxes {
            tu(&mut b.x, &mut b.y);
            b.yaw = wrap_angle(b.yaw + th);
            let v = rotate([b.vx, b.vy], th);
            (b.vx, b.vy) = (v[0], v[1]);
        }
        (pack, log)
    }

    fn assert_close(name: &str, a: &[f32], b: &[f32], ch: usize, heading: Option<usize>) {
        assert_eq!(a.len(), b.len(), "{name}");
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            let d = if heading == Some(i % ch) {
                wrap_angle(*x as f64 - *y as f64).abs()
            } else {
                (*x as f64 - *y as f64).abs()
            };
            assert!(d <= 1e-3, "{name}[{i}]: {x} vs {y}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn anchor_frame_outputs_are_invariant(th in -PI..PI, tx in -500.0f64..500.0, ty in -500.0f64..500.0) {
            let (pack, log) = scene();
            let cfg = FeatureConfig::default();
            let s0 = run(&log, &pack, 40, &cfg).unwrap();
            let (pack1, log1) = transformed(&pack, &log, th, [tx, ty]);
            let s1 = run(&log1, &pack1, 40, &cfg).unwrap();
            // The scene is rich enough to exercise everything compared.
            prop_assert!(s0.routes_valid.iter().filter(|&&v| v).count() >= 3);
            // Tracks start at frames 0, 3, 6, 9, 12: history rows 0, 2, .., 40 miss 0 + 2 + 3 + 5 + 6.
            prop_assert_eq!(s0.agents_history_valid.iter().filter(|&&v| v).count(), 5 * 21 - 16);
            assert_close("ego_history", &s0.ego_history, &s1.ego_history, POSE_CH, Some(2));
            assert_close("ego_future", &s0.ego_future, &s1.ego_future, FUT_CH, Some(2));
            assert_close("ego_future_eval", &s0.ego_future_eval, &s1.ego_future_eval, FUT_CH, Some(2));
            assert_close("agents_history", &s0.agents_history, &s1.agents_history, POSE_CH, Some(2));
            assert_close("agents_future", &s0.agents_future, &s1.agents_future, FUT_CH, Some(2));
            assert_close("static", &s0.static_objects, &s1.static_objects, POSE_CH, Some(2));
            assert_close("routes", &s0.routes, &s1.routes, FUT_CH, Some(2));
            prop_assert_eq!(&s0.agents_history_valid, &s1.agents_history_valid);
            prop_assert_eq!(&s0.agents_future_valid, &s1.agents_future_valid);
            prop_assert_eq!(&s0.agents_category, &s1.agents_category);
            prop_assert_eq!(&s0.map_lane_ids, &s1.map_lane_ids);
            prop_assert_eq!(&s0.map_lane_traffic_light, &s1.map_lane_traffic_light);
            prop_assert_eq!(&s0.map_lane_on_route, &s1.map_lane_on_route);
            prop_assert_eq!(&s0.map_polygon_ids, &s1.map_polygon_ids);
            prop_assert_eq!(&s0.routes_point_valid, &s1.routes_point_valid);
            prop_assert_eq!(&s0.route_element_ids, &s1.route_element_ids);
            prop_assert_eq!((s0.mode_lat, s0.mode_lon, s0.mode), (s1.mode_lat, s1.mode_lon, s1.mode));
            prop_assert_eq!(&s0.knn_agents, &s1.knn_agents);
            prop_assert_eq!(&s0.knn_map, &s1.knn_map);
        }
    }
}

/// A nuPlan-density grid: 7 × 7 roads of 3 lanes (eastbound / northbound) in 50 m pieces,
/// a crosswalk at every crossing, 120 vehicles (40 to 48+ within 80 m); checks the selection invariants on many
/// anchors and prints the (debug-build) rate.
#[test]
fn dense_grid_selection_invariants() {
    let mut pb = PackBuilder::new("grid");
    let mut fid = 1;
    for horizontal in [true, false] {
        for road in -3..=3 {
            for lane in 0..3 {
                let off = road as f64 * 50.0 - lane as f64 * 3.5;
                let mut prev: Option<u32> = None;
                for piece in -4..4 {
                    let (s0, s1) = (piece as f64 * 50.0, piece as f64 * 50.0 + 50.0);
                    let pts = if horizontal {
                        [[s0, off], [s1, off]]
                    } else {
                        [[-off, s0], [-off, s1]]
                    };
                    let id = pb.lane(fid, 1000 + road * 10 + piece, &pts);
                    fid += 1;
                    if let Some(p) = prev {
                        pb.link(p, id);
                    }
                    prev = Some(id);
                }
            }
        }
    }
    // Neighbours: lane index 0 is left of 1, 1 left of 2 (same piece), ids laid out per road.
    let n_pieces = 8u32;
    for road in 0..14u32 {
        for piece in 0..n_pieces {
            for lane in 0..2u32 {
                let l = road * 3 * n_pieces + lane * n_pieces + piece;
                pb.neighbors(l, l + n_pieces);
            }
        }
    }
    for i in -3..=3 {
        for j in -3..=3 {
            let (x, y) = (i as f64 * 50.0, j as f64 * 50.0);
            let ring = [
                [x - 6.0, y + 2.0],
                [x + 6.0, y + 2.0],
                [x + 6.0, y + 5.0],
                [x - 6.0, y + 5.0],
            ];
            pb.polygon(ElementKind::Crosswalk, fid, &ring);
            fid += 1;
        }
    }
    let pack = pb.build();
    let mut lb = LogBuilder::new("grid", 600, straight_ego([-120.0, 0.0], 0.0, 8.0));
    for j in 0..120 {
        let lane = (j % 3) as f64 * 3.5;
        let road = ((j / 3) % 3) as f64 * 50.0 - 50.0;
        let x0 = (j as f64 * 13.0) % 200.0 - 150.0;
        let v = 3.0 + (j % 5) as f64;
        lb.track(Category::Vehicle, 4.5, 2.0, move |f| {
            let t = f as f64 * 0.05;
            Some([x0 + v * t, road - lane, 0.0, v, 0.0])
        });
    }
    let log = lb.build();
    let cfg = FeatureConfig::default();
    let ctx = LogContext::new(&log);
    let index = MapIndex::new(&pack);
    let start = std::time::Instant::now();
    let frames: Vec<usize> = (20..440).step_by(10).collect();
    for &f in &frames {
        let s = compute_sample(&ctx, f, "dense", &pack, &index, &cfg).unwrap();
        // min(48, vehicles within 80 m) agents kept, nearest first (counted by brute force).
        let e = log.frames[f].ego;
        let mut within: Vec<f64> = log
            .boxes_of(f)
            .iter()
            .map(|b| (b.x - e.x).hypot(b.y - e.y))
            .filter(|&d| d <= 80.0)
            .collect();
        within.sort_by(f64::total_cmp);
        let k = within.len().min(48);
        assert!(k >= 40, "frame {f}: only {k} agents around");
        let valid: Vec<bool> = (0..48)
            .map(|n| s.agents_history_valid[n * 21 + 20])
            .collect();
        assert!(valid[..k].iter().all(|&v| v) && valid[k..].iter().all(|&v| !v));
        let d: Vec<f64> = (0..k)
            .map(|n| {
                let o = (n * 21 + 20) * POSE_CH;
                (s.agents_history[o] as f64).hypot(s.agents_history[o + 1] as f64)
            })
            .collect();
        for (got, want) in d.iter().zip(&within) {
            assert!((got - want).abs() < 1e-3, "frame {f}: {got} vs {want}");
        }
        // Map selection = brute force over every element (distance to the f32 geometry).
        let anchor = [e.x - ORIGIN[0], e.y - ORIGIN[1]];
        let brute = |lane_like: bool, cap: usize| -> Vec<u32> {
            let mut v: Vec<(f64, u32)> = pack
                .elements
                .iter()
                .filter(|el| el.kind.is_lane_like() == lane_like)
                .map(|el| {
                    let pts: Vec<[f64; 2]> = el
                        .center
                        .iter()
                        .map(|p| [p[0] as f64, p[1] as f64])
                        .collect();
                    let d = if lane_like {
                        polyline_dist(anchor, &pts)
                    } else {
                        ring_dist(anchor, &pts)
                    };
                    (d, el.id)
                })
                .filter(|x| x.0 <= 80.0)
                .collect();
            v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let mut ids: Vec<u32> = v.into_iter().take(cap).map(|x| x.1).collect();
            ids.resize(cap, NO_ELEMENT);
            ids
        };
        assert_eq!(s.map_lane_ids, brute(true, 64), "frame {f}");
        assert_eq!(s.map_polygon_ids, brute(false, 16), "frame {f}");
        assert!(s.map_lane_ids.iter().filter(|&&i| i != NO_ELEMENT).count() >= 40);
        // The ego drives eastbound on lane 0 of road 0: the first route starts on it and runs
        // straight east (y = 0) with every point valid.
        assert!(s.routes_valid[0]);
        assert!(s.routes_point_valid[..80].iter().all(|&v| v));
        assert!(
            close(s.routes[79 * FUT_CH], 118.5, 1e-2)
                && close(s.routes[79 * FUT_CH + 1], 0.0, 1e-3)
        );
        assert!(s.mode_lat >= 0);
    }
    let rate = frames.len() as f64 / start.elapsed().as_secs_f64();
    eprintln!("dense grid: {rate:.0} samples/s (this build)");
}

#[test]
fn short_routes_are_dropped_when_a_full_length_one_exists() {
    // A runs through (−100..300); its left neighbour C dead-ends at x = 30.
    let mut pb = PackBuilder::new("kit-town");
    let a = pb.lane(1, 10, &[[-100.0, 0.0], [300.0, 0.0]]);
    let c = pb.lane(2, 10, &[[-100.0, 3.5], [30.0, 3.5]]);
    pb.neighbors(c, a);
    let pack = pb.build();
    let log = LogBuilder::new("short", 60, straight_ego([0.0, 0.0], 0.0, 0.0)).build();
    let s = run(&log, &pack, 30, &FeatureConfig::default()).unwrap();
    assert_eq!(s.routes_valid, vec![true, false, false, false, false]);
    assert_eq!(s.route_element_ids[0], a);
}

#[test]
fn light_status_reads_the_frame_rows() {
    let mut lb = LogBuilder::new("lights", 3, straight_ego([0.0, 0.0], 0.0, 0.0));
    lb.light(1, 7, TrafficLightStatus::Green);
    lb.light(1, 9, TrafficLightStatus::Red);
    lb.light(2, 7, TrafficLightStatus::Yellow);
    let log = lb.build();
    use crate::map_select::light_status;
    assert_eq!(light_status(&log, 1, 9), TrafficLightStatus::Red);
    assert_eq!(light_status(&log, 1, 7), TrafficLightStatus::Green);
    assert_eq!(light_status(&log, 2, 7), TrafficLightStatus::Yellow);
    assert_eq!(light_status(&log, 2, 9), TrafficLightStatus::Unknown);
    assert_eq!(light_status(&log, 0, 7), TrafficLightStatus::Unknown);
    assert_eq!(light_status(&log, 5, 7), TrafficLightStatus::Unknown);
}
