//! nuPlan CLS metrics on hand-built scenes with hand-worked answers.

mod common;

use carp_ingest::log::Category;
use carp_sim::geometry::OrientedBox;
use carp_sim::map_query::MapQuery;
use carp_sim::metrics::aggregate::{MetricScores, summarize};
use carp_sim::metrics::collisions::{CollisionType, no_at_fault_collisions};
use carp_sim::metrics::comfort::{comfort_signals, failing_signals, savgol, signals_comfortable};
use carp_sim::metrics::drivable_area::drivable_area_compliance;
use carp_sim::metrics::driving_direction::driving_direction_compliance;
use carp_sim::metrics::progress::{progress_metrics, progress_ratio};
use carp_sim::metrics::speed_limit::speed_limit_compliance;
use carp_sim::metrics::ttc::time_to_collision_within_bound;
use carp_sim::metrics::{AgentBox, EgoMapStatus, MetricInput, ego_map_status};
use carp_sim::vehicle::{VehicleParams, VehicleState};
use common::{straight_map, turn_map, turn_route_pose};

const P: VehicleParams = VehicleParams::PACIFICA;

fn ego(t: f64, x: f64, y: f64, v: f64) -> VehicleState {
    VehicleState {
        t,
        x,
        y,
        v,
        ..Default::default()
    }
}

fn vehicle(track: u32, x: f64, y: f64, speed: f64) -> AgentBox {
    AgentBox {
        track,
        category: Category::Vehicle,
        bx: OrientedBox {
            x,
            y,
            heading: 0.0,
            length: 4.0,
            width: 2.0,
        },
        speed,
    }
}

fn statuses(q: &MapQuery<'_>, e: &[VehicleState]) -> Vec<EgoMapStatus> {
    e.iter().map(|s| ego_map_status(q, &P, s)).collect()
}

fn input<'a>(
    q: &'a MapQuery<'a>,
    e: &'a [VehicleState],
    agents: &'a [Vec<AgentBox>],
) -> MetricInput<'a> {
    MetricInput {
        map: q,
        params: P,
        ego: e,
        expert: e,
        agents,
    }
}

#[test]
fn front_collision_is_at_fault() {
    let map = straight_map();
    let q = MapQuery::new(&map);
    let e = vec![ego(0.0, 0.0, 0.0, 5.0)];
    // Ego front bumper at x = 4.049; a moving car whose rear is at 3.949 overlaps it.
    let agents = vec![vec![vehicle(0, 4.049 + 2.0 - 0.1, 0.0, 2.0)]];
    let inp = input(&q, &e, &agents);
    let r = no_at_fault_collisions(&inp, &statuses(&q, &e));
    assert_eq!(r.collisions.len(), 1);
    assert_eq!(r.collisions[0].kind, CollisionType::ActiveFront);
    assert!(r.collisions[0].at_fault);
    assert_eq!(r.score, 0.0);
    assert_eq!(r.at_fault_steps, vec![0]);
}

#[test]
fn being_rear_ended_is_not_at_fault() {
    let map = straight_map();
    let q = MapQuery::new(&map);
    let e = vec![ego(0.0, 0.0, 0.0, 5.0)];
    // Ego rear bumper at x = −1.127; a faster car behind overlaps it by 0.1 m.
    let agents = vec![vec![vehicle(0, -1.127 - 2.0 + 0.1, 0.0, 8.0)]];
    let inp = input(&q, &e, &agents);
    let r = no_at_fault_collisions(&inp, &statuses(&q, &e));
    assert_eq!(r.collisions[0].kind, CollisionType::ActiveRear);
    assert!(!r.collisions[0].at_fault);
    assert_eq!(r.score, 1.0);
}

