//! A trained CarPlanner as a closed-loop planner: at each query, features of the *simulated*
//! state are computed online (the same `carp_features::compute_sample` as the cache build, on a
//! window of the log whose ego history is replaced by the simulated ego), quantised and expanded
//! exactly as the loader would, planned with the rule-augmented selector, and returned in UTM.

use anyhow::Result;
use carp_cache::loader::{PackGeometry, batch_from_samples};
use carp_features::{FeatureConfig, LogContext, MapIndex, compute_sample};
use carp_ingest::log::{EgoState, LogData};
use carp_ingest::mappack::MapPack;
use carp_sim::{PlannerInput, Trajectory, TrajectoryPoint};
use carp_train::TrainConfig;
use carp_train::model::Planner;
use std::collections::BTreeMap;
use std::sync::Arc;

/// Everything a model planner needs, shared by all scenarios.
pub struct ModelContext {
    /// Trained planner (inference mode is switched on by `plan`).
    pub planner: Planner,
    /// Its training config.
    pub cfg: TrainConfig,
    /// Device.
    pub device: burn::tensor::Device,
    /// Map pack per location.
    pub packs: BTreeMap<String, (MapPack, MapIndex)>,
    /// Pack geometry for the loader's expansion.
    pub geometry: BTreeMap<String, Arc<PackGeometry>>,
}

/// Window of the log around `frame` with the ego replaced by the simulated history at and
/// before `frame`; returns the window and the anchor's index in it.
fn window_log(log: &LogData, input: &PlannerInput<'_>, fc: &FeatureConfig) -> (LogData, usize) {
    let frame = input.frame;
    let back = (fc.history_frames - 1) * fc.history_step_rows();
    let ahead = fc.future_steps * fc.future_step_rows();
    let f0 = frame.saturating_sub(back);
    let f1 = (frame + ahead + 1).min(log.frames.len());
    let mut w = LogData {
        meta: log.meta.clone(),
        scenes: log.scenes.clone(),
        tracks: log.tracks.clone(),
        ..LogData::default()
    };
    for f in f0..f1 {
        let mut fr = log.frames[f].clone();
        if f <= frame {
            // The simulation runs at 10 Hz (every 2nd lidar_pc): j rows back = j/2 iterations.
            let iters_back = (frame - f).div_ceil(2);
            if iters_back < input.history.len() {
                let s = input.history[input.history.len() - 1 - iters_back];
                fr.ego = EgoState {
                    x: s.x,
                    y: s.y,
                    heading: s.heading,
                    vx: s.v,
                    vy: 0.0,
                    ax: s.accel,
                    ay: s.v * s.yaw_rate,
                    yaw_rate: s.yaw_rate,
                };
            }
        }
        w.frames.push(fr);
        for b in log.boxes_of(f) {
            let mut b = *b;
            b.frame = (f - f0) as u32;
            w.boxes.push(b);
        }
        for l in log.lights_of(f) {
            let mut l = *l;
            l.frame = (f - f0) as u32;
            w.traffic_lights.push(l);
        }
    }
    w.rebuild_ranges();
    (w, frame - f0)
}

/// Plans one query; falls back to holding the current pose (an emergency stop) on any error so
/// a failure shows up in the metrics instead of aborting the scenario.
pub fn plan_query(ctx: &ModelContext, input: &PlannerInput<'_>) -> Trajectory {
    match try_plan(ctx, input) {
        Ok(t) => t,
        Err(e) => {
            tracing::warn!("model planner: {e:#}; emergency stop");
            stop(input)
        }
    }
}

fn stop(input: &PlannerInput<'_>) -> Trajectory {
    let e = input.ego;
    Trajectory::new(
        (0..=8)
            .map(|k| TrajectoryPoint {
                t: input.time_s + k as f64,
                x: e.x,
                y: e.y,
                heading: e.heading,
                v: 0.0,
            })
            .collect(),
    )
}

fn try_plan(ctx: &ModelContext, input: &PlannerInput<'_>) -> Result<Trajectory> {
    let fc = &ctx.cfg.features;
    let loc = &input.log.meta.map_name;
    let (pack, index) = ctx
        .packs
        .get(loc)
        .ok_or_else(|| anyhow::anyhow!("no map pack for {loc}"))?;
    let (w, anchor) = window_log(input.log, input, fc);
    let lctx = LogContext::new(&w);
    let sample = compute_sample(&lctx, anchor, "unknown", pack, index, fc)?;
    let batch = batch_from_samples(&[sample], fc, &ctx.geometry)?;
    let raster = &pack.raster;
    let drivable = |b: &carp_cache::Batch, i: usize, x: f32, y: f32| {
        let (ax, ay, ah) = (b.anchor[3 * i], b.anchor[3 * i + 1], b.anchor[3 * i + 2]);
        let (c, s) = (ah.cos(), ah.sin());
        let (x, y) = (x as f64, y as f64);
        raster.is_drivable(ax + c * x - s * y, ay + s * x + c * y)
    };
    let out = carp_train::plan::plan(&ctx.planner, &batch, &ctx.cfg, &ctx.device, &drivable)?;
    let sel = &out.selections[0];
    let e = input.ego;
    let (c, s) = (e.heading.cos(), e.heading.sin());
    let dt = fc.future_step_s;
    let poses: Vec<[f64; 3]> = sel
        .trajectory
        .chunks(3)
        .map(|p| {
            let (x, y, h) = (p[0] as f64, p[1] as f64, p[2] as f64);
            [e.x + c * x - s * y, e.y + s * x + c * y, e.heading + h]
        })
        .collect();
    let poses = carp_sim::retime::limit_acceleration(
        [e.x, e.y, e.heading],
        &poses,
        e.v,
        dt,
        ctx.cfg.ablation.plan_max_accel,
    );
    let start = TrajectoryPoint {
        t: input.time_s,
        x: e.x,
        y: e.y,
        heading: e.heading,
        v: e.v,
    };
    Ok(Trajectory::from_poses(input.time_s, start, &poses, dt))
}

impl ModelContext {
    /// Loads the run's config and latest checkpoint, and the map packs of `cache`.
    pub fn load(run: &std::path::Path, cache: &std::path::Path) -> Result<Self> {
        use anyhow::Context;
        let cfg = TrainConfig::from_file(&run.join("config.yaml"))?;
        let device = carp_train::device::select(carp_train::device::DeviceChoice::Cpu)?;
        let ckpt = carp_train::checkpoint::latest(run)?
            .with_context(|| format!("{}: no checkpoint", run.display()))?;
        let planner = carp_train::checkpoint::load_model(&ckpt, Planner::new(&cfg, &device))?;
        let manifest = carp_cache::Manifest::read(cache)?;
        let mut packs = BTreeMap::new();
        let mut geometry = BTreeMap::new();
        for m in &manifest.maps {
            let pack = carp_ingest::mappack::read_pack(&cache.join(&m.file))?;
            geometry.insert(m.location.clone(), Arc::new(PackGeometry::new(&pack)));
            let index = MapIndex::new(&pack);
            packs.insert(m.location.clone(), (pack, index));
        }
        Ok(Self {
            planner,
            cfg,
            device,
            packs,
            geometry,
        })
    }
}
