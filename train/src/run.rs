//! The training loop of Algorithm 1 (stage 1: transition model; stage 2: selector + generator by
//! IL or PPO), with metrics, atomic checkpoints, resume after a kill, reduce-on-plateau on the
//! validation loss, and the throughput benchmark the CLI calls.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamWConfig, GradientsAccumulator, GradientsParams};
use burn::tensor::{Device, Tensor};
use carp_cache::{Batch, Dims};

use crate::checkpoint::{self, Optimizer, TrainState};
use crate::config::{Stage, TrainConfig};
use crate::error::{Result, TrainError};
use crate::il::{
    DropoutDraw, LossValues, frozen_predictions, il_chunks, il_generator_loss,
    il_generator_loss_part, selector_chunks, selector_loss, selector_loss_part, transition_loss,
};
use crate::metrics::{MetricRecord, MetricsLog};
use crate::model::Planner;
use crate::model::transition::expert_overlap_sum;
use crate::rewards::DrivableFn;
use crate::rl::{collect, ppo_chunks, ppo_loss, ppo_values};
use crate::rng::Rng;
use crate::schedule::ReduceOnPlateau;
use crate::tensors::{BatchTensors, check_batch, scalar};

/// A data item: a batch or the loader's error message.
pub type BatchResult = std::result::Result<Batch, String>;

/// Where and how to run.
pub struct TrainOptions<'a> {
    /// Run folder (metrics.jsonl, checkpoints/, config.yaml).
    pub out_dir: PathBuf,
    /// Device (plain; autodiff is enabled internally).
    pub device: Device,
    /// Drivable-area oracle for the RL reward.
    pub drivable: DrivableFn<'a>,
    /// Continue from the run's latest checkpoint when there is one.
    pub resume: bool,
}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    /// Optimiser steps done in total.
    pub steps: u64,
    /// Epochs completed.
    pub epochs: usize,
    /// Final learning rate.
    pub lr: f64,
    /// Training loss of every step.
    pub losses: Vec<f32>,
    /// Validation loss of every epoch.
    pub val_losses: Vec<f32>,
    /// Mean RL reward of every step (RL stage only).
    pub rewards: Vec<f32>,
    /// Newest checkpoint.
    pub checkpoint: Option<PathBuf>,
    /// Seconds this run's steps waited for batches from the loader.
    pub data_wait_s: f64,
    /// Seconds of this run's step compute (forward, backward, optimiser).
    pub compute_s: f64,
}

impl TrainReport {
    /// The loader's share of step time, data wait / (data wait + compute), measured in the loop.
    pub fn loader_share(&self) -> f64 {
        self.data_wait_s / (self.data_wait_s + self.compute_s).max(1e-12)
    }
}

/// Progress callback payload.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// Global step.
    pub step: u64,
    /// Epoch.
    pub epoch: usize,
    /// Step loss.
    pub loss: f32,
}

fn optimizer(cfg: &TrainConfig) -> Optimizer {
    let t = &cfg.training;
    AdamWConfig::new()
        .with_beta_1(t.beta1 as f32)
        .with_beta_2(t.beta2 as f32)
        .with_epsilon(t.adam_eps as f32)
        .with_weight_decay(t.weight_decay as f32)
        .with_grad_clipping(
            (t.grad_clip_norm > 0.0)
                .then_some(GradientClippingConfig::Norm(t.grad_clip_norm as f32)),
        )
        .init()
}

fn stage_name(s: Stage) -> &'static str {
    match s {
        Stage::Transition => "transition",
        Stage::Il => "il",
        Stage::Rl => "rl",
    }
}

/// The autodiff device of training on `dev`. `CARP_GRAD_CHECKPOINTING=1` turns on burn's
/// balanced gradient checkpointing (memory-bound activations recomputed in the backward pass
/// instead of kept; experiment switch for the speed/memory trade-off).
pub fn autodiff_device(dev: &Device) -> Device {
    let ad = dev.clone().autodiff();
    if std::env::var("CARP_GRAD_CHECKPOINTING").as_deref() == Ok("1") {
        ad.gradient_checkpointing()
    } else {
        ad
    }
}

/// One loss part of a training step: built, backpropagated and freed on its own (see
/// [`step_grads`]).
#[derive(Debug, Clone)]
enum Part {
    /// The transition model's L1 on these samples (normalised by the whole batch's count).
    Transition(std::ops::Range<usize>),
    /// The selector's loss on these samples (normalised by the whole batch's counts).
    Selector(std::ops::Range<usize>),
    /// The IL generator loss on these samples; `anchor`: at the RL stage's IL-anchor weight.
    Il {
        samples: std::ops::Range<usize>,
        anchor: bool,
    },
    /// PPO on these rollout steps.
    Ppo(std::ops::Range<usize>),
}

/// What a part reports besides its gradients and total.
enum PartValue {
    Named(LossValues),
    Il(f32),
    Ppo(crate::rl::PpoParts),
}

/// What one lane (one of a step's two threads) builds its parts' graphs from: a planner whose
/// parameters are autodiff leaves of its own (same parameter ids) and the batch on the autodiff
/// device, so two lanes' graphs never share a node (burn merges graphs that do, and one graph is
/// one lock).
struct Lane {
    planner: Planner,
    inputs: Option<(BatchTensors, Tensor<4>)>,
}

/// Re-makes every parameter an autodiff leaf of its own, keeping its id and value.
struct Releaf;

impl burn::module::ModuleMapper for Releaf {
    fn map_float<const D: usize>(
        &mut self,
        param: burn::module::Param<Tensor<D>>,
    ) -> burn::module::Param<Tensor<D>> {
        param.map(|t| {
            let g = t.is_require_grad();
            let t = t.detach();
            if g { t.require_grad() } else { t }
        })
    }
}

