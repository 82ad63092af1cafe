//! RL rewards per rollout step: negative displacement error to the expert plus a quality term of
//! -1 when the ego box hits a predicted agent or leaves the drivable area (paper §3.4); two
//! switches (off by default) make the quality term the rule selector's: at-fault collisions only,
//! and entering a red connector.

use carp_cache::Batch;
use carp_cache::batch::D_A;

use carp_sim::geometry::f32::{OrientedBox, Pose};

use crate::rule_selector::{RedLights, ego_collides};

/// Drivable-area oracle in the sample's anchor frame: `(batch, sample, x, y) -> drivable`.
/// The real one looks the point up in the location's map-pack raster; the testkit has a road strip.
pub type DrivableFn<'a> = &'a (dyn Fn(&Batch, usize, f32, f32) -> bool + Sync);

/// Which reward terms are on (ablation switches).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardTerms {
    /// -displacement error.
    pub displacement: bool,
    /// -1 on collision.
    pub collision: bool,
    /// -1 off the drivable area.
    pub drivable: bool,
    /// Count only at-fault collisions ([`crate::rule_selector::Contact::at_fault`]).
    pub collision_at_fault: bool,
    /// -1 on a red connector past its stop line ([`crate::rule_selector::RedLights`]).
    pub red_light: bool,
    /// Seconds between rollout steps (speeds for the at-fault classes).
    pub step_s: f32,
}

impl RewardTerms {
    /// The paper's reward: displacement, any collision, drivable area.
    pub fn paper(step_s: f32) -> Self {
        Self {
            displacement: true,
            collision: true,
            drivable: true,
            collision_at_fault: false,
            red_light: false,
            step_s,
        }
    }
}

/// Per-step reward and the events behind it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepRewards {
    /// [B, T'] rewards.
    pub reward: Vec<f32>,
    /// [B, T'] ego box overlaps a predicted agent.
    pub collision: Vec<bool>,
    /// [B, T'] ego footprint leaves the drivable area.
    pub offroad: Vec<bool>,
    /// [B, T'] front bumper on a red connector past its stop line.
    pub red_light: Vec<bool>,
    /// [B, T'] displacement error to the expert (0 where the expert is invalid).
    pub displacement: Vec<f32>,
}

/// Distance from the ego's rear axle (the pose the features store) to its box centre, m
/// (nuPlan's Chrysler Pacifica parameters, as in the devkit's `get_pacifica_parameters`).
pub const REAR_AXLE_TO_CENTER: f32 = 1.461;

/// The ego's footprint for a rear-axle `pose`: the box centre sits `REAR_AXLE_TO_CENTER` ahead.
pub fn ego_box(pose: Pose, length: f32, width: f32) -> OrientedBox {
    let (s, c) = pose.h.sin_cos();
    OrientedBox {
        pose: Pose::new(
            pose.x + REAR_AXLE_TO_CENTER * c,
            pose.y + REAR_AXLE_TO_CENTER * s,
            pose.h,
        ),
        length,
        width,
    }
}

/// The ego's length and width where the cache has none (the devkit's Pacifica).
pub const DEFAULT_EGO_SIZE: (f32, f32) = (5.176, 2.297);

/// Ego length and width from the last history frame (devkit Pacifica defaults when absent).
pub fn ego_size(batch: &Batch, b: usize, h1: usize) -> (f32, f32) {
    let o = (b * h1 + h1 - 1) * D_A;
    let (l, w) = (batch.ego_history[o + 6], batch.ego_history[o + 7]);
    if l > 0.0 && w > 0.0 {
        (l, w)
    } else {
        DEFAULT_EGO_SIZE
    }
}

/// Predicted agent boxes of sample `b` at future step `t` (valid agents only).
pub fn agent_boxes(
    batch: &Batch,
    pred: &[f32],
    b: usize,
    t: usize,
    dims: (usize, usize, usize),
) -> Vec<OrientedBox> {
    let (n, h1, tt) = dims;
    let mut out = Vec::new();
    for i in 0..n {
        if !batch.agents_mask[(b * n + i) * h1 + h1 - 1] {
            continue;
        }
        let a = (((b * n + i) * h1) + h1 - 1) * D_A;
        let p = ((b * n + i) * tt + t) * 3;
        out.push(OrientedBox {
            pose: Pose::new(pred[p], pred[p + 1], pred[p + 2]),
            length: batch.agents[a + 6].max(0.1),
            width: batch.agents[a + 7].max(0.1),
        });
    }
    out
}

