//! Inference: the transition model predicts the agents, the selector scores every mode, the
//! generator rolls every mode out with the action means, and the rule-augmented selector picks.

use burn::module::Module;
use burn::tensor::activation::softmax;
use burn::tensor::{Device, Tensor, TensorData};
use carp_cache::{Batch, Dims};

use crate::config::{ModeType, TrainConfig};
use crate::error::Result;
use crate::model::Planner;
use crate::rewards::DrivableFn;
use crate::rollout::{ViewSpec, rollout};
use crate::rule_selector::{RuleWeights, Selection, select};
use crate::tensors::{BatchTensors, to_vec};

/// Planner output for a batch.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOutput {
    /// [B, N_mode, T', 3] candidate trajectories (anchor frame).
    pub candidates: Vec<f32>,
    /// [B, N_mode] mode probabilities.
    pub mode_probs: Vec<f32>,
    /// [B, N, T, 3] predicted agents.
    pub agents: Vec<f32>,
    /// Rule-augmented choice per sample.
    pub selections: Vec<Selection>,
    /// N_mode.
    pub num_modes: usize,
    /// T'.
    pub steps: usize,
}

/// The transition model's predicted agents [B, N, T, 3] (anchor frame) for `batch`, in
/// inference mode: what [`plan`] computes first, alone (`carp eval open-loop --transition-only`).
pub fn predict_agents(
    planner: &Planner,
    batch: &Batch,
    cfg: &TrainConfig,
    dev: &Device,
) -> Result<Vec<f32>> {
    let d = Dims::from_config(&cfg.features);
    let bt = BatchTensors::from_batch(batch, &d, &dev.clone().without_autodiff())?;
    Ok(planner.valid().transition.predict_host(&bt))
}

/// Plans every sample of `batch` with `planner` (switched to inference mode) on `dev`.
pub fn plan(
    planner: &Planner,
    batch: &Batch,
    cfg: &TrainConfig,
    dev: &Device,
    drivable: DrivableFn<'_>,
) -> Result<PlanOutput> {
    let d = Dims::from_config(&cfg.features);
    let bt = BatchTensors::from_batch(batch, &d, &dev.clone().without_autodiff())?;
    let p = planner.valid();
    let agents = p.transition.predict_host(&bt);
    let pred = Tensor::<4>::from_data(
        TensorData::new(agents.clone(), [batch.size, d.n, d.t, 3]),
        &bt.agents.device(),
    );
    let sel = p.selector.forward(&bt, None, None);
    let probs = to_vec(softmax(sel.logits, 1));
    let n_lat = if cfg.ablation.mode_type == ModeType::LonLat {
        d.l
    } else {
        1
    };
    let nm = n_lat * d.lon;
    let spec = ViewSpec::all_modes(batch.size, n_lat, d.lon);
    let steps = cfg.ablation.horizon;
    let enc = p.generator_backbone(cfg.ablation.backbone_sharing);
    let ro = rollout(
        &p.generator,
        enc,
        &bt,
        &pred,
        &spec,
        steps,
        cfg.features.future_step_s as f32,
        None,
    );
    let candidates = to_vec(ro.trajectory());
    let selections = (0..batch.size)
        .map(|b| {
            let c = &candidates[b * nm * steps * 3..(b + 1) * nm * steps * 3];
            select(
                batch,
                b,
                c,
                steps,
                &probs[b * nm..(b + 1) * nm],
                &agents,
                (d.n, d.h1, d.t),
                cfg.features.future_step_s as f32,
                drivable,
                RuleWeights {
                    ttc: cfg.ablation.rule_ttc,
                    speed_limit: cfg.ablation.rule_speed_limit,
                    ..RuleWeights::default()
                },
            )
        })
        .collect();
    Ok(PlanOutput {
        candidates,
        mode_probs: probs,
        agents,
        selections,
        num_modes: nm,
        steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit;

    #[test]
    fn plans_every_mode_and_selects_a_valid_candidate() {
        let _g = testkit::rng_lock();
        let mut cfg = crate::config::TrainConfig {
            features: testkit::tiny_features(),
            ..Default::default()
        };
        cfg.model.d_model = 16;
        cfg.model.layers = 1;
        cfg.model.heads = 2;
        cfg.ablation.horizon = 4;
        let dev = Device::flex();
        let planner = Planner::new(&cfg, &dev);
        let batch = testkit::synthetic_batch(&cfg.features, 2, 8);
        let out = plan(&planner, &batch, &cfg, &dev, &testkit::drivable).unwrap();
        assert_eq!(out.num_modes, 6);
        assert_eq!(out.candidates.len(), 2 * 6 * 4 * 3);
        for b in 0..2 {
            let s: f32 = out.mode_probs[b * 6..(b + 1) * 6].iter().sum();
            assert!((s - 1.0).abs() < 1e-5);
            let sel = &out.selections[b];
            match sel.index {
                Some(i) => assert_eq!(
                    sel.trajectory,
                    out.candidates[(b * 6 + i) * 12..(b * 6 + i + 1) * 12].to_vec()
                ),
                None => assert!(sel.safe.iter().all(|s| !s)),
            }
        }
    }

    #[test]
    fn leader_clamp_reaches_every_consumer() {
        let _g = testkit::rng_lock();
        let mut cfg = crate::config::TrainConfig {
            features: testkit::tiny_features(),
            ..Default::default()
        };
        cfg.model.d_model = 16;
        cfg.model.layers = 1;
        cfg.model.heads = 2;
        cfg.ablation.horizon = 4;
        let dev = Device::flex();
        let mut planner = Planner::new(&cfg, &dev);
        let mut batch = testkit::synthetic_batch(&cfg.features, 1, 9);
        let d = Dims::from_config(&cfg.features);
        // The ego stands at the origin (4 m x 2 m); agent 0 comes from 20 m behind at 10 m/s.
        let hs = cfg.features.history_step_s as f32;
        for k in 0..d.h1 {
            let e = k * carp_cache::batch::D_A;
            batch.ego_history[e] = 0.0;
            batch.ego_history[e + 4] = 0.0;
            let tk = (k as f32 - (d.h1 - 1) as f32) * hs;
            let a = k * carp_cache::batch::D_A;
            batch.agents[a..a + 6].copy_from_slice(&[-20.0 + 10.0 * tk, 0.0, 1.0, 0.0, 10.0, 0.0]);
        }
        let x_of_agent0 = |p: &[f32]| (0..d.t).map(|k| p[k * 3]).fold(f32::MIN, f32::max);
        let raw = predict_agents(&planner, &batch, &cfg, &dev).unwrap();
        // Untrained, it predicts constant velocity: through the ego.
        assert!(x_of_agent0(&raw) > 0.0);
        planner.transition.leader_clamp = true;
        let on = predict_agents(&planner, &batch, &cfg, &dev).unwrap();
        // Capped 1 m behind the ego's rear bumper: 20 + 1.461 - 2 - 2 - 1 = 16.461 m ahead.
        assert!((x_of_agent0(&on) - (-20.0 + 16.461)).abs() < 1e-3);
        let out = plan(&planner, &batch, &cfg, &dev, &testkit::drivable).unwrap();
        assert_eq!(out.agents, on);
        let bt = BatchTensors::from_batch(&batch, &d, &dev.clone().without_autodiff()).unwrap();
        let (tensor, host) = crate::il::frozen_predictions(&planner, &bt, &dev);
        assert_eq!(host, on);
        assert_eq!(to_vec(tensor), on);
    }
}