/// The step's shared, read-only context of the parts.
struct StepCtx<'a> {
    batch: &'a Batch,
    d: Dims,
    dev_ad: &'a Device,
    cfg: &'a TrainConfig,
    anchor_cfg: TrainConfig,
    drop: &'a DropoutDraw,
    exp: Option<&'a crate::rl::Experience>,
    frozen: Option<(&'a Planner, &'a BatchTensors)>,
    /// Valid (agent, step) count of the whole batch (the transition loss's denominator).
    agent_count: f32,
}

/// Builds `part`'s loss on `lane`.
fn part_loss(part: &Part, lane: &Lane, ctx: &StepCtx<'_>) -> Result<(Tensor<1>, PartValue)> {
    let p = &lane.planner;
    Ok(match part {
        Part::Transition(r) => {
            let bt = BatchTensors::from_batch(&ctx.batch.samples(r.clone()), &ctx.d, ctx.dev_ad)?;
            let pred = p.transition.forward(&bt);
            let w = ctx.cfg.training.transition_overlap_weight;
            let l1 = p
                .transition
                .loss_sum(pred.clone(), &bt)
                .div_scalar(ctx.agent_count);
            let mut values = vec![("transition_l1", scalar(l1.clone()))];
            let l = if w > 0.0 {
                let o = expert_overlap_sum(pred, &bt).div_scalar(ctx.agent_count);
                values.push(("transition_overlap", scalar(o.clone())));
                l1 + o.mul_scalar(w)
            } else {
                l1
            };
            (l, PartValue::Named(values))
        }
        Part::Selector(samples) => {
            let (bt, _) = lane.inputs.as_ref().expect("stage-2 lane inputs");
            let (l, v) = selector_loss_part(p, bt, ctx.cfg, ctx.drop, samples.clone());
            (l, PartValue::Named(v))
        }
        Part::Il { samples, anchor } => {
            let (bt, pred) = lane.inputs.as_ref().expect("stage-2 lane inputs");
            let c = if *anchor { &ctx.anchor_cfg } else { ctx.cfg };
            let (l, v) = il_generator_loss_part(p, bt, pred, c, ctx.drop, samples.clone());
            (l, PartValue::Il(v))
        }
        Part::Ppo(range) => {
            let (bt, _) = lane.inputs.as_ref().expect("stage-2 lane inputs");
            let exp = ctx.exp.expect("PPO experience");
            let (l, v) = ppo_loss(p, bt, exp, ctx.cfg, range.clone(), ctx.frozen);
            (l, PartValue::Ppo(v))
        }
    })
}

/// Per part (in `parts` order): its total and values; and the sum of all parts' gradients.
type PartsOut = (GradientsParams, Vec<(f32, PartValue)>);

/// Backpropagates `parts`, part `i` on lane `i % lanes.len()`, the lanes on two rayon threads
/// (one thread runs them one after the other). Each part draws its dropout masks from its own
/// stream (`seeds[i]`) and each lane sums its parts' gradients in part order before lane 1's sum
/// is added to lane 0's, so the gradients do not depend on the thread count. Only one part's
/// graph per lane is alive at a time (peak memory).
fn run_parts(parts: &[Part], lanes: &[Lane], seeds: &[u64], ctx: &StepCtx<'_>) -> Result<PartsOut> {
    type LaneOut = Result<(GradientsAccumulator<Planner>, Vec<(usize, f32, PartValue)>)>;
    let n = lanes.len();
    let run_lane = |k: usize| -> LaneOut {
        let lane = &lanes[k];
        let mut acc = GradientsAccumulator::<Planner>::new();
        let mut out = Vec::new();
        for i in (k..parts.len()).step_by(n) {
            let (v, pv) = crate::model::layers::with_mask_stream(seeds[i], || -> Result<_> {
                let (loss, pv) = part_loss(&parts[i], lane, ctx)?;
                let v = scalar(loss.clone());
                let g = GradientsParams::from_grads(loss.backward(), &lane.planner);
                acc.accumulate(&lane.planner, g);
                Ok((v, pv))
            })?;
            out.push((i, v, pv));
        }
        Ok((acc, out))
    };
    let (a, b) = if n >= 2 {
        rayon::join(|| run_lane(0), || run_lane(1))
    } else {
        (run_lane(0), Ok((GradientsAccumulator::new(), vec![])))
    };
    let (mut acc, mut out) = a?;
    let (mut acc_b, out_b) = b?;
    if !out_b.is_empty() {
        acc.accumulate(&lanes[0].planner, acc_b.grads());
    }
    out.extend(out_b);
    out.sort_by_key(|(i, _, _)| *i);
    Ok((
        acc.grads(),
        out.into_iter().map(|(_, v, p)| (v, p)).collect(),
    ))
}

/// Adds each named value of `more` to the same-named one of `values` (appended when new): the
/// parts of one loss term report its shares.
fn add_values(values: &mut LossValues, more: LossValues) {
    for (k, v) in more {
        match values.iter_mut().find(|(name, _)| *name == k) {
            Some((_, sum)) => *sum += v,
            None => values.push((k, v)),
        }
    }
}

/// Two halves of `0..b` when `split` (and `b` >= 2), else `0..b` whole: the transition
/// stage's parts.
fn halves(b: usize, split: bool) -> Vec<std::ops::Range<usize>> {
    if split && b >= 2 {
        vec![0..b / 2, b / 2..b]
    } else {
        std::iter::once(0..b).collect()
    }
}

