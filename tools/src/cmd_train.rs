//! `carp train`: Algorithm 1 from a cache — stage 1 (transition model) then stage 2 (IL or RL).

use anyhow::{Context, Result, bail};
use carp_cache::manifest::config_differences;
use carp_cache::{Batch, Loader, LoaderOptions};
use carp_ingest::mappack::DrivableRaster;
use carp_train::TrainConfig;
use carp_train::config::Stage;
use carp_train::device::{DeviceChoice, select};
use carp_train::run::{TrainOptions, TrainReport, train};
use clap::Args;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Arguments of `carp train`.
#[derive(Args)]
pub struct TrainArgs {
    /// Training config YAML (configs/train/default.yaml = paper values, small.yaml = CPU smoke).
    #[arg(long)]
    pub config: PathBuf,
    /// Cache folder built by `carp cache build`.
    #[arg(long)]
    pub cache: PathBuf,
    /// Run folder: config.yaml, metrics.jsonl, checkpoints/ (stage 1 goes to RUN/transition).
    #[arg(long)]
    pub out: PathBuf,
    /// Backend: cpu (burn flex), wgpu (needs the `gpu` build feature) or auto.
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// Every n-th log of the cache is held out for validation.
    #[arg(long, default_value_t = 4)]
    pub val_every: usize,
    /// Stage-1 (transition model) steps when stage 2 needs one and `init_from` is not set;
    /// 0 = the config's `max_steps`.
    #[arg(long, default_value_t = 0)]
    pub transition_steps: u64,
    /// Start afresh instead of resuming from the run's latest checkpoint.
    #[arg(long)]
    pub no_resume: bool,
}

/// Drivable rasters of the cache's map packs, keyed by location (for the RL reward).
pub struct Rasters(pub BTreeMap<String, DrivableRaster>);

impl Rasters {
    /// Loads the raster of every map pack the manifest lists.
    pub fn load(cache: &Path, loader: &Loader) -> Result<Self> {
        let mut m = BTreeMap::new();
        for e in &loader.manifest().maps {
            let pack = carp_ingest::mappack::read_pack(&cache.join(&e.file))?;
            m.insert(e.location.clone(), pack.raster);
        }
        Ok(Self(m))
    }

    /// Is the anchor-frame point (x, y) of sample `b` on the drivable area?
    pub fn drivable(&self, batch: &Batch, b: usize, x: f32, y: f32) -> bool {
        let Some(r) = self.0.get(&batch.locations[b]) else {
            return true;
        };
        let (ax, ay, ah) = (
            batch.anchor[3 * b],
            batch.anchor[3 * b + 1],
            batch.anchor[3 * b + 2],
        );
        let (c, s) = (ah.cos(), ah.sin());
        let (x, y) = (x as f64, y as f64);
        r.is_drivable(ax + c * x - s * y, ay + s * x + c * y)
    }
}

/// Loader over the logs with `ordinal % every (!)= every - 1`.
pub fn split_loader(
    cache: &Path,
    opts: LoaderOptions,
    val_every: usize,
    val: bool,
) -> Result<Loader> {
    let loader = Loader::open(cache, opts)?;
    if val_every < 2 {
        return Ok(loader);
    }
    let keep = move |ord: usize| (ord % val_every == val_every - 1) == val;
    let sub = loader.subset(|s| keep(s.log_ordinal));
    if sub.is_empty() {
        bail!(
            "{}: the {} split is empty (too few logs for --val-every {val_every})",
            cache.display(),
            if val { "validation" } else { "training" }
        );
    }
    Ok(sub)
}

/// Runs `carp train`.
pub fn run(a: TrainArgs) -> Result<()> {
    let cfg = TrainConfig::from_file(&a.config)?;
    let opts = RunOptions {
        device: a.device.clone(),
        val_every: a.val_every,
        transition_steps: a.transition_steps,
        resume: !a.no_resume,
    };
    train_run(&cfg, &a.cache, &a.out, &opts)?;
    println!("  metrics: {}", a.out.join("metrics.jsonl").display());
    Ok(())
}

/// How [`train_run`] runs (the `carp train` flags).
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// cpu, wgpu or auto.
    pub device: String,
    /// Every n-th log is validation.
    pub val_every: usize,
    /// Stage-1 steps (0 = the config's max_steps).
    pub transition_steps: u64,
    /// Resume from the latest checkpoint.
    pub resume: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            device: "cpu".into(),
            val_every: 4,
            transition_steps: 0,
            resume: true,
        }
    }
}

