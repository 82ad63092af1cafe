//! Non-reactive transition model beta: s_0 -> every agent's future over T (one shot), L1 loss.

use burn::module::Module;
use burn::tensor::{Device, Tensor};

use super::Mlp;
use super::encoder::Backbone;
use crate::config::TrainConfig;
use crate::tensors::BatchTensors;

/// Backbone + per-agent MLP decoding T x (dx, dy, dheading) offsets from the present pose.
#[derive(Module, Debug)]
pub struct TransitionModel {
    /// Scene encoder.
    pub backbone: Backbone,
    /// Future decoder.
    pub head: Mlp,
    /// T.
    #[module(skip)]
    pub steps: usize,
}

impl TransitionModel {
    /// New model.
    pub fn new(cfg: &TrainConfig, dev: &Device) -> Self {
        let d = cfg.model.d_model;
        let t = cfg.features.future_steps;
        Self {
            backbone: Backbone::new(cfg, dev),
            head: Mlp::new(d, d, t * 3, dev),
            steps: t,
        }
    }

    /// Predicted agent futures [B, N, T, 3] in the anchor frame.
    pub fn forward(&self, bt: &BatchTensors) -> Tensor<4> {
        let [b, n, h1, _] = bt.agents.dims();
        let scene = self.backbone.encode(bt, None);
        let d = scene.tokens.dims()[2];
        let agent_tok = scene.tokens.slice([0..b, 1..1 + n, 0..d]);
        // Offsets in units of 10 m / 1 rad so a freshly initialised head starts at a useful scale.
        let scale =
            Tensor::<1>::from_floats([10.0, 10.0, 1.0], &bt.agents.device()).reshape([1, 1, 1, 3]);
        let delta: Tensor<4> = self.head.forward(agent_tok).reshape([b, n, self.steps, 3]) * scale;
        let last = bt.agents.clone().slice([0..b, 0..n, h1 - 1..h1, 0..4]);
        let xy = last.clone().slice([0..b, 0..n, 0..1, 0..2]);
        let h = last
            .clone()
            .slice([0..b, 0..n, 0..1, 3..4])
            .atan2(last.slice([0..b, 0..n, 0..1, 2..3]));
        let cur = Tensor::cat(vec![xy, h], 3);
        delta + cur
    }

    /// L1 on valid future steps: mean over valid (agent, step) of |dx| + |dy| + |dh|.
    pub fn loss(&self, pred: Tensor<4>, bt: &BatchTensors) -> Tensor<1> {
        let valid = bt.agents_future_valid.clone();
        let l1: Tensor<3> = (pred - bt.agents_future.clone())
            .abs()
            .sum_dim(3)
            .squeeze_dim(3);
        let count = valid.clone().sum().clamp_min(1.0);
        (l1 * valid).sum() / count
    }
}
