//! Baseline planners: expert log replay, constant velocity and a route-following IDM.

use carp_ingest::map::{Point2, TrafficLightStatus};

use crate::geometry::{point_at_arc_length, project_onto_polyline};
use crate::map_query::LaneRef;
use crate::sim::PlannerInput;
use crate::trajectory::{Trajectory, TrajectoryPoint};

/// Planning horizon of the baselines, s.
pub const HORIZON_S: f64 = 8.0;
/// Output step of the synthetic baselines, s.
pub const STEP_S: f64 = 0.1;

/// Poses of the expert's plan (the devkit `log_future_planner.yaml`: `num_poses`).
pub const EXPERT_POSES: usize = 16;
/// Database rows between two expert poses: the devkit's `sample_indices_with_time_horizon`
/// for 16 samples over 8 s at its nominal 0.05 s row interval (`int(8 / 0.05) + 1` intervals
/// `// 16` = 10 rows, i.e. every 0.5 s at 20 Hz).
pub const EXPERT_ROW_STEP: usize = 10;

/// Expert replay as the devkit's `LogFuturePlanner`: the log's ego state at this iteration's
/// frame followed by the log's states every 10th lidar_pc row after it (16 of them, 8 s at
/// 20 Hz), at their log timestamps. Near the log's end it keeps the rows that exist (the
/// devkit would then fall back to its previous trajectory, which the scenario choice avoids).
/// The tracker reads only the poses, interpolated linearly in time (the devkit's
/// `InterpolatedTrajectory`); the speeds are the log's.
pub fn log_replay(input: &PlannerInput<'_>) -> Trajectory {
    let log = input.log;
    let t0 = log.frames[input.frame].timestamp_us;
    let pts = (0..=EXPERT_POSES)
        .map_while(|k| log.frames.get(input.frame + k * EXPERT_ROW_STEP))
        .map(|f| TrajectoryPoint {
            t: input.time_s + (f.timestamp_us - t0) as f64 * 1e-6,
            x: f.ego.x,
            y: f.ego.y,
            heading: f.ego.heading,
            v: f.ego.vx,
        })
        .collect();
    Trajectory::new(pts)
}

/// Constant velocity: straight ahead along the current heading at the current speed.
pub fn constant_velocity(input: &PlannerInput<'_>) -> Trajectory {
    let e = input.ego;
    let n = (HORIZON_S / STEP_S).round() as usize;
    let pts = (0..=n)
        .map(|k| {
            let t = k as f64 * STEP_S;
            TrajectoryPoint {
                t: input.time_s + t,
                x: e.x + e.v * t * e.heading.cos(),
                y: e.y + e.v * t * e.heading.sin(),
                heading: e.heading,
                v: e.v,
            }
        })
        .collect();
    Trajectory::new(pts)
}

/// IDM parameters (devkit `IDMPlanner` defaults, target speed capped by the lane limit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdmConfig {
    /// Desired speed when the lane has no limit, m/s.
    pub target_speed: f64,
    /// Minimum gap to the leader, m.
    pub min_gap: f64,
    /// Desired time headway, s.
    pub headway: f64,
    /// Maximum acceleration, m/s².
    pub accel_max: f64,
    /// Comfortable deceleration, m/s².
    pub decel_max: f64,
    /// Path length to build ahead, m.
    pub path_length: f64,
    /// Extra lateral margin of the lane corridor, m.
    pub corridor_margin: f64,
}

impl Default for IdmConfig {
    fn default() -> Self {
        IdmConfig {
            target_speed: 10.0,
            min_gap: 1.0,
            headway: 1.5,
            accel_max: 1.0,
            decel_max: 3.0,
            path_length: 120.0,
            corridor_margin: 0.2,
        }
    }
}

/// A centreline path along the route with the elements it passes.
#[derive(Debug, Clone, PartialEq)]
pub struct RoutePath {
    /// Joined baselines.
    pub line: Vec<Point2>,
    /// (element, arc length where it starts on `line`).
    pub elements: Vec<(LaneRef, f64)>,
}

