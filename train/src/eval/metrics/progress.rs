//! `ego_progress_along_expert_route` and `ego_is_making_progress` (nuplan-format §5.2).
//!
//! The expert route is the sequence of lanes/connectors under the expert's centre (consecutive
//! elements of one roadblock collapse to the last one, so a lane change does not double back);
//! their baselines are joined into one route polyline. A run's progress is the arc length
//! between its first and last centre positions that lie on a route element.

use super::MetricInput;
use crate::eval::geometry::project_onto_polyline;
use crate::eval::map_query::LaneRef;
use crate::eval::vehicle::VehicleState;
use carp_ingest::map::Point2;

/// τ: progress below this counts as this much (and below −τ scores 0), metres.
pub const SCORE_PROGRESS_THRESHOLD: f64 = 2.0;
/// Progress ratio at or above which ego "is making progress".
pub const MIN_PROGRESS_RATIO: f64 = 0.2;

/// Result of the two progress metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct ProgressReport {
    /// Route elements in order.
    pub route: Vec<LaneRef>,
    /// Ego progress along the route, metres.
    pub ego_progress: f64,
    /// Expert progress along the route, metres.
    pub expert_progress: f64,
    /// `ego_progress_along_expert_route` ratio in [0, 1].
    pub ratio: f64,
    /// `ego_is_making_progress` ∈ {0, 1}.
    pub making_progress: f64,
}

/// The devkit ratio: min(1, max(ego, τ)/max(expert, τ)); 0 when ego < −τ.
pub fn progress_ratio(ego: f64, expert: f64) -> f64 {
    if ego < -SCORE_PROGRESS_THRESHOLD {
        return 0.0;
    }
    (ego.max(SCORE_PROGRESS_THRESHOLD) / expert.max(SCORE_PROGRESS_THRESHOLD)).min(1.0)
}

/// The expert route elements.
pub fn expert_route(input: &MetricInput<'_>) -> Vec<LaneRef> {
    let mut route: Vec<LaneRef> = Vec::new();
    for s in input.expert {
        let Some(r) = input.map.best_lane_at(s.center(&input.params), s.heading) else {
            continue;
        };
        if route.last() == Some(&r) {
            continue;
        }
        if route.contains(&r) {
            continue;
        }
        if let Some(last) = route.last().copied()
            && input.map.parent(last) == input.map.parent(r)
        {
            route.pop();
        }
        route.push(r);
    }
    route
}

fn run_progress(
    input: &MetricInput<'_>,
    run: &[VehicleState],
    route: &[LaneRef],
    line: &[Point2],
) -> f64 {
    let mut first = None;
    let mut last = None;
    for s in run {
        let c = s.center(&input.params);
        let on_route = input.map.lanes_at(c).iter().any(|l| route.contains(l));
        if !on_route {
            continue;
        }
        if let Some(p) = project_onto_polyline(line, c) {
            if first.is_none() {
                first = Some(p.s);
            }
            last = Some(p.s);
        }
    }
    match (first, last) {
        (Some(a), Some(b)) => b - a,
        _ => 0.0,
    }
}

/// Runs both progress metrics.
pub fn progress_metrics(input: &MetricInput<'_>) -> ProgressReport {
    let route = expert_route(input);
    let mut line: Vec<Point2> = Vec::new();
    for r in &route {
        for p in input.map.baseline(*r) {
            if line.last() != Some(p) {
                line.push(*p);
            }
        }
    }
    let (ego_progress, expert_progress, ratio) = if route.is_empty() || line.len() < 2 {
        (0.0, 0.0, 1.0)
    } else {
        let e = run_progress(input, input.ego, &route, &line);
        let x = run_progress(input, input.expert, &route, &line);
        (e, x, progress_ratio(e, x))
    };
    ProgressReport {
        route,
        ego_progress,
        expert_progress,
        ratio,
        making_progress: if ratio >= MIN_PROGRESS_RATIO {
            1.0
        } else {
            0.0
        },
    }
}
