//! Non-reactive transition model beta: s_0 -> every agent's future over T (one shot), L1 loss.
//!
//! The head predicts a residual on top of constant-velocity extrapolation of each agent's present
//! state, in the agent's own frame (x along its heading). The paper only says the agent features
//! "are decoded into future trajectories" (§3.2); decoding them as a correction to constant
//! velocity means a fresh or under-trained model starts at the constant-velocity baseline instead
//! of having to learn velocity integration from anchor-frame coordinates (which it did not within
//! CPU-scale budgets: agent ADE 8.7 m vs 3.1 m for constant velocity).

use burn::module::Module;
use burn::tensor::{Device, Tensor};

use super::Mlp;
use super::encoder::Backbone;
use crate::config::TrainConfig;
use crate::tensors::BatchTensors;

/// Backbone + per-agent MLP decoding T x (dx, dy, dheading) residuals, in the agent's frame, on
/// top of the constant-velocity extrapolation of its present pose.
#[derive(Module, Debug)]
pub struct TransitionModel {
    /// Scene encoder.
    pub backbone: Backbone,
    /// Future decoder.
    pub head: Mlp,
    /// T.
    #[module(skip)]
    pub steps: usize,
    /// Seconds per future step (for the constant-velocity extrapolation).
    #[module(skip)]
    pub dt: f32,
    /// Followers kept behind their leaders in [`Self::predict_host`] (`model.leader_clamp`).
    #[module(skip)]
    pub leader_clamp: bool,
    /// Vehicles moved onto lane centre lines in [`Self::predict_host`] (`model.lane_snap`).
    #[module(skip)]
    pub lane_snap: bool,
}

impl TransitionModel {
    /// New model.
    pub fn new(cfg: &TrainConfig, dev: &Device) -> Self {
        let d = cfg.model.d_model;
        let t = cfg.features.future_steps;
        Self {
            backbone: Backbone::with_options(
                cfg,
                cfg.model.transition_encoder_layers(),
                cfg.model.agent_light,
                dev,
            ),
            head: Mlp::new(d, d, t * 3, dev),
            steps: t,
            dt: cfg.features.future_step_s as f32,
            leader_clamp: cfg.model.leader_clamp,
            lane_snap: cfg.model.lane_snap,
        }
    }

    /// The model with the head's output layer zeroed, so that before any training it predicts
    /// exactly constant velocity and training moves it from there (a randomly initialised output
    /// layer adds metres of noise at 8 s, which a CPU-scale budget does not train away).
    pub fn with_zero_residual(mut self) -> Self {
        fn zero<const D: usize>(t: Tensor<D>) -> Tensor<D> {
            let z = t.zeros_like();
            if t.is_require_grad() {
                z.require_grad()
            } else {
                z
            }
        }
        let l2 = &mut self.head.l2;
        l2.weight = l2.weight.clone().map(zero);
        l2.bias = l2.bias.take().map(|b| b.map(zero));
        self
    }

    /// Predicted agent futures [B, N, T, 3] in the anchor frame: constant velocity (the last
    /// history frame's velocity, heading kept) plus the head's residual rotated out of the agent
    /// frame. Residual units grow with the horizon (k m and 0.1 k rad at step k) since the
    /// deviation from constant velocity does.
    pub fn forward(&self, bt: &BatchTensors) -> Tensor<4> {
        let [b, n, h1, _] = bt.agents.dims();
        let dev = bt.agents.device();
        let scene = self.backbone.encode(bt, None);
        let d = scene.tokens.dims()[2];
        let t = self.steps;
        let agent_tok = scene.tokens.slice([0..b, 1..1 + n, 0..d]);
        let units: Vec<f32> = (1..=t)
            .flat_map(|k| [k as f32, k as f32, 0.1 * k as f32])
            .collect();
        let units = Tensor::<1>::from_floats(units.as_slice(), &dev).reshape([1, 1, t, 3]);
        let delta: Tensor<4> = self.head.forward(agent_tok).reshape([b, n, t, 3]) * units;
        let last = bt.agents.clone().slice([0..b, 0..n, h1 - 1..h1, 0..6]);
        let ch = |i: usize| last.clone().slice([0..b, 0..n, 0..1, i..i + 1]);
        let (cos, sin) = (ch(2), ch(3));
        let h = sin.clone().atan2(cos.clone());
        // Unit heading vector (the cache stores cos/sin; renormalise against quantisation).
        let norm = (cos.clone().powi_scalar(2) + sin.clone().powi_scalar(2))
            .sqrt()
            .clamp_min(1e-6);
        let (c, s) = (cos / norm.clone(), sin / norm);
        let time: Vec<f32> = (1..=t).map(|k| k as f32 * self.dt).collect();
        let time = Tensor::<1>::from_floats(time.as_slice(), &dev).reshape([1, 1, t, 1]);
        let cv_x = ch(0) + ch(4) * time.clone();
        let cv_y = ch(1) + ch(5) * time;
        let dx = delta.clone().slice([0..b, 0..n, 0..t, 0..1]);
        let dy = delta.clone().slice([0..b, 0..n, 0..t, 1..2]);
        let dh = delta.slice([0..b, 0..n, 0..t, 2..3]);
        let x = cv_x + dx.clone() * c.clone() - dy.clone() * s.clone();
        let y = cv_y + dx * s + dy * c;
        Tensor::cat(vec![x, y, dh + h], 3)
    }

