//! `carp eval open-loop`: a trained checkpoint on the validation split of a cache.
//!
//! Reports ADE/FDE of the selected trajectory and of the best of all modes, the same for a
//! constant-velocity baseline, the selector and generator validation losses, open-loop collision
//! (against the transition model's predicted agents) and drivable-area violation rates over the
//! candidate set (mean/min/max over samples), and the paper's mode-consistency ratios: the share
//! of generated trajectories whose endpoint falls in their own lateral route / longitudinal interval.

use anyhow::{Context, Result, bail};
use carp_cache::batch::D_A;
use carp_cache::{Batch, Dims, LoaderOptions};
use carp_sim::geometry::f32::{OrientedBox, Pose};
use carp_train::TrainConfig;
use carp_train::config::ModeType;
use carp_train::device::{DeviceChoice, select};
use carp_train::diagnostics::{
    AgentErrors, SelectorStats, add_agent_errors, constant_velocity_agents,
};
use carp_train::model::Planner;
use carp_train::plan::plan;
use carp_train::rewards::{agent_boxes, ego_box, ego_size};
use carp_train::rule_selector::{self, RuleWeights};
use clap::Args;
use serde::Serialize;
use std::path::PathBuf;
use std::sync::Arc;

use crate::cmd_train::{Rasters, split_loader};

/// Arguments of `carp eval open-loop`.
#[derive(Args)]
pub struct OpenLoopArgs {
    /// Run folder of `carp train` (config.yaml + checkpoints/).
    #[arg(long)]
    pub run: PathBuf,
    /// Cache folder.
    #[arg(long)]
    pub cache: PathBuf,
    /// Validation split: every n-th log (must match training).
    #[arg(long, default_value_t = 4)]
    pub val_every: usize,
    /// Evaluate at most this many batches.
    #[arg(long, default_value_t = 50)]
    pub max_batches: usize,
    /// Evaluate every n-th batch of the (unshuffled) split only: with `--max-batches` a sample
    /// spread over all its logs at the cost of the first few batches (1 = consecutive batches,
    /// which come from the first logs only).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub batch_stride: u64,
    /// Print as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON report to this file (beside the printed text), so one run gives both.
    #[arg(long)]
    pub json_out: Option<PathBuf>,
    /// Evaluate on the training split instead (to tell overfitting from a train/eval mismatch).
    #[arg(long)]
    pub train_split: bool,
    /// Skip the model: only the expert-overlap rates of the agent-prediction baselines
    /// ([`OverlapBaselines`]), which are cheap, so a whole split can be scored.
    #[arg(long)]
    pub baselines_only: bool,
    /// Run the transition model only (no selector, generator or rule selector): its agent
    /// errors and expert-overlap rates with their baselines, at a small fraction of the cost.
    #[arg(long, conflicts_with = "baselines_only")]
    pub transition_only: bool,
}

/// Open-loop results.
#[derive(Debug, Default, Serialize)]
pub struct OpenLoopReport {
    /// Samples evaluated.
    pub samples: usize,
    /// ADE of the selected trajectory, m.
    pub ade: f64,
    /// FDE of the selected trajectory, m.
    pub fde: f64,
    /// ADE of the mode selector's most probable mode (no rules), m.
    pub top_ade: f64,
    /// FDE of the mode selector's most probable mode (no rules), m.
    pub top_fde: f64,
    /// ADE of the ground-truth (positive) mode's trajectory, m: the generator alone.
    pub positive_ade: f64,
    /// Share of samples with a positive mode whose most probable mode is that mode.
    pub selector_accuracy: f64,
    /// min over modes of ADE, m.
    pub min_ade: f64,
    /// min over modes of FDE, m.
    pub min_fde: f64,
    /// ADE of the constant-velocity baseline, m.
    pub cv_ade: f64,
    /// FDE of the constant-velocity baseline, m.
    pub cv_fde: f64,
    /// Validation loss of the run's stage (selector + generator).
    pub val_loss: f64,
    /// Share of candidates colliding with predicted agents: mean, min, max over samples.
    pub collision_rate: [f64; 3],
    /// Share of candidates leaving the drivable area: mean, min, max over samples.
    pub offroad_rate: [f64; 3],
    /// Share of samples whose expert stands at the present frame (< 0.5 m/s), and the share of
    /// those whose expert stays standing over its whole future (< 1 m): what a transition model
    /// that sees only the present cannot tell apart for the cars queued behind it.
    pub expert_standing_at_present: [f64; 2],
    /// Share of samples whose expert (logged) future overlaps a predicted agent: how often the
    /// rule selector's safety check would reject the ground truth itself.
    pub expert_collision_predicted: f64,
    /// Those samples by the kind of their first overlap (step, where the agent was, its category).
    pub expert_overlap_breakdown: OverlapBreakdown,
    /// Share of samples whose expert future overlaps a logged agent future (should be ~0).
    pub expert_collision_logged: f64,
    /// Share of samples whose expert future has an at-fault collision (the devkit's classes,
    /// [`rule_selector::Contact`]) with a predicted agent: what the selector's gate rejects.
    pub expert_collision_predicted_at_fault: f64,
    /// The same two shares with constant-velocity agents in place of the transition model's
    /// predictions (any overlap, at fault): the baseline the transition model should beat.
    pub expert_collision_cv: [f64; 2],
    /// Among the samples with a light cue ([`light_cue`]): the share whose expert overlaps a
    /// predicted agent (any, at fault); whether the model reads the cue shows against
    /// [`OverlapBaselines::standing_held`] on the same samples.
    pub expert_collision_predicted_cued: [f64; 2],
    /// The expert-overlap rate of prediction baselines built from the log itself: what a
    /// predictor that keeps standing agents standing cannot get under (see [`OverlapBaselines`]).
    pub expert_overlap_baselines: OverlapBaselines,
    /// Share of samples whose expert footprint leaves the drivable raster at some step (the
    /// selector's drivable gate applied to the ground truth).
    pub expert_offroad: f64,
    /// Share of samples whose expert future enters a red connector past its stop line (the
    /// selector's red-light gate applied to the ground truth; should be ~0).
    pub expert_runs_red: f64,
    /// Share of samples where no candidate was safe (the selector's emergency stop).
    pub emergency_stops: f64,
    /// ADE/FDE of the rule selector's variants ([`SELECTOR_VARIANTS`] order): what its
    /// collision gate and horizon cost against the ground truth, m.
    pub selector_variants: Vec<(String, [f64; 2])>,
    /// Share of candidates ending on their own route (lateral consistency).
    pub lateral_consistency: f64,
    /// Share of candidates ending in their own longitudinal interval.
    pub longitudinal_consistency: f64,
    /// ADE/FDE of the selection made with the other setting of the rule selector's TTC and
    /// speed-limit terms (off when the run's config has them on, and vice versa), m.
    pub selected_other_rules: [f64; 2],
    /// Transition model: agent ADE, FDE, and errors at 1, 3 and 8 s (NaN past the horizon), m.
    pub transition_agents: [f64; 5],
    /// The same for constant-velocity agents (the transition model's baseline).
    pub cv_agents: [f64; 5],
    /// Agents scored by the two lines above.
    pub agents_scored: usize,
    /// Mode selector top-5 accuracy (top-1 is `selector_accuracy`).
    pub selector_top5: f64,
    /// Accuracy of always choosing the most frequent positive mode of the evaluated samples.
    pub selector_majority_baseline: f64,
    /// Expected calibration error of the selector's top-1 probability (10 bins).
    pub selector_ece: f64,
    /// The selector's 5 most frequent argmax modes as (mode, share of samples).
    pub selector_predicted_modes: Vec<(usize, f64)>,
    /// The 5 most frequent positive modes as (mode, share of samples).
    pub selector_positive_modes: Vec<(usize, f64)>,
}

