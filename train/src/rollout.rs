//! Autoregressive rollouts of the generator over the horizon: the views of every step (ego pose
//! and velocity, agents at their predicted poses), the policy outputs and the poses reached.

use burn::tensor::{Device, Tensor, TensorData};

use crate::model::Backbone;
use crate::model::generator::{Generator, StepOutput, apply_action};
use crate::model::ivm::{IvmScene, ViewState};
use crate::tensors::{BatchTensors, to_vec};

/// Which rollout views to run: one per (sample, mode) pair.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSpec {
    /// [X] sample index.
    pub batch_idx: Vec<i64>,
    /// [X] route (lateral mode).
    pub route_idx: Vec<i64>,
    /// [X] longitudinal scalar j / N_lon.
    pub lon: Vec<f32>,
    /// [X] 1 keep the route, 0 mode dropout.
    pub route_keep: Vec<f32>,
    /// [X] 1 keep the ego history, 0 ego-history dropout.
    pub hist_keep: Vec<f32>,
}

impl ViewSpec {
    /// Views of the positive mode of every sample (mode -1 -> route 0, its lon mode).
    pub fn positive(bt: &BatchTensors, n_lon: usize) -> Self {
        let b = bt.size;
        Self {
            batch_idx: (0..b as i64).collect(),
            route_idx: bt.mode_lat.iter().map(|&l| l.max(0)).collect(),
            lon: bt
                .mode_lon
                .iter()
                .map(|&j| j.max(0) as f32 / n_lon as f32)
                .collect(),
            route_keep: vec![1.0; b],
            hist_keep: vec![1.0; b],
        }
    }

    /// Views of every mode of every sample, mode-major within a sample (x = b * N_mode + k).
    pub fn all_modes(b: usize, n_lat: usize, n_lon: usize) -> Self {
        let mut s = Self {
            batch_idx: vec![],
            route_idx: vec![],
            lon: vec![],
            route_keep: vec![],
            hist_keep: vec![],
        };
        for i in 0..b {
            for l in 0..n_lat {
                for j in 0..n_lon {
                    s.batch_idx.push(i as i64);
                    s.route_idx.push(l as i64);
                    s.lon.push(j as f32 / n_lon as f32);
                    s.route_keep.push(1.0);
                    s.hist_keep.push(1.0);
                }
            }
        }
        s
    }
}

/// What a rollout produced, step by step.
#[derive(Debug, Clone)]
pub struct Rollout {
    /// Views the policy saw at each step.
    pub views: Vec<ViewState>,
    /// Policy outputs at each step.
    pub outputs: Vec<StepOutput>,
    /// Actions taken at each step [X, 3].
    pub actions: Vec<Tensor<2>>,
    /// Poses reached after each step [X, 3] (anchor frame).
    pub poses: Vec<Tensor<2>>,
}

impl ViewSpec {
    /// The views `r` of this spec.
    pub fn views(&self, r: std::ops::Range<usize>) -> Self {
        Self {
            batch_idx: self.batch_idx[r.clone()].to_vec(),
            route_idx: self.route_idx[r.clone()].to_vec(),
            lon: self.lon[r.clone()].to_vec(),
            route_keep: self.route_keep[r.clone()].to_vec(),
            hist_keep: self.hist_keep[r].to_vec(),
        }
    }
}