    /// [`Self::forward`] read back to the host, vehicles moved onto lane centre lines when
    /// `model.lane_snap` ([`crate::lane_snap`]), then each follower kept behind its leader when
    /// `model.leader_clamp` ([`crate::leader_clamp`]): the predictions every consumer sees (the
    /// loss alone reads [`Self::forward`]).
    pub fn predict_host(&self, bt: &BatchTensors) -> Vec<f32> {
        let pred = self.forward(bt);
        let [b, n, t, _] = pred.dims();
        let mut host = crate::tensors::to_vec(pred);
        if self.lane_snap {
            let [_, m, np, _] = bt.lanes.dims();
            let (agents, agents_valid) = (
                crate::tensors::to_vec(bt.agents.clone()),
                crate::tensors::to_vec(bt.agents_valid.clone()),
            );
            let (lanes, lanes_valid) = (
                crate::tensors::to_vec(bt.lanes.clone()),
                crate::tensors::to_vec(bt.lanes_point_valid.clone()),
            );
            let sc = crate::lane_snap::Scene {
                agents: &agents,
                agents_valid: &agents_valid,
                lanes: &lanes,
                lanes_valid: &lanes_valid,
            };
            let h1 = bt.agents.dims()[2];
            crate::lane_snap::snap_to_lanes(sc, (b, n, h1, t, m, np), &mut host);
        }
        if self.leader_clamp {
            let h1 = bt.agents.dims()[2];
            let (agents, agents_valid) = (
                crate::tensors::to_vec(bt.agents.clone()),
                crate::tensors::to_vec(bt.agents_valid.clone()),
            );
            let (ego, ego_valid) = (
                crate::tensors::to_vec(bt.ego_history.clone()),
                crate::tensors::to_vec(bt.ego_history_valid.clone()),
            );
            let s0 = crate::leader_clamp::Present {
                agents: &agents,
                agents_valid: &agents_valid,
                ego: &ego,
                ego_valid: &ego_valid,
            };
            crate::leader_clamp::clamp_to_leaders(s0, (b, n, h1, t), self.dt, &mut host);
        }
        host
    }

    /// L1 on valid future steps: mean over valid (agent, step) of |dx| + |dy| + |dh|, the
    /// heading error wrapped to [-pi, pi] (oncoming traffic sits at heading +-pi in the anchor
    /// frame, where an unwrapped difference of a prediction at +pi and a log at -pi is 2 pi).
    pub fn loss(&self, pred: Tensor<4>, bt: &BatchTensors) -> Tensor<1> {
        let count = bt.agents_future_valid.clone().sum().clamp_min(1.0);
        self.loss_sum(pred, bt) / count
    }

