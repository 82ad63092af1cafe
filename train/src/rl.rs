//! PPO for the generator (Algorithm 1, RL branch): roll out pi_old with sampled actions, reward
//! the poses, GAE, then the clipped policy loss, value loss and entropy bonus of pi on the same
//! states, evaluated for all steps in parallel.

use burn::tensor::{Tensor, TensorData};
use carp_cache::{Batch, Dims};

use crate::config::TrainConfig;
use crate::dist::{entropy, log_prob};
use crate::il::{DropoutDraw, LossValues};
use crate::model::Planner;
use crate::model::ivm::{IvmScene, ViewState};
use crate::ppo::{clipped_policy_loss, gae_batch};
use crate::rewards::{DrivableFn, RewardTerms, step_rewards};
use crate::rng::Rng;
use crate::rollout::{Rollout, ViewSpec, rollout, view_to_device};
use crate::tensors::{BatchTensors, scalar, to_vec};

/// Reward switches from the config.
pub fn reward_terms(cfg: &TrainConfig) -> RewardTerms {
    RewardTerms {
        displacement: cfg.ablation.reward_displacement,
        collision: cfg.ablation.reward_collision,
        drivable: cfg.ablation.reward_drivable,
        collision_at_fault: cfg.ablation.reward_collision_at_fault,
        red_light: cfg.ablation.reward_red_light,
        step_s: cfg.features.future_step_s as f32,
    }
}

/// Everything the PPO update needs from the pi_old rollout (host side, [B, T'] row-major).
#[derive(Debug, Clone)]
pub struct Experience {
    /// Views of every step, each [B] views.
    pub views: Vec<ViewState>,
    /// [B, T', 3] actions.
    pub actions: Vec<f32>,
    /// [B, T'] log pi_old(a).
    pub logp_old: Vec<f32>,
    /// [B, T'] advantages.
    pub adv: Vec<f32>,
    /// [B, T'] returns.
    pub ret: Vec<f32>,
    /// [B, T'] rewards.
    pub reward: Vec<f32>,
    /// Positive-mode view spec.
    pub spec: ViewSpec,
    /// What the sampled rollouts did (issue 11 RL diagnostics).
    pub stats: RolloutStats,
}

/// Diagnostics of one batch of sampled pi_old rollouts, logged with the PPO losses.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RolloutStats {
    /// Fraction of rollout steps whose ego box overlaps a predicted agent.
    pub collision_rate: f32,
    /// Fraction of rollout steps whose footprint leaves the drivable area.
    pub offroad_rate: f32,
    /// Fraction of rollout steps whose front bumper is on a red connector past its stop line
    /// (counted whether or not the red-light reward term is on).
    pub red_light_rate: f32,
    /// Mean displacement error to the expert over valid steps, m.
    pub displacement_m: f32,
    /// Mean longitudinal position of the last rollout pose in the anchor frame, m.
    pub progress_m: f32,
    /// Mean policy standard deviation (exp of the log-std head) over steps and action dims.
    pub policy_std: f32,
    /// Explained variance of the value head on the GAE returns, 1 − Var(R − V) / Var(R).
    pub value_explained_var: f32,
}

/// `1 − Var(ret − values) / Var(ret)` (0 when the returns do not vary).
pub fn explained_variance(values: &[f32], ret: &[f32]) -> f32 {
    let n = ret.len().max(1) as f64;
    let var = |x: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = x.collect();
        let m = v.iter().sum::<f64>() / n;
        v.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / n
    };
    let vr = var(&mut ret.iter().map(|&r| r as f64));
    if vr <= 1e-12 {
        return 0.0;
    }
    let vd = var(&mut ret.iter().zip(values).map(|(&r, &v)| (r - v) as f64));
    (1.0 - vd / vr) as f32
}

