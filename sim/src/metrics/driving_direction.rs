//! `driving_direction_compliance`: the largest movement of the ego centre against its
//! lane/connector baseline within any 1 s window (nuplan-format §5.2).

use super::{EgoMapStatus, MetricInput};
use crate::geometry::project_onto_polyline;

/// Below this backward movement the score is 1, metres.
pub const COMPLIANCE_THRESHOLD: f64 = 2.0;
/// Below this (and at or above the compliance threshold) the score is 0.5, metres.
pub const VIOLATION_THRESHOLD: f64 = 6.0;
/// Window length, seconds.
pub const TIME_HORIZON: f64 = 1.0;

/// Result: the worst backward movement and the score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrivingDirectionReport {
    /// Largest backward movement within a window, metres (≥ 0).
    pub max_backward: f64,
    /// 1, 0.5 or 0.
    pub score: f64,
}

/// Devkit `_extract_metric` per-step progress: along the baseline of the first driven-route
/// object while it stays the same object; 0 on entering a new one, off the route, and (devkit
/// quirk: a falsy distance) when the distance to the baseline start is exactly 0.
pub fn baseline_progress(input: &MetricInput<'_>, _status: &[EgoMapStatus]) -> Vec<f64> {
    let centres: Vec<_> = input.ego.iter().map(|s| s.center(&input.params)).collect();
    let route = super::progress::get_route(input.map, &centres);
    let mut out = Vec::with_capacity(centres.len());
    let mut prev_obj = route.first().and_then(|r| r.first().copied());
    let mut prev_d: Option<f64> = None;
    for (c, objs) in centres.iter().zip(&route) {
        let Some(first) = objs.first().copied() else {
            out.push(0.0);
            continue;
        };
        if prev_obj == Some(first) {
            let d = project_onto_polyline(input.map.baseline(first), *c).map_or(0.0, |p| p.s);
            out.push(match prev_d {
                Some(p) if d != 0.0 => d - p,
                _ => 0.0,
            });
            prev_d = Some(d);
        } else {
            prev_d = None;
            out.push(0.0);
            prev_obj = Some(first);
        }
    }
    out
}

/// Score from the worst backward movement.
pub fn direction_score(max_backward: f64) -> f64 {
    if max_backward < COMPLIANCE_THRESHOLD {
        1.0
    } else if max_backward < VIOLATION_THRESHOLD {
        0.5
    } else {
        0.0
    }
}

/// Runs the metric; `dt` is the step length. Devkit: the movement over the last
/// `int(1 s / dt)` steps plus the current one, `|min|` over all steps.
pub fn driving_direction_compliance(
    input: &MetricInput<'_>,
    status: &[EgoMapStatus],
    dt: f64,
) -> DrivingDirectionReport {
    let prog = baseline_progress(input, status);
    let w = (TIME_HORIZON / dt.max(1e-6) + 1e-9) as usize;
    let worst = (0..prog.len())
        .map(|i| prog[i.saturating_sub(w)..=i].iter().sum::<f64>())
        .fold(f64::INFINITY, f64::min);
    let max_backward = if worst.is_finite() { worst.abs() } else { 0.0 };
    DrivingDirectionReport {
        max_backward,
        score: direction_score(max_backward),
    }
}
