//! `speed_limit_compliance`: max(0, 1 − Σ overspeed·dt / (2.23 m/s × duration))
//! (nuplan-format §5.2, devkit `_compute_violation_metric_score`).

use super::{EgoMapStatus, MetricInput, mean_dt};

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

/// Runs the metric with the speed limit of the centre's lane at each step.
pub fn speed_limit_compliance(
    input: &MetricInput<'_>,
    status: &[EgoMapStatus],
) -> SpeedLimitReport {
    let overspeed: Vec<f64> = input
        .ego
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let limit = status
                .get(i)
                .and_then(|st| st.center_lane)
                .and_then(|l| input.map.speed_limit(l));
            limit.map_or(0.0, |lim| (s.center_speed(&input.params) - lim).max(0.0))
        })
        .collect();
    let duration = match (input.ego.first(), input.ego.last()) {
        (Some(a), Some(b)) => b.t - a.t,
        _ => 0.0,
    };
    let score = overspeed_score(&overspeed, mean_dt(input.ego), duration);
    SpeedLimitReport { overspeed, score }
}
