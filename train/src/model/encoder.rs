//! Scene encoders: PointNets for agents, lane polylines, polygons and routes, and the
//! Transformer encoder fusing agent + map tokens of s_0 under padding masks.

use burn::module::Module;
use burn::nn::activation::ActivationConfig;
use burn::nn::transformer::{TransformerEncoder, TransformerEncoderConfig};
use burn::tensor::{Bool, Device, Tensor};
use carp_cache::batch::{D_A, D_M};

use super::pointnet::PointNet;
use crate::agent_light::CHANNELS as AGENT_LIGHT;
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
    /// Lane points also carry their light as green / yellow / red indicators
    /// (`model.light_one_hot`).
    #[module(skip)]
    pub light_one_hot: bool,
    /// Agent points also carry each agent's light ahead ([`crate::agent_light`]; the ego and
    /// static objects get zeros there): the transition model's `model.agent_light`.
    #[module(skip)]
    pub agent_light: bool,
}

/// Channel of the traffic light code in a map point (the first of a lane point's three
/// D_M blocks: centre, left, right all carry the lane's code).
const LIGHT_CHANNEL: usize = 6;

impl Encoders {
    /// Encoders of width `d`; `light_one_hot` widens the lane points by three indicators.
    pub fn new(d: usize, light_one_hot: bool, dev: &Device) -> Self {
        Self::with_agent_light(d, light_one_hot, false, dev)
    }

    /// [`Self::new`], with `agent_light` widening the agent points by
    /// [`crate::agent_light::CHANNELS`].
    pub fn with_agent_light(
        d: usize,
        light_one_hot: bool,
        agent_light: bool,
        dev: &Device,
    ) -> Self {
        let lane_in = 3 * D_M + if light_one_hot { 3 } else { 0 };
        let agent_in = D_A + if agent_light { AGENT_LIGHT } else { 0 };
        Self {
            agent: PointNet::new(agent_in, d, dev),
            lane: PointNet::new(lane_in, d, dev),
            polygon: PointNet::new(D_M, d, dev),
            route: PointNet::new(D_M, d, dev),
            light_one_hot,
            agent_light,
        }
    }

    /// The lane PointNet on lane points `x` [B, E, P, 3 D_M] with validity `valid` [B, E, P],
    /// appending the light indicators when configured.
    pub fn lanes(&self, x: Tensor<4>, valid: Tensor<3>) -> (Tensor<3>, Tensor<2>) {
        let x = if self.light_one_hot {
            light_indicators(x)
        } else {
            x
        };
        self.lane.forward(x, valid)
    }
}