/// Rolls out `old` (a no-grad snapshot) on the plain-device batch and scores it.
#[allow(clippy::too_many_arguments)]
pub fn collect(
    old: &Planner,
    bt_plain: &BatchTensors,
    batch: &Batch,
    pred_plain: &Tensor<4>,
    pred_host: &[f32],
    cfg: &TrainConfig,
    drop: &DropoutDraw,
    rng: &mut Rng,
    drivable: DrivableFn<'_>,
) -> Experience {
    let d = Dims::from_config(&cfg.features);
    let steps = cfg.ablation.horizon;
    let b = bt_plain.size;
    let mut spec = ViewSpec::positive(bt_plain, d.lon);
    spec.route_keep = drop.positive_route_keep(bt_plain, d.l);
    spec.hist_keep = drop.hist_keep.clone();
    let noise: Vec<f32> = (0..b * steps * 3).map(|_| rng.normal()).collect();
    let enc = old.generator_backbone(cfg.ablation.backbone_sharing);
    // Views r's rollout (its noise rows are the views' own: noise is [view, step, 3]).
    let half = |r: std::ops::Range<usize>| {
        rollout(
            &old.generator,
            enc,
            bt_plain,
            pred_plain,
            &spec.views(r.clone()),
            steps,
            cfg.features.future_step_s as f32,
            Some(&noise[r.start * steps * 3..r.end * steps * 3]),
        )
    };
    // On the CPU device with two lanes the two halves of the batch roll out on two threads (a
    // fixed split, whatever the thread count, so the experience does not depend on it).
    let two =
        cfg.training.lanes >= 2 && bt_plain.ego_history.device() == burn::tensor::Device::flex();
    let ro = if b >= 2 && two {
        let (x, y) = rayon::join(|| half(0..b / 2), || half(b / 2..b));
        Rollout::concat(x, y)
    } else {
        half(0..b)
    };
    // Host arrays [B, T'].
    let mut actions = vec![0.0; b * steps * 3];
    let mut poses = vec![0.0; b * steps * 3];
    let mut logp = vec![0.0; b * steps];
    let mut values = vec![0.0; b * steps];
    let (mut std_sum, mut std_n) = (0.0f64, 0usize);
    for t in 0..steps {
        let o = &ro.outputs[t];
        let lp = to_vec(log_prob(
            ro.actions[t].clone(),
            o.mean.clone(),
            o.log_std.clone(),
        ));
        let v = to_vec(o.value.clone());
        for ls in to_vec(o.log_std.clone()) {
            std_sum += (ls as f64).exp();
            std_n += 1;
        }
        let a = to_vec(ro.actions[t].clone());
        let p = to_vec(ro.poses[t].clone());
        for s in 0..b {
            logp[s * steps + t] = lp[s];
            values[s * steps + t] = v[s];
            for c in 0..3 {
                actions[(s * steps + t) * 3 + c] = a[s * 3 + c];
                poses[(s * steps + t) * 3 + c] = p[s * 3 + c];
            }
        }
    }
    let r = step_rewards(
        batch,
        &poses,
        steps,
        pred_host,
        (d.n, d.h1, d.t),
        reward_terms(cfg),
        drivable,
    );
    let (mut adv, ret) = gae_batch(
        &r.reward,
        &values,
        steps,
        cfg.ppo.gamma as f32,
        cfg.ppo.gae_lambda as f32,
    );
    let frac = |x: &[bool]| x.iter().filter(|&&c| c).count() as f32 / x.len().max(1) as f32;
    let disp: Vec<f32> = r
        .displacement
        .iter()
        .copied()
        .filter(|d| *d > 0.0)
        .collect();
    let stats = RolloutStats {
        collision_rate: frac(&r.collision),
        offroad_rate: frac(&r.offroad),
        red_light_rate: frac(&r.red_light),
        displacement_m: disp.iter().sum::<f32>() / disp.len().max(1) as f32,
        progress_m: (0..b)
            .map(|s| poses[(s * steps + steps - 1) * 3])
            .sum::<f32>()
            / b.max(1) as f32,
        policy_std: (std_sum / std_n.max(1) as f64) as f32,
        value_explained_var: explained_variance(&values, &ret),
    };
    if cfg.ppo.normalize_advantages {
        crate::ppo::normalize(&mut adv);
    }
    Experience {
        views: ro.views,
        actions,
        logp_old: logp,
        adv,
        ret,
        reward: r.reward,
        spec,
        stats,
    }
}

/// Budget of the PPO update chunks, views x model width: the update is evaluated (and
/// backpropagated) `PPO_CHUNK_BUDGET / d_model` views at a time (64 at D = 256, one rollout step
/// of a 64-sample batch), so the autodiff graph alive at once is that of a few steps, not of all
/// B x T' views (peak memory); a narrow model keeps bigger chunks (fewer, larger ops).
pub const PPO_CHUNK_BUDGET: usize = 64 * 256;

/// Step ranges of the PPO update for a batch of `b` samples, `steps` rollout steps and model
/// width `d_model`.
pub fn ppo_chunks(b: usize, steps: usize, d_model: usize) -> Vec<std::ops::Range<usize>> {
    let views = (PPO_CHUNK_BUDGET / d_model.max(1)).max(1);
    let per = (views / b.max(1)).max(1);
    (0..steps)
        .step_by(per)
        .map(|t| t..(t + per).min(steps))
        .collect()
}

/// Host values of a PPO (partial) loss: policy, value and entropy terms, each already divided by
/// the count over all steps, so the parts of a partition of the steps add up to the whole.
pub type PpoParts = [f32; 3];