/// Algorithm 1 on a cache: stage 1 (transition model, into `out/transition`) unless the config
/// is itself a transition run or names `init_from`, then the config's stage into `out`.
/// Returns the stage-2 report.
pub fn train_run(
    cfg: &TrainConfig,
    cache: &Path,
    out: &Path,
    o: &RunOptions,
) -> Result<TrainReport> {
    let choice: DeviceChoice = o
        .device
        .parse()
        .map_err(|e| anyhow::anyhow!("--device: {e}"))?;
    let device = select(choice)?;
    let lopts = |seed: u64, shuffle: bool| LoaderOptions {
        batch_size: cfg.training.batch_size,
        seed,
        shuffle,
        prefetch: 4,
        drop_last: false,
        epoch: 0,
    };
    let train_loader = split_loader(cache, lopts(cfg.training.seed, true), o.val_every, false)?;
    let val_loader = split_loader(cache, lopts(0, false), o.val_every, true)?;
    let cached = &train_loader.manifest().identity.feature_config;
    let diffs = config_differences(&cfg.features, cached);
    if !diffs.is_empty() {
        bail!(
            "the cache at {} was built with another feature config than the training config's `features`: {}",
            cache.display(),
            diffs.join("; ")
        );
    }
    let rasters = Arc::new(Rasters::load(cache, &train_loader)?);
    println!(
        "train: {} training / {} validation samples, device {:?}",
        train_loader.len(),
        val_loader.len(),
        device
    );

    let mut stage2 = cfg.clone();
    if cfg.training.stage != Stage::Transition && cfg.training.init_from.is_none() {
        let mut s1 = cfg.clone();
        s1.training.stage = Stage::Transition;
        if o.transition_steps > 0 {
            s1.training.max_steps = o.transition_steps;
            // The steps decide stage 1's length, not the planner's epochs.
            s1.training.epochs = s1.training.epochs.max(epochs_for_steps(
                o.transition_steps,
                train_loader.batches_per_epoch(),
            ));
        }
        let dir = out.join("transition");
        let r = train_stage(
            &s1,
            &dir,
            &device,
            &train_loader,
            &val_loader,
            &rasters,
            o.resume,
        )?;
        let ckpt = r
            .checkpoint
            .context("stage 1 wrote no checkpoint")?
            .display()
            .to_string();
        stage2.training.init_from = Some(ckpt);
    }
    let r = train_stage(
        &stage2,
        out,
        &device,
        &train_loader,
        &val_loader,
        &rasters,
        o.resume,
    )?;
    if let Some(c) = &r.checkpoint {
        println!("  checkpoint: {}", c.display());
    }
    Ok(r)
}

/// Epochs that hold `steps` optimiser steps of `batches_per_epoch` batches each.
fn epochs_for_steps(steps: u64, batches_per_epoch: usize) -> usize {
    let per = batches_per_epoch.max(1) as u64;
    steps.div_ceil(per) as usize
}

fn stage_label(s: Stage) -> &'static str {
    match s {
        Stage::Transition => "transition",
        Stage::Il => "il",
        Stage::Rl => "rl",
    }
}