/// `x` [B, E, P, 3 D_M] with three channels appended: light code == 0, 1, 2 (green, yellow,
/// red) as 1 / 0 (unknown = 3 and padding's 0 codes are told apart by the validity mask).
pub fn light_indicators(x: Tensor<4>) -> Tensor<4> {
    let [b, e, p, _] = x.dims();
    let code = x
        .clone()
        .slice([0..b, 0..e, 0..p, LIGHT_CHANNEL..LIGHT_CHANNEL + 1]);
    let ind: Vec<Tensor<4>> = (0..3)
        .map(|k| code.clone().equal_elem(k as f32).float())
        .collect();
    Tensor::cat(std::iter::once(x).chain(ind).collect(), 3)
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
        Self::with_options(cfg, layers, false, dev)
    }

    /// [`Self::with_layers`], the agent points widened by their light ahead when `agent_light`
    /// (the transition model's `model.agent_light`).
    pub fn with_options(cfg: &TrainConfig, layers: usize, agent_light: bool, dev: &Device) -> Self {
        Self {
            enc: Encoders::with_agent_light(
                cfg.model.d_model,
                cfg.model.light_one_hot,
                agent_light,
                dev,
            ),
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
        let mut agents = bt.agents.clone();
        let mut statics = bt.static_objects.clone();
        if self.enc.agent_light {
            // Each agent's light on every one of its history points; zeros for the others.
            let [_, n, _, _] = agents.dims();
            let s = statics.dims()[1];
            let dev = agents.device();
            let light =
                bt.agents_light
                    .clone()
                    .unsqueeze_dim::<4>(2)
                    .expand([b, n, h1, AGENT_LIGHT]);
            agents = Tensor::cat(vec![agents, light], 3);
            ego = Tensor::cat(vec![ego, Tensor::zeros([b, h1, AGENT_LIGHT], &dev)], 2);
            statics = Tensor::cat(vec![statics, Tensor::zeros([b, s, AGENT_LIGHT], &dev)], 2);
        }
        let (ego_f, ego_v) = self
            .enc
            .agent
            .forward(ego.unsqueeze_dim(1), ego_valid.unsqueeze_dim(1));
        let (ag_f, ag_v) = self.enc.agent.forward(agents, bt.agents_valid.clone());
        let (st_f, st_v) = self.enc.agent.forward(
            statics.unsqueeze_dim(2),
            bt.static_valid.clone().unsqueeze_dim(2),
        );
        let (ln_f, ln_v) = self
            .enc
            .lanes(bt.lanes.clone(), bt.lanes_point_valid.clone());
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensors::{BatchTensors, tn, to_vec};

    #[test]
    fn light_indicators_by_hand() {
        let dev = Device::flex();
        // One element, four points whose centre blocks carry codes 0, 1, 2, 3 (green, yellow,
        // red, unknown); the other channels are their index, to see that they pass unchanged.
        let mut v = vec![];
        for code in 0..4 {
            for ch in 0..3 * D_M {
                v.push(if ch == LIGHT_CHANNEL {
                    code as f32
                } else {
                    ch as f32 + 0.5
                });
            }
        }
        let x = tn(&v, [1, 1, 4, 3 * D_M], &dev);
        let out = to_vec(light_indicators(x));
        let w = 3 * D_M + 3;
        assert_eq!(out.len(), 4 * w);
        for (code, point) in out.chunks_exact(w).enumerate() {
            assert_eq!(&point[..3 * D_M], &v[code * 3 * D_M..(code + 1) * 3 * D_M]);
            let want: Vec<f32> = (0..3).map(|k| (k == code) as u8 as f32).collect();
            assert_eq!(&point[3 * D_M..], want.as_slice(), "code {code}");
        }
    }

    #[test]
    fn light_one_hot_widens_the_lane_encoder_only() {
        let dev = Device::flex();
        let x = tn(&vec![1.0; 2 * 3 * 3 * D_M], [1, 2, 3, 3 * D_M], &dev);
        let valid = tn(&[1.0; 6], [1, 2, 3], &dev);
        for on in [false, true] {
            let enc = Encoders::new(8, on, &dev);
            let (f, e) = enc.lanes(x.clone(), valid.clone());
            assert_eq!(f.dims(), [1, 2, 8]);
            assert_eq!(to_vec(e), vec![1.0, 1.0]);
            let weights = |p: &PointNet| p.num_params();
            let extra = weights(&enc.lane) - weights(&Encoders::new(8, false, &dev).lane);
            // Three more input channels: 3 x 8 more first-layer weights.
            assert_eq!(extra, if on { 24 } else { 0 });
            assert_eq!(weights(&enc.polygon), (D_M * 8 + 8) + 2 * 8 + (8 * 8 + 8));
        }
    }

    #[test]
    fn agent_light_reaches_the_transition_model_only() {
        let _g = crate::testkit::rng_lock();
        let dev = Device::flex();
        let mut cfg = TrainConfig::default();
        cfg.model.d_model = 16;
        cfg.model.heads = 2;
        cfg.model.layers = 1;
        let d = carp_cache::Dims::from_config(&cfg.features);
        let batch = crate::testkit::synthetic_batch(&cfg.features, 2, 3);
        let bt = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        // The same batch with every agent's light ahead changed.
        let mut other = bt.clone();
        other.agents_light = other.agents_light.clone().neg() + 1.0;
        let agent_tokens = |bb: &Backbone, t: &BatchTensors| {
            let n = t.agents.dims()[1];
            to_vec(bb.encode(t, None).tokens.slice([0..2, 1..1 + n, 0..16]))
        };
        for on in [false, true] {
            cfg.model.agent_light = on;
            dev.seed(5);
            let tm = crate::model::transition::TransitionModel::new(&cfg, &dev);
            let planner_side = Backbone::new(&cfg, &dev);
            // Only the transition model's agent encoder is widened (5 inputs x 16 weights).
            let extra = tm.backbone.enc.agent.num_params() - planner_side.enc.agent.num_params();
            assert_eq!(extra, if on { AGENT_LIGHT * 16 } else { 0 });
            let (a, b) = (
                agent_tokens(&tm.backbone, &bt),
                agent_tokens(&tm.backbone, &other),
            );
            let moved = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            if on {
                assert!(
                    moved > 1e-4,
                    "the light ahead does not reach the agent tokens"
                );
            } else {
                assert_eq!(moved, 0.0, "without the flag the light ahead is not read");
            }
        }
    }
}
