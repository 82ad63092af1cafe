//! `carp bench --what device`: the backend probe of `scripts/gpu-check.sh`. On batches from a
//! cache it (1) trains the first steps of each stage with the model's dropout off on the chosen
//! device and on flex and compares the losses (1e-3 relative), then (2) times IL and RL steps at
//! each requested batch size and reports samples/s and the process's peak host memory.

use anyhow::{Context, Result, bail};
use carp_cache::{Batch, Loader, LoaderOptions};
use carp_train::TrainConfig;
use carp_train::config::Stage;
use carp_train::device::{DeviceChoice, select};
use carp_train::run::{bench_stage, first_losses};
use std::path::Path;
use std::sync::Arc;

use crate::bench::{peak_rss_bytes, reset_peak_rss};
use crate::cmd_cache::BenchArgs;
use crate::cmd_train::Rasters;

/// Relative tolerance of the device-vs-flex loss comparison.
pub const LOSS_REL_TOL: f64 = 1e-3;

/// `n` batches of exactly `size` samples from the cache (in cache order, cycling when the cache
/// holds fewer than `n * size` samples); error when it holds fewer than `size`.
fn take_batches(cache: &Path, size: usize, n: usize) -> Result<Vec<Batch>> {
    let loader = Loader::open(
        cache,
        LoaderOptions {
            batch_size: size,
            shuffle: false,
            drop_last: true,
            prefetch: 2,
            ..LoaderOptions::default()
        },
    )?;
    if (loader.len() as usize) < size {
        bail!(
            "{}: the cache holds {} samples, fewer than the batch size {size}",
            cache.display(),
            loader.len()
        );
    }
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        for b in loader.iter() {
            out.push(b?);
            if out.len() == n {
                break;
            }
        }
    }
    Ok(out)
}

fn stage_name(s: Stage) -> &'static str {
    match s {
        Stage::Transition => "transition",
        Stage::Il => "il",
        Stage::Rl => "rl",
    }
}

/// Whether `a` and `b` agree to `LOSS_REL_TOL` relative (1e-6 absolute floor for losses near 0).
pub fn losses_agree(a: f32, b: f32) -> bool {
    let (a, b) = (a as f64, b as f64);
    a.is_finite() && b.is_finite() && (a - b).abs() <= LOSS_REL_TOL * a.abs().max(b.abs()) + 1e-6
}

fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|v| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// Runs the probe.
pub fn run(a: &BenchArgs) -> Result<()> {
    let cache = a
        .cache
        .as_deref()
        .context("--what device needs --cache (a cache built by `carp cache build`)")?;
    let choice: DeviceChoice = a.device.parse()?;
    let device = select(choice)?;
    let flex = select(DeviceChoice::Cpu)?;
    let text = std::fs::read_to_string(&a.config)
        .with_context(|| format!("reading {}", a.config.display()))?;
    let mut cfg = TrainConfig::from_yaml(&text, &a.config.display().to_string())?;
    let probe = Loader::open(cache, LoaderOptions::default())?;
    cfg.features = probe.manifest().identity.feature_config.clone();
    let rasters = Arc::new(Rasters::load(cache, &probe)?);
    drop(probe);
    let r2 = Arc::clone(&rasters);
    let drivable = move |b: &Batch, i: usize, x: f32, y: f32| r2.drivable(b, i, x, y);
    let sizes: Vec<usize> = a
        .batches
        .split(',')
        .map(|s| s.trim().parse::<usize>())
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("--batches `{}`: expected e.g. 64,256,1024", a.batches))?;
    if sizes.is_empty() || sizes.contains(&0) {
        bail!("--batches `{}`: batch sizes must be >= 1", a.batches);
    }
    let m = &cfg.model;
    let desc = match choice {
        DeviceChoice::Cpu => format!("flex (CPU: {})", cpu_name()),
        _ => format!("{device:?}"),
    };
    let params = carp_train::checkpoint::num_params(&carp_train::model::Planner::new(&cfg, &flex));
    if a.json {
        println!(
            "{}",
            serde_json::json!({"device": desc, "d_model": m.d_model, "layers": m.layers,
                "heads": m.heads, "parameters": params})
        );
    } else {
        println!("device: {desc}");
        println!(
            "model: D={} layers={} heads={} ({params} parameters), features from {}",
            m.d_model,
            m.layers,
            m.heads,
            cache.display()
        );
    }

    // 1. Losses of the first steps, device vs flex.
    let mut mismatch = Vec::new();
    if a.loss_steps > 0 {
        let b0 = a.loss_batch.unwrap_or(sizes[0]).max(1);
        let batches = take_batches(cache, b0, a.loss_steps)?;
        if !a.json {
            println!(
                "losses of the first {} steps (dropout off, batch {b0}), {} vs flex:",
                a.loss_steps, a.device
            );
        }
        for stage in [Stage::Transition, Stage::Il, Stage::Rl] {
            let got = first_losses(&cfg, stage, &batches, &device, &drivable)?;
            let want = first_losses(&cfg, stage, &batches, &flex, &drivable)?;
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                let ok = losses_agree(*g, *w);
                let rel = ((g - w).abs() / w.abs().max(1e-12)) as f64;
                if !ok {
                    mismatch.push(format!(
                        "{} step {}: {g} vs flex {w}",
                        stage_name(stage),
                        i + 1
                    ));
                }
                if a.json {
                    println!(
                        "{}",
                        serde_json::json!({"check": "loss", "stage": stage_name(stage),
                            "step": i + 1, "device": g, "flex": w, "rel_diff": rel, "ok": ok})
                    );
                } else {
                    println!(
                        "  {:<10} step {}  {:>14.7}  flex {:>14.7}  rel {rel:.2e}  {}",
                        stage_name(stage),
                        i + 1,
                        g,
                        w,
                        if ok { "ok" } else { "MISMATCH" }
                    );
                }
            }
        }
        if !a.json {
            println!(
                "loss check: {} (tolerance {LOSS_REL_TOL} relative)",
                if mismatch.is_empty() { "PASS" } else { "FAIL" }
            );
        }
    }

    // 2. Throughput per batch size.
    for &b in &sizes {
        let batch = take_batches(cache, b, 1)?.remove(0);
        reset_peak_rss();
        let il = bench_stage(&cfg, Stage::Il, &batch, a.steps, &device, &drivable)?;
        let rl = bench_stage(&cfg, Stage::Rl, &batch, a.steps, &device, &drivable)?;
        let rss = peak_rss_bytes() as f64 / (1u64 << 30) as f64;
        if a.json {
            println!(
                "{}",
                serde_json::json!({"batch": b, "il_samples_per_s": il, "rl_samples_per_s": rl,
                    "peak_host_rss_gib": rss, "steps": a.steps})
            );
        } else {
            println!(
                "batch {b:>5}: IL {il:>10.1} samples/s   RL {rl:>10.1} samples/s   peak host RSS {rss:.2} GiB"
            );
        }
    }
    if !mismatch.is_empty() {
        bail!(
            "losses differ from flex beyond {LOSS_REL_TOL} relative: {}",
            mismatch.join("; ")
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loss_tolerance() {
        assert!(losses_agree(2.0, 2.0 + 1e-4));
        assert!(!losses_agree(2.0, 2.01));
        assert!(!losses_agree(f32::NAN, f32::NAN));
        assert!(losses_agree(0.0, 5e-7));
    }
}
