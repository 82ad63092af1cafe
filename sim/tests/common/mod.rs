//! Hand-built maps and logs shared by the eval tests.
#![allow(dead_code)]

use carp_ingest::Token;
use carp_ingest::log::{Category, EgoState, Frame, LogData, LogMeta, Scene, Track, TrackedBox};
use carp_ingest::map::{
    Lane, LaneConnector, MapModel, Point2, Polygon, Roadblock, RoadblockConnector,
};

/// Polygon around a centreline, ±`half` metres (left offsets forward, right offsets back).
pub fn strip(line: &[Point2], half: f64) -> Polygon {
    let n = line.len();
    let normal = |i: usize| {
        let (a, b) = if i + 1 < n {
            (line[i], line[i + 1])
        } else {
            (line[i - 1], line[i])
        };
        let h = (b[1] - a[1]).atan2(b[0] - a[0]);
        [-h.sin(), h.cos()]
    };
    let mut ext: Vec<Point2> = (0..n)
        .map(|i| {
            let m = normal(i);
            [line[i][0] + half * m[0], line[i][1] + half * m[1]]
        })
        .collect();
    for i in (0..n).rev() {
        let m = normal(i);
        ext.push([line[i][0] - half * m[0], line[i][1] - half * m[1]]);
    }
    Polygon {
        exterior: ext,
        holes: vec![],
    }
}

/// Lane fid 1 (roadblock 10) along y = 0 from x = −50 to 400, 4 m wide, limit 15 m/s.
pub fn straight_map() -> MapModel {
    straight_map_with(vec![[-50.0, 0.0], [400.0, 0.0]])
}

/// [`straight_map`] with its baseline sampled every metre, as nuPlan's are (the devkit's IDM
/// agents need more than two points).
pub fn dense_straight_map() -> MapModel {
    straight_map_with((0..=450).map(|k| [-50.0 + k as f64, 0.0]).collect())
}

fn straight_map_with(centerline: Vec<Point2>) -> MapModel {
    let polygon = strip(&[[-50.0, 0.0], [400.0, 0.0]], 2.0);
    let mut m = MapModel {
        lanes: vec![Lane {
            fid: 1,
            roadblock_fid: 10,
            centerline,
            polygon: polygon.clone(),
            speed_limit_mps: Some(15.0),
            ..Default::default()
        }],
        roadblocks: vec![Roadblock {
            fid: 10,
            polygon,
            lane_fids: vec![1],
            ..Default::default()
        }],
        ..Default::default()
    };
    m.rebuild_lookups();
    m
}

/// Radius of the left turn in [`turn_map`].
pub const TURN_R: f64 = 30.0;

/// Lane 1 (roadblock 10) east along y = 0 from x = −100 to 0; connector 2 (roadblock
/// connector 20) a left quarter circle of radius 30 centred (0, 30); lane 3 (roadblock 30)
/// north along x = 30 from y = 30 to 330. All 4 m wide, limits 15 m/s.
pub fn turn_map() -> MapModel {
    let l1 = vec![[-100.0, 0.0], [0.0, 0.0]];
    let arc: Vec<Point2> = (0..=30)
        .map(|k| {
            let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::FRAC_PI_2 * k as f64 / 30.0;
            [TURN_R * a.cos(), TURN_R + TURN_R * a.sin()]
        })
        .collect();
    // Densely sampled as real baselines are (the devkit's IDM path drops the last point).
    let l3: Vec<Point2> = (0..=300).map(|k| [TURN_R, TURN_R + k as f64]).collect();
    let mut m = MapModel {
        lanes: vec![
            Lane {
                fid: 1,
                roadblock_fid: 10,
                polygon: strip(&l1, 2.0),
                centerline: l1.clone(),
                speed_limit_mps: Some(15.0),
                outgoing: vec![2],
                ..Default::default()
            },
            Lane {
                fid: 3,
                roadblock_fid: 30,
                polygon: strip(&l3, 2.0),
                centerline: l3.clone(),
                speed_limit_mps: Some(15.0),
                incoming: vec![2],
                ..Default::default()
            },
        ],
        connectors: vec![LaneConnector {
            fid: 2,
            roadblock_connector_fid: 20,
            exit_lane_fid: 1,
            entry_lane_fid: 3,
            polygon: strip(&arc, 2.0),
            centerline: arc,
            ..Default::default()
        }],
        roadblocks: vec![
            Roadblock {
                fid: 10,
                polygon: strip(&l1, 2.0),
                lane_fids: vec![1],
                outgoing: vec![20],
                ..Default::default()
            },
            Roadblock {
                fid: 30,
                polygon: strip(&l3, 2.0),
                lane_fids: vec![3],
                incoming: vec![20],
                ..Default::default()
            },
        ],
        roadblock_connectors: vec![RoadblockConnector {
            fid: 20,
            from_roadblock_fid: 10,
            to_roadblock_fid: 30,
            connector_fids: vec![2],
            ..Default::default()
        }],
        ..Default::default()
    };
    m.rebuild_lookups();
    m
}