/// The PPO generator loss of pi (autodiff planner) on the collected experience's steps `range`
/// (`0..T'` gives the whole loss). Each term is a sum over the range's views divided by the
/// view count of all steps, so the losses of the chunks of [`ppo_chunks`] add up to the loss of
/// all steps at once and their gradients may be accumulated chunk by chunk.
///
/// `frozen` (the critic warm-up) is the same planner without autodiff and the batch on its
/// device: the trunk runs there and only the value head, on those features, builds a graph, so
/// the loss is the value term alone (the policy and entropy parts are reported as 0).
pub fn ppo_loss(
    planner: &Planner,
    bt: &BatchTensors,
    exp: &Experience,
    cfg: &TrainConfig,
    range: std::ops::Range<usize>,
    frozen: Option<(&Planner, &BatchTensors)>,
) -> (Tensor<1>, PpoParts) {
    let dev = bt.routes.device();
    let steps = exp.views.len();
    let b = bt.size;
    let total = (b * steps).max(1) as f64;
    let x = b * range.len();
    // Step-major order x = t * B + s, as ViewState::cat lays the views out.
    let perm = |v: &[f32], w: usize| -> Vec<f32> {
        range
            .clone()
            .flat_map(|t| (0..b).flat_map(move |s| (0..w).map(move |c| (s, t, c))))
            .map(|(s, t, c)| v[(s * steps + t) * w + c])
            .collect()
    };
    let rep = |v: &[f32]| -> Vec<f32> { range.clone().flat_map(|_| v.iter().copied()).collect() };
    let up1 = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [x]), &dev);
    let step_of = |p: &Planner, bt: &BatchTensors| {
        let d = bt.routes.device();
        let on = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [x]), &d);
        let views = ViewState::cat(
            exp.views[range.clone()]
                .iter()
                .map(|v| view_to_device(v, &d))
                .collect(),
        );
        p.generator.step(
            p.generator_backbone(cfg.ablation.backbone_sharing),
            &IvmScene::new(bt),
            &views,
            on(rep(&exp.spec.lon)),
            on(rep(&exp.spec.route_keep)),
            on(rep(&exp.spec.hist_keep)),
        )
    };
    let share = (x as f64 / total) as f32;
    let ret = up1(perm(&exp.ret, 1));
    if let Some((inner, bt_plain)) = frozen {
        let features = step_of(inner, bt_plain).features;
        let features = Tensor::<2>::from_data(features.into_data(), &dev);
        let v = planner.generator.value.forward(features).reshape([x]);
        let value = (v - ret).powi_scalar(2).mean().mul_scalar(share);
        let parts = [0.0, scalar(value.clone()), 0.0];
        return (value.mul_scalar(cfg.ppo.value_weight), parts);
    }
    let o = step_of(planner, bt);
    let actions = Tensor::<2>::from_data(TensorData::new(perm(&exp.actions, 3), [x, 3]), &dev);
    let lp_new = log_prob(actions, o.mean, o.log_std.clone());
    let policy = clipped_policy_loss(
        lp_new,
        up1(perm(&exp.logp_old, 1)),
        up1(perm(&exp.adv, 1)),
        cfg.ppo.clip as f32,
    )
    .mul_scalar(share);
    let value = (o.value - ret).powi_scalar(2).mean().mul_scalar(share);
    let ent = entropy(o.log_std).mean().mul_scalar(share);
    let parts = [
        scalar(policy.clone()),
        scalar(value.clone()),
        scalar(ent.clone()),
    ];
    let loss = policy.mul_scalar(cfg.ppo.policy_weight) + value.mul_scalar(cfg.ppo.value_weight)
        - ent.mul_scalar(cfg.ppo.entropy_weight);
    (loss, parts)
}