impl Rollout {
    /// The rollout of views `a` then views `b` (two rollouts of the same steps, views appended):
    /// what one rollout of both view sets gives, each view being independent of the others.
    pub fn concat(a: Rollout, b: Rollout) -> Rollout {
        let cat2 = |x: Tensor<2>, y: Tensor<2>| Tensor::cat(vec![x, y], 0);
        let views = a
            .views
            .into_iter()
            .zip(b.views)
            .map(|(x, y)| ViewState {
                batch_idx: [x.batch_idx, y.batch_idx].concat(),
                route_idx: [x.route_idx, y.route_idx].concat(),
                ego_pose: cat2(x.ego_pose, y.ego_pose),
                ego_vel: cat2(x.ego_vel, y.ego_vel),
                agent_pose: Tensor::cat(vec![x.agent_pose, y.agent_pose], 0),
                agent_vel: Tensor::cat(vec![x.agent_vel, y.agent_vel], 0),
                agent_window: Tensor::cat(vec![x.agent_window, y.agent_window], 0),
                agent_window_valid: Tensor::cat(
                    vec![x.agent_window_valid, y.agent_window_valid],
                    0,
                ),
                window_dt: x.window_dt,
            })
            .collect();
        let outputs = a
            .outputs
            .into_iter()
            .zip(b.outputs)
            .map(|(x, y)| StepOutput {
                mean: cat2(x.mean, y.mean),
                log_std: cat2(x.log_std, y.log_std),
                value: Tensor::cat(vec![x.value, y.value], 0),
                features: cat2(x.features, y.features),
            })
            .collect();
        let pairs = |x: Vec<Tensor<2>>, y: Vec<Tensor<2>>| {
            x.into_iter().zip(y).map(|(p, q)| cat2(p, q)).collect()
        };
        Rollout {
            views,
            outputs,
            actions: pairs(a.actions, b.actions),
            poses: pairs(a.poses, b.poses),
        }
    }

    /// Poses as one tensor [X, T', 3].
    pub fn trajectory(&self) -> Tensor<3> {
        Tensor::stack(self.poses.clone(), 1)
    }
}

fn f1(v: &[f32], dev: &Device) -> Tensor<1> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), dev)
}

/// Rolls the generator out for `steps` steps. `pred` [B, N, T, 3] are the frozen transition
/// model's agent futures; `noise` (standard normals [X, steps, 3] row-major) samples the actions,
/// `None` takes the means (IL, inference).
#[allow(clippy::too_many_arguments)]
pub fn rollout(
    gen_: &Generator,
    enc: &Backbone,
    bt: &BatchTensors,
    pred: &Tensor<4>,
    spec: &ViewSpec,
    steps: usize,
    dt: f32,
    noise: Option<&[f32]>,
) -> Rollout {
    let dev = bt.ego_history.device();
    let scene = IvmScene::new(bt);
    let x = spec.batch_idx.len();
    let bidx = crate::tensors::i1(&spec.batch_idx, &dev);
    let [b, h1, _] = bt.ego_history.dims();
    let [_, n, _, _] = bt.agents.dims();
    let last = bt
        .ego_history
        .clone()
        .slice([0..b, h1 - 1..h1, 0..6])
        .reshape([b, 6]);
    let eh = last
        .clone()
        .slice([0..b, 3..4])
        .atan2(last.clone().slice([0..b, 2..3]));
    let mut ego =
        Tensor::cat(vec![last.clone().slice([0..b, 0..2]), eh], 1).select(0, bidx.clone());
    let mut vel = last.slice([0..b, 4..6]).select(0, bidx.clone());
    let alast = bt
        .agents
        .clone()
        .slice([0..b, 0..n, h1 - 1..h1, 0..6])
        .reshape([b, n, 6]);
    let ah = alast
        .clone()
        .slice([0..b, 0..n, 3..4])
        .atan2(alast.clone().slice([0..b, 0..n, 2..3]));
    let mut a_pose = Tensor::cat(vec![alast.clone().slice([0..b, 0..n, 0..2]), ah], 2);
    let mut a_vel = alast.slice([0..b, 0..n, 4..6]);
    let timeline = agent_timeline(bt, pred, &gen_.ivm, steps, dt);
    let w = gen_.ivm.window.max(1);
    let (lon, rk, hk) = (
        f1(&spec.lon, &dev),
        f1(&spec.route_keep, &dev),
        f1(&spec.hist_keep, &dev),
    );
    let mut out = Rollout {
        views: vec![],
        outputs: vec![],
        actions: vec![],
        poses: vec![],
    };
    for t in 0..steps {
        if t > 0 {
            let p: Tensor<3> = pred
                .clone()
                .slice([0..b, 0..n, t - 1..t, 0..3])
                .reshape([b, n, 3]);
            a_vel = (p.clone().slice([0..b, 0..n, 0..2])
                - a_pose.clone().slice([0..b, 0..n, 0..2]))
            .div_scalar(dt);
            a_pose = p;
        }
        let view = ViewState {
            batch_idx: spec.batch_idx.clone(),
            route_idx: spec.route_idx.clone(),
            ego_pose: ego.clone(),
            ego_vel: vel.clone(),
            agent_pose: a_pose.clone().select(0, bidx.clone()),
            agent_vel: a_vel.clone().select(0, bidx.clone()),
            agent_window: timeline
                .0
                .clone()
                .slice([0..b, 0..n, t..t + w, 0..5])
                .select(0, bidx.clone()),
            agent_window_valid: timeline
                .1
                .clone()
                .slice([0..b, 0..n, t..t + w])
                .select(0, bidx.clone()),
            window_dt: dt,
        };
        let o = gen_.step(enc, &scene, &view, lon.clone(), rk.clone(), hk.clone());
        let action = match noise {
            Some(z) => {
                let zt: Vec<f32> = (0..x)
                    .flat_map(|i| z[(i * steps + t) * 3..(i * steps + t) * 3 + 3].to_vec())
                    .collect();
                let zt = Tensor::<2>::from_data(TensorData::new(zt, [x, 3]), &dev);
                (o.mean.clone() + o.log_std.clone().exp() * zt).detach()
            }
            None => o.mean.clone(),
        };
        let next = apply_action(ego.clone(), action.clone(), gen_.ivm.transform);
        vel = (next.clone().slice([0..x, 0..2]) - ego.slice([0..x, 0..2])).div_scalar(dt);
        ego = next.clone();
        out.views.push(view);
        out.outputs.push(o);
        out.actions.push(action);
        out.poses.push(next);
    }
    out
}

