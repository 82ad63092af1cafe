//! Rule-augmented selector (inference): safety (no collision with predicted agents, footprint on
//! the drivable area), progress and comfort scores mixed 1 : 0.3 with the mode selector's
//! probabilities; an emergency stop (zero-speed trajectory) when no candidate is safe.

use carp_cache::Batch;

use crate::geometry::Pose;
use crate::rewards::{DrivableFn, agent_boxes, ego_box, ego_size};

/// Weights of the selector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuleWeights {
    /// Weight of the rule score (paper: 1).
    pub rule: f32,
    /// Weight of the mode score (paper: 0.3).
    pub mode: f32,
    /// Acceleration bound of the comfort score, m/s^2.
    pub max_accel: f32,
}

impl Default for RuleWeights {
    fn default() -> Self {
        Self {
            rule: 1.0,
            mode: 0.3,
            max_accel: 4.0,
        }
    }
}

/// The selector's decision for one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Chosen candidate, `None` on an emergency stop.
    pub index: Option<usize>,
    /// [T', 3] trajectory to execute.
    pub trajectory: Vec<f32>,
    /// Combined score per candidate (unsafe ones 0 rule score).
    pub scores: Vec<f32>,
    /// Safety flag per candidate.
    pub safe: Vec<bool>,
}

/// Picks a trajectory for sample `b` among `cands` ([K, T', 3], anchor frame) with mode
/// probabilities `mode_p` [K], predicted agents `pred` [B, N, T, 3]; `dims` = (N, H1, T).
#[allow(clippy::too_many_arguments)]
pub fn select(
    batch: &Batch,
    b: usize,
    cands: &[f32],
    steps: usize,
    mode_p: &[f32],
    pred: &[f32],
    dims: (usize, usize, usize),
    dt: f32,
    drivable: DrivableFn<'_>,
    w: RuleWeights,
) -> Selection {
    let k = mode_p.len();
    let (_, h1, _) = dims;
    let (el, ew) = ego_size(batch, b, h1);
    let o = (b * h1 + h1 - 1) * carp_cache::batch::D_A;
    let start = Pose::new(
        batch.ego_history[o],
        batch.ego_history[o + 1],
        batch.ego_history[o + 3].atan2(batch.ego_history[o + 2]),
    );
    let mut safe = vec![true; k];
    let mut progress = vec![0.0f32; k];
    let mut comfort = vec![1.0f32; k];
    for c in 0..k {
        let mut prev = start;
        let mut prev_v: Option<f32> = None;
        for t in 0..steps {
            let i = (c * steps + t) * 3;
            let pose = Pose::new(cands[i], cands[i + 1], cands[i + 2]);
            let bx = ego_box(pose, el, ew);
            if agent_boxes(batch, pred, b, t, dims)
                .iter()
                .any(|a| a.overlaps(&bx))
                || bx.corners().iter().any(|&(x, y)| !drivable(batch, b, x, y))
            {
                safe[c] = false;
            }
            let dist = (pose.x - prev.x).hypot(pose.y - prev.y);
            progress[c] += dist;
            let v = dist / dt;
            if let Some(pv) = prev_v
                && ((v - pv) / dt).abs() > w.max_accel
            {
                comfort[c] = 0.0;
            }
            prev_v = Some(v);
            prev = pose;
        }
    }
    let best_progress = progress.iter().copied().fold(0.0f32, f32::max).max(1e-6);
    let scores: Vec<f32> = (0..k)
        .map(|c| {
            let rule = if safe[c] {
                (5.0 * progress[c] / best_progress + 2.0 * comfort[c]) / 7.0
            } else {
                0.0
            };
            w.rule * rule + w.mode * mode_p[c]
        })
        .collect();
    let index = (0..k)
        .filter(|&c| safe[c])
        .max_by(|&a, &b2| scores[a].total_cmp(&scores[b2]).then(b2.cmp(&a)));
    let trajectory = match index {
        Some(c) => cands[c * steps * 3..(c + 1) * steps * 3].to_vec(),
        None => (0..steps)
            .flat_map(|_| [start.x, start.y, start.h])
            .collect(),
    };
    Selection {
        index,
        trajectory,
        scores,
        safe,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit;

    #[test]
    fn unsafe_candidates_lose_and_none_safe_stops() {
        let cfg = testkit::tiny_features();
        let mut batch = testkit::synthetic_batch(&cfg, 1, 4);
        let (n, h1, t) = (cfg.num_agents, cfg.history_frames, cfg.future_steps);
        // One valid agent parked at (20, 0) (4 x 2); ego history ends at (0, 0) (testkit).
        batch.agents_mask.iter_mut().for_each(|m| *m = false);
        batch.agents_mask[h1 - 1] = true;
        let mut pred = vec![0.0f32; n * t * 3];
        for s in 0..t {
            pred[s * 3] = 20.0;
        }
        // Candidate 0: 5 m per step straight into the agent (x = 20 at step 4) -> unsafe.
        // Candidate 1: 2 m per step, stays behind (front at 9 m) -> safe.
        let mut c = Vec::new();
        for s in 0..4 {
            c.extend_from_slice(&[5.0 * (s + 1) as f32, 0.0, 0.0]);
        }
        for s in 0..4 {
            c.extend_from_slice(&[2.0 * (s + 1) as f32, 0.0, 0.0]);
        }
        let sel = select(
            &batch,
            0,
            &c,
            4,
            &[0.9, 0.1],
            &pred,
            (n, h1, t),
            1.0,
            &testkit::drivable,
            RuleWeights::default(),
        );
        assert_eq!(sel.safe, vec![false, true]);
        assert_eq!(sel.index, Some(1));
        // Safe candidate: progress 8 / best 20 = 0.4, comfort 1 -> (5*0.4 + 2)/7 + 0.3*0.1.
        assert!(
            (sel.scores[1] - ((2.0 + 2.0) / 7.0 + 0.03)).abs() < 1e-5,
            "{:?}",
            sel.scores
        );
        // Both off-road (y = 9) or colliding -> emergency stop at the present pose.
        let off: Vec<f32> = c
            .iter()
            .enumerate()
            .map(|(i, v)| if i % 3 == 1 { 9.0 } else { *v })
            .collect();
        let stop = select(
            &batch,
            0,
            &off,
            4,
            &[0.5, 0.5],
            &pred,
            (n, h1, t),
            1.0,
            &testkit::drivable,
            RuleWeights::default(),
        );
        assert_eq!(stop.index, None);
        assert_eq!(stop.trajectory, vec![0.0; 12]);
    }
}
