//! Stage losses shared by IL and RL: the transition model's L1, the selector's cross-entropy +
//! side task, and the IL generator loss (L1 of the mean rollout against the expert).

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};

use crate::config::TrainConfig;
use crate::model::Planner;
use crate::model::selector::{mode_cross_entropy, side_task_loss};
use crate::rng::Rng;
use crate::rollout::{ViewSpec, rollout};
use crate::tensors::{BatchTensors, scalar};

/// Named scalar losses of one step (for metrics), in a stable order.
pub type LossValues = Vec<(&'static str, f32)>;

/// Per-sample keep flags of mode dropout ([B, L]) and ego-history dropout ([B]).
#[derive(Debug, Clone, PartialEq)]
pub struct DropoutDraw {
    /// [B, L] 1 keep / 0 drop of each route.
    pub route_keep: Vec<f32>,
    /// [B] 1 keep / 0 drop of the ego history.
    pub hist_keep: Vec<f32>,
}

impl DropoutDraw {
    /// Draws the masks for a training step (all ones when the switches are off or `train` is false).
    pub fn draw(cfg: &TrainConfig, b: usize, l: usize, rng: &mut Rng, train: bool) -> Self {
        let a = &cfg.ablation;
        let mut route_keep = vec![1.0; b * l];
        let mut hist_keep = vec![1.0; b];
        if train && a.mode_dropout {
            for s in 0..b {
                if rng.chance(a.mode_dropout_prob) {
                    route_keep[s * l..(s + 1) * l]
                        .iter_mut()
                        .for_each(|v| *v = 0.0);
                }
            }
        }
        if train && a.ego_history_dropout {
            for v in hist_keep.iter_mut() {
                if rng.chance(a.ego_history_dropout_prob) {
                    *v = 0.0;
                }
            }
        }
        Self {
            route_keep,
            hist_keep,
        }
    }

    /// Route keep flag of each sample's positive route.
    pub fn positive_route_keep(&self, bt: &BatchTensors, l: usize) -> Vec<f32> {
        bt.mode_lat
            .iter()
            .enumerate()
            .map(|(s, &m)| self.route_keep[s * l + m.max(0) as usize])
            .collect()
    }
}

/// Stage-1 loss of the transition model.
pub fn transition_loss(planner: &Planner, bt: &BatchTensors) -> (Tensor<1>, LossValues) {
    let pred = planner.transition.forward(bt);
    let l = planner.transition.loss(pred, bt);
    let v = scalar(l.clone());
    (l, vec![("transition_l1", v)])
}

/// Selector loss: CE on the positive mode + (optional) side-task L1.
pub fn selector_loss(
    planner: &Planner,
    bt: &BatchTensors,
    cfg: &TrainConfig,
    drop: &DropoutDraw,
) -> (Tensor<1>, LossValues) {
    let dev = bt.routes.device();
    let [b, l] = bt.routes_valid.dims();
    let rk = Tensor::<2>::from_data(TensorData::new(drop.route_keep.clone(), [b, l]), &dev);
    let hk = Tensor::<1>::from_data(TensorData::new(drop.hist_keep.clone(), [b]), &dev);
    let out = planner.selector.forward(bt, Some(rk), Some(hk));
    let targets = planner.selector.targets(bt);
    let ce = mode_cross_entropy(out.logits, &targets);
    let mut vals = vec![("selector_ce", scalar(ce.clone()))];
    let mut loss = ce;
    if cfg.ablation.selector_side_task {
        let side = side_task_loss(out.side, &targets, bt);
        vals.push(("selector_side", scalar(side.clone())));
        loss = loss + side.mul_scalar(cfg.training.side_task_weight);
    }
    (loss.mul_scalar(cfg.training.selector_weight), vals)
}

/// Frozen transition predictions [B, N, T, 3] as a detached tensor on `dev`.
pub fn frozen_predictions(
    planner: &Planner,
    batch_plain: &BatchTensors,
    dev: &Device,
) -> (Tensor<4>, Vec<f32>) {
    let pred = planner.transition.valid().forward(batch_plain);
    let dims = pred.dims();
    let host = crate::tensors::to_vec(pred);
    (
        Tensor::from_data(TensorData::new(host.clone(), dims), dev),
        host,
    )
}

/// IL generator loss: L1 (x, y, heading) of the mean rollout of the positive mode vs the expert,
/// over valid steps of the horizon.
pub fn il_generator_loss(
    planner: &Planner,
    bt: &BatchTensors,
    pred: &Tensor<4>,
    cfg: &TrainConfig,
    drop: &DropoutDraw,
) -> (Tensor<1>, LossValues) {
    let l = cfg.features.num_routes;
    let mut spec = ViewSpec::positive(bt, cfg.features.num_lon_modes);
    spec.route_keep = drop.positive_route_keep(bt, l);
    spec.hist_keep = drop.hist_keep.clone();
    let steps = cfg.ablation.horizon;
    let enc = planner.generator_backbone(cfg.ablation.backbone_sharing);
    let ro = rollout(
        &planner.generator,
        enc,
        bt,
        pred,
        &spec,
        steps,
        cfg.features.future_step_s as f32,
        None,
    );
    let traj = ro.trajectory();
    let b = bt.size;
    let t = bt.ego_future.dims()[1];
    let gt = bt.ego_future.clone().slice([0..b, 0..steps, 0..3]);
    let valid = bt.ego_future_valid.clone().slice([0..b, 0..steps]);
    let _ = t;
    let l1: Tensor<2> = (traj - gt).abs().sum_dim(2).reshape([b, steps]);
    let loss = (l1 * valid.clone()).sum() / valid.sum().clamp_min(1.0);
    let v = scalar(loss.clone());
    (
        loss.mul_scalar(cfg.training.il_weight),
        vec![("generator_l1", v)],
    )
}