    /// The numerator of [`Self::loss`]: the L1 summed over valid (agent, step), so the sums of
    /// a partition of the batch, each divided by the whole batch's count, add up to the loss.
    pub fn loss_sum(&self, pred: Tensor<4>, bt: &BatchTensors) -> Tensor<1> {
        let [b, n, t, _] = pred.dims();
        let valid = bt.agents_future_valid.clone();
        let diff = pred - bt.agents_future.clone();
        let xy: Tensor<3> = diff
            .clone()
            .slice([0..b, 0..n, 0..t, 0..2])
            .abs()
            .sum_dim(3)
            .squeeze_dim(3);
        let dh = diff.slice([0..b, 0..n, 0..t, 2..3]);
        let wrapped: Tensor<3> = dh.clone().sin().atan2(dh.cos()).abs().squeeze_dim(3);
        ((xy + wrapped) * valid).sum()
    }
}

/// How deep the predicted agents run into the logged expert: the penetration depth (metres) of
/// each present agent's predicted box into the expert's box at each valid future step, summed.
///
/// The depth of two rectangles is the smallest overlap of their projections over the four
/// separating axes (both boxes' length and width axes), positive only when they overlap, the
/// test `carp eval open-loop` counts "expert overlaps predicted" with. Logged futures never
/// overlap the expert, so as a loss term (`training.transition_overlap_weight`) it is zero at
/// the target and only pushes predictions that run into the ego out of it: the transition
/// model's phantom collisions, which the RL reward and the rule selector's safety gate see
/// (`docs/planner-diagnostics.md`). Not in the paper.
pub fn expert_overlap_sum(pred: Tensor<4>, bt: &BatchTensors) -> Tensor<1> {
    let [b, n, t, _] = pred.dims();
    let h1 = bt.agents.dims()[2];
    let da = bt.agents.dims()[3];
    // Agents' half extents and presence at the present frame: [B, N, 1].
    let last = bt.agents.clone().slice([0..b, 0..n, h1 - 1..h1, 0..da]);
    let half = |i: usize| {
        last.clone()
            .slice([0..b, 0..n, 0..1, i..i + 1])
            .reshape([b, n, 1])
            .clamp_min(0.1)
            * 0.5
    };
    let (al, aw) = (half(6), half(7));
    let present = bt
        .agents_valid
        .clone()
        .slice([0..b, 0..n, h1 - 1..h1])
        .reshape([b, n, 1]);
    // The ego's half extents ([`crate::rewards::ego_size`]'s fallback where unset): [B, 1, 1].
    let ego = bt.ego_history.clone().slice([0..b, h1 - 1..h1, 6..8]);
    let (el, ew) = (
        ego.clone().slice([0..b, 0..1, 0..1]),
        ego.slice([0..b, 0..1, 1..2]),
    );
    let unset = el.clone().min_pair(ew.clone()).lower_equal_elem(0.0);
    let (default_l, default_w) = crate::rewards::DEFAULT_EGO_SIZE;
    let le = el.mask_fill(unset.clone(), default_l) * 0.5;
    let we = ew.mask_fill(unset, default_w) * 0.5;
    // The expert's box centre (rear axle + offset along the heading) and axes: [B, 1, T].
    let ef = bt.ego_future.clone();
    let ech = |i: usize| ef.clone().slice([0..b, 0..t, i..i + 1]).reshape([b, 1, t]);
    let eh = ech(2);
    let (ce, se) = (eh.clone().cos(), eh.sin());
    let r = crate::rewards::REAR_AXLE_TO_CENTER;
    let cx = ech(0) + ce.clone() * r;
    let cy = ech(1) + se.clone() * r;
    // The agents' predicted centres and axes: [B, N, T].
    let pch = |i: usize| {
        pred.clone()
            .slice([0..b, 0..n, 0..t, i..i + 1])
            .reshape([b, n, t])
    };
    let ph = pch(2);
    let (ca, sa) = (ph.clone().cos(), ph.sin());
    let dx = pch(0) - cx;
    let dy = pch(1) - cy;
    // |cos| and |sin| of the heading difference.
    let c = (ce.clone() * ca.clone() + se.clone() * sa.clone()).abs();
    let s = (ce.clone() * sa.clone() - se.clone() * ca.clone()).abs();
    let along = |u: Tensor<3>, v: Tensor<3>| (dx.clone() * u + dy.clone() * v).abs();
    let o1 = le.clone() + al.clone() * c.clone() + aw.clone() * s.clone()
        - along(ce.clone(), se.clone());
    let o2 = we.clone() + al.clone() * s.clone() + aw.clone() * c.clone() - along(se.neg(), ce);
    let o3 = le.clone() * c.clone() + we.clone() * s.clone() + al - along(ca.clone(), sa.clone());
    let o4 = le * s + we * c + aw - along(sa.neg(), ca);
    let depth = o1.min_pair(o2).min_pair(o3).min_pair(o4).clamp_min(0.0);
    let valid = present * bt.ego_future_valid.clone().reshape([b, 1, t]);
    (depth * valid).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diagnostics::constant_velocity_agents;
    use crate::tensors::scalar;
    use crate::testkit;
    use burn::module::Param;
    use burn::nn::Initializer;
    use burn::nn::LinearConfig;
    use burn::tensor::TensorData;
    use carp_cache::Dims;

    fn model_and_batch(bias: Option<Vec<f32>>) -> (Vec<f32>, carp_cache::Batch, TrainConfig) {
        let _g = testkit::rng_lock();
        let mut cfg = TrainConfig {
            features: testkit::tiny_features(),
            ..Default::default()
        };
        cfg.model.d_model = 16;
        cfg.model.layers = 1;
        cfg.model.heads = 2;
        let dev = Device::flex();
        let mut m = TransitionModel::new(&cfg, &dev);
        let t = cfg.features.future_steps;
        let mut l2 = LinearConfig::new(16, t * 3)
            .with_initializer(Initializer::Zeros)
            .init(&dev);
        if let Some(bv) = bias {
            l2.bias = Some(Param::from_tensor(Tensor::from_data(
                TensorData::new(bv, [t * 3]),
                &dev,
            )));
        }
        m.head.l2 = l2;
        let mut batch = testkit::synthetic_batch(&cfg.features, 2, 5);
        // Turn agent 1 of sample 0 to heading 90 deg (cos 0, sin 1) in every history frame.
        let d = Dims::from_config(&cfg.features);
        for k in 0..d.h1 {
            let o = (d.h1 + k) * carp_cache::batch::D_A;
            batch.agents[o + 2] = 0.0;
            batch.agents[o + 3] = 1.0;
        }
        let bt = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let pred = crate::tensors::to_vec(m.forward(&bt));
        (pred, batch, cfg)
    }

    #[test]
    fn a_fresh_planner_predicts_constant_velocity_agents() {
        let _g = testkit::rng_lock();
        let mut cfg = TrainConfig {
            features: testkit::tiny_features(),
            ..Default::default()
        };
        cfg.model.d_model = 16;
        cfg.model.layers = 1;
        cfg.model.heads = 2;
        let dev = Device::flex();
        let planner = crate::model::Planner::new(&cfg, &dev);
        let batch = testkit::synthetic_batch(&cfg.features, 2, 7);
        let d = Dims::from_config(&cfg.features);
        let bt = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let pred = crate::tensors::to_vec(planner.transition.forward(&bt));
        let f = &cfg.features;
        let dims = (f.num_agents, f.history_frames, f.future_steps);
        let cv = constant_velocity_agents(&batch, dims, f.future_step_s as f32);
        for (i, (p, c)) in pred.iter().zip(&cv).enumerate() {
            assert!(
                (p - c).abs() < 1e-4,
                "value {i}: model {p} vs constant velocity {c}"
            );
        }
    }

    #[test]
    fn zero_residual_is_constant_velocity() {
        let (pred, batch, cfg) = model_and_batch(None);
        let f = &cfg.features;
        let dims = (f.num_agents, f.history_frames, f.future_steps);
        let cv = constant_velocity_agents(&batch, dims, f.future_step_s as f32);
        assert_eq!(pred.len(), cv.len());
        for (i, (p, c)) in pred.iter().zip(&cv).enumerate() {
            assert!(
                (p - c).abs() < 1e-4,
                "value {i}: model {p} vs constant velocity {c}"
            );
        }
    }

    #[test]
    fn residual_is_in_the_agent_frame_and_grows_with_the_horizon() {
        // Bias: +1 unit along the agent's heading at every step (k m at step k), no lateral, no
        // heading change. Agent 1 of sample 0 heads +y, the others +x.
        let t = testkit::tiny_features().future_steps;
        let bias: Vec<f32> = (0..t).flat_map(|_| [1.0, 0.0, 0.0]).collect();
        let (pred, batch, cfg) = model_and_batch(Some(bias));
        let f = &cfg.features;
        let (n, h1) = (f.num_agents, f.history_frames);
        let cv = constant_velocity_agents(&batch, (n, h1, t), f.future_step_s as f32);
        for i in (0..n).filter(|&i| batch.agents_mask[i * h1 + h1 - 1]) {
            let a = ((h1 - 1) + i * h1) * carp_cache::batch::D_A;
            let h = batch.agents[a + 3].atan2(batch.agents[a + 2]);
            for k in 0..t {
                let p = (i * t + k) * 3;
                let want = ((k + 1) as f32 * h.cos(), (k + 1) as f32 * h.sin());
                let got = (pred[p] - cv[p], pred[p + 1] - cv[p + 1]);
                assert!(
                    (got.0 - want.0).abs() < 1e-4 && (got.1 - want.1).abs() < 1e-4,
                    "agent {i} step {k}: offset {got:?}, want {want:?}"
                );
            }
        }
    }

    #[test]
    fn heading_error_of_the_loss_is_wrapped() {
        let _g = testkit::rng_lock();
        let mut cfg = TrainConfig {
            features: testkit::tiny_features(),
            ..Default::default()
        };
        cfg.model.d_model = 16;
        cfg.model.layers = 1;
        cfg.model.heads = 2;
        let dev = Device::flex();
        let m = TransitionModel::new(&cfg, &dev);
        let batch = testkit::synthetic_batch(&cfg.features, 1, 5);
        let d = Dims::from_config(&cfg.features);
        let mut bt = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let (n, t) = (d.n, d.t);
        // Logged: every agent at the origin heading -3.1 rad at every step, all valid; the
        // prediction at (1, -2) heading +3.1 rad: 3 m off, 2 pi - 6.2 = 0.0832 rad off.
        let gt: Vec<f32> = (0..n * t).flat_map(|_| [0.0, 0.0, -3.1]).collect();
        bt.agents_future = Tensor::from_data(TensorData::new(gt, [1, n, t, 3]), &dev);
        bt.agents_future_valid = Tensor::ones([1, n, t], &dev);
        let p: Vec<f32> = (0..n * t).flat_map(|_| [1.0, -2.0, 3.1]).collect();
        let pred = Tensor::<4>::from_data(TensorData::new(p, [1, n, t, 3]), &dev);
        let l = crate::tensors::scalar(m.loss(pred, &bt));
        let want = 3.0 + (std::f32::consts::TAU - 6.2);
        assert!((l - want).abs() < 1e-4, "loss {l}, want {want}");
    }

    #[test]
    fn transition_layers_deepen_the_transition_model_alone() {
        let _g = testkit::rng_lock();
        let mut cfg = TrainConfig {
            features: testkit::tiny_features(),
            ..Default::default()
        };
        cfg.model.d_model = 16;
        cfg.model.heads = 2;
        cfg.model.layers = 1;
        let dev = Device::flex();
        let layers = |p: &crate::model::Planner| {
            (
                p.transition.backbone.fusion.layers.len(),
                p.generator.backbone.fusion.layers.len(),
            )
        };
        assert_eq!(layers(&crate::model::Planner::new(&cfg, &dev)), (1, 1));
        cfg.model.transition_layers = 2;
        let p = crate::model::Planner::new(&cfg, &dev);
        assert_eq!(layers(&p), (2, 1));
        // The deeper model still runs and, fresh, predicts constant velocity.
        let batch = testkit::synthetic_batch(&cfg.features, 2, 5);
        let d = Dims::from_config(&cfg.features);
        let bt = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let pred = crate::tensors::to_vec(p.transition.forward(&bt));
        let f = &cfg.features;
        let dims = (f.num_agents, f.history_frames, f.future_steps);
        let cv = constant_velocity_agents(&batch, dims, f.future_step_s as f32);
        assert_eq!(pred.len(), cv.len());
        for (g, c) in pred.iter().zip(&cv) {
            assert!((g - c).abs() < 1e-4, "{g} vs constant velocity {c}");
        }
    }

    /// One sample's batch on the device with one agent (slot 0, `length` x `width`) present,
    /// the expert `ego_len` x `ego_wid` at rear-axle pose `ego` at every future step (all
    /// valid), and the agent predicted at `agent` at every step.
    fn overlap_case(
        ego: (f32, f32, f32),
        (ego_len, ego_wid): (f32, f32),
        agent: (f32, f32, f32),
        (length, width): (f32, f32),
    ) -> (Tensor<4>, BatchTensors, Dims) {
        overlap_case_on(
            ego,
            (ego_len, ego_wid),
            agent,
            (length, width),
            &Device::flex(),
        )
    }

    fn overlap_case_on(
        ego: (f32, f32, f32),
        (ego_len, ego_wid): (f32, f32),
        agent: (f32, f32, f32),
        (length, width): (f32, f32),
        dev: &Device,
    ) -> (Tensor<4>, BatchTensors, Dims) {
        let f = testkit::tiny_features();
        let d = Dims::from_config(&f);
        let dev = dev.clone();
        let batch = testkit::synthetic_batch(&f, 1, 3);
        let mut bt = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let da = carp_cache::batch::D_A;
        let mut eh = vec![0.0f32; d.h1 * da];
        eh[(d.h1 - 1) * da + 6] = ego_len;
        eh[(d.h1 - 1) * da + 7] = ego_wid;
        bt.ego_history = Tensor::from_data(TensorData::new(eh, [1, d.h1, da]), &dev);
        let ef: Vec<f32> = (0..d.t).flat_map(|_| [ego.0, ego.1, ego.2]).collect();
        bt.ego_future = Tensor::from_data(TensorData::new(ef, [1, d.t, 3]), &dev);
        bt.ego_future_valid = Tensor::ones([1, d.t], &dev);
        let mut ag = vec![0.0f32; d.n * d.h1 * da];
        ag[(d.h1 - 1) * da + 6] = length;
        ag[(d.h1 - 1) * da + 7] = width;
        bt.agents = Tensor::from_data(TensorData::new(ag, [1, d.n, d.h1, da]), &dev);
        let mut valid = vec![0.0f32; d.n * d.h1];
        valid[d.h1 - 1] = 1.0;
        bt.agents_valid = Tensor::from_data(TensorData::new(valid, [1, d.n, d.h1]), &dev);
        let p: Vec<f32> = (0..d.n * d.t)
            .flat_map(|_| [agent.0, agent.1, agent.2])
            .collect();
        let pred = Tensor::from_data(TensorData::new(p, [1, d.n, d.t, 3]), &dev);
        (pred, bt, d)
    }

    #[test]
    fn expert_overlap_depth_by_hand() {
        let r = crate::rewards::REAR_AXLE_TO_CENTER;
        let depth = |agent, size| {
            let (pred, bt, d) = overlap_case((0.0, 0.0, 0.0), (4.0, 2.0), agent, size);
            scalar(expert_overlap_sum(pred, &bt)) / d.t as f32
        };
        // Same heading, centres 3 m apart along x: 2 + 2 - 3 = 1 m deep (lateral 1 + 1 - 0.5).
        let got = depth((r + 3.0, 0.5, 0.0), (4.0, 2.0));
        assert!((got - 1.0).abs() < 1e-5, "{got}");
        // Crossing at 90 deg, 2.5 m ahead of the ego's centre: along the ego's length 2 + 1 - 2.5
        // = 0.5, along the agent's width axis (world x) the same; the other two axes 3 m.
        let got = depth((r + 2.5, 0.0, std::f32::consts::FRAC_PI_2), (4.0, 2.0));
        assert!((got - 0.5).abs() < 1e-5, "{got}");
        // Apart: 4.1 m between centres of two 4 m boxes in line, and side by side 2.2 m apart.
        assert_eq!(depth((r + 4.1, 0.0, 0.0), (4.0, 2.0)), 0.0);
        assert_eq!(depth((r, 2.2, 0.0), (4.0, 2.0)), 0.0);
        // The ego's size unset in the cache: the Pacifica's (5.176 x 2.297), 3 m behind the
        // centre of a 4 m agent: 2.588 + 2 - 3.
        let (pred, bt, d) =
            overlap_case((0.0, 0.0, 0.0), (0.0, 0.0), (r - 3.0, 0.0, 0.0), (4.0, 2.0));
        let got = scalar(expert_overlap_sum(pred, &bt)) / d.t as f32;
        assert!((got - 1.588).abs() < 1e-4, "{got}");
    }

    #[test]
    fn expert_overlap_pushes_the_agent_out_of_the_ego() {
        // 1 m deep along x (the lateral overlap is 1.5 m): d depth / d x = -1 at every step, so a
        // gradient step moves the predicted agent forward, away from the ego; nothing laterally.
        let r = crate::rewards::REAR_AXLE_TO_CENTER;
        let dev = Device::flex().autodiff();
        let (pred, bt, d) = overlap_case_on(
            (0.0, 0.0, 0.0),
            (4.0, 2.0),
            (r + 3.0, 0.5, 0.0),
            (4.0, 2.0),
            &dev,
        );
        let pred = pred.require_grad();
        let grads = expert_overlap_sum(pred.clone(), &bt).backward();
        let g = crate::tensors::to_vec(pred.grad(&grads).expect("pred has a gradient"));
        for k in 0..d.t {
            assert!((g[k * 3] + 1.0).abs() < 1e-5, "step {k}: d/dx {}", g[k * 3]);
            assert!(g[k * 3 + 1].abs() < 1e-5, "step {k}: d/dy {}", g[k * 3 + 1]);
        }
        // Agents in other slots (absent) get no gradient.
        assert!(g[d.t * 3..].iter().all(|&v| v == 0.0));
    }

    #[test]
    fn expert_overlap_counts_present_agents_at_valid_steps_only() {
        let r = crate::rewards::REAR_AXLE_TO_CENTER;
        let dev = Device::flex();
        let (pred, mut bt, d) =
            overlap_case((0.0, 0.0, 0.0), (4.0, 2.0), (r + 3.0, 0.0, 0.0), (4.0, 2.0));
        let all = scalar(expert_overlap_sum(pred.clone(), &bt));
        assert!((all - d.t as f32).abs() < 1e-4, "{all}");
        // Half the expert's steps invalid: half the sum.
        let half: Vec<f32> = (0..d.t).map(|k| (k % 2) as f32).collect();
        bt.ego_future_valid = Tensor::from_data(TensorData::new(half, [1, d.t]), &dev);
        let got = scalar(expert_overlap_sum(pred.clone(), &bt));
        assert!((got - (d.t / 2) as f32).abs() < 1e-4, "{got}");
        // The agent absent at the present frame: nothing.
        bt.agents_valid = Tensor::zeros([1, d.n, d.h1], &dev);
        assert_eq!(scalar(expert_overlap_sum(pred, &bt)), 0.0);
    }

    #[test]
    fn expert_overlap_is_positive_exactly_where_the_boxes_overlap() {
        // A second method: the separating-axis test of carp-sim's boxes, which `carp eval
        // open-loop` counts overlaps with, on random poses and sizes.
        use carp_sim::geometry::f32::{OrientedBox, Pose};
        let mut rng = crate::rng::Rng::new(11);
        let (mut hits, mut misses) = (0, 0);
        for case in 0..300 {
            let ego = (
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
                rng.range(-3.1, 3.1),
            );
            let es = (rng.range(3.0, 6.0), rng.range(1.5, 2.5));
            let agent = (
                rng.range(-6.0, 6.0),
                rng.range(-6.0, 6.0),
                rng.range(-3.1, 3.1),
            );
            let size = (rng.range(0.5, 6.0), rng.range(0.5, 2.5));
            let (pred, bt, d) = overlap_case(ego, es, agent, size);
            let depth = scalar(expert_overlap_sum(pred, &bt)) / d.t as f32;
            let eb = crate::rewards::ego_box(Pose::new(ego.0, ego.1, ego.2), es.0, es.1);
            let ab = OrientedBox {
                pose: Pose::new(agent.0, agent.1, agent.2),
                length: size.0,
                width: size.1,
            };
            let overlaps = eb.overlaps(&ab);
            if depth.abs() < 1e-4 && overlaps {
                continue; // touching: both answers are right
            }
            assert_eq!(depth > 0.0, overlaps, "case {case}: depth {depth}");
            if overlaps { hits += 1 } else { misses += 1 }
        }
        assert!(
            hits > 30 && misses > 30,
            "{hits} overlapping, {misses} apart"
        );
    }
}
