//! End to end on tiny generated data: `carp synth` -> ingest (index + map pack) -> cache build ->
//! stage 1 (transition model) -> stage 2 (IL) -> plan, and the trained planner's open-loop
//! diagnostics against their baselines on its own training log: the transition model's agent
//! ADE below constant-velocity agents and the generator's positive-mode ADE below constant
//! velocity from the present ego state, and the planner's own trajectory (its mode selector's
//! top mode) below constant velocity; the rule-augmented selection is printed beside it. Each
//! figure is computed here from the logged futures; one training serves both tests.

use std::path::Path;
use std::sync::OnceLock;

use carp_cache::batch::D_A;
use carp_cache::{Batch, BuildOptions, Dims, Loader, LoaderOptions, build_cache};
use carp_features::FeatureConfig;
use carp_ingest::index::{ScenarioFilter, build_index, write_index};
use carp_ingest::map::{discover_maps, read_map};
use carp_ingest::mappack::{DrivableRaster, MapPack, write_pack};
use carp_train::TrainConfig;
use carp_train::config::Stage;
use carp_train::device::{DeviceChoice, select};
use carp_train::diagnostics::{
    AgentErrors, SelectorStats, add_agent_errors, constant_velocity_agents,
};
use carp_train::model::Planner;
use carp_train::plan::plan;
use carp_train::run::{TrainOptions, train};

/// Generated log -> cache in `out`; returns the batches (in order) and the map's raster.
fn cache(out: &Path, cfg: &FeatureConfig) -> (Vec<Batch>, DrivableRaster) {
    // Seed 5 drives from the first frame (the default mix of other seeds starts many logs stuck
    // at standstill, where constant velocity is exact and no planner can beat it).
    let rep = carp_synth::synth(&carp_synth::SynthOptions {
        out: out.join("synth"),
        seed: 5,
        logs: 1,
        minutes_per_log: 2.5,
        location: "us-nv-las-vegas-strip".into(),
        agent_density: 1.0,
    })
    .unwrap();
    let idx = build_index(&rep.db_paths, &ScenarioFilter::default(), 10);
    assert!(!idx.rows.is_empty());
    let c = out.join("cache");
    std::fs::create_dir_all(c.join("maps")).unwrap();
    write_index(&idx.rows, &c.join("index.arrow")).unwrap();
    let src = &discover_maps(&out.join("synth").join("maps")).unwrap()[0];
    let model = read_map(&src.gpkg, &src.location, &src.version).unwrap();
    let pack = MapPack::build(
        &model,
        cfg.points_per_element,
        cfg.raster_cell_m,
        "x".into(),
    );
    write_pack(
        &pack,
        &c.join("maps").join(format!("{}.arrow", src.location)),
    )
    .unwrap();
    let r = build_cache(&BuildOptions::new(c.join("index.arrow"), &c, cfg.clone())).unwrap();
    assert_eq!(r.failures, 0);
    let loader = Loader::open(
        &c,
        LoaderOptions {
            batch_size: 16,
            shuffle: false,
            drop_last: false,
            ..LoaderOptions::default()
        },
    )
    .unwrap();
    let batches: Vec<Batch> = loader.iter().map(|b| b.unwrap()).collect();
    (batches, pack.raster)
}

/// IL steps (each a batch of 16 of the log's 160 samples).
const IL_STEPS: u64 = 1000;

fn config(stage: Stage, features: &FeatureConfig) -> TrainConfig {
    let mut c = TrainConfig {
        features: features.clone(),
        ..Default::default()
    };
    c.model.d_model = 32;
    c.model.layers = 1;
    c.model.heads = 4;
    c.model.dropout = 0.0;
    c.training.stage = stage;
    c.training.batch_size = 16;
    c.training.lr = 1e-3;
    c.training.epochs = 1000;
    c.training.checkpoint_every = 0;
    // Both cores (the step's loss parts on two lanes, as the CPU recipe's configs).
    c.training.lanes = 2;
    c
}

/// Open-loop figures of the trained planner on its training log, m.
struct Figures {
    /// The mode selector's top mode: the IL planner's own output (the paper's IL planner).
    top: f64,
    /// Rule-augmented selection on top of it (printed; see the test's comment).
    rule_selected: f64,
    /// Constant velocity from the present ego state.
    cv: f64,
    /// The positive (ground-truth) mode's rollout: the generator alone.
    positive: f64,
    /// Transition-model agents.
    agents: f64,
    /// Constant-velocity agents.
    cv_agents: f64,
}