/// Runs `carp eval open-loop`.
pub fn run(a: OpenLoopArgs) -> Result<()> {
    let cfg = TrainConfig::from_file(&a.run.join("config.yaml"))?;
    if a.baselines_only {
        return run_baselines(&a, &cfg);
    }
    let dev = select(DeviceChoice::Cpu)?;
    let ckpt = carp_train::checkpoint::latest(&a.run)?
        .with_context(|| format!("{}: no checkpoint", a.run.display()))?;
    let planner = carp_train::checkpoint::load_model(&ckpt, Planner::new(&cfg, &dev))?;
    let loader = split_loader(
        &a.cache,
        LoaderOptions {
            batch_size: 32,
            shuffle: false,
            ..LoaderOptions::default()
        },
        a.val_every,
        !a.train_split,
    )?;
    let rasters = Arc::new(Rasters::load(&a.cache, &loader)?);
    let r2 = Arc::clone(&rasters);
    let drivable = move |b: &Batch, i: usize, x: f32, y: f32| r2.drivable(b, i, x, y);
    let d = loader.dims();
    let mut acc = Acc::default();
    let mut losses = vec![];
    for (k, batch) in strided(loader.iter(), a.batch_stride as usize).enumerate() {
        if k >= a.max_batches {
            break;
        }
        let batch = batch?;
        if a.transition_only {
            let agents = carp_train::plan::predict_agents(&planner, &batch, &cfg, &dev)?;
            let dt = cfg.features.future_step_s as f32;
            acc.add_transition(&batch, &d, &agents, dt, &drivable);
            continue;
        }
        losses.push(carp_train::run::validation_loss(&planner, &batch, &cfg, &dev)? as f64);
        let out = plan(&planner, &batch, &cfg, &dev, &drivable)?;
        acc.add(&batch, &d, &cfg, &out, &drivable);
    }
    if acc.n == 0 {
        bail!("{}: no validation samples", a.cache.display());
    }
    let mut r = acc.report();
    r.val_loss = losses.iter().sum::<f64>() / losses.len().max(1) as f64;
    if let Some(path) = &a.json_out {
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(&r)?)
            .with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        println!(
            "open-loop on {} validation samples ({}):",
            r.samples,
            ckpt.display()
        );
        if !a.transition_only {
            println!(
                "  selected      ADE {:.3} m  FDE {:.3} m  (rule-augmented)",
                r.ade, r.fde
            );
            println!(
                "  top mode      ADE {:.3} m  FDE {:.3} m  (selector argmax, no rules)",
                r.top_ade, r.top_fde
            );
            println!(
                "  positive mode ADE {:.3} m  (the ground-truth mode's rollout)",
                r.positive_ade
            );
            println!(
                "  selector accuracy {:.3} (argmax = positive mode)",
                r.selector_accuracy
            );
            println!(
                "  best of modes ADE {:.3} m  FDE {:.3} m",
                r.min_ade, r.min_fde
            );
            println!(
                "  const. vel.   ADE {:.3} m  FDE {:.3} m",
                r.cv_ade, r.cv_fde
            );
            println!("  validation loss {:.4}", r.val_loss);
            println!(
                "  candidates colliding  mean {:.3} min {:.3} max {:.3}",
                r.collision_rate[0], r.collision_rate[1], r.collision_rate[2]
            );
            println!(
                "  candidates off-road   mean {:.3} min {:.3} max {:.3}",
                r.offroad_rate[0], r.offroad_rate[1], r.offroad_rate[2]
            );
        }
        println!(
            "  expert future colliding: with predicted agents {:.3} (at fault {:.3}), with logged agents {:.3}; expert off the drivable raster {:.3}",
            r.expert_collision_predicted,
            r.expert_collision_predicted_at_fault,
            r.expert_collision_logged,
            r.expert_offroad
        );
        let bd = &r.expert_overlap_breakdown;
        if bd.samples > 0 {
            let share = |c: usize| c as f64 / bd.samples as f64;
            let steps: Vec<String> = bd
                .by_step
                .iter()
                .enumerate()
                .map(|(k, &c)| format!("{}:{:.2}", k + 1, share(c)))
                .collect();
            println!(
                "    their first overlap ({} samples): at step {}; agent ahead {:.2} / behind {:.2} / beside {:.2}; vehicle {:.2} / pedestrian {:.2} / bicycle {:.2}; expert standing {:.2}; agent unlogged at that step {:.2}; agent standing at the present {:.2}; predicted >= 1 m further than logged {:.2}; expert standing and agent predicted to start from standstill {:.2}; expert standing and predicted >= 1 m further than logged {:.2}; logged >= 1 m further than predicted {:.2}; agent standing at the present and logged >= 1 m further than predicted {:.2}",
                bd.samples,
                steps.join(" "),
                share(bd.ahead_behind_beside[0]),
                share(bd.ahead_behind_beside[1]),
                share(bd.ahead_behind_beside[2]),
                share(bd.by_category[0]),
                share(bd.by_category[1]),
                share(bd.by_category[2]),
                share(bd.ego_standing),
                share(bd.unlogged),
                share(bd.agent_standing),
                share(bd.ran_past_log),
                share(bd.standing_both_predicted_to_start),
                share(bd.ego_standing_ran_past_log),
                share(bd.fell_behind_log),
                share(bd.standing_agent_fell_behind),
            );
        }
        println!(
            "  expert standing at the present {:.3} of samples; of those, standing all the future {:.3}",
            r.expert_standing_at_present[0], r.expert_standing_at_present[1]
        );
        println!(
            "  expert future colliding with constant-velocity agents (baseline) {:.3} (at fault {:.3})",
            r.expert_collision_cv[0], r.expert_collision_cv[1]
        );
        print_baselines(&r.expert_overlap_baselines);
        println!(
            "  in the samples with a light cue: expert overlaps predicted agents {:.1} % (at fault {:.1} %)",
            100.0 * r.expert_collision_predicted_cued[0],
            100.0 * r.expert_collision_predicted_cued[1]
        );
        if !a.transition_only {
            println!(
                "  expert future entering a red connector {:.3}; emergency stops {:.3}",
                r.expert_runs_red, r.emergency_stops
            );
            for (name, v) in &r.selector_variants {
                println!("  selected, {name}  ADE {:.3} m  FDE {:.3} m", v[0], v[1]);
            }
            println!(
                "  mode consistency: lateral {:.3}, longitudinal {:.3}",
                r.lateral_consistency, r.longitudinal_consistency
            );
            let rules = if cfg.ablation.rule_ttc || cfg.ablation.rule_speed_limit {
                "without"
            } else {
                "with"
            };
            println!(
                "  selected {rules} TTC/speed-limit terms  ADE {:.3} m  FDE {:.3} m",
                r.selected_other_rules[0], r.selected_other_rules[1]
            );
        }
        let row = |v: &[f64; 5]| {
            format!(
                "ADE {:.3}  FDE {:.3}  @1s {:.3}  @3s {:.3}  @8s {:.3}",
                v[0], v[1], v[2], v[3], v[4]
            )
        };
        println!(
            "  transition model agents ({} agents): {}",
            r.agents_scored,
            row(&r.transition_agents)
        );
        println!(
            "  const. vel. agents (baseline):       {}",
            row(&r.cv_agents)
        );
        if !a.transition_only {
            println!(
                "  selector top-1 {:.3}  top-5 {:.3}  most-frequent-mode baseline {:.3}  ECE {:.3}",
                r.selector_accuracy, r.selector_top5, r.selector_majority_baseline, r.selector_ece
            );
            let modes = |v: &[(usize, f64)]| {
                v.iter()
                    .map(|(m, s)| format!("{m}:{s:.2}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            println!(
                "  selector argmax modes {}  positive modes {}  (mode:share; mode = lat * N_lon + lon)",
                modes(&r.selector_predicted_modes),
                modes(&r.selector_positive_modes)
            );
        }
    }
    Ok(())
}

/// `carp eval open-loop --baselines-only`: the agent-prediction baselines' expert-overlap rates
/// over the split, without loading or running a model.
fn run_baselines(a: &OpenLoopArgs, cfg: &TrainConfig) -> Result<()> {
    let loader = split_loader(
        &a.cache,
        LoaderOptions {
            batch_size: 32,
            shuffle: false,
            ..LoaderOptions::default()
        },
        a.val_every,
        !a.train_split,
    )?;
    let rasters = Arc::new(Rasters::load(&a.cache, &loader)?);
    let r2 = Arc::clone(&rasters);
    let drivable = move |b: &Batch, i: usize, x: f32, y: f32| r2.drivable(b, i, x, y);
    let d = loader.dims();
    let dt = cfg.features.future_step_s as f32;
    let mut counts = BaselineCounts::default();
    for (k, batch) in strided(loader.iter(), a.batch_stride as usize).enumerate() {
        if k >= a.max_batches {
            break;
        }
        let batch = batch?;
        let cv = constant_velocity_agents(&batch, (d.n, d.h1, d.t), dt);
        for b in 0..batch.size {
            counts.add(&batch, b, &d, &cv, dt, &drivable);
        }
    }
    if counts.n == 0 {
        bail!("{}: no validation samples", a.cache.display());
    }
    let r = counts.report();
    if let Some(path) = &a.json_out {
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(&r)?)
            .with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        println!("expert-overlap baselines on {} samples:", r.samples);
        print_baselines(&r);
    }
    Ok(())
}

/// The lines `eval open-loop` prints for [`OverlapBaselines`].
fn print_baselines(r: &OverlapBaselines) {
    let pct = |v: [f64; 2]| format!("{:.1} % (at fault {:.1} %)", 100.0 * v[0], 100.0 * v[1]);
    println!(
        "  expert overlaps: constant-velocity agents {}; logged agent futures {}",
        pct(r.constant_velocity),
        pct(r.logged)
    );
    println!(
        "  expert overlaps: logged futures, agents standing at the present held {}; held only without a light cue {} (cue in {:.1} % of samples)",
        pct(r.standing_held),
        pct(r.standing_held_uncued),
        100.0 * r.light_cue
    );
    println!(
        "  in the samples with a light cue: logged futures, standing agents held {}",
        pct(r.standing_held_cued)
    );
    println!(
        "  expert standing at the present {:.1} % of samples, starting within the horizon {:.1} %",
        100.0 * r.expert_standing,
        100.0 * r.expert_starts
    );
}

