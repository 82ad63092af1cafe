//! Closed-loop simulation on hand-built scenes: window, expert replay, constant velocity,
//! IDM, parallel determinism and the CSV report.

mod common;

use carp_ingest::log::{Category, EgoState};
use carp_sim::map_query::MapQuery;
use carp_sim::planners::{IdmConfig, IdmPlanner, constant_velocity, log_replay};
use carp_sim::report::{CSV_HEADER, summary, write_csv};
use carp_sim::sim::{
    PlannerRate, ScenarioSpec, SimConfig, SimJob, simulate, simulate_many, window_frames,
};
use common::{TURN_R, make_log, straight_ego, straight_map, turn_map, turn_route_pose};

/// 20 s at 20 Hz, ego east at 10 m/s from x = 0; tag at 3 s.
fn straight_log() -> carp_ingest::log::LogData {
    make_log(400, straight_ego(0.0, 10.0), &[], |_, _| vec![], vec![10])
}

/// Ego along the turn route at 6 m/s from arc length 70 (the turn spans 100 … 147 m).
fn turn_log() -> carp_ingest::log::LogData {
    let v = 6.0;
    let ego = move |t: f64| {
        let (x, y, h, k) = turn_route_pose(70.0 + v * t);
        EgoState {
            x,
            y,
            heading: h,
            vx: v,
            ay: v * v * k,
            yaw_rate: v * k,
            ..Default::default()
        }
    };
    make_log(400, ego, &[], |_, _| vec![], vec![10, 20, 30])
}

#[test]
fn window_is_151_iterations_at_10_hz() {
    let log = straight_log();
    let f = window_frames(&log, 60, &SimConfig::default()).unwrap();
    // [3 s − 3 s, 3 s + 12 s] inclusive at 20 Hz = frames 0..=300, every 2nd.
    assert_eq!(f.len(), 151);
    assert_eq!((f[0], f[1], f[150]), (0, 2, 300));
    assert!(window_frames(&log, 400, &SimConfig::default()).is_err());
}

#[test]
fn expert_replay_on_straight_road_scores_one() {
    let map = straight_map();
    let q = MapQuery::new(&map);
    let log = straight_log();
    let spec = ScenarioSpec::at_frame(&log, 60, "following_lane_without_lead");
    let r = simulate(
        &log,
        &q,
        &spec,
        &mut |i| log_replay(i),
        &SimConfig::default(),
    )
    .unwrap();
    assert_eq!(r.ego.len(), 151);
    let s = r.report.scores;
    assert_eq!(s.multiplier(), 1.0, "{s:?}");
    assert_eq!(
        (
            s.time_to_collision_within_bound,
            s.speed_limit_compliance,
            s.ego_is_comfortable
        ),
        (1.0, 1.0, 1.0)
    );
    // Devkit quirk: the history holds N−1 iterations while the expert spans N, so a perfect
    // expert run makes 149 of the expert's 150 m: progress 149/150, CLS (5·149/150 + 11)/16.
    let want = (5.0 * 149.0 / 150.0 + 11.0) / 16.0;
    assert!((r.cls - want).abs() < 1e-3, "{} {s:?}", r.cls);
    // The tracked ego stays on the expert: 150 m in 15 s.
    let last = r.ego.last().unwrap();
    assert!(
        (last.x - 150.0).abs() < 0.5 && last.y.abs() < 0.05,
        "{last:?}"
    );
}

#[test]
fn constant_velocity_fails_a_turn_the_expert_passes() {
    let map = turn_map();
    let q = MapQuery::new(&map);
    let log = turn_log();
    let spec = ScenarioSpec::at_frame(&log, 60, "starting_left_turn");
    let cfg = SimConfig::default();
    let expert = simulate(&log, &q, &spec, &mut |i| log_replay(i), &cfg).unwrap();
    let cv = simulate(&log, &q, &spec, &mut |i| constant_velocity(i), &cfg).unwrap();
    assert!(
        expert.cls > 0.95,
        "expert {} {:?}",
        expert.cls,
        expert.report.scores
    );
    let end = expert.ego.last().unwrap();
    // 15 s at 6 m/s: arc length 70 → 160, 13 m up the northbound lane.
    let (x, y, _, _) = turn_route_pose(160.0);
    assert!(
        (end.x - x).abs() < 0.3 && (end.y - y).abs() < 0.5,
        "{end:?}"
    );
    assert_eq!(cv.report.scores.drivable_area_compliance, 0.0);
    assert!(cv.cls < 0.5, "cv {}", cv.cls);
}