/// The figures of one training, shared by the tests of this file (they run in one process).
fn trained_figures() -> &'static Figures {
    static FIGURES: OnceLock<Figures> = OnceLock::new();
    FIGURES.get_or_init(train_and_measure)
}

/// synth -> cache -> transition (100 steps) -> IL (IL_STEPS) -> plan every sample.
fn train_and_measure() -> Figures {
    let tmp = tempfile::tempdir().unwrap();
    let features = FeatureConfig::default();
    let (batches, raster) = cache(tmp.path(), &features);
    let samples: usize = batches.iter().map(|b| b.size).sum();
    assert!(samples >= 48, "{samples} samples");
    let drivable = move |b: &Batch, i: usize, x: f32, y: f32| {
        let (ax, ay, ah) = (b.anchor[3 * i], b.anchor[3 * i + 1], b.anchor[3 * i + 2]);
        let (c, s) = (ah.cos(), ah.sin());
        let (x, y) = (x as f64, y as f64);
        raster.is_drivable(ax + c * x - s * y, ay + s * x + c * y)
    };
    let run = |cfg: &TrainConfig, dir: &Path| {
        let opts = TrainOptions {
            out_dir: dir.to_path_buf(),
            device: select(DeviceChoice::Cpu).unwrap(),
            drivable: &drivable,
            resume: false,
        };
        let b = batches.clone();
        train(
            cfg,
            &opts,
            move |_| b.clone().into_iter().map(Ok),
            Vec::new,
            &mut |_| {},
        )
        .unwrap()
    };
    let mut tc = config(Stage::Transition, &features);
    tc.training.max_steps = 100;
    let t = run(&tc, &tmp.path().join("transition"));
    let mut ic = config(Stage::Il, &features);
    ic.training.max_steps = IL_STEPS;
    ic.training.init_from = Some(t.checkpoint.clone().unwrap().display().to_string());
    let r = run(&ic, &tmp.path().join("il"));
    let dev = select(DeviceChoice::Cpu).unwrap();
    let planner =
        carp_train::checkpoint::load_model(r.checkpoint.as_ref().unwrap(), Planner::new(&ic, &dev))
            .unwrap();

    let d = Dims::from_config(&features);
    let dt = features.future_step_s as f32;
    let dims = (d.n, d.h1, d.t);
    let (mut model_agents, mut cv_agents) = (AgentErrors::new(&[]), AgentErrors::new(&[]));
    let (mut ade, mut cv_ade, mut n) = (0.0f64, 0.0f64, 0usize);
    // Diagnostics only (printed): the positive mode's rollout and the selector.
    let (mut pos_ade, mut pos_n, mut top_ade) = (0.0f64, 0usize, 0.0f64);
    let mut sel = SelectorStats::default();
    for batch in &batches {
        let out = plan(&planner, batch, &ic, &dev, &drivable).unwrap();
        add_agent_errors(&mut model_agents, batch, &out.agents, dims);
        let cv = constant_velocity_agents(batch, dims, dt);
        add_agent_errors(&mut cv_agents, batch, &cv, dims);
        for b in 0..batch.size {
            let o = (b * d.h1 + d.h1 - 1) * D_A;
            let (vx, vy) = (batch.ego_history[o + 4], batch.ego_history[o + 5]);
            let traj = &out.selections[b].trajectory;
            let k_modes = out.num_modes;
            let positive = batch.mode[b];
            let pos_traj = (positive >= 0).then(|| {
                let m = positive as usize;
                sel.add(&out.mode_probs[b * k_modes..(b + 1) * k_modes], m);
                &out.candidates
                    [(b * k_modes + m) * out.steps * 3..(b * k_modes + m + 1) * out.steps * 3]
            });
            let probs = &out.mode_probs[b * k_modes..(b + 1) * k_modes];
            let top = (0..k_modes)
                .max_by(|&x, &y| probs[x].total_cmp(&probs[y]).then(y.cmp(&x)))
                .unwrap_or(0);
            let top_traj = &out.candidates
                [(b * k_modes + top) * out.steps * 3..(b * k_modes + top + 1) * out.steps * 3];
            let (mut e, mut c, mut k) = (0.0f64, 0.0f64, 0usize);
            let (mut pe, mut te) = (0.0f64, 0.0f64);
            for s in 0..out.steps.min(d.t) {
                if !batch.ego_future_mask[b * d.t + s] {
                    continue;
                }
                let g = &batch.ego_future[(b * d.t + s) * 3..(b * d.t + s) * 3 + 2];
                let ts = (s + 1) as f32 * dt;
                e += f64::from((traj[s * 3] - g[0]).hypot(traj[s * 3 + 1] - g[1]));
                c += f64::from((vx * ts - g[0]).hypot(vy * ts - g[1]));
                te += f64::from((top_traj[s * 3] - g[0]).hypot(top_traj[s * 3 + 1] - g[1]));
                if let Some(p) = pos_traj {
                    pe += f64::from((p[s * 3] - g[0]).hypot(p[s * 3 + 1] - g[1]));
                }
                k += 1;
            }
            if k > 0 {
                ade += e / k as f64;
                cv_ade += c / k as f64;
                top_ade += te / k as f64;
                n += 1;
                if pos_traj.is_some() {
                    pos_ade += pe / k as f64;
                    pos_n += 1;
                }
            }
        }
    }
    assert!(n > 0);
    let (ade, cv_ade) = (ade / n as f64, cv_ade / n as f64);
    eprintln!(
        "{n} samples: rule-selected ADE {ade:.3} m vs constant velocity {cv_ade:.3} m; agents ADE {:.3} \
         m vs constant velocity {:.3} m ({} agents); positive-mode ADE {:.3} m; top-mode ADE {:.3} \
         m; selector top-1 \
         {:.3} top-5 {:.3} majority {:.3}; losses transition {:.3} -> {:.3}, IL {:.3} -> {:.3}",
        model_agents.ade(),
        cv_agents.ade(),
        cv_agents.agents,
        pos_ade / pos_n.max(1) as f64,
        top_ade / n as f64,
        sel.top1_accuracy(),
        sel.top5_accuracy(),
        sel.majority_accuracy(),
        t.losses[0],
        t.losses.last().copied().unwrap_or(f32::NAN),
        r.losses[0],
        r.losses.last().copied().unwrap_or(f32::NAN),
    );
    Figures {
        top: top_ade / n as f64,
        rule_selected: ade,
        cv: cv_ade,
        positive: pos_ade / pos_n.max(1) as f64,
        agents: model_agents.ade(),
        cv_agents: cv_agents.ade(),
    }
}