/// Agent predictions made from the log, scored like the transition model's: how often the
/// logged expert's future overlaps them (any overlap, at fault), as shares of the samples.
///
/// `logged` is the log itself (a perfect predictor; agents absent where unlogged), ~0 by
/// construction. `standing_held` is the log with every agent standing at the present
/// (< 0.5 m/s) held where it stands: a predictor perfect in everything except that it never
/// sees a standing car start, which is what a model of s_0 predicts when starting is rare and
/// unannounced (a queue waiting for a green). `standing_held_uncued` holds them only in samples
/// whose map shows no light cue ([`light_cue`]): a predictor that also foresees every start the
/// present lights announce. Their rates bound from below what any such predictor scores.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct OverlapBaselines {
    /// Samples scored.
    pub samples: usize,
    /// Constant-velocity agents: [any, at fault].
    pub constant_velocity: [f64; 2],
    /// The logged agent futures: [any, at fault].
    pub logged: [f64; 2],
    /// Logged futures, agents standing at the present held: [any, at fault].
    pub standing_held: [f64; 2],
    /// The same, held only in samples without a light cue: [any, at fault].
    pub standing_held_uncued: [f64; 2],
    /// Share of samples with a light cue.
    pub light_cue: f64,
    /// Among the samples with a light cue: the share whose expert overlaps the held log
    /// (any, at fault), the rate a predictor that ignores the cue reaches there at best.
    pub standing_held_cued: [f64; 2],
    /// Share of samples whose expert stands at the present (< 0.5 m/s).
    pub expert_standing: f64,
    /// Share of samples whose expert stands at the present and moves at least 2 m within its
    /// (training-grid) future: a start from standstill.
    pub expert_starts: f64,
}

/// Counts behind [`OverlapBaselines`].
#[derive(Debug, Clone, Default)]
struct BaselineCounts {
    n: usize,
    cv: [usize; 2],
    logged: [usize; 2],
    held: [usize; 2],
    held_uncued: [usize; 2],
    cue: usize,
    standing: usize,
    starts: usize,
}

impl BaselineCounts {
    /// Scores sample `b` (skipped without a valid expert future); `cv` = constant-velocity
    /// agents of the batch.
    fn add(
        &mut self,
        batch: &Batch,
        b: usize,
        d: &Dims,
        cv: &[f32],
        dt: f32,
        drivable: carp_train::rewards::DrivableFn<'_>,
    ) {
        if !(0..d.t).any(|t| batch.ego_future_mask[b * d.t + t]) {
            return;
        }
        self.n += 1;
        let (el, ew) = ego_size(batch, b, d.h1);
        let score = |pred: &[f32], into: &mut [usize; 2]| {
            let e = expert_collisions(batch, b, d, pred, (el, ew), dt, drivable);
            into[0] += e.predicted as usize;
            into[1] += e.predicted_at_fault as usize;
        };
        let cue = light_cue(batch, b, d);
        let one = |hold: bool| logged_agents(batch, b, d, hold);
        let (logged, held) = (one(false), one(true));
        score(cv, &mut self.cv);
        score(&logged, &mut self.logged);
        score(&held, &mut self.held);
        score(if cue { &logged } else { &held }, &mut self.held_uncued);
        self.cue += cue as usize;
        let o = (b * d.h1 + d.h1 - 1) * D_A;
        if batch.ego_history[o + 4].hypot(batch.ego_history[o + 5]) < 0.5 {
            self.standing += 1;
            self.starts += (0..d.t).any(|t| {
                let g = &batch.ego_future[(b * d.t + t) * 3..(b * d.t + t) * 3 + 2];
                batch.ego_future_mask[b * d.t + t] && g[0].hypot(g[1]) >= 2.0
            }) as usize;
        }
    }

    fn report(&self) -> OverlapBaselines {
        let n = self.n.max(1) as f64;
        let s = |c: [usize; 2]| [c[0] as f64 / n, c[1] as f64 / n];
        OverlapBaselines {
            samples: self.n,
            constant_velocity: s(self.cv),
            logged: s(self.logged),
            standing_held: s(self.held),
            standing_held_uncued: s(self.held_uncued),
            light_cue: self.cue as f64 / n,
            standing_held_cued: [
                (self.held[0] - self.held_uncued[0]) as f64 / self.cue.max(1) as f64,
                (self.held[1] - self.held_uncued[1]) as f64 / self.cue.max(1) as f64,
            ],
            expert_standing: self.standing as f64 / n,
            expert_starts: self.starts as f64 / n,
        }
    }
}

/// Where a predictor puts an agent it says is absent (no logged pose): far from any ego.
const ABSENT: f32 = 1.0e4;

/// The logged agent futures of sample `b` as a [B, N, T, 3] prediction buffer (other samples'
/// slots absent), each agent standing at the present (< 0.5 m/s) held at its present pose when
/// `hold_standing`; an agent without a logged pose at a step is absent there ([`ABSENT`]).
fn logged_agents(batch: &Batch, b: usize, d: &Dims, hold_standing: bool) -> Vec<f32> {
    let mut out = vec![ABSENT; batch.size * d.n * d.t * 3];
    for i in 0..d.n {
        let slot = b * d.n + i;
        if !batch.agents_mask[slot * d.h1 + d.h1 - 1] {
            continue;
        }
        let a = (slot * d.h1 + d.h1 - 1) * D_A;
        let now = &batch.agents[a..a + 6];
        let held = hold_standing && now[4].hypot(now[5]) < 0.5;
        for t in 0..d.t {
            let p = (slot * d.t + t) * 3;
            if held {
                out[p..p + 3].copy_from_slice(&[now[0], now[1], now[3].atan2(now[2])]);
            } else if batch.agents_future_mask[slot * d.t + t] {
                out[p..p + 3].copy_from_slice(&batch.agents_future[p..p + 3]);
            }
        }
    }
    out
}

/// Whether sample `b`'s present map announces a start: a lane or connector showing yellow
/// (the phase before another's green: in the generated signal plans a conflicting movement's
/// yellow precedes the waiting one's green by its yellow and all-red time), or one on the
/// route showing green (the ego's own movement already released).
fn light_cue(batch: &Batch, b: usize, d: &Dims) -> bool {
    use carp_cache::batch::D_M;
    (0..d.m).any(|m| {
        if !batch.map_lanes_mask[b * d.m + m] {
            return false;
        }
        let o = (b * d.m + m) * 3 * d.np * D_M;
        let (light, on_route) = (batch.map_lanes[o + 6], batch.map_lanes[o + 7]);
        light == 1.0 || (light == 0.0 && on_route == 1.0)
    })
}

/// The rule selector's variants the report scores: (name, at-fault-only gate, horizon s; a
/// negative horizon = 8 s without the red-light gate).
pub const SELECTOR_VARIANTS: [(&str, bool, f32); 5] = [
    ("any-overlap gate, 8 s", false, 0.0),
    ("at-fault gate, 8 s", true, 0.0),
    ("any-overlap gate, 4 s", false, 4.0),
    ("at-fault gate, 4 s", true, 4.0),
    ("at-fault gate, 8 s, no red-light gate", true, -1.0),
];

#[derive(Default)]
struct Acc {
    n: usize,
    ade: f64,
    fde: f64,
    top_ade: f64,
    top_fde: f64,
    pos_ade: f64,
    pos_n: usize,
    top_hits: usize,
    min_ade: f64,
    min_fde: f64,
    cv_ade: f64,
    cv_fde: f64,
    coll: Vec<f64>,
    expert_pred: usize,
    expert_breakdown: OverlapBreakdown,
    expert_logged: usize,
    expert_fault: usize,
    /// Samples with a light cue ([`light_cue`]), and of those the ones whose expert overlaps a
    /// predicted agent (any, at fault).
    expert_cued: [usize; 3],
    /// Samples whose expert future overlaps constant-velocity agents (any, at fault).
    expert_cv: [usize; 2],
    expert_off: usize,
    expert_red: usize,
    /// Samples whose expert stands at the present (< 0.5 m/s), and of those the ones whose
    /// expert stays standing (< 1 m over its future).
    ego_still: [usize; 2],
    stops: usize,
    variants: Vec<[f64; 2]>,
    off: Vec<f64>,
    lat_ok: usize,
    lon_ok: usize,
    cands: usize,
    other_ade: f64,
    other_fde: f64,
    agents_model: Option<AgentErrors>,
    agents_cv: Option<AgentErrors>,
    selector: SelectorStats,
    baselines: BaselineCounts,
}

/// (ADE, FDE) of `traj` ([steps, 3]) against the valid ground-truth steps.
fn errors(traj: &[f32], batch: &Batch, b: usize, d: &Dims, steps: usize) -> Option<(f64, f64)> {
    let mut sum = 0.0;
    let mut n = 0;
    let mut last = None;
    for t in 0..steps.min(d.t) {
        if !batch.ego_future_mask[b * d.t + t] {
            continue;
        }
        let g = &batch.ego_future[(b * d.t + t) * 3..(b * d.t + t) * 3 + 2];
        let p = &traj[t * 3..t * 3 + 2];
        let e = (((p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2)) as f64).sqrt();
        sum += e;
        n += 1;
        last = Some(e);
    }
    last.map(|l| (sum / n as f64, l))
}