/// Named loss values of a PPO update from the summed parts of its chunks.
pub fn ppo_values(parts: PpoParts, exp: &Experience) -> LossValues {
    vec![
        ("ppo_policy", parts[0]),
        ("ppo_value", parts[1]),
        ("ppo_entropy", parts[2]),
        (
            "reward_mean",
            exp.reward.iter().sum::<f32>() / exp.reward.len().max(1) as f32,
        ),
        ("rollout_collision_rate", exp.stats.collision_rate),
        ("rollout_offroad_rate", exp.stats.offroad_rate),
        ("rollout_red_light_rate", exp.stats.red_light_rate),
        ("rollout_displacement_m", exp.stats.displacement_m),
        ("rollout_progress_m", exp.stats.progress_m),
        ("policy_std", exp.stats.policy_std),
        ("value_explained_var", exp.stats.value_explained_var),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explained_variance_by_hand() {
        let ret = [1.0, 2.0, 3.0, 6.0];
        assert!((explained_variance(&ret, &ret) - 1.0).abs() < 1e-6);
        // A constant prediction explains nothing, whatever the constant.
        assert!(explained_variance(&[3.0; 4], &ret).abs() < 1e-6);
        assert!(explained_variance(&[-7.0; 4], &ret).abs() < 1e-6);
        // Residuals (0, 0, 0, 2) around their mean 0.5: Var 0.75; Var(ret) = 3.5.
        let v = [1.0, 2.0, 3.0, 4.0];
        assert!((explained_variance(&v, &ret) - (1.0 - 0.75 / 3.5)).abs() < 1e-6);
        assert_eq!(explained_variance(&[0.0; 3], &[2.0; 3]), 0.0);
    }
    use crate::il::frozen_predictions;
    use crate::testkit;
    use burn::module::Module;
    use burn::optim::{GradientsAccumulator, GradientsParams};
    use burn::tensor::Device;

    #[test]
    fn chunks_partition_the_steps() {
        assert_eq!(ppo_chunks(32, 8, 256), vec![0..2, 2..4, 4..6, 6..8]);
        assert_eq!(ppo_chunks(200, 3, 256), vec![0..1, 1..2, 2..3]);
        assert_eq!(ppo_chunks(4, 8, 256), vec![0..8]);
        assert_eq!(ppo_chunks(25, 5, 256), vec![0..2, 2..4, 4..5]);
        assert_eq!(ppo_chunks(64, 8, 64), vec![0..4, 4..8]);
    }

    /// The PPO loss summed over chunks of steps, and the accumulated gradients of the chunks,
    /// equal the loss and gradient of all steps at once (what the trainer did before chunking).
    #[test]
    fn chunked_ppo_loss_and_gradients_equal_the_whole() {
        let _g = testkit::rng_lock();
        let mut cfg = TrainConfig {
            features: testkit::tiny_features(),
            ..Default::default()
        };
        cfg.model.d_model = 16;
        cfg.model.layers = 1;
        cfg.model.heads = 2;
        cfg.model.dropout = 0.0;
        cfg.ablation.horizon = 4;
        let dev = Device::flex();
        let dev_ad = dev.clone().autodiff();
        dev_ad.seed(4);
        let planner = Planner::new(&cfg, &dev_ad);
        let old = planner.valid();
        let d = Dims::from_config(&cfg.features);
        let batch = testkit::synthetic_batch(&cfg.features, 3, 5);
        let bt = BatchTensors::from_batch(&batch, &d, &dev_ad).unwrap();
        let bt_plain = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let mut rng = Rng::new(3);
        let drop = DropoutDraw::draw(&cfg, batch.size, d.l, &mut rng, true);
        let (pred, host) = frozen_predictions(&planner, &bt_plain, &dev);
        let exp = collect(
            &old,
            &bt_plain,
            &batch,
            &pred,
            &host,
            &cfg,
            &drop,
            &mut rng,
            &testkit::drivable,
        );
        let (whole, whole_parts) = ppo_loss(&planner, &bt, &exp, &cfg, 0..4, None);
        let whole_v = scalar(whole.clone());
        let g_whole = GradientsParams::from_grads(whole.backward(), &planner);
        let mut acc = GradientsAccumulator::<Planner>::new();
        let (mut sum_v, mut sum_parts) = (0.0f32, [0.0f32; 3]);
        for r in [0..1, 1..3, 3..4] {
            let (l, p) = ppo_loss(&planner, &bt, &exp, &cfg, r, None);
            sum_v += scalar(l.clone());
            sum_parts.iter_mut().zip(p).for_each(|(a, v)| *a += v);
            acc.accumulate(
                &planner,
                GradientsParams::from_grads(l.backward(), &planner),
            );
        }
        let g_sum = acc.grads();
        let close = |a: f32, b: f32| (a - b).abs() <= 1e-5 * a.abs().max(b.abs()) + 1e-6;
        assert!(close(whole_v, sum_v), "{whole_v} vs {sum_v}");
        for (a, b) in whole_parts.iter().zip(&sum_parts) {
            assert!(close(*a, *b), "{whole_parts:?} vs {sum_parts:?}");
        }
        // Gradients of a generator weight and of a policy-head weight agree element by element.
        for id in [
            planner.generator.mode_proj.weight.id,
            planner.generator.backbone.enc.lane.l1_weight_id(),
        ] {
            let a = to_vec(g_whole.get::<2>(id).expect("whole gradient"));
            let b = to_vec(g_sum.get::<2>(id).expect("chunk gradient"));
            assert_eq!(a.len(), b.len());
            let scale = a.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(scale > 0.0, "no gradient reached the weight");
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() <= 1e-4 * scale, "{x} vs {y}");
            }
        }
    }
}