#[test]
fn lateral_collision_at_fault_only_between_lanes() {
    let map = common::two_lane_map();
    let q = MapQuery::new(&map);
    // A car alongside on the left, overlapping ego's left side by 0.1 m; its front is behind
    // ego's front edge (x = 4.049) and its bearing from the rear axle is ~54°.
    for (ego_y, want_fault) in [(0.0, false), (1.5, true)] {
        let e = vec![ego(0.0, 0.0, ego_y, 5.0)];
        let agents = vec![vec![vehicle(
            0,
            1.461,
            ego_y + P.width / 2.0 + 1.0 - 0.1,
            5.0,
        )]];
        let st = statuses(&q, &e);
        // At y = 1.5 the left corners (y = 2.65) lie in lane 1, the right ones in lane 2.
        assert_eq!(st[0].multiple_lanes_or_off_lane, want_fault);
        let r = no_at_fault_collisions(&input(&q, &e, &agents), &st);
        assert_eq!(r.collisions[0].kind, CollisionType::ActiveLateral);
        assert_eq!(r.collisions[0].at_fault, want_fault);
        assert_eq!(r.score, if want_fault { 0.0 } else { 1.0 });
    }
}

#[test]
fn objects_counted_once_with_threshold_one() {
    let map = straight_map();
    let q = MapQuery::new(&map);
    let cone = |track, x| AgentBox {
        track,
        category: Category::TrafficCone,
        bx: OrientedBox {
            x,
            y: 0.0,
            heading: 0.0,
            length: 0.5,
            width: 0.5,
        },
        speed: 0.0,
    };
    let e: Vec<_> = (0..3).map(|i| ego(i as f64 * 0.1, 0.0, 0.0, 5.0)).collect();
    // The same cone in contact for three steps: one STOPPED_TRACK collision → 1 − 1/2.
    let one = vec![vec![cone(0, 3.0)]; 3];
    let r = no_at_fault_collisions(&input(&q, &e, &one), &statuses(&q, &e));
    assert_eq!(r.collisions.len(), 1);
    assert_eq!(r.collisions[0].kind, CollisionType::StoppedTrack);
    assert_eq!(r.score, 0.5);
    // Two different cones → 1 − 2/2 = 0.
    let two = vec![vec![cone(0, 3.0), cone(1, 0.0)]; 3];
    let r = no_at_fault_collisions(&input(&q, &e, &two), &statuses(&q, &e));
    assert_eq!(r.score, 0.0);
    // Stopped ego: not at fault.
    let still: Vec<_> = (0..3).map(|i| ego(i as f64 * 0.1, 0.0, 0.0, 0.0)).collect();
    let r = no_at_fault_collisions(&input(&q, &still, &one), &statuses(&q, &still));
    assert_eq!(r.collisions[0].kind, CollisionType::StoppedEgo);
    assert_eq!(r.score, 1.0);
}

#[test]
fn drivable_area_threshold_0_3_m() {
    let map = straight_map(); // lane spans y ∈ [−2, 2]
    let q = MapQuery::new(&map);
    let half_w = P.width / 2.0; // 1.1485
    for (out, want) in [(0.29, 1.0), (0.31, 0.0)] {
        let e = vec![ego(0.0, 10.0, 2.0 + out - half_w, 5.0)];
        let r = drivable_area_compliance(&input(&q, &e, &[vec![]]));
        assert!((r.max_violation - out).abs() < 1e-9, "{}", r.max_violation);
        assert_eq!(r.score, want, "corner {out} m outside");
    }
}

#[test]
fn comfort_savgol_matches_classic_coefficients() {
    // 5-point quadratic smoothing weights (−3, 12, 17, 12, −3)/35 (Savitzky & Golay 1964).
    let s = savgol(&[0.0, 0.0, 1.0, 0.0, 0.0], 5, 2, 0, 1.0);
    assert!((s[2] - 17.0 / 35.0).abs() < 1e-12);
    // A quadratic is reproduced exactly, derivative included, at the ends too.
    let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.1).collect();
    let y: Vec<f64> = t.iter().map(|x| 3.0 * x * x - x).collect();
    let d = savgol(&y, 15, 2, 1, 0.1);
    for (ti, di) in t.iter().zip(&d) {
        assert!((di - (6.0 * ti - 1.0)).abs() < 1e-9);
    }
}