/// One training step on the autodiff planner: its gradients, total loss and named loss values.
///
/// The stage loss is a sum of parts (the transition model on two halves of the batch; the
/// selector; IL generator chunks, or PPO over chunks of the rollout's steps, see
/// [`crate::rl::ppo_chunks`]), each backpropagated on its own with the gradients accumulated, so
/// only one part's autodiff graph per lane is alive at a time (peak memory); on the `flex` CPU
/// device the parts run on two lanes, one per core (see [`run_parts`]). The sum of the gradients
/// is the gradient of the sum, so the update is that of the whole loss.
#[allow(clippy::too_many_arguments)]
fn step_grads(
    planner: &Planner,
    old: &Planner,
    batch: &Batch,
    cfg: &TrainConfig,
    dev: &Device,
    dev_ad: &Device,
    rng: &mut Rng,
    drivable: DrivableFn<'_>,
    step: u64,
) -> Result<(GradientsParams, f32, LossValues)> {
    let d = Dims::from_config(&cfg.features);
    // Two lanes where they run on two cores (the CPU device); one on an accelerator.
    let two = cfg.training.lanes >= 2 && dev.clone().without_autodiff() == Device::flex();
    let nlanes = if two { 2 } else { 1 };
    let lane_copy = || planner.clone().map(&mut Releaf);
    let mut anchor_cfg = cfg.clone();
    anchor_cfg.training.il_weight = cfg.training.rl_il_weight;
    let mut ctx = StepCtx {
        batch,
        d,
        dev_ad,
        cfg,
        anchor_cfg,
        drop: &DropoutDraw::draw(cfg, 0, 0, &mut Rng::new(0), false),
        exp: None,
        frozen: None,
        agent_count: 1.0,
    };
    if cfg.training.stage == Stage::Transition {
        let ranges = halves(batch.size, two);
        let parts: Vec<Part> = ranges.into_iter().map(Part::Transition).collect();
        let seeds: Vec<u64> = parts
            .iter()
            .map(|_| crate::model::layers::part_seed())
            .collect();
        let count = batch.agents_future_mask.iter().filter(|&&v| v).count();
        ctx.agent_count = count.max(1) as f32;
        let mut lanes = vec![Lane {
            planner: planner.clone(),
            inputs: None,
        }];
        if two && parts.len() > 1 {
            lanes.push(Lane {
                planner: lane_copy(),
                inputs: None,
            });
        }
        let (grads, out) = run_parts(&parts, &lanes, &seeds, &ctx)?;
        let total: f32 = out.iter().map(|(v, _)| v).sum();
        let mut values: LossValues = Vec::new();
        for (_, pv) in out {
            if let PartValue::Named(named) = pv {
                add_values(&mut values, named);
            }
        }
        return Ok((grads, total, values));
    }
    let drop = DropoutDraw::draw(cfg, batch.size, d.l, rng, true);
    let bt_plain = BatchTensors::from_batch(batch, &d, dev)?;
    let (pred_ad, pred_host) = frozen_predictions(planner, &bt_plain, dev_ad);
    // Critic warm-up: the first PPO steps train the value head alone. Nothing else may build
    // an autodiff graph then: a graph that never meets `backward` is never freed.
    let warmup = cfg.training.stage == Stage::Rl && step < cfg.ppo.value_warmup_steps;
    let mut parts = Vec::new();
    if !warmup {
        // In sample chunks like the IL rollouts: the s_0 encoding of a whole batch is the
        // biggest graph of the step (2.6 GiB at D = 256, batch 64).
        parts.extend(
            selector_chunks(batch.size, cfg.model.d_model, nlanes)
                .into_iter()
                .map(Part::Selector),
        );
    }
    let exp;
    let inner;
    if cfg.training.stage == Stage::Il {
        parts.extend(
            il_chunks(batch.size, cfg.model.d_model, nlanes)
                .into_iter()
                .map(|samples| Part::Il {
                    samples,
                    anchor: false,
                }),
        );
    } else {
        let pred_plain = Tensor::from_data(
            burn::tensor::TensorData::new(pred_host.clone(), pred_ad.dims()),
            dev,
        );
        exp = collect(
            old,
            &bt_plain,
            batch,
            &pred_plain,
            &pred_host,
            cfg,
            &drop,
            rng,
            drivable,
        );
        ctx.exp = Some(&exp);
        inner = warmup.then(|| planner.valid());
        ctx.frozen = inner.as_ref().map(|p| (p, &bt_plain));
        parts.extend(
            ppo_chunks(batch.size, exp.views.len(), cfg.model.d_model)
                .into_iter()
                .map(Part::Ppo),
        );
        if !warmup && cfg.training.rl_il_weight > 0.0 {
            // The IL anchor: the expert's L1 loss on the positive mode beside PPO.
            parts.extend(
                il_chunks(batch.size, cfg.model.d_model, nlanes)
                    .into_iter()
                    .map(|samples| Part::Il {
                        samples,
                        anchor: true,
                    }),
            );
        }
    }
    ctx.drop = &drop;
    let seeds: Vec<u64> = parts
        .iter()
        .map(|_| crate::model::layers::part_seed())
        .collect();
    let inputs = |dev_ad: &Device| -> Result<(BatchTensors, Tensor<4>)> {
        let bt = BatchTensors::from_batch(batch, &d, dev_ad)?;
        let pred = Tensor::from_data(
            burn::tensor::TensorData::new(pred_host.clone(), pred_ad.dims()),
            dev_ad,
        );
        Ok((bt, pred))
    };
    let mut lanes = vec![Lane {
        planner: planner.clone(),
        inputs: Some(inputs(dev_ad)?),
    }];
    if two && parts.len() > 1 {
        lanes.push(Lane {
            planner: lane_copy(),
            inputs: Some(inputs(dev_ad)?),
        });
    }
    let (grads, out) = run_parts(&parts, &lanes, &seeds, &ctx)?;
    let mut total = 0.0f32;
    let mut vals = LossValues::new();
    let (mut il, mut anchor, mut ppo) = (None::<f32>, None::<f32>, None::<crate::rl::PpoParts>);
    for (part, (v, pv)) in parts.iter().zip(out) {
        total += v;
        match pv {
            PartValue::Named(n) => add_values(&mut vals, n),
            PartValue::Il(x) => {
                let slot = if matches!(part, Part::Il { anchor: true, .. }) {
                    &mut anchor
                } else {
                    &mut il
                };
                *slot = Some(slot.unwrap_or(0.0) + x);
            }
            PartValue::Ppo(p) => {
                let acc = ppo.get_or_insert([0.0; 3]);
                acc.iter_mut().zip(p).for_each(|(a, v)| *a += v);
            }
        }
    }
    if let Some(l1) = il {
        vals.push(("generator_l1", l1));
    }
    if let (Some(p), Some(exp)) = (ppo, ctx.exp) {
        vals.extend(ppo_values(p, exp));
    }
    if let Some(l1) = anchor {
        vals.push(("generator_l1", l1));
    }
    Ok((grads, total, vals))
}

