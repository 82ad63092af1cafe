//! `time_to_collision_within_bound` as the devkit computes it
//! (`time_to_collision_within_bound.py`, devkit commit e9241677): per step, the tracks not yet
//! collided with that are ahead of the rear axle (bearing < 30°), or — when ego is not in
//! common/connected lanes or its rear axle is in an intersection — not behind it (≤ 150°);
//! of those, the ones whose box swept over 3 s overlaps ego's swept box are projected with
//! ego at constant velocity in 0.1 s steps (0.1 … 2.9 s); the first overlap is the TTC.
//! At-fault collision steps get TTC 0; fails when any TTC ≤ 0.95 s.

use std::collections::BTreeSet;

use carp_ingest::log::Category;

use super::{EgoMapStatus, MetricInput};
use crate::geometry::OrientedBox;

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
/// Tracks beyond this bearing are "behind", degrees.
pub const BEHIND_ANGLE_DEG: f64 = 150.0;

/// Result: TTC per step and the score.
#[derive(Debug, Clone, PartialEq)]
pub struct TtcReport {
    /// TTC per step, seconds (`f64::INFINITY` when none).
    pub ttc: Vec<f64>,
    /// 1 or 0.
    pub score: f64,
}

/// Devkit `get_agent_relative_angle`: arccos of the unit heading · unit offset (NaN for a
/// track at the reference point or a rounding overshoot, which is then neither ahead nor behind).
fn relative_angle(x: f64, y: f64, heading: f64, px: f64, py: f64) -> f64 {
    let (dx, dy) = (px - x, py - y);
    let n = dx.hypot(dy);
    (heading.cos() * (dx / n) + heading.sin() * (dy / n)).acos()
}

fn swept(bx: &OrientedBox, dx: f64, dy: f64) -> OrientedBox {
    let k = TIME_HORIZON / TIME_STEP;
    OrientedBox {
        x: bx.x + k / 2.0 * dx,
        y: bx.y + k / 2.0 * dy,
        heading: bx.heading,
        length: bx.length + (dx * k).hypot(dy * k),
        width: bx.width,
    }
}

/// TTC at step `i` over the tracks not in `collided` (`None`: infinite).
fn ttc_at_step(
    input: &MetricInput<'_>,
    status: &[EgoMapStatus],
    collided: &BTreeSet<u32>,
    i: usize,
) -> Option<f64> {
    let ego = &input.ego[i];
    // Devkit `DynamicCarState.speed`: the rear-axle speed.
    let speed = ego.v.abs();
    let wide = status
        .get(i)
        .is_some_and(|s| s.multiple_lanes_or_off_lane || s.in_intersection);
    let agents = input.agents.get(i).map_or(&[][..], |a| a);
    let tracks: Vec<_> = agents
        .iter()
        .filter(|a| {
            if collided.contains(&a.track) {
                return false;
            }
            // NaN angle: neither ahead nor behind (devkit numpy comparisons are False).
            let ang = relative_angle(ego.x, ego.y, ego.heading, a.bx.x, a.bx.y);
            ang < AHEAD_ANGLE_DEG.to_radians()
                || (wide
                    && ang.partial_cmp(&BEHIND_ANGLE_DEG.to_radians())
                        != Some(std::cmp::Ordering::Greater))
        })
        .collect();
    if tracks.is_empty() || speed <= STOPPED_SPEED {
        return None;
    }
    let fp = ego.footprint(&input.params);
    let (edx, edy) = (
        fp.heading.cos() * speed * TIME_STEP,
        fp.heading.sin() * speed * TIME_STEP,
    );
    let ego_swept = swept(&fp, edx, edy);
    // Devkit: static objects (not `Agent`) move at 0.
    let moving = |c: Category| {
        matches!(
            c,
            Category::Vehicle | Category::Pedestrian | Category::Bicycle
        )
    };
    let mut rel: Vec<(OrientedBox, f64, f64)> = tracks
        .iter()
        .map(|a| {
            let v = if moving(a.category) { a.speed } else { 0.0 };
            (
                a.bx,
                a.bx.heading.cos() * v * TIME_STEP,
                a.bx.heading.sin() * v * TIME_STEP,
            )
        })
        .filter(|(b, dx, dy)| ego_swept.intersects(&swept(b, *dx, *dy)))
        .collect();
    if rel.is_empty() {
        return None;
    }
    let mut e = fp;
    // np.arange(0.1, 3.0, 0.1): 29 steps; positions accumulate step by step.
    let n = ((TIME_HORIZON - TIME_STEP) / TIME_STEP).ceil() as usize;
    for k in 0..n {
        let t = TIME_STEP + k as f64 * TIME_STEP;
        e.x += edx;
        e.y += edy;
        for (b, dx, dy) in rel.iter_mut() {
            b.x += *dx;
            b.y += *dy;
            if e.intersects(b) {
                return Some(t);
            }
        }
    }
    None
}

/// Runs the metric. `at_fault_steps` (from the collision metric) get TTC 0; tracks collided
/// with (at fault or not, from `collisions` as (step, track)) are dropped from that step on.
pub fn time_to_collision_within_bound(
    input: &MetricInput<'_>,
    status: &[EgoMapStatus],
    at_fault_steps: &[usize],
    collisions: &[(usize, u32)],
) -> TtcReport {
    let mut collided = BTreeSet::new();
    let ttc: Vec<f64> = (0..input.ego.len())
        .map(|i| {
            collided.extend(collisions.iter().filter(|(s, _)| *s == i).map(|(_, t)| *t));
            if at_fault_steps.binary_search(&i).is_ok() {
                0.0
            } else {
                ttc_at_step(input, status, &collided, i).unwrap_or(f64::INFINITY)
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