impl Acc {
    fn add(
        &mut self,
        batch: &Batch,
        d: &Dims,
        cfg: &TrainConfig,
        out: &carp_train::plan::PlanOutput,
        drivable: carp_train::rewards::DrivableFn<'_>,
    ) {
        let steps = out.steps;
        let k = out.num_modes;
        let dt = cfg.features.future_step_s as f32;
        let dims = (d.n, d.h1, d.t);
        // Transition model vs constant-velocity agents at 1, 3 and 8 s.
        let at: Vec<usize> = [1.0f32, 3.0, 8.0]
            .iter()
            .map(|s| ((s / dt).round() as usize).max(1) - 1)
            .collect();
        let model = self
            .agents_model
            .get_or_insert_with(|| AgentErrors::new(&at));
        add_agent_errors(model, batch, &out.agents, dims);
        let cv_agents = constant_velocity_agents(batch, dims, dt);
        let cva = self.agents_cv.get_or_insert_with(|| AgentErrors::new(&at));
        add_agent_errors(cva, batch, &cv_agents, dims);
        let other = RuleWeights {
            ttc: !(cfg.ablation.rule_ttc || cfg.ablation.rule_speed_limit),
            speed_limit: !(cfg.ablation.rule_ttc || cfg.ablation.rule_speed_limit),
            ..RuleWeights::default()
        };
        for b in 0..batch.size {
            let sel = &out.selections[b];
            let Some((ade, fde)) = errors(&sel.trajectory, batch, b, d, steps) else {
                continue;
            };
            self.n += 1;
            self.ade += ade;
            self.fde += fde;
            let cand =
                |m: usize| &out.candidates[(b * k + m) * steps * 3..(b * k + m + 1) * steps * 3];
            let (mut best_a, mut best_f) = (f64::MAX, f64::MAX);
            for m in 0..k {
                if let Some((a, f)) = errors(cand(m), batch, b, d, steps) {
                    best_a = best_a.min(a);
                    best_f = best_f.min(f);
                }
            }
            self.min_ade += best_a;
            self.min_fde += best_f;
            // The selector's own choice, without the rules.
            let probs = &out.mode_probs[b * k..(b + 1) * k];
            let top = (0..k)
                .max_by(|&x, &y| probs[x].total_cmp(&probs[y]).then(y.cmp(&x)))
                .unwrap_or(0);
            if let Some((a, f)) = errors(cand(top), batch, b, d, steps) {
                self.top_ade += a;
                self.top_fde += f;
            }
            let positive = if cfg.ablation.mode_type == ModeType::LonLat {
                batch.mode[b]
            } else {
                batch.mode_lon[b]
            };
            let alt = rule_selector::select(
                batch,
                b,
                &out.candidates[b * k * steps * 3..(b + 1) * k * steps * 3],
                steps,
                probs,
                &out.agents,
                dims,
                dt,
                drivable,
                other,
            );
            let (oa, of) = errors(&alt.trajectory, batch, b, d, steps).unwrap_or((ade, fde));
            self.other_ade += oa;
            self.other_fde += of;
            self.stops += sel.index.is_none() as usize;
            if self.variants.is_empty() {
                self.variants = vec![[0.0; 2]; SELECTOR_VARIANTS.len()];
            }
            for (v, (_, at_fault_only, horizon_s)) in SELECTOR_VARIANTS.iter().enumerate() {
                let alt = rule_selector::select(
                    batch,
                    b,
                    &out.candidates[b * k * steps * 3..(b + 1) * k * steps * 3],
                    steps,
                    probs,
                    &out.agents,
                    dims,
                    dt,
                    drivable,
                    RuleWeights {
                        ttc: cfg.ablation.rule_ttc,
                        speed_limit: cfg.ablation.rule_speed_limit,
                        at_fault_only: *at_fault_only,
                        horizon_s: horizon_s.max(0.0),
                        red_light: *horizon_s >= 0.0,
                        ..RuleWeights::default()
                    },
                );
                let (va, vf) = errors(&alt.trajectory, batch, b, d, steps).unwrap_or((ade, fde));
                self.variants[v][0] += va;
                self.variants[v][1] += vf;
            }
            if positive >= 0 && (positive as usize) < k {
                let p = positive as usize;
                self.selector.add(probs, p);
                if let Some((a, _)) = errors(cand(p), batch, b, d, steps) {
                    self.pos_ade += a;
                    self.pos_n += 1;
                    self.top_hits += (top == p) as usize;
                }
            }
            // Constant velocity from the present ego state (anchor frame).
            let o = (b * d.h1 + d.h1 - 1) * D_A;
            let (vx, vy) = (batch.ego_history[o + 4], batch.ego_history[o + 5]);
            let cv: Vec<f32> = (0..steps)
                .flat_map(|t| {
                    let s = (t + 1) as f32 * dt;
                    [vx * s, vy * s, 0.0]
                })
                .collect();
            let (ca, cf) = errors(&cv, batch, b, d, steps).unwrap_or((0.0, 0.0));
            self.cv_ade += ca;
            self.cv_fde += cf;
            // Candidate safety.
            let (el, ew) = ego_size(batch, b, d.h1);
            let (mut coll, mut off) = (0usize, 0usize);
            for m in 0..k {
                let c = cand(m);
                let mut hit = false;
                let mut offroad = false;
                for t in 0..steps.min(d.t) {
                    let (x, y, h) = (c[t * 3], c[t * 3 + 1], c[t * 3 + 2]);
                    let ego = ego_box(Pose::new(x, y, h), el, ew);
                    if agent_boxes(batch, &out.agents, b, t, (d.n, d.h1, d.t))
                        .iter()
                        .any(|a| a.overlaps(&ego))
                    {
                        hit = true;
                    }
                    if !drivable(batch, b, x, y) {
                        offroad = true;
                    }
                }
                coll += hit as usize;
                off += offroad as usize;
                // Consistency: the endpoint's nearest route and longitudinal interval.
                if cfg.ablation.mode_type == ModeType::LonLat && k == d.l * d.lon {
                    let (lat, lon) = (m / d.lon, m % d.lon);
                    if batch.routes_mask[b * d.l + lat] {
                        let end = (c[(steps - 1) * 3], c[(steps - 1) * 3 + 1]);
                        if let Some((near, progress)) = nearest_route(batch, b, d, end) {
                            self.cands += 1;
                            self.lat_ok += (near == lat) as usize;
                            let interval = ((progress / cfg.features.lon_max_distance_m)
                                * d.lon as f64)
                                .floor()
                                .clamp(0.0, d.lon as f64 - 1.0)
                                as usize;
                            self.lon_ok += (interval == lon) as usize;
                        }
                    }
                }
            }
            self.add_expert(batch, b, d, &out.agents, &cv_agents, dt, drivable);
            self.coll.push(coll as f64 / k as f64);
            self.off.push(off as f64 / k as f64);
        }
    }

    /// The transition model alone (`--transition-only`): its agents `agents` ([B, N, T, 3]) and
    /// constant-velocity agents against the log, and the expert's overlaps with each.
    fn add_transition(
        &mut self,
        batch: &Batch,
        d: &Dims,
        agents: &[f32],
        dt: f32,
        drivable: carp_train::rewards::DrivableFn<'_>,
    ) {
        let dims = (d.n, d.h1, d.t);
        let at: Vec<usize> = [1.0f32, 3.0, 8.0]
            .iter()
            .map(|s| ((s / dt).round() as usize).max(1) - 1)
            .collect();
        let model = self
            .agents_model
            .get_or_insert_with(|| AgentErrors::new(&at));
        add_agent_errors(model, batch, agents, dims);
        let cv_agents = constant_velocity_agents(batch, dims, dt);
        let cva = self.agents_cv.get_or_insert_with(|| AgentErrors::new(&at));
        add_agent_errors(cva, batch, &cv_agents, dims);
        for b in 0..batch.size {
            if !(0..d.t).any(|t| batch.ego_future_mask[b * d.t + t]) {
                continue;
            }
            self.n += 1;
            self.add_expert(batch, b, d, agents, &cv_agents, dt, drivable);
        }
    }

    /// Sample `b`'s expert future against the predicted agents `agents`, constant-velocity
    /// agents `cv_agents` and the log baselines; the drivable and red-light checks of it.
    #[allow(clippy::too_many_arguments)]
    fn add_expert(
        &mut self,
        batch: &Batch,
        b: usize,
        d: &Dims,
        agents: &[f32],
        cv_agents: &[f32],
        dt: f32,
        drivable: carp_train::rewards::DrivableFn<'_>,
    ) {
        let o = (b * d.h1 + d.h1 - 1) * D_A;
        if batch.ego_history[o + 4].hypot(batch.ego_history[o + 5]) < 0.5 {
            self.ego_still[0] += 1;
            self.ego_still[1] += stays_standing(batch, b, d) as usize;
        }
        let (el, ew) = ego_size(batch, b, d.h1);
        let ec = expert_collisions(batch, b, d, agents, (el, ew), dt, drivable);
        self.expert_pred += ec.predicted as usize;
        if let Some(f) = &ec.first_predicted {
            self.expert_breakdown.add(f, d.t);
        }
        self.expert_logged += ec.logged as usize;
        self.expert_fault += ec.predicted_at_fault as usize;
        if light_cue(batch, b, d) {
            self.expert_cued[0] += 1;
            self.expert_cued[1] += ec.predicted as usize;
            self.expert_cued[2] += ec.predicted_at_fault as usize;
        }
        let cv_before = self.baselines.cv;
        self.baselines.add(batch, b, d, cv_agents, dt, drivable);
        self.expert_cv[0] += self.baselines.cv[0] - cv_before[0];
        self.expert_cv[1] += self.baselines.cv[1] - cv_before[1];
        self.expert_off += ec.offroad as usize;
        self.expert_red += ec.runs_red as usize;
    }

