//! Per-stage open-loop diagnostics, each with its baseline: the transition model's agent
//! displacement errors against constant-velocity agents, and the mode selector's top-k accuracy
//! and calibration against always picking the most frequent mode.

use carp_cache::Batch;
use carp_cache::batch::D_A;

/// Accumulated agent displacement errors of one predictor (model or baseline).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AgentErrors {
    /// Sum of per-agent ADE (over the agent's valid future steps).
    pub ade_sum: f64,
    /// Sum of per-agent FDE (its last valid step).
    pub fde_sum: f64,
    /// Agents scored.
    pub agents: usize,
    /// Per horizon of [`AgentErrors::at_steps`]: (sum of errors, count) at that step.
    pub at: Vec<(f64, usize)>,
    /// 0-based future step indices the `at` entries refer to.
    pub at_steps: Vec<usize>,
}

impl AgentErrors {
    /// Errors at the given 0-based future step indices (e.g. 1 s, 3 s, 8 s at 1 s steps).
    pub fn new(at_steps: &[usize]) -> Self {
        Self {
            at: vec![(0.0, 0); at_steps.len()],
            at_steps: at_steps.to_vec(),
            ..Self::default()
        }
    }

    /// Mean ADE over agents, m.
    pub fn ade(&self) -> f64 {
        self.ade_sum / self.agents.max(1) as f64
    }

    /// Mean FDE over agents, m.
    pub fn fde(&self) -> f64 {
        self.fde_sum / self.agents.max(1) as f64
    }

    /// Mean error at each horizon of `at_steps`, m (NaN where no agent was valid there).
    pub fn at_means(&self) -> Vec<f64> {
        self.at
            .iter()
            .map(|&(s, n)| if n == 0 { f64::NAN } else { s / n as f64 })
            .collect()
    }
}

/// Adds the errors of predicted agent futures `pred` ([B, N, T, 3]) against the logged
/// futures of `batch` for every agent present at the anchor time; `dims` = (N, H1, T).
pub fn add_agent_errors(
    acc: &mut AgentErrors,
    batch: &Batch,
    pred: &[f32],
    dims: (usize, usize, usize),
) {
    let (n, h1, t) = dims;
    for b in 0..batch.size {
        for i in 0..n {
            if !batch.agents_mask[(b * n + i) * h1 + h1 - 1] {
                continue;
            }
            let (mut sum, mut cnt, mut last) = (0.0f64, 0usize, None);
            for s in 0..t {
                if !batch.agents_future_mask[(b * n + i) * t + s] {
                    continue;
                }
                let p = ((b * n + i) * t + s) * 3;
                let e = ((pred[p] - batch.agents_future[p]) as f64)
                    .hypot((pred[p + 1] - batch.agents_future[p + 1]) as f64);
                sum += e;
                cnt += 1;
                last = Some(e);
                if let Some(k) = acc.at_steps.iter().position(|&a| a == s) {
                    acc.at[k].0 += e;
                    acc.at[k].1 += 1;
                }
            }
            if let Some(l) = last {
                acc.ade_sum += sum / cnt as f64;
                acc.fde_sum += l;
                acc.agents += 1;
            }
        }
    }
}

/// Constant-velocity agent futures ([B, N, T, 3]): each agent moves on with the velocity of
/// its last history frame for `t` steps of `dt` seconds, heading kept.
pub fn constant_velocity_agents(batch: &Batch, dims: (usize, usize, usize), dt: f32) -> Vec<f32> {
    let (n, h1, t) = dims;
    let mut out = vec![0.0f32; batch.size * n * t * 3];
    for b in 0..batch.size {
        for i in 0..n {
            let a = ((b * n + i) * h1 + h1 - 1) * D_A;
            let (x, y) = (batch.agents[a], batch.agents[a + 1]);
            let h = batch.agents[a + 3].atan2(batch.agents[a + 2]);
            let (vx, vy) = (batch.agents[a + 4], batch.agents[a + 5]);
            for s in 0..t {
                let k = (s + 1) as f32 * dt;
                let p = ((b * n + i) * t + s) * 3;
                out[p] = x + vx * k;
                out[p + 1] = y + vy * k;
                out[p + 2] = h;
            }
        }
    }
    out
}

/// Accumulated mode-selector statistics over samples that have a positive mode.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SelectorStats {
    /// Samples with a positive mode.
    pub samples: usize,
    /// Samples whose most probable mode is the positive one.
    pub top1: usize,
    /// Samples whose positive mode is among the 5 most probable.
    pub top5: usize,
    /// How often each mode was the positive one (for the most-frequent-mode baseline).
    pub positive_counts: Vec<usize>,
    /// How often each mode was the selector's most probable one (to tell a selector stuck on
    /// one mode, or on modes that never occur, from a label mismatch).
    pub predicted_counts: Vec<usize>,
    /// Calibration bins of the top-1 probability: (sum of confidences, hits, count), 10 bins.
    pub bins: [(f64, usize, usize); 10],
}

impl SelectorStats {
    /// Adds one sample: mode probabilities `probs` and its positive mode.
    pub fn add(&mut self, probs: &[f32], positive: usize) {
        if self.positive_counts.len() < probs.len() {
            self.positive_counts.resize(probs.len(), 0);
            self.predicted_counts.resize(probs.len(), 0);
        }
        let mut order: Vec<usize> = (0..probs.len()).collect();
        // Most probable first; ties to the lower index (as the planner's argmax).
        order.sort_by(|&x, &y| probs[y].total_cmp(&probs[x]).then(x.cmp(&y)));
        let top = order[0];
        self.samples += 1;
        self.top1 += usize::from(top == positive);
        self.top5 += usize::from(order.iter().take(5).any(|&m| m == positive));
        if positive < self.positive_counts.len() {
            self.positive_counts[positive] += 1;
        }
        self.predicted_counts[top] += 1;
        let conf = f64::from(probs[top]).clamp(0.0, 1.0);
        let bin = ((conf * 10.0) as usize).min(9);
        self.bins[bin].0 += conf;
        self.bins[bin].1 += usize::from(top == positive);
        self.bins[bin].2 += 1;
    }