#[test]
fn comfort_even_window_is_scipys() {
    // scipy 1.9.3 `savgol_filter(y, 8, 2)` on y = 0.3 i² − 2 i + 1, i = 0..19: the interior is
    // the window polynomial at the half-sample centre i + 0.5, the first/last 4 samples the
    // end windows' polynomial at the sample (values printed by scipy).
    let y: Vec<f64> = (0..20)
        .map(|i| 0.3 * (i * i) as f64 - 2.0 * i as f64 + 1.0)
        .collect();
    let s = savgol(&y, 8, 2, 0, 1.0);
    for (i, want) in [
        (0, 1.0),
        (3, -2.3),
        (4, -1.925),
        (5, -0.925),
        (10, 13.075),
        (15, 42.075),
        (16, 45.8),
        (19, 71.3),
    ] {
        assert!((s[i] - want).abs() < 1e-9, "i={i}: {} vs {want}", s[i]);
    }
}

fn comfortable(lon: &[f64], lat: &[f64], heading: &[f64]) -> bool {
    let mag: Vec<f64> = lon.iter().zip(lat).map(|(a, b)| a.hypot(*b)).collect();
    signals_comfortable(&comfort_signals(lon, lat, &mag, heading, 0.1))
}

#[test]
fn comfort_bounds_just_inside_and_outside() {
    let n = 40;
    let zeros = vec![0.0; n];
    let c = |v: f64| vec![v; n];
    // Longitudinal acceleration (−4.05, 2.40).
    assert!(comfortable(&c(2.39), &zeros, &zeros));
    assert!(!comfortable(&c(2.41), &zeros, &zeros));
    assert!(comfortable(&c(-4.04), &zeros, &zeros));
    assert!(!comfortable(&c(-4.06), &zeros, &zeros));
    // Lateral acceleration |·| < 4.89 (magnitude stays constant, so no jerk).
    assert!(comfortable(&zeros, &c(-4.88), &zeros));
    assert!(!comfortable(&zeros, &c(4.90), &zeros));
    // Yaw rate: heading ramp ω·t.
    let ramp = |w: f64, m: usize| (0..m).map(|i| w * i as f64 * 0.1).collect::<Vec<_>>();
    assert!(comfortable(&zeros, &zeros, &ramp(0.94, n)));
    assert!(!comfortable(&zeros, &zeros, &ramp(0.96, n)));
    // Yaw acceleration: heading ½αt² over t ∈ [−0.4, 0.4] (yaw rate stays < 0.8).
    let parab = |a: f64| {
        (0..9)
            .map(|i| 0.5 * a * ((i as f64 - 4.0) * 0.1).powi(2))
            .collect::<Vec<_>>()
    };
    let z9 = vec![0.0; 9];
    assert!(comfortable(&z9, &z9, &parab(1.92)));
    assert!(!comfortable(&z9, &z9, &parab(1.94)));
    // Longitudinal jerk: acceleration ramp j·t over 0.5 s (6 samples, accel ≤ 2.07).
    let z6 = vec![0.0; 6];
    assert!(comfortable(&ramp(4.12, 6), &z6, &z6));
    assert!(!comfortable(&ramp(4.14, 6), &z6, &z6));
    // Jerk magnitude: lateral ramp (|a| = lateral), lon jerk stays 0.
    assert!(comfortable(&z6, &ramp(8.36, 6), &z6));
    assert!(!comfortable(&z6, &ramp(8.38, 6), &z6));
}

