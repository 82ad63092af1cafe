//! `drivable_area_compliance`: fails when, at any step, an ego corner lies off every lane,
//! connector and drivable-area polygon by at least 0.3 m (nuplan-format §5.2).

use super::MetricInput;

/// Violation distance at or above which the run fails, metres.
pub const MAX_VIOLATION_THRESHOLD: f64 = 0.3;

/// Result: the largest corner distance seen and the score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrivableAreaReport {
    /// Largest distance of an off-road corner to the drivable area over the run (0 if none).
    pub max_violation: f64,
    /// First step whose violation reached the threshold.
    pub first_failure: Option<usize>,
    /// 1 or 0.
    pub score: f64,
}

/// Runs the metric. A corner on a lane/connector or drivable polygon has distance 0; otherwise
/// its distance is that to the nearest lane, connector or drivable polygon (the devkit's
/// "ego-centre lanes or nearest drivable polygon" minimum; lanes lie inside the drivable area).
pub fn drivable_area_compliance(input: &MetricInput<'_>) -> DrivableAreaReport {
    let mut max_violation: f64 = 0.0;
    let mut first_failure = None;
    for (i, s) in input.ego.iter().enumerate() {
        for c in s.footprint(&input.params).corners() {
            if input.map.on_drivable(c) {
                continue;
            }
            let d = input.map.distance_to_drivable(c);
            max_violation = max_violation.max(d);
            if d >= MAX_VIOLATION_THRESHOLD && first_failure.is_none() {
                first_failure = Some(i);
            }
        }
    }
    DrivableAreaReport {
        max_violation,
        first_failure,
        score: if first_failure.is_some() { 0.0 } else { 1.0 },
    }
}