fn train_stage(
    cfg: &TrainConfig,
    out: &Path,
    device: &burn::tensor::Device,
    train_loader: &Loader,
    val_loader: &Loader,
    rasters: &Arc<Rasters>,
    resume: bool,
) -> Result<TrainReport> {
    let r2 = Arc::clone(rasters);
    let drivable = move |b: &Batch, i: usize, x: f32, y: f32| r2.drivable(b, i, x, y);
    let opts = TrainOptions {
        out_dir: out.to_path_buf(),
        device: device.clone(),
        drivable: &drivable,
        resume,
    };
    let total = if cfg.training.max_steps > 0 {
        cfg.training.max_steps
    } else {
        (train_loader.batches_per_epoch() * cfg.training.epochs) as u64
    };
    let pb = crate::progress::bar(total, stage_label(cfg.training.stage));
    let bs = cfg.training.batch_size as u64;
    let t0 = std::time::Instant::now();
    let mut progress = |p: &carp_train::run::Progress| {
        pb.set_position(p.step);
        let rate = (p.step as f64 * bs as f64) / t0.elapsed().as_secs_f64().max(1e-9);
        pb.set_message(format!("loss {:.4}, {rate:.0} samples/s", p.loss));
    };
    let report = train(
        cfg,
        &opts,
        |epoch| {
            train_loader
                .iter_epoch(epoch as u64)
                .map(|b| b.map_err(|e| e.to_string()))
        },
        || val_loader.iter().map(|b| b.map_err(|e| e.to_string())),
        &mut progress,
    )?;
    pb.finish_and_clear();
    let first = report.losses.first().copied().unwrap_or(f32::NAN);
    let last = report.losses.last().copied().unwrap_or(f32::NAN);
    println!(
        "  stage {}: loader share of step time {:.3} % (waited {:.2} s for batches, {:.1} s of compute)",
        stage_label(cfg.training.stage),
        100.0 * report.loader_share(),
        report.data_wait_s,
        report.compute_s
    );
    println!(
        "  stage {}: {} steps, {} epochs, loss {first:.4} -> {last:.4}, val {:?}{}",
        stage_label(cfg.training.stage),
        report.steps,
        report.epochs,
        report.val_losses,
        if report.rewards.is_empty() {
            String::new()
        } else {
            let n = report.rewards.len().min(10);
            let head: f32 = report.rewards[..n].iter().sum::<f32>() / n as f32;
            let tail: f32 = report.rewards[report.rewards.len() - n..]
                .iter()
                .sum::<f32>()
                / n as f32;
            format!(", mean reward first {n} steps {head:.3} -> last {n} {tail:.3}")
        }
    );
    Ok(report)
}