/// Every agent's poses on the rollout grid from `window - 1` steps before the anchor time to
/// `steps - 1` after it: ([B, N, window - 1 + steps, 5] of x, y, heading, vx, vy in the anchor
/// frame, [B, N, window - 1 + steps] validity). Entries at or before the anchor time are logged
/// history frames (`history_stride` frames per step back from the present one); later ones are
/// the transition model's predictions `pred`, with velocities by finite differences as the
/// rollout moves the agents. The view of step t takes entries t..t + window.
pub fn agent_timeline(
    bt: &BatchTensors,
    pred: &Tensor<4>,
    ivm: &crate::model::ivm::IvmOptions,
    steps: usize,
    dt: f32,
) -> (Tensor<4>, Tensor<3>) {
    let dev = bt.agents.device();
    let [b, n, h1, _] = bt.agents.dims();
    let w = ivm.window.max(1);
    let frame = |fi: usize| {
        let a: Tensor<3> = bt
            .agents
            .clone()
            .slice([0..b, 0..n, fi..fi + 1, 0..6])
            .reshape([b, n, 6]);
        let h = a
            .clone()
            .slice([0..b, 0..n, 3..4])
            .atan2(a.clone().slice([0..b, 0..n, 2..3]));
        let pose = Tensor::cat(
            vec![
                a.clone().slice([0..b, 0..n, 0..2]),
                h,
                a.slice([0..b, 0..n, 4..6]),
            ],
            2,
        );
        let v: Tensor<2> = bt
            .agents_valid
            .clone()
            .slice([0..b, 0..n, fi..fi + 1])
            .reshape([b, n]);
        (pose, v)
    };
    let (mut poses, mut valid) = (vec![], vec![]);
    for k in (0..w).rev() {
        // Window entry k steps before the anchor time.
        let back = k * ivm.history_stride.max(1);
        if back < h1 {
            let (p, v) = frame(h1 - 1 - back);
            poses.push(p);
            valid.push(v);
        } else {
            poses.push(Tensor::zeros([b, n, 5], &dev));
            valid.push(Tensor::zeros([b, n], &dev));
        }
    }
    let present_valid = valid[w - 1].clone();
    let mut prev: Tensor<3> = poses[w - 1].clone().slice([0..b, 0..n, 0..2]);
    let t_pred = pred.dims()[2];
    for t in 0..steps.saturating_sub(1).min(t_pred) {
        let p: Tensor<3> = pred
            .clone()
            .slice([0..b, 0..n, t..t + 1, 0..3])
            .reshape([b, n, 3]);
        let xy = p.clone().slice([0..b, 0..n, 0..2]);
        let vel = (xy.clone() - prev).div_scalar(dt);
        prev = xy;
        poses.push(Tensor::cat(vec![p, vel], 2));
        valid.push(present_valid.clone());
    }
    (Tensor::stack(poses, 2), Tensor::stack(valid, 2))
}

