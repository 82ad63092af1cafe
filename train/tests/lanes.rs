//! The two-lane training step (its loss parts built and backpropagated on two threads, see
//! `run::run_parts`) gives bit-identical results on one thread and on two: every stage, with
//! model dropout on (each part draws its masks from its own stream), 3 optimiser steps, compared
//! by the bits of the per-step losses and of the validation loss of the final weights.

use std::sync::Mutex;

use burn::tensor::Device;
use carp_cache::Batch;
use carp_train::TrainConfig;
use carp_train::config::Stage;
use carp_train::run::{TrainOptions, train};
use carp_train::testkit;

/// burn's device RNG and carp's mask generator are process-global: one run at a time.
static RNG: Mutex<()> = Mutex::new(());

fn cfg(stage: Stage) -> TrainConfig {
    let mut c = TrainConfig {
        features: testkit::tiny_features(),
        ..Default::default()
    };
    c.model.d_model = 16;
    c.model.layers = 1;
    c.model.heads = 2;
    c.model.dropout = 0.2;
    c.training.stage = stage;
    c.training.batch_size = 6;
    c.training.lr = 1e-3;
    c.training.epochs = 1;
    c.training.checkpoint_every = 0;
    c.training.seed = 5;
    c.ppo.update_interval = 2;
    c.ppo.value_warmup_steps = 1;
    c.training.rl_il_weight = 0.5;
    c.ablation.horizon = 4;
    c.training.lanes = 2;
    c
}

/// Per-step losses and the final weights' validation loss (as bits) of 3 steps on `threads`.
fn run(stage: Stage, threads: usize) -> (Vec<u32>, Vec<u32>) {
    run_cfg(cfg(stage), threads)
}

fn run_cfg(c: TrainConfig, threads: usize) -> (Vec<u32>, Vec<u32>) {
    let _g = RNG.lock().unwrap_or_else(|e| e.into_inner());
    let batches: Vec<Batch> = (0..3u64)
        .map(|s| testkit::synthetic_batch(&c.features, 6, 40 + s))
        .collect();
    let val = testkit::synthetic_batch(&c.features, 6, 99);
    let dir = tempfile::tempdir().unwrap();
    let opts = TrainOptions {
        out_dir: dir.path().to_path_buf(),
        device: Device::flex(),
        drivable: &testkit::drivable,
        resume: false,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let report = pool
        .install(|| {
            train(
                &c,
                &opts,
                move |_| batches.clone().into_iter().map(Ok),
                move || vec![Ok(val.clone())],
                &mut |_| {},
            )
        })
        .unwrap();
    assert_eq!(report.losses.len(), 3);
    assert_eq!(report.val_losses.len(), 1);
    let bits = |v: &[f32]| v.iter().map(|l| l.to_bits()).collect();
    (bits(&report.losses), bits(&report.val_losses))
}

fn same_on_one_and_two_threads(stage: Stage) {
    let (l1, m1) = run(stage, 1);
    let (l2, m2) = run(stage, 2);
    assert_eq!(
        l1, l2,
        "{stage:?}: per-step losses differ between 1 and 2 threads"
    );
    assert_eq!(
        m1, m2,
        "{stage:?}: final weights differ between 1 and 2 threads"
    );
    assert!(l1.iter().all(|b| f32::from_bits(*b).is_finite()));
}

#[test]
fn transition_steps_do_not_depend_on_the_thread_count() {
    same_on_one_and_two_threads(Stage::Transition);
}

#[test]
fn il_steps_do_not_depend_on_the_thread_count() {
    same_on_one_and_two_threads(Stage::Il);
}

#[test]
fn rl_steps_do_not_depend_on_the_thread_count() {
    same_on_one_and_two_threads(Stage::Rl);
}

/// Dropout is really on in this test: two runs whose dropout seeds differ give other losses
/// (else the thread test above could pass with the masks never drawn).
#[test]
fn dropout_is_drawn_in_the_parts() {
    let (a, _) = run(Stage::Il, 1);
    let mut c = cfg(Stage::Il);
    c.model.dropout = 0.0;
    let batches: Vec<Batch> = (0..3u64)
        .map(|s| testkit::synthetic_batch(&c.features, 6, 40 + s))
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let opts = TrainOptions {
        out_dir: dir.path().to_path_buf(),
        device: Device::flex(),
        drivable: &testkit::drivable,
        resume: false,
    };
    let _g = RNG.lock().unwrap_or_else(|e| e.into_inner());
    let r = train(
        &c,
        &opts,
        move |_| batches.clone().into_iter().map(Ok),
        Vec::new,
        &mut |_| {},
    )
    .unwrap();
    let b: Vec<u32> = r.losses.iter().map(|l| l.to_bits()).collect();
    assert_ne!(a, b, "dropout 0.2 and 0.0 gave the same losses");
}

/// `training.lanes: 1` (the parts one after another, whole-batch RL rollout) and 2 compute the
/// same losses up to float summation order: 1e-5 relative, dropout off (the parts differ, so
/// their masks would), every stage.
#[test]
fn one_lane_and_two_lanes_agree() {
    for stage in [Stage::Transition, Stage::Il, Stage::Rl] {
        let mut c = cfg(stage);
        c.model.dropout = 0.0;
        let (a, va) = run_cfg(c.clone(), 2);
        c.training.lanes = 1;
        let (b, vb) = run_cfg(c, 2);
        for (x, y) in a.iter().chain(&va).zip(b.iter().chain(&vb)) {
            let (x, y) = (f32::from_bits(*x) as f64, f32::from_bits(*y) as f64);
            assert!(
                (x - y).abs() <= 1e-5 * x.abs().max(y.abs()) + 1e-6,
                "{stage:?}: 2 lanes {x} vs 1 lane {y}"
            );
        }
    }
}
