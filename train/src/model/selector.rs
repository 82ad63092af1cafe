//! Mode selector: N_lat x N_lon mode queries (route feature ⊕ longitudinal scalar j/N_lon,
//! Linear 2D -> D) cross-attending to the s_0 memory, an MLP scoring each mode, and the side
//! task regressing the ego trajectory.

use burn::module::Module;
use burn::nn::activation::ActivationConfig;
use burn::nn::transformer::{TransformerDecoder, TransformerDecoderConfig};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Int, Tensor, TensorData};

use super::Mlp;
use super::encoder::Backbone;
use crate::config::{ModeType, TrainConfig};
use crate::tensors::BatchTensors;

/// Decoder config shared by the selector and the generator.
pub fn decoder_config(cfg: &TrainConfig) -> TransformerDecoderConfig {
    let m = &cfg.model;
    TransformerDecoderConfig::new(m.d_model, m.d_model * m.ff_mult, m.heads, m.layers)
        .with_dropout(m.dropout)
        .with_norm_first(true)
        .with_activation(ActivationConfig::Relu)
}

/// Longitudinal mode features [N_lon, D]: row j is j / N_lon repeated over D.
pub fn lon_features(n_lon: usize, d: usize, dev: &Device) -> Tensor<2> {
    let v: Vec<f32> = (0..n_lon)
        .flat_map(|j| std::iter::repeat_n(j as f32 / n_lon as f32, d))
        .collect();
    Tensor::from_data(TensorData::new(v, [n_lon, d]), dev)
}

/// Selector outputs.
#[derive(Debug, Clone)]
pub struct SelectorOutput {
    /// [B, N_mode] logits (invalid modes at -1e4).
    pub logits: Tensor<2>,
    /// [B, N_mode, T, 3] side-task trajectories.
    pub side: Tensor<4>,
}

/// The mode selector.
#[derive(Module, Debug)]
pub struct ModeSelector {
    /// s_0 encoder (shared with the generator under backbone sharing).
    pub backbone: Backbone,
    /// Linear(2D -> D) of the concatenated mode.
    pub mode_proj: Linear,
    /// Query-based decoder.
    pub decoder: TransformerDecoder,
    /// Score head.
    pub score: Mlp,
    /// Side-task head (ego trajectory).
    pub side: Mlp,
    /// Lon-Lat (true) or Lon-only modes.
    #[module(skip)]
    pub lon_lat: bool,
    /// N_lon.
    #[module(skip)]
    pub n_lon: usize,
    /// T.
    #[module(skip)]
    pub steps: usize,
}

impl ModeSelector {
    /// New selector.
    pub fn new(cfg: &TrainConfig, dev: &Device) -> Self {
        let d = cfg.model.d_model;
        Self {
            backbone: Backbone::new(cfg, dev),
            mode_proj: LinearConfig::new(2 * d, d).init(dev),
            decoder: decoder_config(cfg).init(dev),
            score: Mlp::new(d, d, 1, dev),
            side: Mlp::new(d, d, cfg.features.future_steps * 3, dev),
            lon_lat: cfg.ablation.mode_type == ModeType::LonLat,
            n_lon: cfg.features.num_lon_modes,
            steps: cfg.features.future_steps,
        }
    }

    /// Scores every mode; `route_keep` [B, L] (1 keep, 0 dropped) is mode dropout.
    pub fn forward(
        &self,
        bt: &BatchTensors,
        route_keep: Option<Tensor<2>>,
        ego_keep: Option<Tensor<1>>,
    ) -> SelectorOutput {
        let dev = bt.routes.device();
        let scene = self.backbone.encode(bt, ego_keep);
        let [b, _, d] = scene.tokens.dims();
        let lon = lon_features(self.n_lon, d, &dev);
        let (route_f, mode_valid, lat) = if self.lon_lat {
            let (rf, rv) = self
                .backbone
                .enc
                .route
                .forward(bt.routes.clone(), bt.routes_point_valid.clone());
            let rf = match route_keep {
                Some(k) => rf * k.unsqueeze_dim(2),
                None => rf,
            };
            let l = rf.dims()[1];
            let mv: Tensor<2> = rv
                .unsqueeze_dim::<3>(2)
                .repeat_dim(2, self.n_lon)
                .reshape([b, l * self.n_lon]);
            (rf, mv, l)
        } else {
            (
                Tensor::zeros([b, 1, d], &dev),
                Tensor::ones([b, self.n_lon], &dev),
                1,
            )
        };
        let rf4 = route_f.unsqueeze_dim::<4>(2).repeat_dim(2, self.n_lon);
        let lon4 = lon
            .reshape([1, 1, self.n_lon, d])
            .repeat_dim(0, b)
            .repeat_dim(1, lat);
        let q = self
            .mode_proj
            .forward(Tensor::cat(vec![rf4, lon4], 3))
            .reshape([b, lat * self.n_lon, d]);
        let out = super::layers::decode(&self.decoder, q, scene.tokens, Some(scene.pad));
        let nm = lat * self.n_lon;
        let logits: Tensor<2> = self.score.forward(out.clone()).reshape([b, nm]);
        let logits = logits.mask_fill(mode_valid.lower_elem(0.5), -1e4);
        let side = self.side.forward(out).reshape([b, nm, self.steps, 3]);
        SelectorOutput { logits, side }
    }

