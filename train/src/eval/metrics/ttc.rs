//! `time_to_collision_within_bound`: constant-velocity projection of ego and the relevant
//! tracks in 0.1 s steps; fails when any step's TTC is ≤ 0.95 s (nuplan-format §5.2).

use super::{EgoMapStatus, MetricInput};
use crate::eval::geometry::wrap_angle;

/// Projection step, s.
pub const TIME_STEP: f64 = 0.1;
/// Projection horizon, s (steps run 0.1 … 2.9 s).
pub const TIME_HORIZON: f64 = 3.0;
/// TTC must stay above this, s.
pub const LEAST_MIN_TTC: f64 = 0.95;
/// Ego speed at or below which TTC is infinite, m/s.
pub const STOPPED_SPEED: f64 = 0.005;
/// Tracks within this bearing from ego's heading are "ahead", degrees.
pub const AHEAD_ANGLE_DEG: f64 = 30.0;
/// Between lanes or in an intersection, tracks within this bearing are considered, degrees.
pub const NOT_BEHIND_ANGLE_DEG: f64 = 150.0;

/// Result: TTC per step and the score.
#[derive(Debug, Clone, PartialEq)]
pub struct TtcReport {
    /// TTC per step, seconds (`f64::INFINITY` when none).
    pub ttc: Vec<f64>,
    /// 1 or 0.
    pub score: f64,
}

/// TTC at one step.
pub fn ttc_at_step(input: &MetricInput<'_>, status: &[EgoMapStatus], i: usize) -> f64 {
    let ego = &input.ego[i];
    let speed = ego.center_speed(&input.params);
    if speed <= STOPPED_SPEED {
        return f64::INFINITY;
    }
    let wide = status
        .get(i)
        .is_some_and(|s| s.multiple_lanes_or_off_lane || s.in_intersection);
    let limit = if wide {
        NOT_BEHIND_ANGLE_DEG
    } else {
        AHEAD_ANGLE_DEG
    }
    .to_radians();
    let fp = ego.footprint(&input.params);
    let agents = input.agents.get(i).map_or(&[][..], |a| a);
    let tracks: Vec<_> = agents
        .iter()
        .filter(|a| {
            let bearing = (a.bx.y - ego.y).atan2(a.bx.x - ego.x);
            wrap_angle(bearing - ego.heading).abs() < limit
        })
        .collect();
    if tracks.is_empty() {
        return f64::INFINITY;
    }
    let n = ((TIME_HORIZON / TIME_STEP).round() as usize).saturating_sub(1);
    for k in 1..=n {
        let t = k as f64 * TIME_STEP;
        let e = fp.advanced(speed * t);
        if tracks
            .iter()
            .any(|a| e.intersects(&a.bx.advanced(a.speed * t)))
        {
            return t;
        }
    }
    f64::INFINITY
}

/// Runs the metric; `at_fault_steps` (from the collision metric) get TTC 0.
pub fn time_to_collision_within_bound(
    input: &MetricInput<'_>,
    status: &[EgoMapStatus],
    at_fault_steps: &[usize],
) -> TtcReport {
    let ttc: Vec<f64> = (0..input.ego.len())
        .map(|i| {
            if at_fault_steps.binary_search(&i).is_ok() {
                0.0
            } else {
                ttc_at_step(input, status, i)
            }
        })
        .collect();
    let score = if ttc.iter().all(|t| *t > LEAST_MIN_TTC) {
        1.0
    } else {
        0.0
    };
    TtcReport { ttc, score }
}