#[test]
fn idm_follows_the_turn_and_stops_at_a_parked_car() {
    let map = turn_map();
    let q = MapQuery::new(&map);
    // A parked car on the northbound lane, centre 60 m up from the turn's end.
    let car_y = TURN_R + 60.0;
    let log = {
        let base = turn_log();
        let mut l = make_log(
            400,
            |t| base.frames[(t / 0.05).round() as usize].ego,
            &[(Category::Vehicle, 4.0, 2.0)],
            |_, _| vec![(0, TURN_R, car_y, std::f64::consts::FRAC_PI_2, 0.0)],
            vec![10, 20, 30],
        );
        l.meta.log_name = "parked".into();
        l
    };
    let spec = ScenarioSpec::at_frame(&log, 60, "stopping_with_lead");
    let cfg = SimConfig {
        duration_s: 25.0,
        ..Default::default()
    };
    let idm_cfg = IdmConfig::default();
    let mut p = IdmPlanner::new(idm_cfg);
    let r = simulate(&log, &q, &spec, &mut |i| p.plan(i), &cfg).unwrap();
    assert_eq!(r.report.scores.drivable_area_compliance, 1.0);
    let end = r.ego.last().unwrap();
    // Stopped on the northbound lane at the car (its rear at car_y − 2, ego front = y + 4.049).
    // As the devkit's IDMPlanner does, it brakes late: its 0.5 s forward-Euler plan advances
    // at the old speed each sample and the tracker reaches the planned speed only over its 1 s
    // look-ahead through the 0.2 s acceleration lag, so the front ends up to ~2 m past the
    // car's rear (a collision the devkit would score too), never past its centre.
    assert!((end.x - TURN_R).abs() < 0.5, "{end:?}");
    let gap = car_y - 2.0 - (end.y + 4.049);
    assert!(gap > -2.0 && gap < 6.0, "gap {gap}, {end:?}");
    assert!(end.y + 4.049 < car_y, "{end:?}");
    assert!(end.v < 0.2, "{end:?}");
}

#[test]
fn parallel_runs_are_deterministic_and_ordered() {
    let map_s = straight_map();
    let map_t = turn_map();
    let (qs, qt) = (MapQuery::new(&map_s), MapQuery::new(&map_t));
    let (ls, lt) = (straight_log(), turn_log());
    let specs = [
        ScenarioSpec::at_frame(&ls, 60, "a"),
        ScenarioSpec::at_frame(&lt, 60, "b"),
        ScenarioSpec::at_frame(&ls, 80, "a"),
    ];
    let jobs = [
        SimJob {
            log: &ls,
            map: &qs,
            spec: &specs[0],
        },
        SimJob {
            log: &lt,
            map: &qt,
            spec: &specs[1],
        },
        SimJob {
            log: &ls,
            map: &qs,
            spec: &specs[2],
        },
    ];
    let cfg = SimConfig {
        rate: PlannerRate::OneHz,
        ..Default::default()
    };
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let res: Vec<_> = pool
            .install(|| {
                simulate_many(&jobs, &cfg, || {
                    |i: &carp_sim::PlannerInput<'_>| constant_velocity(i)
                })
            })
            .into_iter()
            .map(|r| r.unwrap())
            .collect();
        let mut buf = Vec::new();
        write_csv(&res, &mut buf).unwrap();
        (res, buf)
    };
    let (r1, csv1) = run(1);
    let (_, csv3) = run(3);
    assert_eq!(csv1, csv3);
    assert_eq!(
        r1.iter()
            .map(|r| r.scenario_type.as_str())
            .collect::<Vec<_>>(),
        ["a", "b", "a"]
    );
    let text = String::from_utf8(csv1).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], CSV_HEADER);
    assert_eq!(lines.len(), 4);
    // CV on the straight road is the expert; on the turn it leaves the road.
    // (0.997: the devkit's N−1 history makes an exact expert run score 0.9979.)
    assert!(
        r1[0].cls > 0.997 && r1[1].cls < 0.5,
        "{} {}",
        r1[0].cls,
        r1[1].cls
    );
    let sm = summary(&r1);
    assert!((sm.final_score - (r1[0].cls + r1[1].cls + r1[2].cls) / 3.0).abs() < 1e-12);
    assert_eq!(sm.per_type[0].2, 2);
}

#[test]
fn idm_stops_for_a_red_light_at_the_connector() {
    let map = turn_map();
    let q = MapQuery::new(&map);
    let mut log = turn_log(); // ego at x = −30, 6 m/s, heading for connector 2 at x = 0
    log.traffic_lights = (0..log.frames.len() as u32)
        .map(|frame| carp_ingest::log::TrafficLight {
            frame,
            connector_fid: 2,
            status: carp_ingest::map::TrafficLightStatus::Red,
        })
        .collect();
    log.rebuild_ranges();
    let spec = ScenarioSpec::at_frame(&log, 60, "stopping_at_traffic_light_without_lead");
    let mut p = IdmPlanner::new(IdmConfig::default());
    let r = simulate(&log, &q, &spec, &mut |i| p.plan(i), &SimConfig::default()).unwrap();
    let end = r.ego.last().unwrap();
    let front = end.x + 4.049;
    assert!(front < 0.0 && front > -5.0, "front {front}, {end:?}");
    // The devkit tracker's curvature term starts the turn early, so the ego stands ~0.3 m left.
    assert!(end.v < 0.2 && end.y.abs() < 0.5, "{end:?}");
}

#[test]
fn idm_on_a_one_roadblock_route_fails_as_the_devkit_and_falls_back() {
    // The devkit's IDMPlanner asserts on routes of fewer than two roadblocks; carp's reports it
    // and drives constant velocity instead, so the run still completes.
    let map = straight_map();
    let q = MapQuery::new(&map);
    let log = straight_log();
    let spec = ScenarioSpec::at_frame(&log, 60, "stationary");
    let mut p = IdmPlanner::new(IdmConfig::default());
    let idm_run = simulate(&log, &q, &spec, &mut |i| p.plan(i), &SimConfig::default()).unwrap();
    assert_eq!(
        p.failure(),
        Some(carp_sim::planners::IdmFailure::ShortRoute)
    );
    let cv_run = simulate(
        &log,
        &q,
        &spec,
        &mut constant_velocity,
        &SimConfig::default(),
    )
    .unwrap();
    assert_eq!(idm_run.ego, cv_run.ego);
}