#[test]
fn failing_signals_name_the_bound_that_is_crossed() {
    let fails = |lon: &[f64], lat: &[f64], heading: &[f64]| {
        let mag: Vec<f64> = lon.iter().zip(lat).map(|(a, b)| a.hypot(*b)).collect();
        failing_signals(&comfort_signals(lon, lat, &mag, heading, 0.1))
    };
    let n = 40;
    let zeros = vec![0.0; n];
    let c = |v: f64| vec![v; n];
    let ramp = |w: f64, m: usize| (0..m).map(|i| w * i as f64 * 0.1).collect::<Vec<_>>();
    assert!(fails(&c(2.39), &zeros, &zeros).is_empty());
    assert_eq!(fails(&c(2.41), &zeros, &zeros), ["lon_accel"]);
    assert_eq!(fails(&c(-4.06), &zeros, &zeros), ["lon_accel"]);
    assert_eq!(fails(&zeros, &c(4.90), &zeros), ["lat_accel"]);
    assert_eq!(fails(&zeros, &zeros, &ramp(0.96, n)), ["yaw_rate"]);
    let z6 = vec![0.0; 6];
    assert_eq!(fails(&ramp(4.14, 6), &z6, &z6), ["lon_jerk"]);
    assert_eq!(fails(&z6, &ramp(8.38, 6), &z6), ["jerk"]);
    let parab: Vec<f64> = (0..9)
        .map(|i| 0.5 * 1.94 * ((i as f64 - 4.0) * 0.1).powi(2))
        .collect();
    let z9 = vec![0.0; 9];
    assert_eq!(fails(&z9, &z9, &parab), ["yaw_accel"]);
    // Two at once, in the devkit's order.
    assert_eq!(
        fails(&c(2.41), &zeros, &ramp(0.96, n)),
        ["lon_accel", "yaw_rate"]
    );
}

#[test]
fn ttc_with_braking_lead() {
    let map = straight_map();
    let q = MapQuery::new(&map);
    // Ego rear axle at 0, 10 m/s: front at 4.049 + 10t. Lead (length 4) rear at xc − 2 + u·t.
    // Overlap from t = (xc − 6.049)/(10 − u), rounded up to the 0.1 s grid.
    let e: Vec<_> = (0..3)
        .map(|i| ego(i as f64 * 0.1, 0.0, 0.0, 10.0))
        .collect();
    let agents = vec![
        vec![vehicle(0, 26.049, 0.0, 8.0)], // 20/2 = 10 s → none within 2.9 s
        vec![vehicle(0, 16.049, 0.0, 2.0)], // 10/8 = 1.25 → 1.3 s
        vec![vehicle(0, 12.049, 0.0, 1.0)], // 6/9 = 0.667 → 0.7 s
    ];
    let inp = input(&q, &e, &agents);
    let st = statuses(&q, &e);
    let r = time_to_collision_within_bound(&inp, &st, &[], &[]);
    assert!(r.ttc[0].is_infinite());
    assert!((r.ttc[1] - 1.3).abs() < 1e-9, "{:?}", r.ttc);
    assert!((r.ttc[2] - 0.7).abs() < 1e-9, "{:?}", r.ttc);
    assert_eq!(r.score, 0.0);
    // Only the first two frames: TTC 1.3 > 0.95 → passes.
    let r2 = time_to_collision_within_bound(&input(&q, &e[..2], &agents[..2]), &st[..2], &[], &[]);
    assert_eq!(r2.score, 1.0);
    // A car at bearing 40° crossing southwards at 5 m/s: boxes would overlap from
    // t ≈ 0.713 s (its y-range reaches ego's) to 1.01 s (ego's rear passes x = 7).
    let b = 40f64.to_radians();
    let crossing = vec![vec![AgentBox {
        track: 0,
        category: Category::Vehicle,
        bx: OrientedBox {
            x: 8.0,
            y: 8.0 * b.tan(),
            heading: -std::f64::consts::FRAC_PI_2,
            length: 4.0,
            width: 2.0,
        },
        speed: 5.0,
    }]];
    // Inside one lane only tracks within 30° count: ignored.
    let r3 = time_to_collision_within_bound(&input(&q, &e[..1], &crossing), &st[..1], &[], &[]);
    assert!(r3.ttc[0].is_infinite());
    // In an intersection tracks within 150° count: TTC = 0.8 s.
    let mut imap = straight_map();
    imap.polygons.push(carp_ingest::map::MapPolygon {
        kind: carp_ingest::map::PolygonKind::Intersection,
        fid: 1,
        polygon: common::strip(&[[-20.0, 0.0], [20.0, 0.0]], 5.0),
        type_fid: None,
    });
    let iq = MapQuery::new(&imap);
    let ist = statuses(&iq, &e[..1]);
    assert!(ist[0].in_intersection);
    let r4 = time_to_collision_within_bound(&input(&iq, &e[..1], &crossing), &ist, &[], &[]);
    assert!((r4.ttc[0] - 0.8).abs() < 1e-9, "{:?}", r4.ttc);
}

