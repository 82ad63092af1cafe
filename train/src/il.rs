//! Stage losses shared by IL and RL: the transition model's L1, the selector's cross-entropy +
//! side task, and the IL generator loss (L1 of the mean rollout against the expert).

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};

use crate::config::TrainConfig;
use crate::model::Planner;
use crate::model::selector::{mode_cross_entropy_over, side_task_sum};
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
    selector_loss_part(planner, bt, cfg, drop, 0..bt.size)
}

/// The selector loss of the samples `samples`, each term normalised by its count over the whole
/// batch (samples with a target; valid expert steps), so the parts of a partition of the samples
/// add up to [`selector_loss`] and their gradients may be accumulated chunk by chunk (the
/// selector's s_0 encoding of a whole batch is the biggest graph of a stage-2 step). The values
/// are the unweighted terms' shares.
pub fn selector_loss_part(
    planner: &Planner,
    bt: &BatchTensors,
    cfg: &TrainConfig,
    drop: &DropoutDraw,
    samples: std::ops::Range<usize>,
) -> (Tensor<1>, LossValues) {
    let l = bt.routes_valid.dims()[1];
    let all_targets = planner.selector.targets(bt);
    let count = all_targets.iter().filter(|&&t| t >= 0).count();
    let valid_steps = scalar(bt.ego_future_valid.clone().sum()).max(1.0);
    let whole = samples.start == 0 && samples.end == bt.size;
    let part = if whole {
        bt.clone()
    } else {
        bt.narrow(samples.clone())
    };
    let dev = part.routes.device();
    let b = part.size;
    let rk = drop.route_keep[samples.start * l..samples.end * l].to_vec();
    let rk = Tensor::<2>::from_data(TensorData::new(rk, [b, l]), &dev);
    let hk = drop.hist_keep[samples.clone()].to_vec();
    let hk = Tensor::<1>::from_data(TensorData::new(hk, [b]), &dev);
    let out = planner.selector.forward(&part, Some(rk), Some(hk));
    let targets = &all_targets[samples];
    let ce = mode_cross_entropy_over(out.logits, targets, count);
    let mut vals = vec![("selector_ce", scalar(ce.clone()))];
    let mut loss = ce;
    if cfg.ablation.selector_side_task {
        let side = side_task_sum(out.side, targets, &part).div_scalar(valid_steps);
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
    let tm = planner.transition.valid();
    let host = tm.predict_host(batch_plain);
    let [b, n, _, _] = batch_plain.agents.dims();
    let dims = [b, n, tm.steps, 3];
    (
        Tensor::from_data(TensorData::new(host.clone(), dims), dev),
        host,
    )
}

/// Budget of the IL rollout chunks, samples x model width: the autodiff graph of a T'-step
/// rollout is kept whole until its backward pass, so the batch is rolled out in chunks of
/// `IL_CHUNK_BUDGET / d_model` samples (16 at D = 256: ~1.3 GiB of graph, measured; half that
/// per lane when two lanes' graphs are alive at once) to bound peak memory, while a narrow model (whose steps are op-overhead bound, not memory bound) keeps
/// bigger chunks.
pub const IL_CHUNK_BUDGET: usize = 16 * 256;

/// Budget of the selector loss's sample chunks (32 at D = 256: ~1.3 GiB of graph, the s_0
/// encoding of 64 samples took 2.6 GiB).
pub const SELECTOR_CHUNK_BUDGET: usize = 32 * 256;

/// Sample ranges of the IL generator loss for a batch of `b` samples at width `d_model`, on
/// `lanes` lanes (each lane's graph alive at once: the budget is shared).
pub fn il_chunks(b: usize, d_model: usize, lanes: usize) -> Vec<std::ops::Range<usize>> {
    sample_chunks(b, d_model, IL_CHUNK_BUDGET / lanes.max(1))
}

/// Sample ranges of the selector loss for a batch of `b` samples at width `d_model`, on `lanes`
/// lanes.
pub fn selector_chunks(b: usize, d_model: usize, lanes: usize) -> Vec<std::ops::Range<usize>> {
    sample_chunks(b, d_model, SELECTOR_CHUNK_BUDGET / lanes.max(1))
}

/// `0..b` in consecutive ranges of `budget / d_model` samples, at least two when `b` >= 2 (the
/// parts of a step run on two lanes, one per core).
fn sample_chunks(b: usize, d_model: usize, budget: usize) -> Vec<std::ops::Range<usize>> {
    let per = (budget / d_model.max(1)).max(1).min(b.div_ceil(2).max(1));
    (0..b).step_by(per).map(|s| s..(s + per).min(b)).collect()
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
    let (loss, v) = il_generator_loss_part(planner, bt, pred, cfg, drop, 0..bt.size);
    (loss, vec![("generator_l1", v)])
}

/// The IL generator loss restricted to the rollouts of `samples`, normalised by the valid-step
/// count of the whole batch, so the parts of a partition of the samples add up to
/// [`il_generator_loss`] (each sample's rollout is independent of the others'). Returns the
/// weighted loss and its unweighted host value.
pub fn il_generator_loss_part(
    planner: &Planner,
    bt: &BatchTensors,
    pred: &Tensor<4>,
    cfg: &TrainConfig,
    drop: &DropoutDraw,
    samples: std::ops::Range<usize>,
) -> (Tensor<1>, f32) {
    let l = cfg.features.num_routes;
    let mut spec = ViewSpec::positive(bt, cfg.features.num_lon_modes);
    let keep = drop.positive_route_keep(bt, l);
    let r = samples.clone();
    spec.batch_idx = spec.batch_idx[r.clone()].to_vec();
    spec.route_idx = spec.route_idx[r.clone()].to_vec();
    spec.lon = spec.lon[r.clone()].to_vec();
    spec.route_keep = keep[r.clone()].to_vec();
    spec.hist_keep = drop.hist_keep[r.clone()].to_vec();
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
    let x = r.len();
    let gt = bt.ego_future.clone().slice([r.clone(), 0..steps, 0..3]);
    let valid_all = bt.ego_future_valid.clone().slice([0..b, 0..steps]);
    let valid = valid_all.clone().slice([r, 0..steps]);
    let l1: Tensor<2> = (traj - gt).abs().sum_dim(2).reshape([x, steps]);
    let loss = (l1 * valid).sum() / valid_all.sum().clamp_min(1.0);
    let v = scalar(loss.clone());
    (loss.mul_scalar(cfg.training.il_weight), v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit;
    use burn::optim::{GradientsAccumulator, GradientsParams};
    use carp_cache::Dims;

    #[test]
    fn il_chunks_partition_the_batch() {
        let eights: Vec<_> = (0..8).map(|i| i * 8..i * 8 + 8).collect();
        assert_eq!(il_chunks(64, 256, 1), vec![0..16, 16..32, 32..48, 48..64]);
        assert_eq!(il_chunks(40, 256, 1), vec![0..16, 16..32, 32..40]);
        assert_eq!(il_chunks(5, 256, 1), vec![0..3, 3..5]);
        assert_eq!(il_chunks(1, 256, 1), vec![0..1]);
        assert_eq!(il_chunks(64, 512, 1), eights);
        assert_eq!(il_chunks(64, 256, 2), eights);
        assert_eq!(il_chunks(64, 64, 1), vec![0..32, 32..64]);
        assert_eq!(il_chunks(64, 64, 2), vec![0..32, 32..64]);
        assert_eq!(selector_chunks(64, 256, 1), vec![0..32, 32..64]);
        assert_eq!(
            selector_chunks(64, 256, 2),
            vec![0..16, 16..32, 32..48, 48..64]
        );
        assert_eq!(selector_chunks(70, 256, 1), vec![0..32, 32..64, 64..70]);
        assert_eq!(selector_chunks(16, 64, 2), vec![0..8, 8..16]);
    }

    /// The IL generator loss summed over sample chunks, and the accumulated gradients of the
    /// chunks, equal the loss and gradient of the whole batch at once.
    #[test]
    fn chunked_il_loss_and_gradients_equal_the_whole() {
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
        cfg.ablation.mode_dropout_prob = 0.5;
        let dev = Device::flex();
        let dev_ad = dev.clone().autodiff();
        dev_ad.seed(9);
        let planner = Planner::new(&cfg, &dev_ad);
        let d = Dims::from_config(&cfg.features);
        let batch = testkit::synthetic_batch(&cfg.features, 3, 8);
        let bt = BatchTensors::from_batch(&batch, &d, &dev_ad).unwrap();
        let bt_plain = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let mut rng = Rng::new(2);
        let drop = DropoutDraw::draw(&cfg, batch.size, d.l, &mut rng, true);
        let (pred, _) = frozen_predictions(&planner, &bt_plain, &dev_ad);
        let (whole, vals) = il_generator_loss(&planner, &bt, &pred, &cfg, &drop);
        let whole_v = scalar(whole.clone());
        assert_eq!(vals[0].1 * cfg.training.il_weight as f32, whole_v);
        let g_whole = GradientsParams::from_grads(whole.backward(), &planner);
        let mut acc = GradientsAccumulator::<Planner>::new();
        let mut sum_v = 0.0f32;
        for r in [0..1, 1..3] {
            let (l, _) = il_generator_loss_part(&planner, &bt, &pred, &cfg, &drop, r);
            sum_v += scalar(l.clone());
            acc.accumulate(
                &planner,
                GradientsParams::from_grads(l.backward(), &planner),
            );
        }
        let g_sum = acc.grads();
        assert!(
            (whole_v - sum_v).abs() <= 1e-5 * whole_v.abs() + 1e-6,
            "{whole_v} vs {sum_v}"
        );
        for id in [
            planner.generator.mode_proj.weight.id,
            planner.generator.backbone.enc.lane.l1_weight_id(),
        ] {
            let a = crate::tensors::to_vec(g_whole.get::<2>(id).expect("whole gradient"));
            let b = crate::tensors::to_vec(g_sum.get::<2>(id).expect("chunk gradient"));
            let scale = a.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(scale > 0.0, "no gradient reached the weight");
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() <= 1e-4 * scale, "{x} vs {y}");
            }
        }
    }

    /// The selector loss over sample chunks (and their accumulated gradients) equals the loss
    /// of the whole batch computed by the unchunked terms, with a sample without a target and
    /// invalid expert steps in the batch (the normalisers are whole-batch counts).
    #[test]
    fn chunked_selector_loss_and_gradients_equal_the_whole() {
        use crate::model::selector::{mode_cross_entropy, side_task_loss};
        let _g = testkit::rng_lock();
        let mut cfg = TrainConfig {
            features: testkit::tiny_features(),
            ..Default::default()
        };
        cfg.model.d_model = 16;
        cfg.model.layers = 1;
        cfg.model.heads = 2;
        cfg.model.dropout = 0.0;
        cfg.ablation.mode_dropout_prob = 0.5;
        cfg.training.side_task_weight = 0.7;
        cfg.training.selector_weight = 1.3;
        let dev = Device::flex().autodiff();
        dev.seed(4);
        let planner = Planner::new(&cfg, &dev);
        let d = Dims::from_config(&cfg.features);
        let mut batch = testkit::synthetic_batch(&cfg.features, 4, 8);
        batch.mode[1] = -1;
        batch.mode_lat[1] = -1;
        batch.mode_lon[1] = -1;
        for v in &mut batch.ego_future_mask[2 * d.t + 1..3 * d.t] {
            *v = false;
        }
        let bt = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let mut rng = Rng::new(5);
        let drop = DropoutDraw::draw(&cfg, batch.size, d.l, &mut rng, true);
        // The whole batch by the unchunked terms.
        let rk = Tensor::<2>::from_data(TensorData::new(drop.route_keep.clone(), [4, d.l]), &dev);
        let hk = Tensor::<1>::from_data(TensorData::new(drop.hist_keep.clone(), [4]), &dev);
        let out = planner.selector.forward(&bt, Some(rk), Some(hk));
        let targets = planner.selector.targets(&bt);
        let ce = mode_cross_entropy(out.logits, &targets);
        let ce_v = scalar(ce.clone());
        let side = side_task_loss(out.side, &targets, &bt);
        let whole = (ce + side.mul_scalar(0.7)).mul_scalar(1.3);
        let whole_v = scalar(whole.clone());
        let g_whole = GradientsParams::from_grads(whole.backward(), &planner);
        let mut acc = GradientsAccumulator::<Planner>::new();
        let (mut sum_v, mut sum_ce) = (0.0f32, 0.0f32);
        for r in [0..1, 1..3, 3..4] {
            let (l, vals) = selector_loss_part(&planner, &bt, &cfg, &drop, r);
            sum_v += scalar(l.clone());
            sum_ce += vals[0].1;
            acc.accumulate(
                &planner,
                GradientsParams::from_grads(l.backward(), &planner),
            );
        }
        assert!(
            (whole_v - sum_v).abs() <= 1e-5 * whole_v.abs() + 1e-6,
            "{whole_v} vs {sum_v}"
        );
        assert!(
            (ce_v - sum_ce).abs() <= 1e-5 * ce_v.abs() + 1e-6,
            "{ce_v} vs {sum_ce}"
        );
        let g_sum = acc.grads();
        for id in [
            planner.selector.mode_proj.weight.id,
            planner.selector.backbone.enc.lane.l1_weight_id(),
        ] {
            let a = crate::tensors::to_vec(g_whole.get::<2>(id).expect("whole gradient"));
            let b = crate::tensors::to_vec(g_sum.get::<2>(id).expect("chunk gradient"));
            let scale = a.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(scale > 0.0, "no gradient reached the weight");
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() <= 1e-4 * scale, "{x} vs {y}");
            }
        }
    }
}
