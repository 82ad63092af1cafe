//! `driving_direction_compliance`: the largest movement of the ego centre against its
//! lane/connector baseline within any 1 s window (nuplan-format §5.2).

use super::{EgoMapStatus, MetricInput};
use crate::eval::geometry::project_onto_polyline;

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

/// Per-step progress of the centre along the baseline of its lane at that step (0 off-lane).
pub fn baseline_progress(input: &MetricInput<'_>, status: &[EgoMapStatus]) -> Vec<f64> {
    let step = |i: usize| -> f64 {
        let Some(lane) = status.get(i).and_then(|s| s.center_lane) else {
            return 0.0;
        };
        let line = input.map.baseline(lane);
        let a = project_onto_polyline(line, input.ego[i - 1].center(&input.params));
        let b = project_onto_polyline(line, input.ego[i].center(&input.params));
        match (a, b) {
            (Some(a), Some(b)) => b.s - a.s,
            _ => 0.0,
        }
    };
    let out: Vec<f64> = (0..input.ego.len())
        .map(|i| if i == 0 { 0.0 } else { step(i) })
        .collect();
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

/// Runs the metric; `dt` is the step length.
pub fn driving_direction_compliance(
    input: &MetricInput<'_>,
    status: &[EgoMapStatus],
    dt: f64,
) -> DrivingDirectionReport {
    let prog = baseline_progress(input, status);
    let w = ((TIME_HORIZON / dt.max(1e-6)).round() as usize).max(1);
    let mut worst: f64 = 0.0;
    // A window of w steps covers the movements prog[j+1..=j+w].
    let n = prog.len();
    if n > 1 {
        for start in 1..n {
            let end = (start + w).min(n);
            let sum: f64 = prog[start..end].iter().sum();
            worst = worst.min(sum);
            if end == n {
                break;
            }
        }
    }
    let max_backward = -worst;
    DrivingDirectionReport {
        max_backward,
        score: direction_score(max_backward),
    }
}