    fn report(&self) -> OpenLoopReport {
        let n = self.n.max(1) as f64;
        let stats = |v: &[f64]| {
            let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
            let min = v.iter().copied().fold(f64::MAX, f64::min);
            let max = v.iter().copied().fold(f64::MIN, f64::max);
            [mean, min, max]
        };
        OpenLoopReport {
            samples: self.n,
            ade: self.ade / n,
            fde: self.fde / n,
            top_ade: self.top_ade / n,
            top_fde: self.top_fde / n,
            positive_ade: self.pos_ade / self.pos_n.max(1) as f64,
            selector_accuracy: self.top_hits as f64 / self.pos_n.max(1) as f64,
            min_ade: self.min_ade / n,
            min_fde: self.min_fde / n,
            cv_ade: self.cv_ade / n,
            cv_fde: self.cv_fde / n,
            val_loss: 0.0,
            collision_rate: stats(&self.coll),
            offroad_rate: stats(&self.off),
            expert_collision_predicted: self.expert_pred as f64 / n,
            expert_overlap_breakdown: self.expert_breakdown.clone(),
            expert_collision_predicted_at_fault: self.expert_fault as f64 / n,
            expert_collision_cv: [self.expert_cv[0] as f64 / n, self.expert_cv[1] as f64 / n],
            expert_overlap_baselines: self.baselines.report(),
            expert_collision_predicted_cued: [
                self.expert_cued[1] as f64 / self.expert_cued[0].max(1) as f64,
                self.expert_cued[2] as f64 / self.expert_cued[0].max(1) as f64,
            ],
            expert_offroad: self.expert_off as f64 / n,
            expert_standing_at_present: [
                self.ego_still[0] as f64 / n,
                self.ego_still[1] as f64 / self.ego_still[0].max(1) as f64,
            ],
            expert_runs_red: self.expert_red as f64 / n,
            emergency_stops: self.stops as f64 / n,
            selector_variants: SELECTOR_VARIANTS
                .iter()
                .zip(&self.variants)
                .map(|((name, _, _), v)| (name.to_string(), [v[0] / n, v[1] / n]))
                .collect(),
            expert_collision_logged: self.expert_logged as f64 / n,
            lateral_consistency: self.lat_ok as f64 / self.cands.max(1) as f64,
            longitudinal_consistency: self.lon_ok as f64 / self.cands.max(1) as f64,
            selected_other_rules: [self.other_ade / n, self.other_fde / n],
            transition_agents: agent_row(self.agents_model.as_ref()),
            cv_agents: agent_row(self.agents_cv.as_ref()),
            agents_scored: self.agents_model.as_ref().map_or(0, |a| a.agents),
            selector_top5: self.selector.top5_accuracy(),
            selector_majority_baseline: self.selector.majority_accuracy(),
            selector_ece: self.selector.ece(),
            selector_predicted_modes: self
                .selector
                .most_frequent(&self.selector.predicted_counts, 5),
            selector_positive_modes: self
                .selector
                .most_frequent(&self.selector.positive_counts, 5),
        }
    }
}

/// ADE, FDE and the errors at 1/3/8 s of an agent-error accumulator (NaN when absent).
fn agent_row(a: Option<&AgentErrors>) -> [f64; 5] {
    let Some(a) = a else {
        return [f64::NAN; 5];
    };
    let at = a.at_means();
    let g = |i: usize| at.get(i).copied().unwrap_or(f64::NAN);
    [a.ade(), a.fde(), g(0), g(1), g(2)]
}

/// How sample `b`'s expert future meets the world: overlaps with predicted agents (any, at
/// fault) and logged agent futures, and footprint corners off the drivable raster.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct ExpertCollisions {
    predicted: bool,
    /// Where the expert first overlaps a predicted agent, when it does.
    first_predicted: Option<FirstOverlap>,
    predicted_at_fault: bool,
    logged: bool,
    offroad: bool,
    runs_red: bool,
}

/// The first overlap of the expert future with a predicted agent: what kind of overlap the
/// transition model's error makes (the breakdown printed by `eval open-loop`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct FirstOverlap {
    /// Future step (0-based) of the first overlap.
    step: usize,
    /// The agent's present position in the anchor (ego) frame: its x and y.
    rel: (f32, f32),
    /// `agents_category` of the agent (0 vehicle, 1 pedestrian, 2 bicycle).
    category: u8,
    /// The agent has no logged pose at that step (left the log or the radius).
    unlogged: bool,
    /// The expert moves less than 1 m over its whole future.
    ego_standing: bool,
    /// The agent stands at the present frame (speed < 0.5 m/s).
    agent_standing: bool,
    /// The agent is logged at that step and its predicted position lies at least 1 m further
    /// from its present one than its logged position does: predicted to go where it did not.
    ran_past_log: bool,
    /// The agent is logged at that step at least 1 m further from its present position than
    /// predicted: it went on (drove off, or away) where the prediction stayed behind.
    fell_behind_log: bool,
}

/// Counts of the samples whose expert future overlaps a predicted agent, by the kind of their
/// first overlap ([`FirstOverlap`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct OverlapBreakdown {
    /// Samples with an overlap.
    pub samples: usize,
    /// By the step of the first overlap (index = step, 0-based).
    pub by_step: Vec<usize>,
    /// The agent was ahead of the ego (within 45 deg of its heading, from the rear axle),
    /// behind it (within 45 deg of its back), or beside it.
    pub ahead_behind_beside: [usize; 3],
    /// The agent is a vehicle, a pedestrian, a bicycle.
    pub by_category: [usize; 3],
    /// The expert stands (< 1 m over its future).
    pub ego_standing: usize,
    /// The agent has no logged pose at the overlap step.
    pub unlogged: usize,
    /// The agent stands at the present frame (< 0.5 m/s).
    pub agent_standing: usize,
    /// The agent's prediction runs at least 1 m further from its present position than its
    /// logged pose at that step (it went less far, or stayed).
    pub ran_past_log: usize,
    /// Both: the expert stands all the future and the agent stood at the present but is
    /// predicted to move off (a queue predicted to start that did not).
    pub standing_both_predicted_to_start: usize,
    /// The expert stands all the future and the agent's prediction runs at least 1 m past its
    /// log: an agent that stopped short of (or turned away from) the standing ego, predicted on.
    pub ego_standing_ran_past_log: usize,
    /// The agent's logged pose lies at least 1 m further from its present one than predicted.
    pub fell_behind_log: usize,
    /// The agent stood at the present and drove off in the log (>= 1 m further than
    /// predicted): a standing car predicted to stay that started, the ego following it.
    pub standing_agent_fell_behind: usize,
}

impl OverlapBreakdown {
    fn add(&mut self, f: &FirstOverlap, steps: usize) {
        if self.by_step.len() < steps {
            self.by_step.resize(steps, 0);
        }
        self.samples += 1;
        self.by_step[f.step.min(steps.saturating_sub(1))] += 1;
        let side = if f.rel.0 > f.rel.1.abs() {
            0
        } else if f.rel.0 < -f.rel.1.abs() {
            1
        } else {
            2
        };
        self.ahead_behind_beside[side] += 1;
        self.by_category[(f.category as usize).min(2)] += 1;
        self.ego_standing += f.ego_standing as usize;
        self.unlogged += f.unlogged as usize;
        self.agent_standing += f.agent_standing as usize;
        self.ran_past_log += f.ran_past_log as usize;
        self.standing_both_predicted_to_start +=
            (f.ego_standing && f.agent_standing && f.ran_past_log) as usize;
        self.ego_standing_ran_past_log += (f.ego_standing && f.ran_past_log) as usize;
        self.fell_behind_log += f.fell_behind_log as usize;
        self.standing_agent_fell_behind += (f.agent_standing && f.fell_behind_log) as usize;
    }
}

fn expert_collisions(
    batch: &Batch,
    b: usize,
    d: &Dims,
    pred: &[f32],
    (el, ew): (f32, f32),
    dt: f32,
    drivable: carp_train::rewards::DrivableFn<'_>,
) -> ExpertCollisions {
    let mut r = ExpertCollisions::default();
    let dims = (d.n, d.h1, d.t);
    let mut prev = Pose::default();
    let o = (b * d.h1 + d.h1 - 1) * D_A;
    let h = &batch.ego_history[o..o + 4];
    let red =
        rule_selector::RedLights::new(batch, b, Pose::new(h[0], h[1], h[3].atan2(h[2])), el, true);
    for t in 0..d.t {
        if !batch.ego_future_mask[b * d.t + t] {
            continue;
        }
        let g = &batch.ego_future[(b * d.t + t) * 3..(b * d.t + t) * 3 + 3];
        let pose = Pose::new(g[0], g[1], g[2]);
        let v = (pose.x - prev.x).hypot(pose.y - prev.y) / dt.max(1e-6);
        prev = pose;
        let ego = ego_box(pose, el, ew);
        if agent_boxes(batch, pred, b, t, dims)
            .iter()
            .any(|a| a.overlaps(&ego))
        {
            r.predicted = true;
            if r.first_predicted.is_none() {
                r.first_predicted = first_overlap(batch, b, d, pred, &ego, t);
            }
        }
        if rule_selector::ego_collides(batch, pred, b, t, dims, dt, (pose, v, el, ew), true) {
            r.predicted_at_fault = true;
        }
        if ego
            .corners()
            .iter()
            .any(|&(x, y)| !drivable(batch, b, x, y))
        {
            r.offroad = true;
        }
        r.runs_red |= red.runs(pose);
        for i in 0..d.n {
            let present = batch.agents_mask[(b * d.n + i) * d.h1 + d.h1 - 1];
            if !present || !batch.agents_future_mask[(b * d.n + i) * d.t + t] {
                continue;
            }
            let a = ((b * d.n + i) * d.h1 + d.h1 - 1) * D_A;
            let p = ((b * d.n + i) * d.t + t) * 3;
            let f = &batch.agents_future[p..p + 3];
            let agent = OrientedBox {
                pose: Pose::new(f[0], f[1], f[2]),
                length: batch.agents[a + 6].max(0.1),
                width: batch.agents[a + 7].max(0.1),
            };
            if agent.overlaps(&ego) {
                r.logged = true;
            }
        }
    }
    r
}

