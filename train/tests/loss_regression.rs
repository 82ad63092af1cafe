//! Loss-regression guard for speed work on the trainer: a fixed seed on tiny synthetic batches
//! must give the same per-step losses (total and every named term) as recorded in
//! `tests/fixtures/loss_reference.json`, to 1e-5 relative, for the transition, IL and RL stages.
//!
//! Each stage runs 3 optimiser steps through the real `train` loop (forward, backward, AdamW),
//! so a change to the forward pass, the gradients or the update shows up in steps 2 and 3.
//! The model's dropout is off (the values would otherwise depend on burn's dropout RNG, which a
//! speed change may legitimately replace); mode dropout (the trainer's own host RNG) stays on.
//!
//! Regenerate the fixture (only when a change is meant to alter the numbers, and say so in the
//! commit): `CARP_REGEN_LOSS_FIXTURE=1 cargo test -p carp-train --test loss_regression`.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use burn::tensor::Device;
use carp_cache::Batch;
use carp_train::TrainConfig;
use carp_train::config::Stage;
use carp_train::run::{TrainOptions, train};
use carp_train::testkit;
use serde_json::{Value, json};

/// burn's device RNG is process-global: the stages run one at a time.
static RNG: Mutex<()> = Mutex::new(());

/// Relative tolerance of the guard.
const REL: f64 = 1e-5;
/// Absolute floor for terms that are ~0 by construction (the PPO policy loss at ratio 1 with
/// normalised advantages is a sum of rounding errors).
const ABS_FLOOR: f64 = 1e-6;

const STEPS: usize = 3;

fn fixture_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/loss_reference.json")
}

/// The tiny configuration of the guard (2 layers so the stacked path is covered).
fn cfg(stage: Stage) -> TrainConfig {
    let mut c = TrainConfig {
        features: testkit::tiny_features(),
        ..Default::default()
    };
    c.model.d_model = 16;
    c.model.layers = 2;
    c.model.heads = 2;
    c.model.dropout = 0.0;
    c.training.stage = stage;
    c.training.batch_size = 4;
    c.training.lr = 1e-3;
    c.training.epochs = 1;
    c.training.checkpoint_every = 0;
    c.training.seed = 11;
    c.ppo.update_interval = 2;
    c.ablation.horizon = 4;
    c.ablation.mode_dropout = true;
    c.ablation.mode_dropout_prob = 0.3;
    c
}

/// Runs `STEPS` steps of `stage` and returns, per step, the total loss and the named terms.
fn run_stage(stage: Stage) -> Vec<(f64, Vec<(String, f64)>)> {
    let _g = RNG.lock().unwrap_or_else(|e| e.into_inner());
    let c = cfg(stage);
    let batches: Vec<Batch> = (0..STEPS as u64)
        .map(|s| testkit::synthetic_batch(&c.features, 4, 100 + s))
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let opts = TrainOptions {
        out_dir: dir.path().to_path_buf(),
        device: Device::flex(),
        drivable: &testkit::drivable,
        resume: false,
    };
    let report = train(
        &c,
        &opts,
        move |_| batches.clone().into_iter().map(Ok),
        Vec::new,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(report.losses.len(), STEPS);
    let text = std::fs::read_to_string(dir.path().join("metrics.jsonl")).unwrap();
    let steps: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v["kind"] == "step")
        .collect();
    assert_eq!(steps.len(), STEPS);
    steps
        .iter()
        .zip(&report.losses)
        .map(|(v, &loss)| {
            let terms = v["terms"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| {
                    (
                        p[0].as_str().unwrap().to_string(),
                        p[1].as_f64().unwrap_or(f64::NAN),
                    )
                })
                .collect();
            (loss as f64, terms)
        })
        .collect()
}

fn stage_json(rows: &[(f64, Vec<(String, f64)>)]) -> Value {
    let mut obj = serde_json::Map::new();
    obj.insert(
        "loss".into(),
        json!(rows.iter().map(|r| r.0).collect::<Vec<_>>()),
    );
    for (k, (name, _)) in rows[0].1.iter().enumerate() {
        obj.insert(
            name.clone(),
            json!(rows.iter().map(|r| r.1[k].1).collect::<Vec<_>>()),
        );
    }
    Value::Object(obj)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= REL * a.abs().max(b.abs()) + ABS_FLOOR
}

fn check(stage: Stage, name: &str) {
    let got = stage_json(&run_stage(stage));
    let path = fixture_path();
    if std::env::var_os("CARP_REGEN_LOSS_FIXTURE").is_some() {
        // Rewrite this stage's entry (atomically: temp file + rename), keeping the others.
        let _g = RNG.lock().unwrap_or_else(|e| e.into_inner());
        let mut doc: Value = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_else(|| json!({}));
        doc["_comment"] = json!(
            "Per-step losses of 3 training steps per stage on tiny synthetic batches \
             (train/tests/loss_regression.rs). Regenerate with CARP_REGEN_LOSS_FIXTURE=1 \
             cargo test -p carp-train --test loss_regression and set `commit` to the commit \
             whose code produced the values."
        );
        // The regenerator names the commit whose code produced the new values.
        doc["commit"] = json!("<set me>");
        doc[name] = got;
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(&doc).unwrap() + "\n").unwrap();
        std::fs::rename(&tmp, &path).unwrap();
        return;
    }
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (regenerate: see the file doc)", path.display()));
    let doc: Value = serde_json::from_str(&text).unwrap();
    let want = doc[name]
        .as_object()
        .unwrap_or_else(|| panic!("{}: no `{name}` entry", path.display()));
    let got = got.as_object().unwrap();
    let mut keys: Vec<&String> = want.keys().collect();
    keys.sort();
    let mut got_keys: Vec<&String> = got.keys().collect();
    got_keys.sort();
    assert_eq!(got_keys, keys, "{name}: loss terms differ from the fixture");
    let mut bad = Vec::new();
    for k in keys {
        let w: Vec<f64> = want[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let g: Vec<f64> = got[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(g.len(), w.len(), "{name}.{k}: step count");
        for (i, (a, b)) in g.iter().zip(&w).enumerate() {
            if !close(*a, *b) {
                bad.push(format!(
                    "{name}.{k}[step {}]: got {a}, reference {b}",
                    i + 1
                ));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "losses moved beyond {REL} relative:\n{}",
        bad.join("\n")
    );
}

#[test]
fn transition_losses_match_the_reference() {
    check(Stage::Transition, "transition");
}

#[test]
fn il_losses_match_the_reference() {
    check(Stage::Il, "il");
}

#[test]
fn rl_losses_match_the_reference() {
    check(Stage::Rl, "rl");
}

#[test]
fn tolerance_rejects_a_relative_change_of_1e_4() {
    // The comparison itself can fail: a 1e-4 relative change on a unit-sized loss is caught,
    // a 1e-6 one passes.
    assert!(!close(1.0, 1.0 + 1e-4));
    assert!(close(1.0, 1.0 + 1e-6));
    assert!(!close(0.5, 0.5 * (1.0 + 1e-4)));
}