/// Expert pose on the turn map's route at arc length `s` from (−100, 0): (x, y, heading, yaw rate factor).
pub fn turn_route_pose(s: f64) -> (f64, f64, f64, f64) {
    let quarter = std::f64::consts::FRAC_PI_2 * TURN_R;
    if s <= 100.0 {
        (-100.0 + s, 0.0, 0.0, 0.0)
    } else if s <= 100.0 + quarter {
        let a = (s - 100.0) / TURN_R;
        (TURN_R * a.sin(), TURN_R - TURN_R * a.cos(), a, 1.0 / TURN_R)
    } else {
        (
            TURN_R,
            TURN_R + (s - 100.0 - quarter),
            std::f64::consts::FRAC_PI_2,
            0.0,
        )
    }
}

/// A 20 Hz log of `n` frames with ego states from `ego(t)` and boxes from `boxes(frame, t)`
/// (track index, category, x, y, yaw, speed along yaw, length, width); one scene with `route`.
pub fn make_log(
    n: usize,
    ego: impl Fn(f64) -> EgoState,
    tracks: &[(Category, f64, f64)],
    boxes: impl Fn(usize, f64) -> Vec<(u32, f64, f64, f64, f64)>,
    route: Vec<i64>,
) -> LogData {
    let frames: Vec<Frame> = (0..n)
        .map(|i| Frame {
            token: Token(vec![0, 0, (i >> 8) as u8, i as u8]),
            timestamp_us: 1_000_000_000 + 50_000 * i as i64,
            scene: 0,
            ego: ego(i as f64 * 0.05),
        })
        .collect();
    let mut bx = Vec::new();
    for i in 0..n {
        for (track, x, y, yaw, v) in boxes(i, i as f64 * 0.05) {
            let (_, len, wid) = tracks[track as usize];
            bx.push(TrackedBox {
                frame: i as u32,
                track,
                x,
                y,
                yaw,
                vx: v * yaw.cos(),
                vy: v * yaw.sin(),
                width: wid,
                length: len,
                height: 1.5,
                row: bx.len() as u32,
            });
        }
    }
    let mut log = LogData {
        meta: LogMeta {
            log_name: "handmade".into(),
            ..Default::default()
        },
        scenes: vec![Scene {
            token: Token(vec![9]),
            name: "s0".into(),
            goal: None,
            roadblock_ids: route,
        }],
        frames,
        tracks: tracks
            .iter()
            .enumerate()
            .map(|(i, (c, l, w))| Track {
                token: Token(vec![i as u8]),
                category: *c,
                width: *w,
                length: *l,
                height: 1.5,
            })
            .collect(),
        boxes: bx,
        ..Default::default()
    };
    log.rebuild_ranges();
    log
}

/// Ego state driving straight east at speed `v` from x0.
pub fn straight_ego(x0: f64, v: f64) -> impl Fn(f64) -> EgoState {
    move |t| EgoState {
        x: x0 + v * t,
        y: 0.0,
        heading: 0.0,
        vx: v,
        ..Default::default()
    }
}

/// Two eastbound lanes in roadblock 10 along x ∈ [−50, 400]: lane 1 (left, centre y = 4) and
/// lane 2 (right, centre y = 0), each 4 m wide, limit 15 m/s.
pub fn two_lane_map() -> MapModel {
    let lane = |fid: i64, idx: i32, y: f64| {
        let centerline = vec![[-50.0, y], [400.0, y]];
        Lane {
            fid,
            roadblock_fid: 10,
            lane_index: idx,
            polygon: strip(&centerline, 2.0),
            centerline,
            speed_limit_mps: Some(15.0),
            left_neighbor: (fid == 2).then_some(1),
            right_neighbor: (fid == 1).then_some(2),
            ..Default::default()
        }
    };
    let mut m = MapModel {
        lanes: vec![lane(1, 0, 4.0), lane(2, 1, 0.0)],
        roadblocks: vec![Roadblock {
            fid: 10,
            polygon: strip(&[[-50.0, 2.0], [400.0, 2.0]], 4.0),
            lane_fids: vec![1, 2],
            ..Default::default()
        }],
        ..Default::default()
    };
    m.rebuild_lookups();
    m
}