    /// Top-1 accuracy.
    pub fn top1_accuracy(&self) -> f64 {
        self.top1 as f64 / self.samples.max(1) as f64
    }

    /// Top-5 accuracy.
    pub fn top5_accuracy(&self) -> f64 {
        self.top5 as f64 / self.samples.max(1) as f64
    }

    /// Accuracy of always answering the most frequent positive mode of these same samples
    /// (an optimistic baseline: it knows the evaluated distribution).
    pub fn majority_accuracy(&self) -> f64 {
        let best = self.positive_counts.iter().copied().max().unwrap_or(0);
        best as f64 / self.samples.max(1) as f64
    }

    /// The `k` most frequent modes of `counts` as (mode, share of samples), most frequent first.
    pub fn most_frequent(&self, counts: &[usize], k: usize) -> Vec<(usize, f64)> {
        let mut order: Vec<usize> = (0..counts.len()).filter(|&m| counts[m] > 0).collect();
        order.sort_by(|&x, &y| counts[y].cmp(&counts[x]).then(x.cmp(&y)));
        let n = self.samples.max(1) as f64;
        order
            .into_iter()
            .take(k)
            .map(|m| (m, counts[m] as f64 / n))
            .collect()
    }

    /// Expected calibration error of the top-1 probability over 10 equal-width bins:
    /// Σ_bins (count / N) · |mean confidence − accuracy|.
    pub fn ece(&self) -> f64 {
        let n = self.samples.max(1) as f64;
        self.bins
            .iter()
            .filter(|b| b.2 > 0)
            .map(|&(c, h, k)| (k as f64 / n) * (c / k as f64 - h as f64 / k as f64).abs())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit;

    #[test]
    fn constant_velocity_agents_match_the_testkit_truth() {
        // The testkit's agents drive straight at constant speed: CV is exact for them.
        let cfg = testkit::tiny_features();
        let batch = testkit::synthetic_batch(&cfg, 2, 9);
        let dims = (cfg.num_agents, cfg.history_frames, cfg.future_steps);
        let cv = constant_velocity_agents(&batch, dims, cfg.future_step_s as f32);
        let mut acc = AgentErrors::new(&[0, cfg.future_steps - 1]);
        add_agent_errors(&mut acc, &batch, &cv, dims);
        assert!(acc.agents > 0);
        assert!(acc.ade() < 1e-4 && acc.fde() < 1e-4, "{acc:?}");
        // A prediction 3 m off in x and 4 m off in y everywhere is 5 m off at every step.
        let off: Vec<f32> = cv
            .iter()
            .enumerate()
            .map(|(k, v)| match k % 3 {
                0 => v + 3.0,
                1 => v - 4.0,
                _ => *v,
            })
            .collect();
        let mut acc = AgentErrors::new(&[0, 2]);
        add_agent_errors(&mut acc, &batch, &off, dims);
        assert!((acc.ade() - 5.0).abs() < 1e-4, "{acc:?}");
        assert!((acc.fde() - 5.0).abs() < 1e-4);
        for m in acc.at_means() {
            assert!((m - 5.0).abs() < 1e-4, "{m}");
        }
    }

    #[test]
    fn selector_stats_by_hand() {
        let mut s = SelectorStats::default();
        // 6 modes. Sample 1: positive 2 is top-1 (p 0.7). Sample 2: positive 2 ranked third
        // (p 0.2 behind 0.5, 0.25). Sample 3: positive 0, ranked sixth (p 0.0), top p 0.95.
        s.add(&[0.1, 0.05, 0.7, 0.05, 0.05, 0.05], 2);
        s.add(&[0.5, 0.25, 0.2, 0.02, 0.02, 0.01], 2);
        s.add(&[0.0, 0.95, 0.01, 0.02, 0.01, 0.01], 0);
        assert_eq!(s.samples, 3);
        assert!((s.top1_accuracy() - 1.0 / 3.0).abs() < 1e-12);
        assert!((s.top5_accuracy() - 2.0 / 3.0).abs() < 1e-12);
        // Mode 2 is positive twice: always answering it is right 2 of 3 times.
        assert!((s.majority_accuracy() - 2.0 / 3.0).abs() < 1e-12);
        // Argmax modes: 2, 0, 1 once each; positives: 2 twice, 0 once.
        assert_eq!(s.predicted_counts, vec![1, 1, 1, 0, 0, 0]);
        let pos = s.most_frequent(&s.positive_counts, 5);
        assert_eq!(pos.len(), 2);
        assert_eq!((pos[0].0, pos[1].0), (2, 0));
        assert!((pos[0].1 - 2.0 / 3.0).abs() < 1e-12);
        // Bins: 0.7 (hit) in bin 7, 0.5 (miss) in bin 5, 0.95 (miss) in bin 9.
        // ECE = (1/3)|0.7 - 1| + (1/3)|0.5 - 0| + (1/3)|0.95 - 0| = (0.3 + 0.5 + 0.95) / 3.
        let want = (0.3 + 0.5 + 0.95) / 3.0;
        assert!((s.ece() - want).abs() < 1e-6, "{} vs {want}", s.ece());
    }
}