/// The first present agent (slot order) whose predicted box at step `t` overlaps `ego`, with
/// where it was and whether the expert stands ([`FirstOverlap`]).
fn first_overlap(
    batch: &Batch,
    b: usize,
    d: &Dims,
    pred: &[f32],
    ego: &OrientedBox,
    t: usize,
) -> Option<FirstOverlap> {
    let i = (0..d.n).find(|&i| {
        let a = ((b * d.n + i) * d.h1 + d.h1 - 1) * D_A;
        let p = ((b * d.n + i) * d.t + t) * 3;
        batch.agents_mask[(b * d.n + i) * d.h1 + d.h1 - 1]
            && OrientedBox {
                pose: Pose::new(pred[p], pred[p + 1], pred[p + 2]),
                length: batch.agents[a + 6].max(0.1),
                width: batch.agents[a + 7].max(0.1),
            }
            .overlaps(ego)
    })?;
    let a = ((b * d.n + i) * d.h1 + d.h1 - 1) * D_A;
    let (x0, y0) = (batch.agents[a], batch.agents[a + 1]);
    let p = ((b * d.n + i) * d.t + t) * 3;
    let unlogged = !batch.agents_future_mask[(b * d.n + i) * d.t + t];
    let travel = |x: f32, y: f32| (x - x0).hypot(y - y0);
    let (went, predicted) = (
        travel(batch.agents_future[p], batch.agents_future[p + 1]),
        travel(pred[p], pred[p + 1]),
    );
    let ran_past_log = !unlogged && predicted >= went + 1.0;
    let fell_behind_log = !unlogged && went >= predicted + 1.0;
    Some(FirstOverlap {
        step: t,
        rel: (x0, y0),
        category: batch.agents[a + 9].round().clamp(0.0, 255.0) as u8,
        unlogged,
        ego_standing: stays_standing(batch, b, d),
        agent_standing: batch.agents[a + 4].hypot(batch.agents[a + 5]) < 0.5,
        ran_past_log,
        fell_behind_log,
    })
}

/// Every `stride`-th item of `it`, from the first (`--batch-stride`).
fn strided<I: Iterator>(it: I, stride: usize) -> impl Iterator<Item = I::Item> {
    it.step_by(stride.max(1))
}

/// Whether sample `b`'s expert ends its (valid) future less than 1 m from where it is now.
fn stays_standing(batch: &Batch, b: usize, d: &Dims) -> bool {
    (0..d.t)
        .rev()
        .find(|&k| batch.ego_future_mask[b * d.t + k])
        .is_some_and(|k| {
            let g = &batch.ego_future[(b * d.t + k) * 3..(b * d.t + k) * 3 + 2];
            g[0].hypot(g[1]) < 1.0
        })
}

/// The valid route nearest to `p` and the arc length of `p`'s nearest route point along it.
fn nearest_route(batch: &Batch, b: usize, d: &Dims, p: (f32, f32)) -> Option<(usize, f64)> {
    let mut best: Option<(f32, usize, f64)> = None;
    for l in 0..d.l {
        if !batch.routes_mask[b * d.l + l] {
            continue;
        }
        let mut arc = 0.0f64;
        let mut prev: Option<(f32, f32)> = None;
        for k in 0..d.r {
            if !batch.routes_point_mask[(b * d.l + l) * d.r + k] {
                continue;
            }
            let o = ((b * d.l + l) * d.r + k) * carp_cache::batch::D_M;
            let q = (batch.routes[o], batch.routes[o + 1]);
            if let Some(pr) = prev {
                arc += (((q.0 - pr.0).powi(2) + (q.1 - pr.1).powi(2)) as f64).sqrt();
            }
            prev = Some(q);
            let dist = (q.0 - p.0).powi(2) + (q.1 - p.1).powi(2);
            if best.is_none_or(|(bd, _, _)| dist < bd) {
                best = Some((dist, l, arc));
            }
        }
    }
    best.map(|(_, l, a)| (l, a))
}

/// Validation losses and ADE of a run (the sweep's open-loop columns).
pub struct OpenLosses {
    /// Mean selector loss (cross-entropy + side task) over validation batches.
    pub selector_loss: f64,
    /// Mean IL generator loss (L1 of the positive-mode rollout to the expert).
    pub generator_loss: f64,
    /// ADE of the mode selector's top mode (the learned planner's open-loop output).
    pub ade: f64,
    /// Samples evaluated.
    pub samples: usize,
}

