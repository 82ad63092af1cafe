//! `speed_limit_compliance` as the devkit computes it (`speed_limit_compliance.py`, devkit
//! commit e9241677): per step, the lanes/connectors of ego's driven route (devkit `get_route`
//! over the box centres); a lane's limit, or for connectors the largest limit of their
//! incoming and outgoing lanes (no violation when any of those limits is missing); the
//! overspeed of the *rear-axle* speed (devkit `DynamicCarState.speed`); score
//! max(0, 1 − Σ overspeed·dt / (2.23 m/s × duration)), 1 without any violation.

use super::progress::get_route;
use super::{EgoMapStatus, MetricInput, mean_dt};
use crate::map_query::LaneRef;

/// Overspeed scale, m/s.
pub const MAX_OVERSPEED_VALUE_THRESHOLD: f64 = 2.23;

/// Result: per-step overspeed and the score.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedLimitReport {
    /// Overspeed per step, m/s (0 when within the limit or no limit is known).
    pub overspeed: Vec<f64>,
    /// Score in [0, 1].
    pub score: f64,
}

/// Score from an overspeed series with mean step `dt` over `duration` seconds.
pub fn overspeed_score(overspeed: &[f64], dt: f64, duration: f64) -> f64 {
    if duration <= 0.0 {
        return 1.0;
    }
    let loss = overspeed.iter().sum::<f64>() * dt / (MAX_OVERSPEED_VALUE_THRESHOLD * duration);
    (1.0 - loss).max(0.0)
}

/// The speed limit the devkit applies on one step's route objects (`None`: not checked).
fn route_limit(input: &MetricInput<'_>, objs: &[LaneRef]) -> Option<f64> {
    let map = input.map;
    let limits: Vec<Option<f64>> = match objs.first()? {
        LaneRef::Lane(f) => vec![map.map.lane(*f).and_then(|l| l.speed_limit_mps)],
        LaneRef::Connector(_) => objs
            .iter()
            .filter_map(|o| match o {
                LaneRef::Connector(c) => map.map.connector(*c),
                LaneRef::Lane(_) => None,
            })
            .flat_map(|c| [c.entry_lane_fid, c.exit_lane_fid])
            .map(|l| map.map.lane(l).and_then(|l| l.speed_limit_mps))
            .collect(),
    };
    // Python `all(speed_limits)`: a missing or zero limit disables the check.
    if limits.iter().all(|l| l.is_some_and(|v| v != 0.0)) {
        limits.into_iter().flatten().reduce(f64::max)
    } else {
        None
    }
}

/// Runs the metric.
pub fn speed_limit_compliance(
    input: &MetricInput<'_>,
    _status: &[EgoMapStatus],
) -> SpeedLimitReport {
    let centres: Vec<_> = input.ego.iter().map(|s| s.center(&input.params)).collect();
    let route = get_route(input.map, &centres);
    let overspeed: Vec<f64> = input
        .ego
        .iter()
        .zip(&route)
        .map(|(s, objs)| route_limit(input, objs).map_or(0.0, |lim| (s.v.abs() - lim).max(0.0)))
        .collect();
    let duration = match (input.ego.first(), input.ego.last()) {
        (Some(a), Some(b)) => b.t - a.t,
        _ => 0.0,
    };
    let score = if overspeed.iter().all(|o| *o <= 0.0) {
        1.0
    } else {
        overspeed_score(&overspeed, mean_dt(input.ego), duration)
    };
    SpeedLimitReport { overspeed, score }
}