fn lane_run(steps: &[f64]) -> Vec<VehicleState> {
    let mut x = 100.0;
    let mut out = vec![ego(0.0, x, 0.0, 1.0)];
    for (i, d) in steps.iter().enumerate() {
        x += d;
        out.push(ego((i + 1) as f64 * 0.1, x, 0.0, 1.0));
    }
    out
}

#[test]
fn driving_direction_thresholds() {
    let map = straight_map();
    let q = MapQuery::new(&map);
    for (per_step, want) in [(0.19, 1.0), (0.21, 0.5), (0.61, 0.0)] {
        // Ten backward steps (1 s) then ten still ones, heading east on an eastbound lane.
        let mut steps = vec![-per_step; 10];
        steps.extend([0.0; 10]);
        let e = lane_run(&steps);
        let agents = vec![vec![]; e.len()];
        let r = driving_direction_compliance(&input(&q, &e, &agents), &statuses(&q, &e), 0.1);
        assert!(
            (r.max_backward - 10.0 * per_step).abs() < 1e-9,
            "{}",
            r.max_backward
        );
        assert_eq!(r.score, want);
    }
    // 3 m back spread over 2 s is < 2 m in every window. Devkit quirk: a window sums the
    // current and the previous int(1 s / dt) = 10 movements, 11 × 0.15 m = 1.65 m.
    let e = lane_run(&[-0.15; 20]);
    let agents = vec![vec![]; e.len()];
    let r = driving_direction_compliance(&input(&q, &e, &agents), &statuses(&q, &e), 0.1);
    assert!((r.max_backward - 1.65).abs() < 1e-9, "{}", r.max_backward);
    assert_eq!(r.score, 1.0);
}

#[test]
fn speed_limit_integral_by_hand() {
    let map = straight_map(); // limit 15 m/s
    let q = MapQuery::new(&map);
    // 101 states over 10 s: 17 m/s for the first 50 (2 m/s over), 14 m/s after.
    let e: Vec<_> = (0..=100)
        .map(|i| {
            ego(
                i as f64 * 0.1,
                10.0 + i as f64,
                0.0,
                if i < 50 { 17.0 } else { 14.0 },
            )
        })
        .collect();
    let agents = vec![vec![]; e.len()];
    let r = speed_limit_compliance(&input(&q, &e, &agents), &statuses(&q, &e));
    // Σ overspeed · dt = 50·2·0.1 = 10; 1 − 10/(2.23·10) = 0.551569506726…
    assert!((r.score - (1.0 - 10.0 / 22.3)).abs() < 1e-12, "{}", r.score);
}

#[test]
fn progress_ratio_rules() {
    assert_eq!(progress_ratio(30.0, 60.0), 0.5);
    assert_eq!(progress_ratio(1.0, 60.0), 2.0 / 60.0);
    assert_eq!(progress_ratio(-3.0, 60.0), 0.0);
    assert_eq!(progress_ratio(5.0, 1.0), 1.0);
}