/// Builds the path ahead of the ego rear axle: the lane/connector under it (preferring route
/// roadblocks), then successors whose parent is on the route (else the first by fid).
pub fn route_path(input: &PlannerInput<'_>, length: f64) -> Option<RoutePath> {
    let map = input.map;
    let on_route = |r: LaneRef| {
        map.parent(r)
            .is_some_and(|p| input.route_roadblocks.contains(&p))
    };
    let here = [input.ego.x, input.ego.y];
    let candidates = map.lanes_at(here);
    let start = candidates
        .iter()
        .copied()
        .filter(|r| on_route(*r))
        .min_by(|a, b| heading_cost(input, *a).total_cmp(&heading_cost(input, *b)))
        .or_else(|| map.best_lane_at(here, input.ego.heading))?;
    let mut line: Vec<Point2> = Vec::new();
    let mut elements = Vec::new();
    let mut cur = start;
    let mut total = 0.0;
    let mut visited = Vec::new();
    loop {
        visited.push(cur);
        let base = map.baseline(cur);
        elements.push((cur, total));
        for p in base {
            if let Some(last) = line.last() {
                if last == p {
                    continue;
                }
                total += crate::geometry::dist(*last, *p);
            }
            line.push(*p);
        }
        if total > length {
            break;
        }
        let succ = map.successors(cur);
        let next = succ
            .iter()
            .copied()
            .find(|s| on_route(*s) || map.successors(*s).iter().any(|t| on_route(*t)))
            .or_else(|| succ.first().copied());
        match next {
            Some(n) if !visited.contains(&n) => cur = n,
            _ => break,
        }
    }
    (line.len() >= 2).then_some(RoutePath { line, elements })
}

fn heading_cost(input: &PlannerInput<'_>, r: LaneRef) -> f64 {
    project_onto_polyline(input.map.baseline(r), [input.ego.x, input.ego.y])
        .map_or(f64::INFINITY, |p| {
            crate::geometry::wrap_angle(p.heading - input.ego.heading).abs() + 0.01 * p.distance
        })
}

/// IDM acceleration for speed `v`, desired speed `v0`, and an optional leader (gap, speed).
pub fn idm_accel(cfg: &IdmConfig, v: f64, v0: f64, leader: Option<(f64, f64)>) -> f64 {
    let free = 1.0 - (v / v0.max(0.1)).powi(4);
    let interaction = leader.map_or(0.0, |(gap, lv)| {
        let s_star = cfg.min_gap
            + (v * cfg.headway + v * (v - lv) / (2.0 * (cfg.accel_max * cfg.decel_max).sqrt()))
                .max(0.0);
        (s_star / gap.max(0.1)).powi(2)
    });
    cfg.accel_max * (free - interaction)
}

/// Route-following IDM: the leader is the nearest agent ahead inside the corridor, and a red
/// light on a connector of the path acts as a stopped leader at the connector's start.
pub fn idm(input: &PlannerInput<'_>, cfg: &IdmConfig) -> Trajectory {
    let Some(path) = route_path(input, cfg.path_length) else {
        return constant_velocity(input);
    };
    let p = input.params;
    let Some(ego_proj) = project_onto_polyline(&path.line, [input.ego.x, input.ego.y]) else {
        return constant_velocity(input);
    };
    let s0 = ego_proj.s;
    let front = s0 + p.front_length;
    // Leader candidates: (gap from ego front to the obstacle's rear, speed along the path).
    let mut leader: Option<(f64, f64)> = None;
    let mut consider = |gap: f64, speed: f64| {
        if gap > -0.5 && leader.is_none_or(|(g, _)| gap < g) {
            leader = Some((gap.max(0.0), speed));
        }
    };
    for a in input.agents {
        let Some(pr) = project_onto_polyline(&path.line, [a.bx.x, a.bx.y]) else {
            continue;
        };
        let half = 0.5 * (p.width + a.bx.width) + cfg.corridor_margin;
        if pr.distance > half || pr.s <= s0 {
            continue;
        }
        let along = a.speed * (a.bx.heading - pr.heading).cos();
        consider(pr.s - 0.5 * a.bx.length - front, along.max(0.0));
    }
    for (r, s_start) in &path.elements {
        if let LaneRef::Connector(fid) = r {
            let red = input
                .lights
                .iter()
                .any(|l| l.connector_fid == *fid && l.status == TrafficLightStatus::Red);
            if red && *s_start > front - 0.5 {
                consider(*s_start - front, 0.0);
            }
        }
    }
    let v0 = input
        .map
        .best_lane_at([input.ego.x, input.ego.y], input.ego.heading)
        .and_then(|r| input.map.speed_limit(r))
        .unwrap_or(cfg.target_speed);
    let n = (HORIZON_S / STEP_S).round() as usize;
    let (mut s, mut v) = (s0, input.ego.v.max(0.0));
    let mut pts = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = k as f64 * STEP_S;
        let (xy, h) = point_at_arc_length(&path.line, s)
            .unwrap_or(([input.ego.x, input.ego.y], input.ego.heading));
        pts.push(TrajectoryPoint {
            t: input.time_s + t,
            x: xy[0],
            y: xy[1],
            heading: h,
            v,
        });
        let lead_now = leader.map(|(g, lv)| (g + lv * t - (s - s0), lv));
        let a = idm_accel(cfg, v, v0, lead_now).max(-2.0 * cfg.decel_max);
        let v_next = (v + a * STEP_S).max(0.0);
        s += 0.5 * (v + v_next) * STEP_S;
        v = v_next;
    }
    Trajectory::new(pts)
}