/// Computes [`OpenLosses`] on the validation split of `cache`.
pub fn losses(
    ctx: &crate::model_planner::ModelContext,
    cache: &std::path::Path,
    val_every: usize,
    max_batches: usize,
) -> Result<OpenLosses> {
    use burn::module::Module;
    use carp_train::il::{DropoutDraw, frozen_predictions, il_generator_loss, selector_loss};
    use carp_train::tensors::{BatchTensors, scalar};
    let loader = split_loader(
        cache,
        LoaderOptions {
            batch_size: 32,
            shuffle: false,
            ..LoaderOptions::default()
        },
        val_every,
        true,
    )?;
    let d = loader.dims();
    let raster = Rasters::load(cache, &loader)?;
    let drivable = |b: &Batch, i: usize, x: f32, y: f32| raster.drivable(b, i, x, y);
    let planner = ctx.planner.valid();
    let (mut sel, mut generator, mut n_batches) = (0.0, 0.0, 0usize);
    let mut acc = Acc::default();
    let mut rng = carp_train::rng::Rng::new(0);
    for (k, batch) in loader.iter().enumerate() {
        if k >= max_batches {
            break;
        }
        let batch = batch?;
        let bt = BatchTensors::from_batch(&batch, &d, &ctx.device)?;
        let drop = DropoutDraw::draw(&ctx.cfg, batch.size, d.l, &mut rng, false);
        sel += scalar(selector_loss(&planner, &bt, &ctx.cfg, &drop).0) as f64;
        let (pred, _) = frozen_predictions(&planner, &bt, &ctx.device);
        generator += scalar(il_generator_loss(&planner, &bt, &pred, &ctx.cfg, &drop).0) as f64;
        n_batches += 1;
        let out = plan(&planner, &batch, &ctx.cfg, &ctx.device, &drivable)?;
        acc.add(&batch, &d, &ctx.cfg, &out, &drivable);
    }
    if n_batches == 0 {
        bail!("{}: no validation samples", cache.display());
    }
    let r = acc.report();
    Ok(OpenLosses {
        selector_loss: sel / n_batches as f64,
        generator_loss: generator / n_batches as f64,
        ade: r.top_ade,
        samples: r.samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use carp_train::plan::PlanOutput;
    use carp_train::rule_selector::Selection;

    /// One sample, 2 routes x 3 lon modes, expert straight along x at 1 m per step. Mode m's
    /// candidate is the expert shifted sideways by `shift[m]` m, so its ADE and FDE are exactly
    /// `shift[m]`; the rule-augmented selection is the 3 m candidate.
    fn case(probs: [f32; 6], positive: i64) -> (OpenLoopReport, Batch) {
        let mut cfg = TrainConfig {
            features: carp_train::testkit::tiny_features(),
            ..Default::default()
        };
        cfg.ablation.horizon = 4;
        let d = Dims::from_config(&cfg.features);
        let mut batch = carp_train::testkit::synthetic_batch(&cfg.features, 1, 5);
        for t in 0..d.t {
            batch.ego_future[t * 3..t * 3 + 3].copy_from_slice(&[(t + 1) as f32, 0.0, 0.0]);
            batch.ego_future_mask[t] = true;
        }
        batch.mode[0] = positive;
        batch.agents_mask.iter_mut().for_each(|m| *m = false);
        let shift = [5.0f32, 0.0, 2.0, 3.0, 5.0, 5.0];
        let mut candidates = vec![];
        for s in shift {
            for t in 0..4 {
                candidates.extend_from_slice(&[(t + 1) as f32, s, 0.0]);
            }
        }
        let selected = candidates[3 * 12..4 * 12].to_vec();
        let out = PlanOutput {
            candidates,
            mode_probs: probs.to_vec(),
            agents: vec![0.0; d.n * d.t * 3],
            selections: vec![Selection {
                index: Some(3),
                trajectory: selected,
                scores: vec![0.0; 6],
                safe: vec![true; 6],
            }],
            num_modes: 6,
            steps: 4,
        };
        let mut acc = Acc::default();
        let all_drivable = |_: &Batch, _: usize, _: f32, _: f32| true;
        acc.add(&batch, &d, &cfg, &out, &all_drivable);
        (acc.report(), batch)
    }

    #[test]
    fn top_mode_positive_mode_and_accuracy_by_hand() {
        // The selector's favourite is mode 2 (2 m off), the positive mode is 1 (exact).
        let (r, _) = case([0.1, 0.2, 0.4, 0.1, 0.1, 0.1], 1);
        assert_eq!(r.samples, 1);
        assert!(
            (r.ade - 3.0).abs() < 1e-6 && (r.fde - 3.0).abs() < 1e-6,
            "{r:?}"
        );
        assert!((r.top_ade - 2.0).abs() < 1e-6 && (r.top_fde - 2.0).abs() < 1e-6);
        assert!(r.positive_ade.abs() < 1e-6 && r.min_ade.abs() < 1e-6);
        assert_eq!(r.selector_accuracy, 0.0);
        // Favourite = positive: accuracy 1 and the top mode is exact.
        let (r, _) = case([0.1, 0.5, 0.1, 0.1, 0.1, 0.1], 1);
        assert_eq!(r.selector_accuracy, 1.0);
        assert!(r.top_ade.abs() < 1e-6);
        // No positive mode: accuracy and positive ADE have no samples (reported 0).
        let (r, _) = case([0.1, 0.5, 0.1, 0.1, 0.1, 0.1], -1);
        assert_eq!((r.selector_accuracy, r.positive_ade), (0.0, 0.0));
    }

    #[test]
    fn batch_stride_spreads_the_batches() {
        let got: Vec<usize> = strided(0..10, 3).collect();
        assert_eq!(got, vec![0, 3, 6, 9]);
        assert_eq!(strided(0..4, 1).count(), 4);
        // Ten of the 75 batches of a 12-log held-out cache (200 samples a log, 32 a batch, in
        // log order): stride 7 spreads them over 10 of the logs, stride 1 keeps them in two.
        let logs = |s: usize| {
            let mut l: Vec<usize> = strided(0..75usize, s)
                .take(10)
                .map(|k| k * 32 / 200)
                .collect();
            l.dedup();
            l
        };
        assert_eq!(logs(1), vec![0, 1]);
        assert_eq!(logs(7), vec![0, 1, 2, 3, 4, 5, 6, 7, 8, 10]);
    }

    #[test]
    fn standing_expert_by_hand() {
        let (_, mut batch) = case([0.1, 0.5, 0.1, 0.1, 0.1, 0.1], 1);
        let d = Dims::from_config(&carp_train::testkit::tiny_features());
        // The case's expert drives 1 m a step: not standing.
        assert!(!stays_standing(&batch, 0, &d));
        // 0.9 m from the present at its last valid step (the step after it masked): standing;
        // the masked step 1.5 m away does not count, 1 m does not count as standing.
        for t in 0..d.t {
            batch.ego_future[t * 3..t * 3 + 2].copy_from_slice(&[0.45 * t as f32, 0.0]);
        }
        batch.ego_future[(d.t - 1) * 3] = 1.5;
        batch.ego_future_mask[d.t - 1] = false;
        assert!(stays_standing(&batch, 0, &d));
        batch.ego_future[(d.t - 2) * 3] = 1.0;
        assert!(!stays_standing(&batch, 0, &d));
        // No valid future: not standing (nothing to say it stays).
        batch.ego_future_mask.iter_mut().for_each(|m| *m = false);
        assert!(!stays_standing(&batch, 0, &d));
    }

    #[test]
    fn expert_collisions_by_hand() {
        let (_, mut batch) = case([0.1, 0.5, 0.1, 0.1, 0.1, 0.1], 1);
        let cfg = carp_train::testkit::tiny_features();
        let d = Dims::from_config(&cfg);
        // Agent 0 present, 4 x 2: predicted parked at (9.5, 0); logged future 20 m to the side.
        batch.agents_mask[d.h1 - 1] = true;
        let a = (d.h1 - 1) * D_A;
        batch.agents[a + 6] = 4.0;
        batch.agents[a + 7] = 2.0;
        batch.agents[a + 1] = 0.0;
        let mut pred = vec![0.0f32; d.n * d.t * 3];
        for t in 0..d.t {
            pred[t * 3] = 9.5;
            batch.agents_future[t * 3..t * 3 + 3].copy_from_slice(&[9.5, 20.0, 0.0]);
            batch.agents_future_mask[t] = true;
        }
        let (el, ew) = (4.0, 2.0);
        let all = |_: &Batch, _: usize, _: f32, _: f32| true;
        let run = |batch: &Batch, pred: &[f32]| {
            let r = expert_collisions(batch, 0, &d, pred, (el, ew), 1.0, &all);
            (r.predicted, r.predicted_at_fault, r.logged)
        };
        // The agent's last history pose is where it is predicted to stay: parked.
        batch.agents[a] = 9.5;
        // Expert rear axle reaches x = 4 at the last step: front at 4 + 1.461 + 2 = 7.461 < 7.5
        // (the agent's rear) -> no overlap; one more metre (x = 5) would overlap.
        assert_eq!(run(&batch, &pred), (false, false, false));
        batch.agents[a] = 8.5;
        for t in 0..d.t {
            pred[t * 3] = 8.5;
        }
        // Parked agent on the path of a moving ego: a stopped-track collision, at fault.
        assert_eq!(run(&batch, &pred), (true, true, false));
        // First at the last step: the front (x + 3.461) passes the agent's rear (6.5) only at
        // x = 4; the agent ahead, a pedestrian here, logged at that step; the expert drives 4 m.
        batch.agents[a + 9] = 1.0;
        let first = |batch: &Batch, pred: &[f32]| {
            expert_collisions(batch, 0, &d, pred, (el, ew), 1.0, &all).first_predicted
        };
        let f = first(&batch, &pred).expect("an overlap");
        assert_eq!(f.step, 3);
        assert_eq!(f.rel, (8.5, 0.0));
        assert_eq!(f.category, 1);
        assert!(!f.unlogged && !f.ego_standing);
        batch.agents_future_mask[3] = false;
        assert!(first(&batch, &pred).expect("an overlap").unlogged);
        batch.agents_future_mask[3] = true;
        batch.agents[a + 9] = 0.0;
        // Logged future on the path too (8.5, 0).
        for t in 0..d.t {
            batch.agents_future[t * 3..t * 3 + 2].copy_from_slice(&[8.5, 0.0]);
        }
        assert_eq!(run(&batch, &pred), (true, true, true));
        // A predicted follower 2 m behind the rear axle at the ego's 1 m/s: its front (x) passes
        // the ego's rear (x - 0.539) -> overlap, but from behind (180 deg): not at fault.
        batch.agents[a] = -2.0;
        for t in 0..d.t {
            pred[t * 3] = (t + 1) as f32 - 2.0;
        }
        assert_eq!(run(&batch, &pred), (true, false, true));
        // Its front (-1 + 2) is past the ego's rear (1 - 0.539) from the first step on.
        let f = first(&batch, &pred).expect("an overlap");
        assert_eq!((f.step, f.rel), (0, (-2.0, 0.0)));
        // Standing at the present (no velocity); logged 10.5 m on at that step (8.5, 0), so the
        // prediction (1 m on) did not run past its log; logged where it stood, it did.
        batch.agents[a + 4] = 0.0;
        batch.agents[a + 5] = 0.0;
        let f = first(&batch, &pred).expect("an overlap");
        assert!(f.agent_standing && !f.ran_past_log && f.fell_behind_log);
        batch.agents_future[0] = -2.0;
        let f = first(&batch, &pred).expect("an overlap");
        assert!(f.agent_standing && f.ran_past_log && !f.fell_behind_log && !f.ego_standing);
        // Logged 0.4 m on, predicted 1 m on: not 1 m past its log; at 0.6 m/s it is not standing.
        batch.agents_future[0] = -1.6;
        let f = first(&batch, &pred).expect("an overlap");
        assert!(!f.ran_past_log && !f.fell_behind_log);
        batch.agents_future[0] = -2.0;
        batch.agents[a + 4] = 0.6;
        assert!(!first(&batch, &pred).expect("an overlap").agent_standing);
        batch.agents[a + 4] = 0.0;
        let f = first(&batch, &pred).expect("an overlap");
        let mut bd = OverlapBreakdown::default();
        bd.add(&f, d.t);
        bd.add(
            &FirstOverlap {
                step: 2,
                rel: (1.0, 3.0),
                category: 2,
                unlogged: true,
                ego_standing: true,
                agent_standing: true,
                ran_past_log: true,
                fell_behind_log: false,
            },
            d.t,
        );
        assert_eq!(bd.samples, 2);
        assert_eq!(bd.by_step, vec![1, 0, 1, 0]);
        assert_eq!(bd.ahead_behind_beside, [0, 1, 1]);
        assert_eq!(bd.by_category, [1, 0, 1]);
        assert_eq!((bd.ego_standing, bd.unlogged), (1, 1));
        assert_eq!((bd.agent_standing, bd.ran_past_log), (2, 2));
        assert_eq!(bd.standing_both_predicted_to_start, 1);
        assert_eq!(bd.ego_standing_ran_past_log, 1);
        assert_eq!((bd.fell_behind_log, bd.standing_agent_fell_behind), (0, 0));
        // A standing agent that drove off in the log, and a moving one that did.
        let drove_off = FirstOverlap {
            ran_past_log: false,
            fell_behind_log: true,
            ..f
        };
        bd.add(&drove_off, d.t);
        bd.add(
            &FirstOverlap {
                agent_standing: false,
                ..drove_off
            },
            d.t,
        );
        assert_eq!((bd.fell_behind_log, bd.standing_agent_fell_behind), (2, 1));
        // The expert's corners leave a road of half-width 1 m (ego half-width 1.0 + 0.0 lateral
        // sits exactly on the edge; 1.2 m of lateral offset at the last step leaves it).
        let narrow = |_: &Batch, _: usize, _: f32, y: f32| y.abs() <= 1.0;
        assert!(!expert_collisions(&batch, 0, &d, &pred, (el, ew), 1.0, &narrow).offroad);
        batch.ego_future[(d.t - 1) * 3 + 1] = 1.2;
        assert!(expert_collisions(&batch, 0, &d, &pred, (el, ew), 1.0, &narrow).offroad);
    }

    /// The case's batch with agent 0 standing at (8.5, 0) (4 x 2, facing +x) and driving off
    /// at 3 m a step in the log, agent 1 moving 20 m to the side and unlogged at step 1, and
    /// every lane red and off the route (no light cue).
    fn standing_leader_batch() -> (Batch, Dims) {
        let (_, mut batch) = case([0.1, 0.5, 0.1, 0.1, 0.1, 0.1], 1);
        let d = Dims::from_config(&carp_train::testkit::tiny_features());
        for (i, (x, vx)) in [(8.5f32, 0.0f32), (0.0, 2.0)].into_iter().enumerate() {
            batch.agents_mask[i * d.h1 + d.h1 - 1] = true;
            let a = (i * d.h1 + d.h1 - 1) * D_A;
            batch.agents[a..a + 8].copy_from_slice(&[
                x,
                20.0 * i as f32,
                1.0,
                0.0,
                vx,
                0.0,
                4.0,
                2.0,
            ]);
            for t in 0..d.t {
                let p = (i * d.t + t) * 3;
                let go = if i == 0 { 3.0 } else { vx };
                batch.agents_future[p..p + 3].copy_from_slice(&[
                    x + go * (t + 1) as f32,
                    20.0 * i as f32,
                    0.0,
                ]);
                batch.agents_future_mask[i * d.t + t] = !(i == 1 && t == 1);
            }
        }
        for point in batch.map_lanes.chunks_exact_mut(carp_cache::batch::D_M) {
            point[6] = 2.0;
            point[7] = 0.0;
        }
        (batch, d)
    }

    #[test]
    fn logged_agents_hold_the_standing_ones_by_hand() {
        let (batch, d) = standing_leader_batch();
        let pose = |v: &[f32], i: usize, t: usize| {
            let p = (i * d.t + t) * 3;
            [v[p], v[p + 1], v[p + 2]]
        };
        let logged = logged_agents(&batch, 0, &d, false);
        let held = logged_agents(&batch, 0, &d, true);
        for t in 0..d.t {
            assert_eq!(pose(&logged, 0, t), [8.5 + 3.0 * (t + 1) as f32, 0.0, 0.0]);
            assert_eq!(pose(&held, 0, t), [8.5, 0.0, 0.0]);
            // The moving agent is its log in both; absent where unlogged.
            let want = if t == 1 {
                [ABSENT; 3]
            } else {
                [2.0 * (t + 1) as f32, 20.0, 0.0]
            };
            assert_eq!(pose(&logged, 1, t), want);
            assert_eq!(pose(&held, 1, t), want);
            // Slots not present at the present frame are absent.
            assert_eq!(pose(&logged, 2, t), [ABSENT; 3]);
        }
        // Standing = under 0.5 m/s at the present frame.
        let mut batch = batch;
        let a = (d.h1 - 1) * D_A;
        batch.agents[a + 4] = 0.3;
        batch.agents[a + 5] = 0.3;
        assert_eq!(
            pose(&logged_agents(&batch, 0, &d, true), 0, 3),
            [8.5, 0.0, 0.0]
        );
        batch.agents[a + 4] = 0.4;
        let moving = logged_agents(&batch, 0, &d, true);
        assert_eq!(pose(&moving, 0, 3), [8.5 + 12.0, 0.0, 0.0]);
    }

    #[test]
    fn overlap_baselines_by_hand() {
        let (mut batch, d) = standing_leader_batch();
        let all = |_: &Batch, _: usize, _: f32, _: f32| true;
        let dims = (d.n, d.h1, d.t);
        let score = |batch: &Batch| {
            let mut c = BaselineCounts::default();
            let cv = constant_velocity_agents(batch, dims, 1.0);
            c.add(batch, 0, &d, &cv, 1.0, &all);
            c.report()
        };
        // The expert's front reaches 4 + 3.461 > 6.5 (the held leader's rear) at the last step:
        // constant velocity and the held log keep the leader there (a stopped track ahead of a
        // moving ego: at fault); its log drove off. No cue, so the uncued hold holds too.
        let r = score(&batch);
        assert_eq!(r.samples, 1);
        assert_eq!(r.standing_held_cued, [0.0, 0.0]);
        assert_eq!(r.constant_velocity, [1.0, 1.0]);
        assert_eq!(r.logged, [0.0, 0.0]);
        assert_eq!(r.standing_held, [1.0, 1.0]);
        assert_eq!(r.standing_held_uncued, [1.0, 1.0]);
        assert_eq!(r.light_cue, 0.0);
        assert_eq!((r.expert_standing, r.expert_starts), (0.0, 0.0));
        // A lane's green off the route is no cue; on the route it is; so is a yellow anywhere.
        let lane = 3 * d.np * carp_cache::batch::D_M;
        batch.map_lanes[6] = 0.0;
        assert_eq!(score(&batch).light_cue, 0.0);
        batch.map_lanes[7] = 1.0;
        assert_eq!(score(&batch).light_cue, 1.0);
        assert_eq!(score(&batch).standing_held_uncued, [0.0, 0.0]);
        batch.map_lanes[6] = 2.0;
        batch.map_lanes[lane + 6] = 1.0;
        let r = score(&batch);
        assert_eq!((r.light_cue, r.standing_held_uncued), (1.0, [0.0, 0.0]));
        assert_eq!(
            (r.standing_held, r.standing_held_cued),
            ([1.0, 1.0], [1.0, 1.0])
        );
        // ... unless that lane is padding.
        batch.map_lanes_mask[1] = false;
        assert_eq!(score(&batch).light_cue, 0.0);
        // An expert standing at the present that moves 2 m or more within its future starts.
        let o = (d.h1 - 1) * D_A;
        batch.ego_history[o + 4] = 0.3;
        batch.ego_history[o + 5] = 0.0;
        let r = score(&batch);
        assert_eq!((r.expert_standing, r.expert_starts), (1.0, 1.0));
        for t in 0..d.t {
            batch.ego_future[t * 3] = 0.5;
        }
        assert_eq!(score(&batch).expert_starts, 0.0);
        // No valid expert future: not scored.
        batch.ego_future_mask.iter_mut().for_each(|m| *m = false);
        assert_eq!(score(&batch).samples, 0);
    }

    #[test]
    fn transition_only_counts_as_the_full_evaluation() {
        let (batch, d) = standing_leader_batch();
        let cfg = TrainConfig {
            features: carp_train::testkit::tiny_features(),
            ..Default::default()
        };
        let all = |_: &Batch, _: usize, _: f32, _: f32| true;
        // Predictions: the leader held, the other agent 1 m a step too fast.
        let mut agents = logged_agents(&batch, 0, &d, true);
        for t in 0..d.t {
            agents[(d.t + t) * 3] = 3.0 * (t + 1) as f32;
        }
        let mut candidates = vec![];
        for _ in 0..6 {
            for t in 0..4 {
                candidates.extend_from_slice(&[(t + 1) as f32, 0.0, 0.0]);
            }
        }
        let out = PlanOutput {
            candidates: candidates.clone(),
            mode_probs: vec![1.0 / 6.0; 6],
            agents: agents.clone(),
            selections: vec![Selection {
                index: Some(0),
                trajectory: candidates[..12].to_vec(),
                scores: vec![0.0; 6],
                safe: vec![true; 6],
            }],
            num_modes: 6,
            steps: 4,
        };
        let mut full = Acc::default();
        full.add(&batch, &d, &cfg, &out, &all);
        let mut only = Acc::default();
        only.add_transition(&batch, &d, &agents, 1.0, &all);
        let (f, o) = (full.report(), only.report());
        assert_eq!(f.samples, 1);
        assert_eq!(o.samples, 1);
        assert_eq!(o.expert_collision_predicted, 1.0);
        for (a, b) in [
            (f.expert_collision_predicted, o.expert_collision_predicted),
            (
                f.expert_collision_predicted_at_fault,
                o.expert_collision_predicted_at_fault,
            ),
            (f.expert_collision_logged, o.expert_collision_logged),
            (
                f.expert_standing_at_present[0],
                o.expert_standing_at_present[0],
            ),
        ] {
            assert_eq!(a, b);
        }
        assert_eq!(f.expert_collision_cv, o.expert_collision_cv);
        assert_eq!(f.expert_overlap_breakdown, o.expert_overlap_breakdown);
        assert_eq!(f.expert_overlap_baselines, o.expert_overlap_baselines);
        assert_eq!(
            f.expert_collision_predicted_cued,
            o.expert_collision_predicted_cued
        );
        assert_eq!(f.agents_scored, o.agents_scored);
        for (a, b) in f.transition_agents.iter().zip(&o.transition_agents) {
            assert!(a == b || (a.is_nan() && b.is_nan()));
        }
        assert!(o.transition_agents[0] > 0.0);
    }
}
