//! The devkit's IDM agents (CLS-R) on hand-built scenes, against values worked out by hand
//! from the devkit's rules (`idm_agents_observation.yaml`: 10 m/s, 1 m, 1.5 s, 1 / 2 m/s²).

mod common;

use carp_ingest::log::{Category, EgoState};
use carp_sim::idm_agents::{IdmAgents, IdmAgentsConfig};
use carp_sim::map_query::MapQuery;
use carp_sim::{VehicleParams, VehicleState};
use common::{dense_straight_map, make_log};

fn ego_at(x: f64) -> VehicleState {
    VehicleState {
        x,
        ..Default::default()
    }
}

fn parked_ego(x: f64) -> impl Fn(f64) -> EgoState {
    move |_| EgoState {
        x,
        ..Default::default()
    }
}

#[test]
fn a_free_agent_accelerates_by_one_forward_euler_idm_step() {
    let map = dense_straight_map();
    let q = MapQuery::new(&map);
    // One car at x = 0 doing 5 m/s east, 4.5 m long; the ego parked 40 m behind.
    let log = make_log(
        4,
        parked_ego(-40.0),
        &[(Category::Vehicle, 4.5, 2.0)],
        |_, _| vec![(0, 0.0, 0.0, 0.0, 5.0)],
        vec![10],
    );
    let p = VehicleParams::PACIFICA;
    let cfg = IdmAgentsConfig::default();
    let mut a = IdmAgents::build(&log, &q, 0, &ego_at(-40.0), &p, cfg);
    assert_eq!(a.len(), 1);
    let o = a.observation(&log, 0);
    assert_eq!((o[0].bx.x, o[0].bx.y, o[0].speed), (0.0, 0.0, 5.0));
    a.propagate(&q, &log, 2, &ego_at(-40.0), &p, 0.1);
    // Free road: the leader is the path's end. The path is the baseline without its last
    // point (x = 399), progress 50 from x = −50; the target is the lane's 15 m/s.
    let (v, gap, lr) = (5.0f64, 399.0 - (-50.0) - 50.0, 4.5 / 2.0);
    let s_star = 1.0 + v * 1.5 + v * v / (2.0 * 2f64.sqrt());
    let accel = 1.0 * (1.0 - (v / 15.0).powi(4) - (s_star / (gap - lr)).powi(2));
    let o = a.observation(&log, 2);
    assert!((o[0].bx.x - 0.5).abs() < 1e-9, "moved v·dt: {}", o[0].bx.x);
    assert!(
        (o[0].speed - (v + 0.1 * accel)).abs() < 1e-9,
        "{} vs {}",
        o[0].speed,
        v + 0.1 * accel
    );
}

#[test]
fn an_agent_stops_about_the_minimum_gap_behind_a_barrier() {
    let map = dense_straight_map();
    let q = MapQuery::new(&map);
    // A car at x = 0 doing 10 m/s toward a barrier (open-loop, replayed) at x = 60.
    let log = make_log(
        2,
        parked_ego(-20.0),
        &[(Category::Vehicle, 4.5, 2.0), (Category::Barrier, 1.0, 3.0)],
        |_, _| vec![(0, 0.0, 0.0, 0.0, 10.0), (1, 60.0, 0.0, 0.0, 0.0)],
        vec![10],
    );
    let p = VehicleParams::PACIFICA;
    let mut a = IdmAgents::build(&log, &q, 0, &ego_at(-20.0), &p, IdmAgentsConfig::default());
    let mut min_gap = f64::INFINITY;
    let mut last = None;
    for _ in 0..400 {
        a.propagate(&q, &log, 1, &ego_at(-20.0), &p, 0.1);
        let o = a.observation(&log, 1);
        let car = o.iter().find(|b| b.track == 0).unwrap();
        // Bumper to bumper: the barrier's rear is at 59.5.
        let gap = 59.5 - (car.bx.x + 2.25);
        min_gap = min_gap.min(gap);
        last = Some((gap, car.speed));
    }
    let (gap, speed) = last.unwrap();
    assert!(speed < 0.05, "stopped: {speed}");
    // IDM creeps until the gap is the 1 m minimum; it never touches the barrier.
    assert!(min_gap > 0.3, "closest approach {min_gap}");
    assert!((0.5..=1.5).contains(&gap), "final gap {gap}");
}

#[test]
fn build_keeps_lane_vehicles_replays_open_loop_objects_and_drops_the_rest() {
    let map = dense_straight_map();
    let q = MapQuery::new(&map);
    let tracks = [
        (Category::Vehicle, 4.5, 2.0),    // 0: in the lane → IDM agent
        (Category::Vehicle, 4.5, 2.0),    // 1: 20 m off the road → dropped
        (Category::Vehicle, 4.5, 2.0),    // 2: on top of the ego → dropped
        (Category::Pedestrian, 0.5, 0.5), // 3: open loop, replayed from the log
        (Category::Bicycle, 1.8, 0.6),    // 4: neither: gone in CLS-R
    ];
    let log = make_log(
        3,
        parked_ego(-10.0),
        &tracks,
        |i, _| {
            vec![
                (0, 30.0, 0.0, 0.0, 3.0),
                (1, 30.0, 20.0, 0.0, 3.0),
                (2, -9.0, 0.0, 0.0, 0.0),
                (3, 50.0 + i as f64, 3.0, 0.0, 1.0),
                (4, 70.0, 1.0, 0.0, 4.0),
            ]
        },
        vec![10],
    );
    let p = VehicleParams::PACIFICA;
    let mut a = IdmAgents::build(&log, &q, 0, &ego_at(-10.0), &p, IdmAgentsConfig::default());
    assert_eq!(a.build.vehicles, 3);
    assert_eq!(a.build.off_map, 1);
    assert_eq!(a.build.overlapping, 1);
    a.propagate(&q, &log, 2, &ego_at(-10.0), &p, 0.1);
    let o = a.observation(&log, 2);
    let ids: Vec<u32> = o.iter().map(|b| b.track).collect();
    assert_eq!(ids, vec![0, 3]);
    // The pedestrian is the log's box of that frame.
    assert_eq!(o[1].bx.x, 52.0);
}

#[test]
fn agents_farther_than_100_m_from_the_ego_are_removed_for_good() {
    let map = dense_straight_map();
    let q = MapQuery::new(&map);
    // The car starts 95 m ahead of the ego's centre and drives away at 10 m/s.
    let p = VehicleParams::PACIFICA;
    let ego = ego_at(-95.0 - p.rear_axle_to_center);
    let log = make_log(
        2,
        parked_ego(ego.x),
        &[(Category::Vehicle, 4.5, 2.0)],
        |_, _| vec![(0, 0.0, 0.0, 0.0, 10.0)],
        vec![10],
    );
    let mut a = IdmAgents::build(&log, &q, 0, &ego, &p, IdmAgentsConfig::default());
    let mut steps = 0;
    while !a.is_empty() && steps < 20 {
        a.propagate(&q, &log, 1, &ego, &p, 0.1);
        steps += 1;
    }
    // Checked before each step on the pose after the last: 95 + 1.0 + … passes 100 m after
    // five steps of ~1 m, so the sixth step removes it.
    assert_eq!(steps, 6, "removed at step {steps}");
    assert!(a.observation(&log, 1).is_empty());
}
