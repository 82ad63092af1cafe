//! CLS aggregation (devkit `WeightedAverageMetricAggregator`, nuplan-format §5.1):
//! per scenario, (∏ multipliers) × weighted mean of the weighted metrics; per type the mean;
//! overall the mean over scenarios.

use std::collections::BTreeMap;

/// Weight of `ego_progress_along_expert_route`.
pub const W_PROGRESS: f64 = 5.0;
/// Weight of `time_to_collision_within_bound`.
pub const W_TTC: f64 = 5.0;
/// Weight of `speed_limit_compliance`.
pub const W_SPEED: f64 = 4.0;
/// Weight of `ego_is_comfortable`.
pub const W_COMFORT: f64 = 2.0;

/// The eight per-scenario metric scores.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricScores {
    /// Multiplier ∈ {0, 0.5, 1}.
    pub no_ego_at_fault_collisions: f64,
    /// Multiplier ∈ {0, 1}.
    pub drivable_area_compliance: f64,
    /// Multiplier ∈ {0, 1}.
    pub ego_is_making_progress: f64,
    /// Multiplier ∈ {0, 0.5, 1}.
    pub driving_direction_compliance: f64,
    /// Weighted (5), in [0, 1].
    pub ego_progress_along_expert_route: f64,
    /// Weighted (5), ∈ {0, 1}.
    pub time_to_collision_within_bound: f64,
    /// Weighted (4), in [0, 1].
    pub speed_limit_compliance: f64,
    /// Weighted (2), ∈ {0, 1}.
    pub ego_is_comfortable: f64,
}

impl MetricScores {
    /// Product of the four multiplier metrics.
    pub fn multiplier(&self) -> f64 {
        self.no_ego_at_fault_collisions
            * self.drivable_area_compliance
            * self.ego_is_making_progress
            * self.driving_direction_compliance
    }

    /// Weighted mean of the four weighted metrics.
    pub fn weighted_mean(&self) -> f64 {
        let sum = W_PROGRESS * self.ego_progress_along_expert_route
            + W_TTC * self.time_to_collision_within_bound
            + W_SPEED * self.speed_limit_compliance
            + W_COMFORT * self.ego_is_comfortable;
        sum / (W_PROGRESS + W_TTC + W_SPEED + W_COMFORT)
    }

    /// The scenario score.
    pub fn cls(&self) -> f64 {
        self.multiplier() * self.weighted_mean()
    }
}

/// Aggregate over many scenarios.
#[derive(Debug, Clone, PartialEq)]
pub struct ClsSummary {
    /// (scenario type, mean score, scenario count), sorted by type.
    pub per_type: Vec<(String, f64, usize)>,
    /// Mean over all scenarios (type means weighted by count); 0 for no scenarios.
    pub final_score: f64,
}

/// Aggregates `(scenario type, scenario score)` pairs.
pub fn summarize<'a>(scores: impl IntoIterator<Item = (&'a str, f64)>) -> ClsSummary {
    let mut by: BTreeMap<&str, (f64, usize)> = BTreeMap::new();
    let (mut sum, mut n) = (0.0, 0usize);
    for (t, s) in scores {
        let e = by.entry(t).or_insert((0.0, 0));
        e.0 += s;
        e.1 += 1;
        sum += s;
        n += 1;
    }
    ClsSummary {
        per_type: by
            .into_iter()
            .map(|(t, (s, c))| (t.to_string(), s / c as f64, c))
            .collect(),
        final_score: if n == 0 { 0.0 } else { sum / n as f64 },
    }
}
