//! Autoregressive trajectory generator: at every step the IVM view of the current state is
//! encoded (PointNets, then the backbone's self-attention fusion), a mode query (route feature ⊕ j/N_lon, or a learned query for vanilla
//! autoregression) cross-attends to it, and a Gaussian policy head (mean, log-std of the next
//! pose x, y, heading) and a value head read the result.

use burn::module::Module;
use burn::nn::transformer::TransformerDecoder;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Tensor};

use super::Mlp;
use super::encoder::Backbone;
use super::ivm::{IvmOptions, IvmScene, ViewState, view_tokens};
use super::selector::decoder_config;
use crate::config::{Autoregression, ModeType, TrainConfig};

/// Units of the raw policy outputs (x m, y m, heading rad per step), so a fresh head starts at
/// a useful scale.
pub const ACTION_SCALE: [f32; 3] = [5.0, 1.0, 0.2];

/// Offset of the raw log-std (ln 0.2): initial exploration of a fifth of an action unit.
pub const INIT_LOG_STD: f32 = -1.609_438;

/// Policy and value at one set of views.
#[derive(Debug, Clone)]
pub struct StepOutput {
    /// [X, 3] action mean.
    pub mean: Tensor<2>,
    /// [X, 3] action log-std.
    pub log_std: Tensor<2>,
    /// [X] value.
    pub value: Tensor<1>,
    /// [X, D] decoder output both heads read (for a value-only update on frozen features).
    pub features: Tensor<2>,
}

/// The generator network.
#[derive(Module, Debug)]
pub struct Generator {
    /// Own PointNets + self-attention fusion (unused under backbone sharing, where the
    /// selector's backbone encodes the views: "the same backbone network architecture").
    pub backbone: Backbone,
    /// Linear(2D -> D) of the mode query.
    pub mode_proj: Linear,
    /// Learned query of vanilla autoregression.
    pub vanilla_query: Linear,
    /// Query-based decoder.
    pub decoder: TransformerDecoder,
    /// Policy head (3 means + 3 log-stds).
    pub policy: Mlp,
    /// Value head.
    pub value: Mlp,
    /// IVM options.
    #[module(skip)]
    pub ivm: IvmOptions,
    /// Consistent (true) or vanilla autoregression.
    #[module(skip)]
    pub consistent: bool,
    /// Lon-Lat (true) or Lon-only modes.
    #[module(skip)]
    pub lon_lat: bool,
    /// Log-std clamp.
    #[module(skip)]
    pub log_std_range: (f32, f32),
    /// Value head on a gradient-stopped decoder output (`ppo.value_detach`).
    #[module(skip)]
    pub value_detach: bool,
}

impl Generator {
    /// New generator.
    pub fn new(cfg: &TrainConfig, dev: &Device) -> Self {
        let d = cfg.model.d_model;
        let f = &cfg.features;
        let a = &cfg.ablation;
        let km = f.knn_map;
        let total = (f.num_map_lanes + f.num_map_polygons).max(1);
        let k_lanes = ((km * f.num_map_lanes + total / 2) / total)
            .min(f.num_map_lanes)
            .max(1.min(f.num_map_lanes));
        let k_polys = km.saturating_sub(k_lanes).min(f.num_map_polygons);
        let (window, history_stride) =
            IvmOptions::window_for(f.history_frames, f.history_step_s, f.future_step_s);
        Self {
            backbone: Backbone::new(cfg, dev),
            mode_proj: LinearConfig::new(2 * d, d).init(dev),
            vanilla_query: LinearConfig::new(1, d).init(dev),
            decoder: decoder_config(cfg).init(dev),
            policy: Mlp::new(d, d, 6, dev),
            value: Mlp::new(d, d, 1, dev),
            ivm: IvmOptions {
                transform: a.coord_transform,
                knn: a.knn,
                ka: f.knn_agents.max(1).min(f.num_agents),
                k_lanes,
                k_polys: k_polys.max(1.min(f.num_map_polygons)),
                kr: f.knn_route_points.max(1),
                window,
                history_stride,
            },
            consistent: a.autoregression == Autoregression::Consistent,
            lon_lat: a.mode_type == ModeType::LonLat,
            log_std_range: (cfg.model.log_std_min as f32, cfg.model.log_std_max as f32),
            value_detach: cfg.ppo.value_detach,
        }
    }