/// `carp bench --what train`: training samples/s (IL and RL, batch 64) on the CPU backend and
/// the loader's share of a step.
/// With `cache` (a built cache), also runs a few real IL steps of the same model fed by the
/// streaming loader and reports the loader's share of step time as measured inside the loop.
pub fn bench_train(json: bool, cache: Option<&Path>) -> Result<()> {
    // CARP_BENCH_TRAIN_CONFIG picks another model config (e.g. configs/train/small.yaml); the
    // batch stays 64 unless CARP_BENCH_TRAIN_BATCH says otherwise.
    let path = std::env::var("CARP_BENCH_TRAIN_CONFIG")
        .unwrap_or_else(|_| "configs/train/default.yaml".into());
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("reading {path} (run from the repository root)"))?;
    let mut cfg = TrainConfig::from_yaml(&text, &path)?;
    let bsz = std::env::var("CARP_BENCH_TRAIN_BATCH")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
        .unwrap_or(64);
    cfg.training.batch_size = bsz;
    let batch = carp_train::testkit::synthetic_batch(&cfg.features, bsz, 1);
    let device = select(DeviceChoice::Cpu)?;
    // Timed steps per stage (after one warm-up); CARP_BENCH_TRAIN_STEPS overrides the 3.
    let steps = std::env::var("CARP_BENCH_TRAIN_STEPS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
        .unwrap_or(3);
    let params = carp_train::checkpoint::num_params(&carp_train::model::Planner::new(
        &cfg,
        &device.clone().without_autodiff(),
    ));
    if json {
        println!(
            "{}",
            serde_json::json!({"metric": format!("train parameters (D={}, {} layers)", cfg.model.d_model, cfg.model.layers), "value": params, "unit": "parameters"})
        );
    } else {
        println!(
            "{:<46} {params:>10} parameters",
            format!(
                "train parameters (D={}, {} layers)",
                cfg.model.d_model, cfg.model.layers
            )
        );
    }
    let (d, layers) = (cfg.model.d_model, cfg.model.layers);
    // CARP_BENCH_TRAIN_STAGE=il or rl runs one stage only (its peak RSS then is its own: memory
    // freed by an earlier stage stays with the allocator and counts toward the next one's).
    let only = std::env::var("CARP_BENCH_TRAIN_STAGE").unwrap_or_default();
    let stages: Vec<Stage> = [Stage::Il, Stage::Rl]
        .into_iter()
        .filter(|s| match only.as_str() {
            "il" => *s == Stage::Il,
            "rl" => *s == Stage::Rl,
            _ => true,
        })
        .collect();
    for stage in stages {
        // Peak RSS since the stage began (the counter is reset before it).
        crate::bench::reset_peak_rss();
        let v = carp_train::run::bench_stage(
            &cfg,
            stage,
            &batch,
            steps,
            &device,
            &carp_train::testkit::drivable,
        )?;
        let rss = crate::bench::peak_rss_bytes() as f64 / (1u64 << 30) as f64;
        let s = if stage == Stage::Il { "IL" } else { "RL" };
        let name = format!("train {s} (samples/s, D={d}, {layers} layers, batch {bsz}, flex)");
        let rss_name = format!("train {s} peak RSS (GiB)");
        if json {
            println!(
                "{}",
                serde_json::json!({"metric": name, "value": v, "unit": "samples/s"})
            );
            println!(
                "{}",
                serde_json::json!({"metric": rss_name, "value": rss, "unit": "GiB"})
            );
        } else {
            println!("{name:<46} {v:>10.2} samples/s   target (GPU) >= 1632 RL");
            println!("{rss_name:<46} {rss:>10.2} GiB");
        }
    }
    let Some(cache) = cache else {
        if !json {
            println!(
                "(no cache given: loader share of step time not measured; run --what loader first)"
            );
        }
        return Ok(());
    };
    // Real steps through `train` with the loader: IL on the cache's training split.
    let steps = 4u64;
    let mut c = cfg.clone();
    c.training.stage = Stage::Il;
    c.training.max_steps = steps;
    c.training.epochs = 1;
    c.training.checkpoint_every = 0;
    let loader = Loader::open(
        cache,
        LoaderOptions {
            batch_size: 64,
            shuffle: true,
            prefetch: 4,
            ..LoaderOptions::default()
        },
    )?;
    let diffs = config_differences(&c.features, &loader.manifest().identity.feature_config);
    if !diffs.is_empty() {
        bail!(
            "{}: cache feature config differs from configs/train/default.yaml: {}",
            cache.display(),
            diffs.join("; ")
        );
    }
    let rasters = Arc::new(Rasters::load(cache, &loader)?);
    let r2 = Arc::clone(&rasters);
    let drivable = move |b: &Batch, i: usize, x: f32, y: f32| r2.drivable(b, i, x, y);
    let dir = tempfile_dir(cache)?;
    let opts = TrainOptions {
        out_dir: dir.clone(),
        device,
        drivable: &drivable,
        resume: false,
    };
    let report = train(
        &c,
        &opts,
        |e| {
            loader
                .iter_epoch(e as u64)
                .map(|b| b.map_err(|e| e.to_string()))
        },
        std::iter::empty,
        &mut |_| {},
    )?;
    let _ = std::fs::remove_dir_all(&dir);
    let share = 100.0 * report.loader_share();
    let rate = (report.steps * 64) as f64 / report.compute_s.max(1e-9);
    if json {
        println!(
            "{}",
            serde_json::json!({"metric": "loader share of IL step time (real cache, batch 64)",
                "value": share, "unit": "%", "steps": report.steps,
                "data_wait_s": report.data_wait_s, "compute_s": report.compute_s,
                "compute_samples_per_s": rate})
        );
    } else {
        println!(
            "{:<46} {share:>10.3} %           ({} steps: waited {:.3} s for batches, {:.1} s compute, {rate:.1} samples/s)",
            "loader share of IL step time (real cache)",
            report.steps,
            report.data_wait_s,
            report.compute_s
        );
    }
    Ok(())
}

/// A fresh scratch run folder beside `cache` for the benchmark's throwaway checkpoints.
fn tempfile_dir(cache: &Path) -> Result<PathBuf> {
    let dir = cache
        .parent()
        .unwrap_or(Path::new("."))
        .join(format!("bench-train-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::epochs_for_steps;

    #[test]
    fn stage_one_gets_the_epochs_its_steps_need() {
        // 6,400 steps of 225 batches an epoch (run3's training cache at batch 16): 28.4 epochs.
        assert_eq!(epochs_for_steps(6_400, 225), 29);
        assert_eq!(epochs_for_steps(450, 225), 2);
        assert_eq!(epochs_for_steps(451, 225), 3);
        // An empty loader still gives a finite count.
        assert_eq!(epochs_for_steps(5, 0), 5);
    }
}
