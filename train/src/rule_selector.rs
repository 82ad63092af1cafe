//! Rule-augmented selector (inference): safety (no collision with predicted agents, footprint on
//! the drivable area) gates a weighted rule score of progress, time to collision, speed-limit
//! compliance and comfort (PDM-Closed's weights 5 : 5 : 4 : 2), mixed 1 : 0.3 with the mode
//! selector's probabilities; an emergency stop (zero-speed trajectory) when no candidate is safe.
//! Without the TTC and speed-limit terms the selector prefers the fastest safe candidate, since
//! progress is measured against the best candidate.

use carp_cache::Batch;

use carp_cache::batch::D_A;

use crate::rewards::{DrivableFn, agent_boxes, ego_box, ego_size};
use carp_sim::geometry::f32::{OrientedBox, Pose};

/// Weights of the selector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuleWeights {
    /// Weight of the rule score (paper: 1).
    pub rule: f32,
    /// Weight of the mode score (paper: 0.3).
    pub mode: f32,
    /// Acceleration bound of the comfort score, m/s^2.
    pub max_accel: f32,
    /// Score time to collision (PDM weight 5): 0 when the ego, moved ahead along its heading
    /// at its speed for any of [`TTC_PROBES_S`], meets an agent moved by its own velocity.
    pub ttc: bool,
    /// Score speed-limit compliance (PDM weight 4): 1 − overspeed integral over
    /// (`max_overspeed` × horizon), floored at 0 (nuPlan's speed_limit_compliance).
    pub speed_limit: bool,
    /// Overspeed normalisation of the speed-limit score, m/s (nuPlan: 2.23).
    pub max_overspeed: f32,
}

/// Look-ahead times of the TTC check, s: below nuPlan's 0.95 s TTC threshold.
pub const TTC_PROBES_S: [f32; 3] = [0.3, 0.6, 0.9];

impl Default for RuleWeights {
    fn default() -> Self {
        Self {
            rule: 1.0,
            mode: 0.3,
            max_accel: 4.0,
            ttc: true,
            speed_limit: true,
            max_overspeed: 2.23,
        }
    }
}

/// The weighted rule score of a safe candidate: PDM-Closed's weighted average of progress (5),
/// TTC (5), speed limit (4) and comfort (2) over the terms that are switched on.
fn rule_score(w: &RuleWeights, progress: f32, ttc: f32, speed: f32, comfort: f32) -> f32 {
    let mut num = 5.0 * progress + 2.0 * comfort;
    let mut den = 7.0;
    if w.ttc {
        num += 5.0 * ttc;
        den += 5.0;
    }
    if w.speed_limit {
        num += 4.0 * speed;
        den += 4.0;
    }
    num / den
}

/// Speed limit (m/s) of the lane or connector centre point nearest to `(x, y)` among the
/// sample's selected map elements; 0 (no limit) when none is valid or the map has none.
fn speed_limit_at(batch: &Batch, b: usize, x: f32, y: f32) -> f32 {
    use carp_cache::batch::D_M;
    let bsz = batch.size.max(1);
    let nm = batch.map_lanes_mask.len() / bsz;
    // [B, M, 3 * Np, D_M]: the first Np points of an element are its centre line.
    let np = batch.map_lanes.len() / (bsz * nm.max(1) * 3 * D_M);
    let mut best = (f32::MAX, 0.0f32);
    for m in 0..nm {
        if !batch.map_lanes_mask[b * nm + m] {
            continue;
        }
        for p in 0..np {
            let o = ((b * nm + m) * 3 * np + p) * D_M;
            if batch.map_lanes[o + D_M - 1] <= 0.5 {
                continue;
            }
            let dist = (batch.map_lanes[o] - x).hypot(batch.map_lanes[o + 1] - y);
            if dist < best.0 {
                best = (dist, batch.map_lanes[o + 4]);
            }
        }
    }
    best.1
}