/// Moves a view set to another device through the host (e.g. a no-grad rollout to the
/// autodiff device of the update).
pub fn view_to_device(v: &ViewState, dev: &Device) -> ViewState {
    let mv2 =
        |t: &Tensor<2>| Tensor::<2>::from_data(TensorData::new(to_vec(t.clone()), t.dims()), dev);
    let mv3 =
        |t: &Tensor<3>| Tensor::<3>::from_data(TensorData::new(to_vec(t.clone()), t.dims()), dev);
    let mv4 =
        |t: &Tensor<4>| Tensor::<4>::from_data(TensorData::new(to_vec(t.clone()), t.dims()), dev);
    ViewState {
        batch_idx: v.batch_idx.clone(),
        route_idx: v.route_idx.clone(),
        ego_pose: mv2(&v.ego_pose),
        ego_vel: mv2(&v.ego_vel),
        agent_pose: mv3(&v.agent_pose),
        agent_vel: mv3(&v.agent_vel),
        agent_window: mv4(&v.agent_window),
        agent_window_valid: mv3(&v.agent_window_valid),
        window_dt: v.window_dt,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Planner;
    use crate::testkit;
    use burn::module::Module;
    use carp_cache::Dims;

    /// Mean rollout of every mode of `batch` with agent predictions `pred` (host [B, N, T, 3]).
    fn rollout_of(
        planner: &Planner,
        cfg: &crate::TrainConfig,
        batch: &carp_cache::Batch,
        pred: &[f32],
    ) -> Vec<f32> {
        let dev = Device::flex();
        let d = Dims::from_config(&cfg.features);
        let bt = BatchTensors::from_batch(batch, &d, &dev).unwrap();
        let pred = Tensor::<4>::from_data(
            TensorData::new(pred.to_vec(), [batch.size, d.n, d.t, 3]),
            &dev,
        );
        let spec = ViewSpec::all_modes(batch.size, d.l, d.lon);
        let enc = planner.generator_backbone(cfg.ablation.backbone_sharing);
        let ro = rollout(&planner.generator, enc, &bt, &pred, &spec, 4, 1.0, None);
        to_vec(ro.trajectory())
    }

    #[test]
    fn padded_agents_do_not_reach_the_generator_but_valid_ones_do() {
        let _g = testkit::rng_lock();
        let mut cfg = crate::TrainConfig {
            features: testkit::tiny_features(),
            ..Default::default()
        };
        cfg.model.d_model = 16;
        cfg.model.layers = 1;
        cfg.model.heads = 2;
        cfg.model.dropout = 0.0;
        cfg.ablation.horizon = 4;
        cfg.ablation.knn = false; // every agent slot enters the view, padded ones too
        let dev = Device::flex();
        let planner = Planner::new(&cfg, &dev).valid();
        let d = Dims::from_config(&cfg.features);
        let mut batch = testkit::synthetic_batch(&cfg.features, 1, 3);
        // Agent 0 valid, agent 1 padded (no present frame).
        for h in 0..d.h1 {
            batch.agents_mask[h] = true;
            batch.agents_mask[d.h1 + h] = false;
        }
        let mut pred = vec![0.0f32; d.n * d.t * 3];
        for t in 0..d.t {
            pred[t * 3..t * 3 + 3].copy_from_slice(&[10.0 + t as f32, 3.5, 0.0]);
            pred[(d.t + t) * 3..(d.t + t) * 3 + 3].copy_from_slice(&[6.0, -3.5, 0.0]);
        }
        let base = rollout_of(&planner, &cfg, &batch, &pred);
        // Moving the padded agent (its history and its predictions) changes nothing ...
        let (mut b2, mut p2) = (batch.clone(), pred.clone());
        for v in &mut b2.agents[d.h1 * carp_cache::batch::D_A..2 * d.h1 * carp_cache::batch::D_A] {
            *v += 7.0;
        }
        for v in &mut p2[d.t * 3..2 * d.t * 3] {
            *v -= 9.0;
        }
        assert_eq!(rollout_of(&planner, &cfg, &b2, &p2), base);
        // ... while moving the valid agent's predictions changes the plan.
        let mut p3 = pred.clone();
        for v in &mut p3[..d.t * 3] {
            *v -= 9.0;
        }
        let moved = rollout_of(&planner, &cfg, &batch, &p3);
        let diff: f32 = moved.iter().zip(&base).map(|(a, b)| (a - b).abs()).sum();
        assert!(diff > 1e-4, "valid agent had no effect ({diff})");
    }

    #[test]
    fn views_carry_each_agents_window_from_history_then_predictions() {
        let _g = testkit::rng_lock();
        let mut cfg = crate::TrainConfig {
            features: testkit::tiny_features(),
            ..Default::default()
        };
        cfg.model.d_model = 16;
        cfg.model.layers = 1;
        cfg.model.heads = 2;
        let dev = Device::flex();
        let planner = Planner::new(&cfg, &dev).valid();
        assert_eq!(
            planner.generator.ivm.window, 2,
            "4 frames at 0.5 s -> poses at -1 s, 0 s"
        );
        let d = Dims::from_config(&cfg.features);
        let batch = testkit::synthetic_batch(&cfg.features, 1, 3);
        let bt = BatchTensors::from_batch(&batch, &d, &dev).unwrap();
        let pred: Vec<f32> = (0..d.n * d.t)
            .flat_map(|k| [100.0 + k as f32, -(k as f32), 0.25])
            .collect();
        let predt = Tensor::<4>::from_data(TensorData::new(pred.clone(), [1, d.n, d.t, 3]), &dev);
        let spec = ViewSpec::positive(&bt, d.lon);
        let enc = planner.generator_backbone(cfg.ablation.backbone_sharing);
        let ro = rollout(&planner.generator, enc, &bt, &predt, &spec, 3, 1.0, None);
        let da = carp_cache::batch::D_A;
        // Logged frame `f` of agent `i` as (x, y, heading, vx, vy).
        let logged = |i: usize, f: usize| {
            let a = &batch.agents[(i * d.h1 + f) * da..(i * d.h1 + f + 1) * da];
            [a[0], a[1], a[3].atan2(a[2]), a[4], a[5]]
        };
        let predicted = |i: usize, t: usize| {
            let p = &pred[(i * d.t + t) * 3..(i * d.t + t) * 3 + 3];
            let prev = if t == 0 {
                let l = logged(i, d.h1 - 1);
                [l[0], l[1]]
            } else {
                [pred[(i * d.t + t - 1) * 3], pred[(i * d.t + t - 1) * 3 + 1]]
            };
            [p[0], p[1], p[2], p[0] - prev[0], p[1] - prev[1]]
        };
        for (t, view) in ro.views.iter().enumerate() {
            let win = to_vec(view.agent_window.clone());
            assert_eq!(view.agent_window.dims(), [1, d.n, 2, 5]);
            for i in 0..d.n {
                let want: Vec<[f32; 5]> = match t {
                    // Step 0: the frame 1 s (2 frames) before the present, then the present.
                    0 => vec![logged(i, d.h1 - 3), logged(i, d.h1 - 1)],
                    1 => vec![logged(i, d.h1 - 1), predicted(i, 0)],
                    _ => vec![predicted(i, t - 2), predicted(i, t - 1)],
                };
                for (k, w) in want.iter().enumerate() {
                    let got = &win[(i * 2 + k) * 5..(i * 2 + k + 1) * 5];
                    for c in 0..5 {
                        assert!(
                            (got[c] - w[c]).abs() < 1e-4,
                            "step {t} agent {i} entry {k}: {got:?} vs {w:?}"
                        );
                    }
                }
            }
        }
    }
}