    /// Policy and value for views `view` with longitudinal scalars `lon` [X] (j / N_lon),
    /// route keep flags `route_keep` [X] (mode dropout) and ego-history keep flags [X].
    pub fn step(
        &self,
        bb: &Backbone,
        scene: &IvmScene,
        view: &ViewState,
        lon: Tensor<1>,
        route_keep: Tensor<1>,
        hist_keep: Tensor<1>,
    ) -> StepOutput {
        let x = view.batch_idx.len();
        let dev = view.ego_pose.device();
        let tok = view_tokens(scene, view, &self.ivm, hist_keep);
        let enc = &bb.enc;
        let (ego_f, ego_v) = enc.agent.forward(tok.ego.0, tok.ego.1);
        let (ag_f, ag_v) = enc.agent.forward(tok.agents.0, tok.agents.1);
        let (ln_f, ln_v) = enc.lanes(tok.lanes.0, tok.lanes.1);
        let (pg_f, pg_v) = enc.polygon.forward(tok.polys.0, tok.polys.1);
        let d = ego_f.dims()[2];
        let memory = Tensor::cat(vec![ego_f, ag_f, ln_f, pg_f], 1);
        let pad = Tensor::cat(vec![ego_v, ag_v, ln_v, pg_v], 1).lower_elem(0.5);
        // Fuse the view's tokens by self-attention as the s_0 backbone does (the ego token is
        // always valid, so no row is fully padded).
        let memory = super::layers::encode(&bb.fusion, memory, Some(pad.clone()));
        let query = if self.consistent {
            let route = if self.lon_lat {
                let (rf, _) = enc.route.forward(tok.route.0, tok.route.1);
                rf * route_keep.reshape([x, 1, 1])
            } else {
                Tensor::zeros([x, 1, d], &dev)
            };
            let lon_f = lon.reshape([x, 1, 1]).repeat_dim(2, d);
            self.mode_proj.forward(Tensor::cat(vec![route, lon_f], 2))
        } else {
            self.vanilla_query.forward(Tensor::ones([x, 1, 1], &dev))
        };
        let out: Tensor<2> =
            super::layers::decode(&self.decoder, query, memory, Some(pad)).reshape([x, d]);
        let p = self.policy.forward(out.clone());
        // Actions in units of ACTION_SCALE (metres, metres, radians) per step.
        let scale = Tensor::<1>::from_floats(ACTION_SCALE, &dev).reshape([1, 3]);
        let mean = p.clone().slice([0..x, 0..3]) * scale.clone();
        // A fresh head (raw log-std ~ 0) explores with std = 0.2 units.
        let log_std = (p.slice([0..x, 3..6]) + INIT_LOG_STD)
            .clamp(self.log_std_range.0, self.log_std_range.1)
            + scale.log();
        let value_in = if self.value_detach {
            out.clone().detach()
        } else {
            out.clone()
        };
        let value = self.value.forward(value_in).reshape([x]);
        StepOutput {
            mean,
            log_std,
            value,
            features: out,
        }
    }
}

/// Next ego pose from an action: the pose in the ego frame (IVM transform on) or in the anchor
/// frame (transform off).
pub fn apply_action(ego: Tensor<2>, action: Tensor<2>, transform: bool) -> Tensor<2> {
    if !transform {
        return action;
    }
    let x = ego.dims()[0];
    let c = |t: &Tensor<2>, i: usize| t.clone().slice([0..x, i..i + 1]);
    let (h, ax, ay) = (c(&ego, 2), c(&action, 0), c(&action, 1));
    let (co, si) = (h.clone().cos(), h.clone().sin());
    let nx = c(&ego, 0) + ax.clone() * co.clone() - ay.clone() * si.clone();
    let ny = c(&ego, 1) + ax * si + ay * co;
    Tensor::cat(vec![nx, ny, h + c(&action, 2)], 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensors::{tn, to_vec};

    #[test]
    fn action_in_ego_frame() {
        let dev = Device::flex();
        // Ego at (1, 2) heading 90 deg, action (2, 1, 0.5): 2 m ahead (+y), 1 m left (-x).
        let ego = tn(&[1.0, 2.0, std::f32::consts::FRAC_PI_2], [1, 3], &dev);
        let a = tn(&[2.0, 1.0, 0.5], [1, 3], &dev);
        let n = to_vec(apply_action(ego.clone(), a.clone(), true));
        let want = [0.0, 4.0, std::f32::consts::FRAC_PI_2 + 0.5];
        for i in 0..3 {
            assert!((n[i] - want[i]).abs() < 1e-5, "{n:?}");
        }
        assert_eq!(to_vec(apply_action(ego, a, false)), vec![2.0, 1.0, 0.5]);
    }
}