/// Agent boxes at step `t` moved `tau` seconds ahead by their predicted velocity (finite
/// difference of the predicted poses; the last history frame before step 0).
fn agent_boxes_ahead(
    batch: &Batch,
    pred: &[f32],
    b: usize,
    t: usize,
    dims: (usize, usize, usize),
    dt: f32,
    tau: f32,
) -> Vec<OrientedBox> {
    let (n, h1, tt) = dims;
    let mut out = Vec::new();
    for i in 0..n {
        if !batch.agents_mask[(b * n + i) * h1 + h1 - 1] {
            continue;
        }
        let a = (((b * n + i) * h1) + h1 - 1) * D_A;
        let p = ((b * n + i) * tt + t) * 3;
        let (px, py) = if t == 0 {
            (batch.agents[a], batch.agents[a + 1])
        } else {
            (pred[p - 3], pred[p - 2])
        };
        let (vx, vy) = ((pred[p] - px) / dt, (pred[p + 1] - py) / dt);
        out.push(OrientedBox {
            pose: Pose::new(pred[p] + vx * tau, pred[p + 1] + vy * tau, pred[p + 2]),
            length: batch.agents[a + 6].max(0.1),
            width: batch.agents[a + 7].max(0.1),
        });
    }
    out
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
    let mut ttc = vec![1.0f32; k];
    let mut overspeed = vec![0.0f32; k];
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
            if w.ttc && ttc[c] > 0.0 {
                let (s, co) = pose.h.sin_cos();
                let hit = TTC_PROBES_S.iter().any(|&tau| {
                    let ahead = Pose::new(pose.x + v * tau * co, pose.y + v * tau * s, pose.h);
                    let eb = ego_box(ahead, el, ew);
                    agent_boxes_ahead(batch, pred, b, t, dims, dt, tau)
                        .iter()
                        .any(|a| a.overlaps(&eb))
                });
                if hit {
                    ttc[c] = 0.0;
                }
            }
            if w.speed_limit {
                let limit = speed_limit_at(batch, b, pose.x, pose.y);
                if limit > 0.0 && v > limit {
                    overspeed[c] += (v - limit) * dt;
                }
            }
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
    let horizon = steps as f32 * dt;
    let scores: Vec<f32> = (0..k)
        .map(|c| {
            let speed = (1.0 - overspeed[c] / (w.max_overspeed * horizon).max(1e-6)).max(0.0);
            let rule = if safe[c] {
                rule_score(&w, progress[c] / best_progress, ttc[c], speed, comfort[c])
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
        let a = (h1 - 1) * D_A;
        batch.agents[a] = 20.0;
        batch.agents[a + 1] = 0.0;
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
            RuleWeights {
                ttc: false,
                speed_limit: false,
                ..RuleWeights::default()
            },
        );
        assert_eq!(sel.safe, vec![false, true]);
        assert_eq!(sel.index, Some(1));
        // Safe candidate: progress 8 / best 20 = 0.4, comfort 1 -> (5*0.4 + 2)/7 + 0.3*0.1.
        assert!(
            (sel.scores[1] - ((2.0 + 2.0) / 7.0 + 0.03)).abs() < 1e-5,
            "{:?}",
            sel.scores
        );
        // With TTC and speed limit: its front (8 + 1.461 + 2 + 0.9 s * 2 m/s = 13.3 m) stays
        // short of the agent's rear (18 m), and 2 m/s is under the 15 m/s limit: both score 1,
        // so (5*0.4 + 5 + 4 + 2)/16 + 0.03.
        let full = select(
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
        assert!(
            (full.scores[1] - (13.0 / 16.0 + 0.03)).abs() < 1e-5,
            "{:?}",
            full.scores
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

    /// Straight candidates along y = 0 at constant speeds (m per 1 s step), 4 steps each.
    fn straight(speeds: &[f32]) -> Vec<f32> {
        let mut c = Vec::new();
        for v in speeds {
            for s in 0..4 {
                c.extend_from_slice(&[v * (s + 1) as f32, 0.0, 0.0]);
            }
        }
        c
    }

    #[test]
    fn ttc_prefers_the_candidate_that_keeps_a_time_gap() {
        let cfg = testkit::tiny_features();
        let mut batch = testkit::synthetic_batch(&cfg, 1, 4);
        let (n, h1, t) = (cfg.num_agents, cfg.history_frames, cfg.future_steps);
        // One agent parked at (20, 0), 4 x 2 m: its rear is at 18 m; ego boxes are 4 x 2 m.
        batch.agents_mask.iter_mut().for_each(|m| *m = false);
        batch.agents_mask[h1 - 1] = true;
        let a = (h1 - 1) * D_A;
        batch.agents[a] = 20.0;
        batch.agents[a + 1] = 0.0;
        let mut pred = vec![0.0f32; n * t * 3];
        for s in 0..t {
            pred[s * 3] = 20.0;
        }
        // 3 m/s: at step 4 the front is at 12 + 1.461 + 2 = 15.46 m (no collision), but 0.9 s
        // ahead it reaches 18.16 m > 18 m: TTC fails. 2.5 m/s: 13.46 + 2.25 = 15.71 m: passes.
        let c = straight(&[3.0, 2.5]);
        let run = |w: RuleWeights| {
            select(
                &batch,
                0,
                &c,
                4,
                &[0.5, 0.5],
                &pred,
                (n, h1, t),
                1.0,
                &testkit::drivable,
                w,
            )
        };
        let without = run(RuleWeights {
            ttc: false,
            speed_limit: false,
            ..RuleWeights::default()
        });
        assert_eq!(without.safe, vec![true, true]);
        assert_eq!(without.index, Some(0), "{:?}", without.scores);
        let with = run(RuleWeights {
            speed_limit: false,
            ..RuleWeights::default()
        });
        assert_eq!(with.index, Some(1), "{:?}", with.scores);
        // Progress 12 and 10 of best 12; TTC 0 and 1; comfort 1: (5p + 5ttc + 2)/12 + 0.15.
        let want = [7.0 / 12.0 + 0.15, (5.0 * 10.0 / 12.0 + 7.0) / 12.0 + 0.15];
        for (got, want) in with.scores.iter().zip(want) {
            assert!((got - want).abs() < 1e-5, "{:?} vs {want}", with.scores);
        }
    }

    #[test]
    fn speed_limit_penalises_the_overspeed_integral() {
        let cfg = testkit::tiny_features();
        let mut batch = testkit::synthetic_batch(&cfg, 1, 4);
        let (n, h1, t) = (cfg.num_agents, cfg.history_frames, cfg.future_steps);
        batch.agents_mask.iter_mut().for_each(|m| *m = false);
        let pred = vec![0.0f32; n * t * 3];
        // The testkit's lanes carry a 15 m/s limit. 20 m/s: overspeed 5 m/s x 4 s = 20 m,
        // score max(0, 1 - 20 / (2.23 x 4)) = 0; 16 m/s: 1 - 4 / 8.92; 15 m/s: 1.
        let c = straight(&[20.0, 16.0, 15.0]);
        let run = |w: RuleWeights| {
            select(
                &batch,
                0,
                &c,
                4,
                &[0.2, 0.4, 0.4],
                &pred,
                (n, h1, t),
                1.0,
                &testkit::drivable,
                w,
            )
        };
        let without = run(RuleWeights {
            ttc: false,
            speed_limit: false,
            ..RuleWeights::default()
        });
        assert_eq!(without.index, Some(0), "{:?}", without.scores);
        let with = run(RuleWeights {
            ttc: false,
            ..RuleWeights::default()
        });
        assert_eq!(with.index, Some(2), "{:?}", with.scores);
        let sl16 = 1.0 - 4.0 / (2.23 * 4.0);
        let want = [
            (5.0 + 2.0) / 11.0 + 0.06,
            (5.0 * 64.0 / 80.0 + 4.0 * sl16 + 2.0) / 11.0 + 0.12,
            (5.0 * 60.0 / 80.0 + 4.0 + 2.0) / 11.0 + 0.12,
        ];
        for (got, want) in with.scores.iter().zip(want) {
            assert!((got - want).abs() < 1e-5, "{:?} vs {want}", with.scores);
        }
    }
}