/// Rewards of ego rollouts `ego` ([B, T', 3], anchor frame, pose after step t) against the
/// expert and the predicted agents `pred` ([B, N, T, 3]).
pub fn step_rewards(
    batch: &Batch,
    ego: &[f32],
    steps: usize,
    pred: &[f32],
    dims: (usize, usize, usize),
    terms: RewardTerms,
    drivable: DrivableFn<'_>,
) -> StepRewards {
    let (_, h1, tt) = dims;
    let bsz = batch.size;
    let mut r = StepRewards::default();
    for b in 0..bsz {
        let (el, ew) = ego_size(batch, b, h1);
        // the anchor frame puts the current ego at the origin, heading +x
        let reds = RedLights::new(batch, b, Pose::new(0.0, 0.0, 0.0), el, true);
        let mut prev = Pose::new(0.0, 0.0, 0.0);
        for t in 0..steps {
            let o = (b * steps + t) * 3;
            let pose = Pose::new(ego[o], ego[o + 1], ego[o + 2]);
            let ego_v = (pose.x - prev.x).hypot(pose.y - prev.y) / terms.step_s.max(1e-6);
            prev = pose;
            let g = (b * tt + t) * 3;
            let de = if batch.ego_future_mask[b * tt + t] {
                let (dx, dy) = (
                    pose.x - batch.ego_future[g],
                    pose.y - batch.ego_future[g + 1],
                );
                (dx * dx + dy * dy).sqrt()
            } else {
                0.0
            };
            let ego_box = ego_box(pose, el, ew);
            let coll = if terms.collision_at_fault {
                let ego_state = (pose, ego_v, el, ew);
                ego_collides(batch, pred, b, t, dims, terms.step_s, ego_state, true)
            } else {
                agent_boxes(batch, pred, b, t, dims)
                    .iter()
                    .any(|a| a.overlaps(&ego_box))
            };
            let red = reds.runs(pose);
            let off = ego_box
                .corners()
                .iter()
                .any(|&(x, y)| !drivable(batch, b, x, y));
            let mut rew = 0.0;
            if terms.displacement {
                rew -= de;
            }
            if (terms.collision && coll) || (terms.drivable && off) || (terms.red_light && red) {
                rew -= 1.0;
            }
            r.reward.push(rew);
            r.collision.push(coll);
            r.offroad.push(off);
            r.red_light.push(red);
            r.displacement.push(de);
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit;

    #[test]
    fn ego_box_is_centred_ahead_of_the_rear_axle() {
        // Rear axle at (5, 0) heading 0, 4 m long: centre 6.461, front 8.461; an agent whose rear
        // is at 8.0 (centre 10, 4 m long) overlaps, though a box centred on the axle (front 7.0)
        // would not.
        let agent = OrientedBox {
            pose: Pose::new(10.0, 0.0, 0.0),
            length: 4.0,
            width: 2.0,
        };
        let b = ego_box(Pose::new(5.0, 0.0, 0.0), 4.0, 2.0);
        assert!((b.pose.x - 6.461).abs() < 1e-6 && b.pose.y.abs() < 1e-6);
        assert!(b.overlaps(&agent));
        let axle_centred = OrientedBox {
            pose: Pose::new(5.0, 0.0, 0.0),
            length: 4.0,
            width: 2.0,
        };
        assert!(!axle_centred.overlaps(&agent));
        // Heading +90 deg: the centre moves along +y.
        let up = ego_box(Pose::new(1.0, 2.0, std::f32::consts::FRAC_PI_2), 4.0, 2.0);
        assert!((up.pose.x - 1.0).abs() < 1e-5 && (up.pose.y - 3.461).abs() < 1e-5);
    }

    #[test]
    fn constructed_collision_and_offroad() {
        let cfg = testkit::tiny_features();
        let mut batch = testkit::synthetic_batch(&cfg, 1, 7);
        let (n, h1, t) = (cfg.num_agents, cfg.history_frames, cfg.future_steps);
        // Expert: straight along x at 1 m per step; ego size 4 x 2 (testkit).
        for s in 0..t {
            batch.ego_future[s * 3] = (s + 1) as f32;
            batch.ego_future[s * 3 + 1] = 0.0;
            batch.ego_future[s * 3 + 2] = 0.0;
            batch.ego_future_mask[s] = true;
        }
        // One valid agent parked at x = 10 (size 4 x 2 in the testkit), all others invalid.
        batch.agents_mask.iter_mut().for_each(|m| *m = false);
        batch.agents_mask[h1 - 1] = true;
        let a = (h1 - 1) * D_A;
        batch.agents[a + 6] = 4.0;
        batch.agents[a + 7] = 2.0;
        let mut pred = vec![0.0f32; n * t * 3];
        for s in 0..t {
            pred[s * 3] = 10.0;
        }
        // Ego rollout (rear axle; the box centre is 1.461 m ahead): step 0 at (1, 0): no error, front
        // at 4.461 short of the agent's rear (8.0); step 1 at (7, 0): 5 m error and the front (10.461)
        // passes the agent rear -> collision; step 2 at (3, 3): 3 m error and the left corners at
        // y = 4 leave the road |y| <= 3.5 -> off-road.
        let ego = [1.0, 0.0, 0.0, 7.0, 0.0, 0.0, 3.0, 3.0, 0.0];
        let drivable = |_: &Batch, _: usize, _x: f32, y: f32| y.abs() <= 3.5;
        let all = RewardTerms::paper(1.0);
        let r = step_rewards(&batch, &ego, 3, &pred, (n, h1, t), all, &drivable);
        assert_eq!(r.collision, vec![false, true, false]);
        assert_eq!(r.offroad, vec![false, false, true]);
        let want = [0.0, -5.0 - 1.0, -3.0 - 1.0];
        for (got, want) in r.reward.iter().zip(want) {
            assert!((got - want).abs() < 1e-5, "{:?}", r.reward);
        }
        let de_only = RewardTerms {
            collision: false,
            drivable: false,
            ..RewardTerms::paper(1.0)
        };
        let r2 = step_rewards(&batch, &ego, 3, &pred, (n, h1, t), de_only, &drivable);
        assert!((r2.reward[1] - -5.0).abs() < 1e-5 && (r2.reward[2] - -3.0).abs() < 1e-5);
        let quality = RewardTerms {
            displacement: false,
            ..RewardTerms::paper(1.0)
        };
        let r3 = step_rewards(&batch, &ego, 3, &pred, (n, h1, t), quality, &drivable);
        assert_eq!(r3.reward, vec![0.0, -1.0, -1.0]);
    }

    #[test]
    fn rule_terms_blame_only_at_fault_collisions_and_red_lights() {
        // A red connector along y = 0 from x = 10 to 30 (stop line: its first two points, x <= 15).
        let (mut batch, (n, h1, t)) = testkit::batch_with_connector(2.0);
        for s in 0..t {
            batch.ego_future_mask[s] = false;
        }
        // Ego 4 x 2 m (the testkit size): front bumper 1.461 + 2 = 3.461 m ahead of the axle.
        // Rollout A stands at the origin for 3 steps; rollout B drives 6 m per step, so its
        // bumper is at 9.46 (before the line), 15.46 (past point 1 by 0.46 m, nearer point 1:
        // the stop line) and 21.46 m (nearest point 2: inside).
        let stand = [0.0f32; 9];
        let drive = [6.0, 0.0, 0.0, 12.0, 0.0, 0.0, 18.0, 0.0, 0.0];
        // One agent, 4 x 2 m, driving at 2 m/s into the standing ego from behind: centre at
        // (-5, 0), (-3, 0), (-1, 0) (the ego box spans x -0.539 .. 3.461).
        batch.agents_mask[h1 - 1] = true;
        let a = (h1 - 1) * D_A;
        batch.agents[a] = -7.0;
        batch.agents[a + 1] = 0.0;
        batch.agents[a + 6] = 4.0;
        batch.agents[a + 7] = 2.0;
        let mut pred = vec![0.0f32; n * t * 3];
        for s in 0..t {
            pred[s * 3] = -5.0 + 2.0 * s as f32;
        }
        let road = |_: &Batch, _: usize, _x: f32, y: f32| y.abs() <= 3.5;
        let dims = (n, h1, t);
        let paper = RewardTerms {
            displacement: false,
            ..RewardTerms::paper(1.0)
        };
        let rules = RewardTerms {
            collision_at_fault: true,
            red_light: true,
            ..paper
        };
        // standing: the agent's front (x = -3, -1, +1) reaches the ego's rear (-0.539) at step 2
        let r = step_rewards(&batch, &stand, 3, &pred, dims, paper, &road);
        assert_eq!(r.collision, vec![false, false, true]);
        assert_eq!(r.reward, vec![0.0, 0.0, -1.0]);
        // a stopped ego is not at fault
        let r = step_rewards(&batch, &stand, 3, &pred, dims, rules, &road);
        assert_eq!(r.collision, vec![false, false, false]);
        assert_eq!(r.red_light, vec![false, false, false]);
        assert_eq!(r.reward, vec![0.0, 0.0, 0.0]);
        // driving: the red connector is entered at step 2 only; the paper's reward counts it but does
        // not penalise it
        let r = step_rewards(&batch, &drive, 3, &pred, dims, rules, &road);
        assert_eq!(r.red_light, vec![false, false, true]);
        assert_eq!(r.reward, vec![0.0, 0.0, -1.0]);
        let r = step_rewards(&batch, &drive, 3, &pred, dims, paper, &road);
        assert_eq!(r.red_light, vec![false, false, true]);
        assert_eq!(r.reward, vec![0.0, 0.0, 0.0]);
    }
}