/// Validation loss of the stage (no dropout, means for the generator).
pub fn validation_loss(
    planner: &Planner,
    batch: &Batch,
    cfg: &TrainConfig,
    dev: &Device,
) -> Result<f32> {
    let d = Dims::from_config(&cfg.features);
    let bt = BatchTensors::from_batch(batch, &d, dev)?;
    let p = planner.valid();
    if cfg.training.stage == Stage::Transition {
        return Ok(scalar(transition_loss(&p, &bt).0));
    }
    let mut rng = Rng::new(0);
    let drop = DropoutDraw::draw(cfg, batch.size, d.l, &mut rng, false);
    let (pred, _) = frozen_predictions(&p, &bt, dev);
    let (s, _) = selector_loss(&p, &bt, cfg, &drop);
    let (g, _) = il_generator_loss(&p, &bt, &pred, cfg, &drop);
    Ok(scalar(s) + scalar(g))
}

/// Trains per `cfg.training.stage`. `batches(epoch)` yields that epoch's training batches,
/// `val()` the validation batches (an empty set skips the plateau schedule).
pub fn train<F, I, V, J>(
    cfg: &TrainConfig,
    opts: &TrainOptions<'_>,
    mut batches: F,
    mut val: V,
    progress: &mut dyn FnMut(&Progress),
) -> Result<TrainReport>
where
    F: FnMut(usize) -> I,
    I: IntoIterator<Item = BatchResult>,
    V: FnMut() -> J,
    J: IntoIterator<Item = BatchResult>,
{
    cfg.validate().map_err(|m| TrainError::Config {
        path: "<config>".into(),
        message: m,
    })?;
    let dims = Dims::from_config(&cfg.features);
    let dev = opts.device.clone().without_autodiff();
    let dev_ad = autodiff_device(&dev);
    let run = &opts.out_dir;
    std::fs::create_dir_all(run).map_err(|e| TrainError::io(run, e))?;
    std::fs::write(run.join("config.yaml"), cfg.to_yaml())
        .map_err(|e| TrainError::io(run.join("config.yaml"), e))?;
    crate::model::layers::seed(&dev_ad, cfg.training.seed);
    let mut planner = Planner::new(cfg, &dev_ad);
    if let Some(init) = &cfg.training.init_from {
        planner = checkpoint::load_model(Path::new(init), planner)?;
    }
    let mut optim = optimizer(cfg);
    let mut state = TrainState {
        step: 0,
        epoch: 0,
        batch_in_epoch: 0,
        rng: Rng::new(cfg.training.seed),
        schedule: ReduceOnPlateau::new(
            cfg.training.lr,
            cfg.training.plateau_factor,
            cfg.training.plateau_patience,
            cfg.training.min_lr,
        ),
        metrics_len: 0,
        config_hash: cfg.hash_hex(),
        losses: vec![],
        val_losses: vec![],
    };
    let mut rewards = Vec::new();
    let (mut data_wait_s, mut compute_s) = (0.0f64, 0.0f64);
    if opts.resume
        && let Some(dir) = checkpoint::latest(run)?
    {
        let (p, o, s) = checkpoint::load(&dir, planner, optim)?;
        if s.config_hash != state.config_hash {
            return Err(TrainError::ckpt(
                &dir,
                "checkpoint was written with a different config",
            ));
        }
        planner = p;
        optim = o;
        state = s;
    }
    let mut log = MetricsLog::open(&run.join("metrics.jsonl"), state.metrics_len)?;
    let mut old = planner.valid();
    let mut last_ckpt = None;
    let stage = stage_name(cfg.training.stage);
    let max_steps = if cfg.training.max_steps == 0 {
        u64::MAX
    } else {
        cfg.training.max_steps
    };
    'epochs: while state.epoch < cfg.training.epochs {
        let epoch = state.epoch;
        let mut epoch_batches = batches(epoch).into_iter().enumerate();
        loop {
            // Time spent waiting on the loader (decode + expansion not hidden by prefetch).
            let tw = Instant::now();
            let Some((i, item)) = epoch_batches.next() else {
                break;
            };
            let wait = tw.elapsed().as_secs_f64();
            if i < state.batch_in_epoch {
                continue;
            }
            if state.step >= max_steps {
                break 'epochs;
            }
            let mut batch = item.map_err(TrainError::Data)?;
            check_batch(&batch, &dims)?;
            if cfg.training.mirror_prob > 0.0 {
                crate::augment::mirror_batch(
                    &mut batch,
                    &dims,
                    cfg.training.mirror_prob,
                    cfg.training.seed,
                    state.step,
                );
            }
            let t0 = Instant::now();
            // Dropout draws from the device RNG: reseed per step so a resumed run matches.
            crate::model::layers::seed(
                &dev_ad,
                cfg.training.seed ^ state.step.wrapping_mul(0x9e37_79b9_7f4a_7c15),
            );
            if cfg.training.stage == Stage::Rl && state.step.is_multiple_of(cfg.ppo.update_interval)
            {
                old = planner.valid();
            }
            let (grads, lv, vals) = step_grads(
                &planner,
                &old,
                &batch,
                cfg,
                &dev,
                &dev_ad,
                &mut state.rng,
                opts.drivable,
                state.step,
            )?;
            if !lv.is_finite() {
                return Err(TrainError::NonFinite {
                    what: "loss".into(),
                    step: state.step,
                });
            }
            planner = optim.step(state.schedule.lr, planner, grads);
            state.step += 1;
            state.batch_in_epoch = i + 1;
            state.losses.push(lv);
            if let Some((_, r)) = vals.iter().find(|(k, _)| *k == "reward_mean") {
                rewards.push(*r);
            }
            let compute = t0.elapsed().as_secs_f64();
            let sps = batch.size as f64 / compute.max(1e-9);
            data_wait_s += wait;
            compute_s += compute;
            log.write(&MetricRecord {
                kind: "step",
                stage: stage.into(),
                step: state.step,
                epoch,
                lr: state.schedule.lr,
                loss: lv,
                samples_per_s: sps,
                data_wait_s: wait,
                compute_s: compute,
                terms: vals.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
            })?;
            progress(&Progress {
                step: state.step,
                epoch,
                loss: lv,
            });
            if cfg.training.checkpoint_every > 0
                && state.step.is_multiple_of(cfg.training.checkpoint_every)
            {
                state.metrics_len = log.len();
                last_ckpt = Some(checkpoint::save(run, &planner, &optim, &state)?);
            }
        }
        // Epoch end: validation + plateau schedule.
        let mut vsum = 0.0f64;
        let mut vn = 0usize;
        for item in val() {
            let b = item.map_err(TrainError::Data)?;
            vsum += validation_loss(&planner, &b, cfg, &dev)? as f64;
            vn += 1;
        }
        if vn > 0 {
            let vl = (vsum / vn as f64) as f32;
            state.val_losses.push(vl);
            state.schedule.step(vl as f64);
            log.write(&MetricRecord {
                kind: "epoch",
                stage: stage.into(),
                step: state.step,
                epoch,
                lr: state.schedule.lr,
                loss: vl,
                samples_per_s: 0.0,
                data_wait_s: 0.0,
                compute_s: 0.0,
                terms: vec![],
            })?;
        }
        state.epoch += 1;
        state.batch_in_epoch = 0;
        state.metrics_len = log.len();
        last_ckpt = Some(checkpoint::save(run, &planner, &optim, &state)?);
    }
    if last_ckpt.is_none() || state.batch_in_epoch > 0 {
        state.metrics_len = log.len();
        last_ckpt = Some(checkpoint::save(run, &planner, &optim, &state)?);
    }
    Ok(TrainReport {
        steps: state.step,
        epochs: state.epoch,
        lr: state.schedule.lr,
        losses: state.losses,
        val_losses: state.val_losses,
        rewards,
        checkpoint: last_ckpt,
        data_wait_s,
        compute_s,
    })
}