#[test]
fn transition_model_and_il_generator_beat_constant_velocity_on_their_training_log() {
    let f = trained_figures();
    assert!(
        f.agents < f.cv_agents,
        "transition model agent ADE {:.3} m is not below constant-velocity agents {:.3} m",
        f.agents,
        f.cv_agents
    );
    assert!(
        f.positive < f.cv,
        "IL generator (positive mode) ADE {:.3} m is not below constant velocity {:.3} m",
        f.positive,
        f.cv
    );
}

/// The IL planner's own output, its mode selector's top mode, against constant velocity (the
/// issue's "IL top-mode ADE"). At 200 IL steps the selector only learned the most frequent mode
/// (top-1 0.694 = the majority baseline); at 1000 steps (IL_STEPS) the top mode is 1.44-1.46 m
/// against 2.73 m (AVX2 box, one and two lanes, 2026-12-20 / 24) and 1.76 m (AVX-512 box,
/// 2026-12-25). The rule-augmented selection on top of it (printed, not asserted) depends on the
/// 100-step transition model's phantom agents, which its safety gate avoids: 2.11 m on the AVX2
/// box, 2.79 m on the AVX-512 one (against 2.73 m), so it is not a property of the planner alone.
#[test]
fn il_planner_beats_constant_velocity_on_its_training_log() {
    let f = trained_figures();
    assert!(
        f.top < f.cv,
        "IL planner (top mode) ADE {:.3} m is not below constant velocity {:.3} m (rule-selected {:.3} m)",
        f.top,
        f.cv,
        f.rule_selected
    );
}
