//! Checkpoints: `RUN/checkpoints/step-NNNNNNNN/` holding `model.bpk` (burn's BurnpackStore),
//! `optim.bpk` (AdamW state) and `state.json` (step, epoch, RNG, schedule, metrics length),
//! written to a temporary folder then renamed, with `RUN/checkpoints/latest` (temp + rename)
//! naming the newest complete one. A kill at any point leaves the previous checkpoint intact.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::store::{BurnpackStore, ModuleSnapshot};
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};
use crate::model::Planner;
use crate::rng::Rng;
use crate::schedule::ReduceOnPlateau;

/// Trainer state stored next to the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Optimiser steps done.
    pub step: u64,
    /// Current epoch.
    pub epoch: usize,
    /// Batches of `epoch` already consumed.
    pub batch_in_epoch: usize,
    /// Host RNG.
    pub rng: Rng,
    /// LR schedule.
    pub schedule: ReduceOnPlateau,
    /// Length of metrics.jsonl at save time.
    pub metrics_len: u64,
    /// Config hash of the run.
    pub config_hash: String,
    /// Training losses so far (one per step).
    pub losses: Vec<f32>,
    /// Validation losses so far (one per epoch).
    pub val_losses: Vec<f32>,
}

/// The optimiser type the trainer uses (AdamW behind burn's module optimiser).
pub type Optimizer = burn::optim::ModuleOptimizer;

fn io<T>(r: std::io::Result<T>, p: &Path) -> Result<T> {
    r.map_err(|e| TrainError::io(p, e))
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    io(std::fs::write(&tmp, bytes), &tmp)?;
    io(std::fs::rename(&tmp, path), path)
}

/// Saves a checkpoint under `run/checkpoints/`; returns its folder.
pub fn save(
    run: &Path,
    planner: &Planner,
    optim: &Optimizer,
    state: &TrainState,
) -> Result<PathBuf> {
    let root = run.join("checkpoints");
    io(std::fs::create_dir_all(&root), &root)?;
    let name = format!("step-{:08}", state.step);
    let tmp = root.join(format!(".{name}.tmp"));
    if tmp.exists() {
        io(std::fs::remove_dir_all(&tmp), &tmp)?;
    }
    io(std::fs::create_dir_all(&tmp), &tmp)?;
    let mp = tmp.join("model.bpk");
    let mut store = BurnpackStore::from_file(&mp).overwrite(true);
    planner
        .save_into(&mut store)
        .map_err(|e| TrainError::ckpt(&mp, e))?;
    let op = tmp.join("optim.bpk");
    optim.save(&op).map_err(|e| TrainError::ckpt(&op, e))?;
    let sp = tmp.join("state.json");
    io(
        std::fs::write(
            &sp,
            serde_json::to_vec_pretty(state).map_err(|e| TrainError::ckpt(&sp, e))?,
        ),
        &sp,
    )?;
    let dst = root.join(&name);
    if dst.exists() {
        io(std::fs::remove_dir_all(&dst), &dst)?;
    }
    io(std::fs::rename(&tmp, &dst), &dst)?;
    write_atomic(&root.join("latest"), name.as_bytes())?;
    // Keep the two newest checkpoints.
    let mut all: Vec<String> = io(std::fs::read_dir(&root), &root)?
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.starts_with("step-"))
        .collect();
    all.sort();
    for old in all.iter().rev().skip(2) {
        let _ = std::fs::remove_dir_all(root.join(old));
    }
    Ok(dst)
}

/// The newest complete checkpoint folder of a run, if any.
pub fn latest(run: &Path) -> Result<Option<PathBuf>> {
    let p = run.join("checkpoints").join("latest");
    if !p.exists() {
        return Ok(None);
    }
    let name = io(std::fs::read_to_string(&p), &p)?;
    let dir = run.join("checkpoints").join(name.trim());
    if !dir.join("state.json").exists() {
        return Err(TrainError::ckpt(
            &dir,
            "`latest` names a checkpoint without state.json",
        ));
    }
    Ok(Some(dir))
}

/// Loads model weights from a checkpoint folder (or a `.bpk` file) into `planner`.
pub fn load_model(path: &Path, planner: Planner) -> Result<Planner> {
    let file = if path.is_dir() {
        path.join("model.bpk")
    } else {
        path.to_path_buf()
    };
    if !file.exists() {
        return Err(TrainError::ckpt(&file, "no such model file"));
    }
    let mut planner = planner;
    let mut store = BurnpackStore::from_file(&file);
    let res = planner
        .load_from(&mut store)
        .map_err(|e| TrainError::ckpt(&file, e))?;
    if !res.missing.is_empty() {
        return Err(TrainError::ckpt(
            &file,
            format!("missing tensors: {:?}", res.missing),
        ));
    }
    Ok(planner)
}

/// Loads a full checkpoint: model, optimiser and state.
pub fn load(
    dir: &Path,
    planner: Planner,
    optim: Optimizer,
) -> Result<(Planner, Optimizer, TrainState)> {
    let planner = load_model(dir, planner)?;
    let op = dir.join("optim.bpk");
    let optim = optim.load(&op).map_err(|e| TrainError::ckpt(&op, e))?;
    let sp = dir.join("state.json");
    let text = io(std::fs::read(&sp), &sp)?;
    let state: TrainState = serde_json::from_slice(&text).map_err(|e| TrainError::ckpt(&sp, e))?;
    Ok((planner, optim, state))
}

/// Marker so `Module` stays in scope for `load_from`/`save_into` users.
pub fn num_params(planner: &Planner) -> usize {
    planner.num_params()
}