/// Samples per second of `steps` IL steps and `steps` RL steps (selector + generator, full
/// backward + AdamW) on `batch` at `cfg`'s model size, on `device`.
pub fn bench_throughput(
    cfg: &TrainConfig,
    batch: &Batch,
    steps: usize,
    device: &Device,
    drivable: DrivableFn<'_>,
) -> Result<(f64, f64)> {
    let il = bench_stage(cfg, Stage::Il, batch, steps, device, drivable)?;
    let rl = bench_stage(cfg, Stage::Rl, batch, steps, device, drivable)?;
    Ok((il, rl))
}

/// Samples per second of `steps` optimiser steps of `stage` on `batch` (after one untimed
/// warm-up step), from a freshly initialised planner on `device`.
pub fn bench_stage(
    cfg: &TrainConfig,
    stage: Stage,
    batch: &Batch,
    steps: usize,
    device: &Device,
    drivable: DrivableFn<'_>,
) -> Result<f64> {
    let dims = Dims::from_config(&cfg.features);
    check_batch(batch, &dims)?;
    let dev = device.clone().without_autodiff();
    let dev_ad = autodiff_device(&dev);
    crate::model::layers::seed(&dev_ad, cfg.training.seed);
    let mut c = cfg.clone();
    c.training.stage = stage;
    let mut planner = Planner::new(&c, &dev_ad);
    let mut optim = optimizer(&c);
    let mut rng = Rng::new(c.training.seed);
    let old = planner.valid();
    let mut run_step = |planner: Planner| -> Result<Planner> {
        // u64::MAX: past any critic warm-up, so the full step is timed.
        let (grads, _, _) = step_grads(
            &planner,
            &old,
            batch,
            &c,
            &dev,
            &dev_ad,
            &mut rng,
            drivable,
            u64::MAX,
        )?;
        let p = optim.step(c.training.lr, planner, grads);
        let _ = dev.sync();
        Ok(p)
    };
    planner = run_step(planner)?; // warm-up
    let t0 = Instant::now();
    for _ in 0..steps.max(1) {
        planner = run_step(planner)?;
    }
    Ok((batch.size * steps.max(1)) as f64 / t0.elapsed().as_secs_f64().max(1e-9))
}