#[test]
fn progress_along_turning_route() {
    let map = turn_map();
    let q = MapQuery::new(&map);
    // Expert drives arc length 60 → 160 (through the turn); ego only 60 → 85.
    let state = |t: f64, s: f64| {
        let (x, y, h, _) = turn_route_pose(s);
        // Rear axle placed so the box centre is on the route.
        let (cx, cy) = (
            x - P.rear_axle_to_center * h.cos(),
            y - P.rear_axle_to_center * h.sin(),
        );
        VehicleState {
            t,
            x: cx,
            y: cy,
            heading: h,
            v: 8.0,
            ..Default::default()
        }
    };
    let expert: Vec<_> = (0..=100)
        .map(|i| state(i as f64 * 0.1, 60.0 + 1.0 * i as f64))
        .collect();
    let ego_run: Vec<_> = (0..=100)
        .map(|i| state(i as f64 * 0.1, 60.0 + 0.25 * i as f64))
        .collect();
    let agents = vec![vec![]; expert.len()];
    let inp = MetricInput {
        map: &q,
        params: P,
        ego: &ego_run,
        expert: &expert,
        agents: &agents,
    };
    let r = progress_metrics(&inp);
    assert_eq!(r.route.len(), 3, "{:?}", r.route);
    assert!(
        (r.expert_progress - 100.0).abs() < 0.05,
        "{}",
        r.expert_progress
    );
    assert!((r.ego_progress - 25.0).abs() < 1e-6, "{}", r.ego_progress);
    assert!((r.ratio - 0.25).abs() < 1e-3);
    assert_eq!(r.making_progress, 1.0);
}

#[test]
fn cls_worked_example() {
    let s = MetricScores {
        no_ego_at_fault_collisions: 1.0,
        drivable_area_compliance: 1.0,
        ego_is_making_progress: 1.0,
        driving_direction_compliance: 0.5,
        ego_progress_along_expert_route: 0.8,
        time_to_collision_within_bound: 1.0,
        speed_limit_compliance: 0.9,
        ego_is_comfortable: 0.0,
    };
    // (5·0.8 + 5·1 + 4·0.9 + 2·0)/16 = 12.6/16 = 0.7875; × 0.5 = 0.39375.
    assert!((s.weighted_mean() - 0.7875).abs() < 1e-12);
    assert!((s.cls() - 0.39375).abs() < 1e-12);
    let sum = summarize([("a", 0.39375), ("b", 0.0), ("a", 1.0)]);
    assert_eq!(sum.per_type.len(), 2);
    assert_eq!(sum.per_type[0].0, "a");
    assert!((sum.per_type[0].1 - 0.696875).abs() < 1e-12);
    assert_eq!(sum.per_type[1], ("b".to_string(), 0.0, 1));
    assert!((sum.final_score - 1.39375 / 3.0).abs() < 1e-12);
}

#[test]
fn local_map_query_keeps_only_nearby_elements() {
    let mut map = straight_map(); // lane 1 spans x ∈ [−50, 400]
    let far = vec![[1000.0, 0.0], [1100.0, 0.0]];
    map.lanes.push(carp_ingest::map::Lane {
        fid: 5,
        roadblock_fid: 50,
        polygon: common::strip(&far, 2.0),
        centerline: far,
        ..Default::default()
    });
    map.rebuild_lookups();
    let all = MapQuery::new(&map);
    let local = MapQuery::around(&map, &[[0.0, 0.0], [100.0, 0.0]], 50.0);
    use carp_sim::map_query::LaneRef;
    assert_eq!(all.lanes_at([1050.0, 0.0]), vec![LaneRef::Lane(5)]);
    assert!(local.lanes_at([1050.0, 0.0]).is_empty());
    assert_eq!(local.lanes_at([10.0, 1.0]), vec![LaneRef::Lane(1)]);
    // Distance from (10, 5) to the lane edge y = 2 is 3 m either way.
    assert!((local.distance_to_drivable([10.0, 5.0]) - 3.0).abs() < 1e-12);
}
