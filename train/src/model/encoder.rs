//! Scene encoders: PointNets for agents, lane polylines, polygons and routes, and the
//! Transformer encoder fusing agent + map tokens of s_0 under padding masks.

use burn::module::Module;
use burn::nn::activation::ActivationConfig;
use burn::nn::transformer::{TransformerEncoder, TransformerEncoderConfig};
use burn::tensor::{Bool, Device, Tensor};
use carp_cache::batch::{D_A, D_M};

use super::pointnet::PointNet;
use crate::config::TrainConfig;
use crate::tensors::BatchTensors;

/// The four PointNet encoders of the paper.
#[derive(Module, Debug)]
pub struct Encoders {
    /// Agent poses (D_A per point; history frames as points).
    pub agent: PointNet,
    /// Lane polylines (3 D_M per point: centre, left, right).
    pub lane: PointNet,
    /// Polygons (D_M per point).
    pub polygon: PointNet,
    /// Routes (D_M per point).
    pub route: PointNet,
}

impl Encoders {
    /// Encoders of width `d`.
    pub fn new(d: usize, dev: &Device) -> Self {
        Self {
            agent: PointNet::new(D_A, d, dev),
            lane: PointNet::new(3 * D_M, d, dev),
            polygon: PointNet::new(D_M, d, dev),
            route: PointNet::new(D_M, d, dev),
        }
    }
}

/// Encoded s_0: fused tokens [B, 1 + N + S + M + P, D] (ego first) and the padding mask
/// (true = padded, burn's convention).
#[derive(Debug, Clone)]
pub struct SceneTokens {
    /// Tokens after the Transformer encoder.
    pub tokens: Tensor<3>,
    /// [B, L] true = padded.
    pub pad: Tensor<2, Bool>,
}

/// PointNets + Transformer encoder over s_0.
#[derive(Module, Debug)]
pub struct Backbone {
    /// PointNet encoders.
    pub enc: Encoders,
    /// Self-attention fusion.
    pub fusion: TransformerEncoder,
}

/// Transformer encoder config of `layers` layers from the model config (ReLU, dropout as
/// configured).
pub fn encoder_config(cfg: &TrainConfig, layers: usize) -> TransformerEncoderConfig {
    let m = &cfg.model;
    TransformerEncoderConfig::new(m.d_model, m.d_model * m.ff_mult, m.heads, layers)
        .with_dropout(m.dropout)
        .with_norm_first(true)
        .with_activation(ActivationConfig::Relu)
}

impl Backbone {
    /// New backbone with `model.layers` encoder layers.
    pub fn new(cfg: &TrainConfig, dev: &Device) -> Self {
        Self::with_layers(cfg, cfg.model.layers, dev)
    }

    /// New backbone with `layers` encoder layers (the transition model's may differ).
    pub fn with_layers(cfg: &TrainConfig, layers: usize, dev: &Device) -> Self {
        Self {
            enc: Encoders::new(cfg.model.d_model, dev),
            fusion: encoder_config(cfg, layers).init(dev),
        }
    }

    /// Encodes s_0; `ego_keep` [B] (1 keep, 0 drop) implements ego-history dropout.
    pub fn encode(&self, bt: &BatchTensors, ego_keep: Option<Tensor<1>>) -> SceneTokens {
        let [b, h1, _] = bt.ego_history.dims();
        let mut ego = bt.ego_history.clone();
        let mut ego_valid = bt.ego_history_valid.clone();
        if let Some(keep) = ego_keep {
            // Dropped samples keep only the present frame with zero velocity.
            let k3 = keep.clone().reshape([b, 1, 1]);
            let vel_mask = Tensor::<1>::from_floats(
                [1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0],
                &ego.device(),
            )
            .reshape([1, 1, D_A]);
            let dropped = ego.clone() * vel_mask;
            ego = ego.clone() * k3.clone() + dropped * (k3.neg() + 1.0);
            let present = Tensor::<2>::zeros([1, h1], &ego.device())
                .slice_assign([0..1, h1 - 1..h1], Tensor::ones([1, 1], &ego.device()));
            let k2 = keep.reshape([b, 1]);
            ego_valid = ego_valid.clone() * k2.clone() + ego_valid * present * (k2.neg() + 1.0);
        }
        let (ego_f, ego_v) = self
            .enc
            .agent
            .forward(ego.unsqueeze_dim(1), ego_valid.unsqueeze_dim(1));
        let (ag_f, ag_v) = self
            .enc
            .agent
            .forward(bt.agents.clone(), bt.agents_valid.clone());
        let (st_f, st_v) = self.enc.agent.forward(
            bt.static_objects.clone().unsqueeze_dim(2),
            bt.static_valid.clone().unsqueeze_dim(2),
        );
        let (ln_f, ln_v) = self
            .enc
            .lane
            .forward(bt.lanes.clone(), bt.lanes_point_valid.clone());
        let (pg_f, pg_v) = self
            .enc
            .polygon
            .forward(bt.polygons.clone(), bt.polygons_point_valid.clone());
        let tokens = Tensor::cat(vec![ego_f, ag_f, st_f, ln_f, pg_f], 1);
        let valid = Tensor::cat(vec![ego_v, ag_v, st_v, ln_v, pg_v], 1);
        let pad = valid.lower_elem(0.5);
        let tokens = super::layers::encode(&self.fusion, tokens, Some(pad.clone()));
        SceneTokens { tokens, pad }
    }
}
