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
use crate::rollout::{ViewSpec, rollout, view_to_device};
use crate::tensors::{BatchTensors, scalar, to_vec};

/// Reward switches from the config.
pub fn reward_terms(cfg: &TrainConfig) -> RewardTerms {
    RewardTerms {
        displacement: cfg.ablation.reward_displacement,
        collision: cfg.ablation.reward_collision,
        drivable: cfg.ablation.reward_drivable,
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
    let ro = rollout(
        &old.generator,
        enc,
        bt_plain,
        pred_plain,
        &spec,
        steps,
        cfg.features.future_step_s as f32,
        Some(&noise),
    );
    // Host arrays [B, T'].
    let mut actions = vec![0.0; b * steps * 3];
    let mut poses = vec![0.0; b * steps * 3];
    let mut logp = vec![0.0; b * steps];
    let mut values = vec![0.0; b * steps];
    for t in 0..steps {
        let o = &ro.outputs[t];
        let lp = to_vec(log_prob(
            ro.actions[t].clone(),
            o.mean.clone(),
            o.log_std.clone(),
        ));
        let v = to_vec(o.value.clone());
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
    }
}

/// The PPO generator loss of pi (autodiff planner) on the collected experience.
pub fn ppo_loss(
    planner: &Planner,
    bt: &BatchTensors,
    exp: &Experience,
    cfg: &TrainConfig,
) -> (Tensor<1>, LossValues) {
    let dev = bt.routes.device();
    let steps = exp.views.len();
    let b = bt.size;
    let x = b * steps;
    // Step-major order x = t * B + s, as ViewState::cat lays the views out.
    let views = ViewState::cat(exp.views.iter().map(|v| view_to_device(v, &dev)).collect());
    let perm = |v: &[f32], w: usize| -> Vec<f32> {
        (0..steps)
            .flat_map(|t| (0..b).flat_map(move |s| (0..w).map(move |c| (s, t, c))))
            .map(|(s, t, c)| v[(s * steps + t) * w + c])
            .collect()
    };
    let rep = |v: &[f32]| -> Vec<f32> { (0..steps).flat_map(|_| v.iter().copied()).collect() };
    let up1 = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [x]), &dev);
    let actions = Tensor::<2>::from_data(TensorData::new(perm(&exp.actions, 3), [x, 3]), &dev);
    let scene = IvmScene::new(bt);
    let enc = planner.generator_backbone(cfg.ablation.backbone_sharing);
    let o = planner.generator.step(
        enc,
        &scene,
        &views,
        up1(rep(&exp.spec.lon)),
        up1(rep(&exp.spec.route_keep)),
        up1(rep(&exp.spec.hist_keep)),
    );
    let lp_new = log_prob(actions, o.mean, o.log_std.clone());
    let policy = clipped_policy_loss(
        lp_new,
        up1(perm(&exp.logp_old, 1)),
        up1(perm(&exp.adv, 1)),
        cfg.ppo.clip as f32,
    );
    let value = (o.value - up1(perm(&exp.ret, 1))).powi_scalar(2).mean();
    let ent = entropy(o.log_std).mean();
    let vals = vec![
        ("ppo_policy", scalar(policy.clone())),
        ("ppo_value", scalar(value.clone())),
        ("ppo_entropy", scalar(ent.clone())),
        (
            "reward_mean",
            exp.reward.iter().sum::<f32>() / exp.reward.len().max(1) as f32,
        ),
    ];
    let loss = policy.mul_scalar(cfg.ppo.policy_weight) + value.mul_scalar(cfg.ppo.value_weight)
        - ent.mul_scalar(cfg.ppo.entropy_weight);
    (loss, vals)
}