    /// Positive mode per sample for this selector's mode type (-1 = excluded).
    pub fn targets(&self, bt: &BatchTensors) -> Vec<i64> {
        if self.lon_lat {
            bt.mode.clone()
        } else {
            bt.mode_lon.clone()
        }
    }
}

/// Cross-entropy of the positive mode, averaged over samples whose target is >= 0.
pub fn mode_cross_entropy(logits: Tensor<2>, targets: &[i64]) -> Tensor<1> {
    let count = targets.iter().filter(|&&t| t >= 0).count().max(1);
    mode_cross_entropy_over(logits, targets, count)
}

/// The summed cross-entropy of the samples with a target divided by `count` (the count of a
/// whole batch when `logits` holds a chunk of it, so the chunks' losses add up).
pub fn mode_cross_entropy_over(logits: Tensor<2>, targets: &[i64], count: usize) -> Tensor<1> {
    let dev = logits.device();
    let b = targets.len();
    let idx: Vec<i64> = targets.iter().map(|&t| t.max(0)).collect();
    let w: Vec<f32> = targets
        .iter()
        .map(|&t| if t >= 0 { 1.0 } else { 0.0 })
        .collect();
    let idx = Tensor::<2, Int>::from_data(TensorData::new(idx, [b, 1]), &dev);
    let w = Tensor::<1>::from_data(TensorData::new(w, [b]), &dev);
    let lp: Tensor<1> = log_softmax(logits, 1).gather(1, idx).reshape([b]);
    (lp * w).sum().neg().div_scalar(count.max(1) as f32)
}

/// Side-task L1 of the positive mode's trajectory vs the expert (valid steps), over samples
/// with a target (samples without one use mode 0).
pub fn side_task_loss(side: Tensor<4>, targets: &[i64], bt: &BatchTensors) -> Tensor<1> {
    let valid = bt.ego_future_valid.clone().sum().clamp_min(1.0);
    side_task_sum(side, targets, bt) / valid
}

/// The side-task L1 summed over the valid steps (not normalised): a chunk's share of
/// [`side_task_loss`] is this divided by the whole batch's valid-step count.
pub fn side_task_sum(side: Tensor<4>, targets: &[i64], bt: &BatchTensors) -> Tensor<1> {
    let [b, _, t, _] = side.dims();
    let dev = side.device();
    let idx: Vec<i64> = targets.iter().map(|&m| m.max(0)).collect();
    let idx = Tensor::<1, Int>::from_data(TensorData::new(idx, [b]), &dev)
        .reshape([b, 1, 1, 1])
        .repeat_dim(2, t)
        .repeat_dim(3, 3);
    let traj: Tensor<3> = side.gather(1, idx).reshape([b, t, 3]);
    let valid = bt.ego_future_valid.clone();
    let l1: Tensor<2> = (traj - bt.ego_future.clone())
        .abs()
        .sum_dim(2)
        .reshape([b, t]);
    (l1 * valid).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensors::{scalar, t2};

    #[test]
    fn cross_entropy_two_modes_by_hand() {
        let dev = Device::flex();
        // Sample 0: logits (0, ln 3) -> p = (1/4, 3/4); target 1 -> -ln 0.75 = 0.2876821.
        // Sample 1: logits (2, 2), target 0 -> ln 2 = 0.6931472. Sample 2: target -1, excluded.
        let logits = t2(&[0.0, 3f32.ln(), 2.0, 2.0, 50.0, -50.0], [3, 2], &dev);
        let ce = scalar(mode_cross_entropy(logits, &[1, 0, -1]));
        assert!(
            (ce - (0.287_682_1 + std::f32::consts::LN_2) / 2.0).abs() < 1e-5,
            "{ce}"
        );
    }

    #[test]
    fn lon_features_rows() {
        let f = crate::tensors::to_vec(lon_features(4, 3, &Device::flex()));
        assert_eq!(
            f,
            vec![
                0.0, 0.0, 0.0, 0.25, 0.25, 0.25, 0.5, 0.5, 0.5, 0.75, 0.75, 0.75
            ]
        );
    }
}