/// Total losses of the first optimiser steps of `stage`, one per batch of `batches`, from a
/// freshly initialised planner on `device` with the model's dropout off: every other random
/// draw (weights, mode dropout, RL action noise) comes from the trainer's own seeded RNG, so two
/// backends given the same batches must agree up to floating-point error (the GPU check compares
/// a device against flex this way).
pub fn first_losses(
    cfg: &TrainConfig,
    stage: Stage,
    batches: &[Batch],
    device: &Device,
    drivable: DrivableFn<'_>,
) -> Result<Vec<f32>> {
    let dims = Dims::from_config(&cfg.features);
    let dev = device.clone().without_autodiff();
    let dev_ad = autodiff_device(&dev);
    crate::model::layers::seed(&dev_ad, cfg.training.seed);
    let mut c = cfg.clone();
    c.training.stage = stage;
    c.model.dropout = 0.0;
    let mut planner = Planner::new(&c, &dev_ad);
    let mut optim = optimizer(&c);
    let mut rng = Rng::new(c.training.seed);
    let old = planner.valid();
    let mut out = Vec::with_capacity(batches.len());
    for (i, batch) in batches.iter().enumerate() {
        check_batch(batch, &dims)?;
        let (grads, loss, _) = step_grads(
            &planner, &old, batch, &c, &dev, &dev_ad, &mut rng, drivable, i as u64,
        )?;
        out.push(loss);
        planner = optim.step(c.training.lr, planner, grads);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit;

    pub(crate) fn tiny_cfg(stage: Stage) -> TrainConfig {
        let mut c = TrainConfig {
            features: testkit::tiny_features(),
            ..Default::default()
        };
        c.model.d_model = 16;
        c.model.layers = 1;
        c.model.heads = 2;
        c.model.dropout = 0.0;
        c.training.stage = stage;
        c.training.batch_size = 4;
        c.training.lr = 3e-3;
        c.training.epochs = 1;
        c.training.checkpoint_every = 0;
        c.ablation.horizon = 4;
        c
    }

    fn run(cfg: &TrainConfig, dir: &Path, batches: &[Batch], resume: bool) -> TrainReport {
        let opts = TrainOptions {
            out_dir: dir.to_path_buf(),
            device: Device::flex(),
            drivable: &testkit::drivable,
            resume,
        };
        let b = batches.to_vec();
        train(
            cfg,
            &opts,
            move |_| b.clone().into_iter().map(Ok),
            Vec::new,
            &mut |_| {},
        )
        .unwrap()
    }

    #[test]
    fn smoke_all_stages() {
        let _g = testkit::rng_lock();
        let dir = tempfile::tempdir().unwrap();
        let batch = testkit::synthetic_batch(&testkit::tiny_features(), 4, 1);
        for stage in [Stage::Transition, Stage::Il, Stage::Rl] {
            let cfg = tiny_cfg(stage);
            let r = run(
                &cfg,
                &dir.path().join(stage_name(stage)),
                &[batch.clone(), batch.clone()],
                false,
            );
            assert_eq!(r.steps, 2);
            assert!(
                r.losses.iter().all(|l| l.is_finite()),
                "{stage:?} {:?}",
                r.losses
            );
        }
    }
}

#[cfg(test)]
mod training_tests {
    use super::tests::tiny_cfg;
    use super::*;
    use crate::testkit;

    fn opts(dir: &Path, resume: bool) -> TrainOptions<'static> {
        TrainOptions {
            out_dir: dir.to_path_buf(),
            device: Device::flex(),
            drivable: &testkit::drivable,
            resume,
        }
    }

    fn run_n(
        cfg: &TrainConfig,
        dir: &Path,
        batches: Vec<Batch>,
        epochs: usize,
        resume: bool,
    ) -> TrainReport {
        let _g = testkit::rng_lock();
        let mut c = cfg.clone();
        c.training.epochs = epochs;
        train(
            &c,
            &opts(dir, resume),
            move |_| batches.clone().into_iter().map(Ok),
            Vec::new,
            &mut |_| {},
        )
        .unwrap()
    }

    /// Stage 1 then stage 2 on a fixed batch; returns (stage-2 report).
    fn two_stage(stage: Stage, steps: usize, dir: &Path) -> TrainReport {
        let batch = testkit::synthetic_batch(&testkit::tiny_features(), 4, 5);
        let mut tc = tiny_cfg(Stage::Transition);
        tc.training.lr = 1e-2;
        let t = run_n(&tc, &dir.join("tm"), vec![batch.clone(); 40], 1, false);
        // The testkit's agents drive straight at constant speed, where the transition model's
        // constant-velocity base is exact: its loss starts at ~0 and must stay there, else halve.
        let last = *t.losses.last().unwrap();
        assert!(
            last < t.losses[0] * 0.5 || last < 1e-3,
            "transition {:?}",
            t.losses
        );
        let mut c = tiny_cfg(stage);
        c.training.init_from = Some(t.checkpoint.unwrap().display().to_string());
        c.training.lr = 3e-3;
        c.ablation.mode_dropout = false;
        run_n(&c, &dir.join("s2"), vec![batch; steps], 1, false)
    }

    #[test]
    fn il_overfits_a_tiny_batch() {
        let dir = tempfile::tempdir().unwrap();
        let r = two_stage(Stage::Il, 60, dir.path());
        let (first, last) = (r.losses[0], *r.losses.last().unwrap());
        assert!(last < first * 0.3, "IL loss {first} -> {last}");
    }

    #[test]
    fn rl_mean_reward_rises() {
        let dir = tempfile::tempdir().unwrap();
        let r = two_stage(Stage::Rl, 200, dir.path());
        let head: f32 = r.rewards[..10].iter().sum::<f32>() / 10.0;
        let tail: f32 = r.rewards[r.rewards.len() - 10..].iter().sum::<f32>() / 10.0;
        // Rewards are negative (displacement error + penalties): the penalty must shrink by half.
        assert!(
            head < 0.0 && tail > head * 0.5,
            "reward {head} -> {tail} {:?}",
            r.rewards
        );
    }

    #[test]
    fn same_seed_same_losses_and_resume_matches() {
        let batches: Vec<Batch> = (0..6)
            .map(|s| testkit::synthetic_batch(&testkit::tiny_features(), 4, s))
            .collect();
        let mut cfg = tiny_cfg(Stage::Il);
        cfg.model.dropout = 0.1;
        cfg.ablation.ego_history_dropout = true;
        let dir = tempfile::tempdir().unwrap();
        let a = run_n(&cfg, &dir.path().join("a"), batches.clone(), 2, false);
        let b = run_n(&cfg, &dir.path().join("b"), batches.clone(), 2, false);
        assert_eq!(a.losses, b.losses);
        assert_eq!(a.losses.len(), 12);
        // Kill after 4 steps (a checkpoint every 2), then resume to the end.
        let mut c2 = cfg.clone();
        c2.training.checkpoint_every = 2;
        let full = run_n(&c2, &dir.path().join("full"), batches.clone(), 2, false);
        assert_eq!(full.losses, a.losses);
        let mut killed = c2.clone();
        killed.training.max_steps = 5; // stops after step 5; the last checkpoint is step 4 ...
        let p = dir.path().join("k");
        run_n(&killed, &p, batches.clone(), 2, false);
        // ... but the finished run also checkpointed step 5 on exit; drop it to mimic a kill.
        std::fs::remove_dir_all(p.join("checkpoints/step-00000005")).unwrap();
        std::fs::write(p.join("checkpoints/latest"), "step-00000004").unwrap();
        let resumed = run_n(&c2, &p, batches, 2, true);
        assert_eq!(resumed.losses, a.losses);
        let lines = std::fs::read_to_string(p.join("metrics.jsonl")).unwrap();
        assert_eq!(
            lines
                .lines()
                .filter(|l| l.contains("\"kind\":\"step\""))
                .count(),
            12
        );
    }

    /// `mirror_prob` 1 trains on exactly the mirrored batches (the same losses as mirroring
    /// them beforehand with 0), and 0.5 mirrors some samples (other losses than none).
    #[test]
    fn mirrored_training_sees_the_mirrored_batches() {
        let f = testkit::tiny_features();
        let d = Dims::from_config(&f);
        // Futures off constant velocity (the zero-initialised residual head predicts it), so
        // the L1 is not zero and its gradient moves the model.
        let batches: Vec<Batch> = (0..3)
            .map(|s| {
                let mut b = testkit::synthetic_batch(&f, 4, s);
                for (k, v) in b.agents_future.iter_mut().enumerate() {
                    *v += 0.3 * ((k * 7 + s as usize) % 5) as f32 - 0.6;
                }
                b
            })
            .collect();
        let mirrored: Vec<Batch> = batches
            .iter()
            .map(|b| {
                let mut m = b.clone();
                for i in 0..m.size {
                    crate::augment::mirror_sample(&mut m, &d, i);
                }
                m
            })
            .collect();
        let cfg = tiny_cfg(Stage::Transition);
        let dir = tempfile::tempdir().unwrap();
        let plain = run_n(&cfg, &dir.path().join("p"), batches.clone(), 1, false);
        let pre = run_n(&cfg, &dir.path().join("m"), mirrored, 1, false);
        let mut all = cfg.clone();
        all.training.mirror_prob = 1.0;
        let on = run_n(&all, &dir.path().join("a"), batches.clone(), 1, false);
        assert_eq!(on.losses, pre.losses);
        assert_ne!(on.losses, plain.losses);
        let mut half = cfg.clone();
        half.training.mirror_prob = 0.5;
        let some = run_n(&half, &dir.path().join("h"), batches, 1, false);
        assert_ne!(some.losses, plain.losses);
        assert_ne!(some.losses, on.losses);
    }

    #[test]
    fn checkpoint_round_trip_gives_same_outputs() {
        let _g = testkit::rng_lock();
        let mut cfg = tiny_cfg(Stage::Il);
        cfg.training.seed = 3;
        let dev = Device::flex();
        let p = Planner::new(&cfg, &dev);
        let batch = testkit::synthetic_batch(&cfg.features, 2, 9);
        let dir = tempfile::tempdir().unwrap();
        let st = TrainState {
            step: 7,
            epoch: 0,
            batch_in_epoch: 0,
            rng: Rng::new(1),
            schedule: ReduceOnPlateau::new(1e-3, 0.3, 0, 0.0),
            metrics_len: 0,
            config_hash: cfg.hash_hex(),
            losses: vec![],
            val_losses: vec![],
        };
        let ck = checkpoint::save(dir.path(), &p, &optimizer(&cfg), &st).unwrap();
        let mut other = cfg.clone();
        other.training.seed = 99;
        let fresh = Planner::new(&other, &dev);
        let before = validation_loss(&fresh, &batch, &cfg, &dev).unwrap();
        let (loaded, _, st2) = checkpoint::load(&ck, fresh, optimizer(&cfg)).unwrap();
        assert_eq!(st2, st);
        let want = validation_loss(&p, &batch, &cfg, &dev).unwrap();
        assert_eq!(validation_loss(&loaded, &batch, &cfg, &dev).unwrap(), want);
        assert_ne!(before, want);
        assert_eq!(checkpoint::latest(dir.path()).unwrap(), Some(ck));
    }

    /// Every float parameter of a module, flattened in visiting order.
    fn params<M: Module>(m: &M) -> Vec<f32> {
        struct Flat(Vec<f32>);
        impl burn::module::ModuleVisitor for Flat {
            fn visit_float<const D: usize>(&mut self, p: &burn::module::Param<Tensor<D>>) {
                self.0
                    .extend(p.val().into_data().try_to_vec::<f32>().unwrap());
            }
        }
        let mut f = Flat(vec![]);
        m.visit(&mut f);
        f.0
    }

    /// One RL optimiser step at `step` from a fresh planner; returns (before, after).
    fn one_rl_step(cfg: &TrainConfig, step: u64) -> (Planner, Planner) {
        let _g = testkit::rng_lock();
        let dev = Device::flex();
        let dev_ad = autodiff_device(&dev);
        crate::model::layers::seed(&dev_ad, cfg.training.seed);
        let planner = Planner::new(cfg, &dev_ad);
        let old = planner.valid();
        let batch = testkit::synthetic_batch(&cfg.features, 4, 3);
        let mut rng = Rng::new(1);
        let (grads, _, _) = step_grads(
            &planner,
            &old,
            &batch,
            cfg,
            &dev,
            &dev_ad,
            &mut rng,
            &testkit::drivable,
            step,
        )
        .unwrap();
        let after = optimizer(cfg).step(cfg.training.lr, planner.clone(), grads);
        (planner, after)
    }

    #[test]
    fn critic_warmup_moves_only_the_value_head() {
        let mut cfg = tiny_cfg(Stage::Rl);
        cfg.ppo.value_warmup_steps = 5;
        let (a, b) = one_rl_step(&cfg, 4);
        assert_ne!(params(&a.generator.value), params(&b.generator.value));
        assert_eq!(params(&a.generator.policy), params(&b.generator.policy));
        assert_eq!(params(&a.generator.decoder), params(&b.generator.decoder));
        assert_eq!(params(&a.generator.backbone), params(&b.generator.backbone));
        assert_eq!(params(&a.selector), params(&b.selector));
        // Past the warm-up the policy moves again.
        let (a, b) = one_rl_step(&cfg, 5);
        assert_ne!(params(&a.generator.policy), params(&b.generator.policy));
        assert_ne!(params(&a.selector), params(&b.selector));
    }

    #[test]
    fn detached_value_loss_does_not_reach_the_decoder() {
        // Only the value term has a weight (and no weight decay), so whatever moves the
        // decoder comes from the value loss.
        let mut cfg = tiny_cfg(Stage::Rl);
        cfg.ppo.policy_weight = 0.0;
        cfg.ppo.entropy_weight = 0.0;
        cfg.training.weight_decay = 0.0;
        let (a, b) = one_rl_step(&cfg, 0);
        assert_ne!(params(&a.generator.decoder), params(&b.generator.decoder));
        cfg.ppo.value_detach = true;
        let (a, b) = one_rl_step(&cfg, 0);
        assert_eq!(params(&a.generator.decoder), params(&b.generator.decoder));
        assert_eq!(params(&a.generator.policy), params(&b.generator.policy));
        assert_ne!(params(&a.generator.value), params(&b.generator.value));
    }

    #[test]
    fn rl_il_anchor_is_the_only_policy_gradient_when_ppo_terms_are_off() {
        // PPO's policy and entropy terms off, the value head detached, no weight decay: the
        // generator's policy head moves only through the IL anchor.
        let mut cfg = tiny_cfg(Stage::Rl);
        cfg.ppo.policy_weight = 0.0;
        cfg.ppo.entropy_weight = 0.0;
        cfg.ppo.value_detach = true;
        cfg.training.weight_decay = 0.0;
        let (a, b) = one_rl_step(&cfg, 0);
        assert_eq!(params(&a.generator.policy), params(&b.generator.policy));
        cfg.training.rl_il_weight = 1.0;
        let (a, b) = one_rl_step(&cfg, 0);
        assert_ne!(params(&a.generator.policy), params(&b.generator.policy));
        // ... and not during the critic warm-up.
        cfg.ppo.value_warmup_steps = 1;
        let (a, b) = one_rl_step(&cfg, 0);
        assert_eq!(params(&a.generator.policy), params(&b.generator.policy));
    }

    #[test]
    fn batch_that_does_not_fit_is_refused() {
        let cfg = tiny_cfg(Stage::Il);
        let mut other = testkit::tiny_features();
        other.num_agents = 5;
        let batch = testkit::synthetic_batch(&other, 2, 1);
        let dir = tempfile::tempdir().unwrap();
        let _g = testkit::rng_lock();
        let e = train(
            &cfg,
            &opts(dir.path(), false),
            |_| vec![Ok(batch.clone())],
            Vec::new,
            &mut |_| {},
        )
        .unwrap_err();
        assert!(e.to_string().contains("`agents`"), "{e}");
    }
}
