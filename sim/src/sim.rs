//! Closed-loop simulation of one scenario (nuplan-format §3.2, §5.1): window tag − 3 s …
//! tag + 12 s at 10 Hz (every 2nd lidar_pc), ego initialised from the log, the planner queried
//! at 10 Hz (or 1 Hz), its trajectory tracked by the LQR on the bicycle model, agents replayed
//! from the log (CLS-NR) or simulated as the devkit's IDM agents (CLS-R), then the CLS metrics.

use carp_ingest::log::{LogData, TrafficLight};
use rayon::prelude::*;

use crate::controller::{LqrConfig, track};
use crate::error::EvalError;
use crate::geometry::OrientedBox;
use crate::idm_agents::{IdmAgents, IdmAgentsBuild, IdmAgentsConfig};
use crate::map_query::MapQuery;
use crate::metrics::{AgentBox, MetricInput, MetricReport, evaluate};
use crate::trajectory::Trajectory;
use crate::vehicle::{VehicleParams, VehicleState, step};

/// How often the planner is queried.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerRate {
    /// Every simulation step (10 Hz).
    TenHz,
    /// Every 10th step (1 Hz); the last trajectory is tracked in between.
    OneHz,
}

/// Simulation settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Nominal simulation step, s (the steps themselves are the log's iteration intervals).
    pub dt: f64,
    /// Window start relative to the tag, s (negative = before).
    pub offset_s: f64,
    /// Window duration, s.
    pub duration_s: f64,
    /// Keep every n-th lidar_pc of the window (2: 20 Hz → 10 Hz).
    pub subsample: usize,
    /// Planner query rate.
    pub rate: PlannerRate,
    /// Ego vehicle.
    pub params: VehicleParams,
    /// Tracker.
    pub lqr: LqrConfig,
    /// Agents: `None` replays the log (CLS-NR); `Some` simulates the devkit's IDM agents
    /// (CLS-R, [`crate::idm_agents`]).
    pub reactive: Option<IdmAgentsConfig>,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            dt: 0.1,
            offset_s: -3.0,
            duration_s: 15.0,
            subsample: 2,
            rate: PlannerRate::TenHz,
            params: VehicleParams::PACIFICA,
            lqr: LqrConfig::default(),
            reactive: None,
        }
    }
}

/// Which scenario to run: the tagged frame of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioSpec {
    /// Scenario token (the tagged lidar_pc token, hex).
    pub token: String,
    /// Scenario type.
    pub scenario_type: String,
    /// Index of the tagged frame in `LogData::frames`.
    pub frame: usize,
}

impl ScenarioSpec {
    /// A spec for frame `frame` of `log` with its token taken from the log (empty if out of range).
    pub fn at_frame(log: &LogData, frame: usize, scenario_type: &str) -> Self {
        ScenarioSpec {
            token: log
                .frames
                .get(frame)
                .map_or(String::new(), |f| f.token.hex()),
            scenario_type: scenario_type.to_string(),
            frame,
        }
    }
}

/// What a planner sees at one iteration.
#[derive(Debug, Clone, Copy)]
pub struct PlannerInput<'a> {
    /// Iteration index (0-based).
    pub iteration: usize,
    /// Scenario time, s (the iteration's log timestamp minus the window's first).
    pub time_s: f64,
    /// Current simulated ego state.
    pub ego: VehicleState,
    /// Simulated ego states so far, including the current one.
    pub history: &'a [VehicleState],
    /// Agents observed at this iteration (log replay).
    pub agents: &'a [AgentBox],
    /// Traffic-light rows of this iteration's frame.
    pub lights: &'a [TrafficLight],
    /// Map queries.
    pub map: &'a MapQuery<'a>,
    /// The log (for the expert planner and richer observations).
    pub log: &'a LogData,
    /// Frame index of this iteration in `log.frames`.
    pub frame: usize,
    /// Route roadblock ids of the scene of the scenario's tagged frame ([`route_roadblocks`]).
    pub route_roadblocks: &'a [i64],
    /// Ego vehicle.
    pub params: VehicleParams,
}

/// Per-scenario result.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioResult {
    /// Log name.
    pub log_name: String,
    /// Scenario token.
    pub token: String,
    /// Scenario type.
    pub scenario_type: String,
    /// Simulated ego states, one per iteration.
    pub ego: Vec<VehicleState>,
    /// Expert ego states at the same iterations.
    pub expert: Vec<VehicleState>,
    /// Metric detail and scores.
    pub report: MetricReport,
    /// Agents per iteration as the planner and the metrics saw them (the log's, or the IDM
    /// agents' with the open-loop objects).
    pub agents: Vec<Vec<AgentBox>>,
    /// The IDM agents' build counts (reactive runs only).
    pub idm_build: Option<IdmAgentsBuild>,
    /// The scenario score: CLS-NR, or CLS-R for a reactive run (same metrics and weights).
    pub cls: f64,
}

/// Frame indices of the scenario's iterations: lidar_pcs with timestamp in
/// `[t_tag + offset, t_tag + offset + duration]`, every `subsample`-th from the first.
pub fn window_frames(
    log: &LogData,
    tag_frame: usize,
    cfg: &SimConfig,
) -> Result<Vec<usize>, EvalError> {
    let tag = log
        .frames
        .get(tag_frame)
        .ok_or_else(|| EvalError::FrameOutOfRange {
            log: log.meta.log_name.clone(),
            frame: tag_frame,
            frames: log.frames.len(),
        })?;
    let lo = tag.timestamp_us + (cfg.offset_s * 1e6).round() as i64;
    let hi = lo + (cfg.duration_s * 1e6).round() as i64;
    let first = log.frames.partition_point(|f| f.timestamp_us < lo);
    let end = log.frames.partition_point(|f| f.timestamp_us <= hi);
    Ok((first..end).step_by(cfg.subsample.max(1)).collect())
}

/// The route roadblock ids the planner is initialised with: those of the scene of the
/// scenario's *tagged* frame (the devkit's `get_route_roadblock_ids` joins the initial lidar_pc
/// token, not the first iteration's, which with the −3 s extraction offset may lie in the
/// previous scene); empty if the frame or its scene is missing.
pub fn route_roadblocks<'a>(log: &'a LogData, spec: &ScenarioSpec) -> &'a [i64] {
    log.frames
        .get(spec.frame)
        .and_then(|f| log.scenes.get(f.scene as usize))
        .map_or(&[], |s| s.roadblock_ids.as_slice())
}

/// Expert state of a log frame at scenario time `t`.
pub fn expert_state(log: &LogData, frame: usize, t: f64) -> VehicleState {
    let e = log.frames[frame].ego;
    VehicleState {
        t,
        x: e.x,
        y: e.y,
        heading: e.heading,
        v: e.vx,
        accel: e.ax,
        steer: 0.0,
        yaw_rate: e.yaw_rate,
        yaw_accel: 0.0,
    }
}

/// A log box as a metric box (`None` when its track index is out of range).
pub fn box_agent(log: &LogData, b: &carp_ingest::log::TrackedBox) -> Option<AgentBox> {
    let tr = log.tracks.get(b.track as usize)?;
    Some(AgentBox {
        track: b.track,
        category: tr.category,
        bx: OrientedBox {
            x: b.x,
            y: b.y,
            heading: b.yaw,
            length: b.length,
            width: b.width,
        },
        speed: b.vx.hypot(b.vy),
    })
}

/// Agents of a log frame as metric boxes, in track order.
pub fn frame_agents(log: &LogData, frame: usize) -> Vec<AgentBox> {
    let mut v: Vec<AgentBox> = log
        .boxes_of(frame)
        .iter()
        .filter_map(|b| box_agent(log, b))
        .collect();
    v.sort_by_key(|a| a.track);
    v
}

/// Simulates one scenario with `planner` and scores it.
pub fn simulate(
    log: &LogData,
    map: &MapQuery<'_>,
    spec: &ScenarioSpec,
    planner: &mut dyn FnMut(&PlannerInput<'_>) -> Trajectory,
    cfg: &SimConfig,
) -> Result<ScenarioResult, EvalError> {
    if log.frame_boxes.len() != log.frames.len() || log.frame_lights.len() != log.frames.len() {
        return Err(EvalError::RangesMismatch {
            log: log.meta.log_name.clone(),
            ranges: log.frame_boxes.len().min(log.frame_lights.len()),
            frames: log.frames.len(),
        });
    }
    let frames = window_frames(log, spec.frame, cfg)?;
    if frames.len() < 2 {
        return Err(EvalError::WindowTooShort {
            log: log.meta.log_name.clone(),
            token: spec.token.clone(),
            iterations: frames.len(),
        });
    }
    let n = frames.len();
    // Scenario clock: the iterations' lidar_pc timestamps from the window's first (the
    // devkit's iteration time points; a synth or real log's steps are not exactly 0.1 s).
    let t0 = log.frames[frames[0]].timestamp_us;
    let times: Vec<f64> = frames
        .iter()
        .map(|&f| (log.frames[f].timestamp_us - t0) as f64 * 1e-6)
        .collect();
    let expert: Vec<VehicleState> = frames
        .iter()
        .zip(&times)
        .map(|(&f, &t)| expert_state(log, f, t))
        .collect();
    let mut reactive = cfg
        .reactive
        .map(|c| IdmAgents::build(log, map, frames[0], &expert[0], &cfg.params, c));
    let mut agents: Vec<Vec<AgentBox>> = match &reactive {
        None => frames.iter().map(|&f| frame_agents(log, f)).collect(),
        Some(r) => vec![r.observation(log, frames[0])],
    };
    let idm_build = reactive.as_ref().map(|r| r.build);
    let route = route_roadblocks(log, spec);
    let replan_every = match cfg.rate {
        PlannerRate::TenHz => 1,
        PlannerRate::OneHz => 10,
    };
    let mut ego = Vec::with_capacity(n);
    // Devkit quirk: its initial ego state is built from the log's pose, velocity and
    // acceleration only (`get_ego_state_for_lidarpc_token_from_db`), so the yaw rate and
    // steering angle the simulation starts from are 0.
    ego.push(VehicleState {
        yaw_rate: 0.0,
        yaw_accel: 0.0,
        steer: 0.0,
        ..expert[0]
    });
    let mut traj: Option<Trajectory> = None;
    for i in 0..n - 1 {
        let cur = ego[i];
        if i.is_multiple_of(replan_every) || traj.is_none() {
            let input = PlannerInput {
                iteration: i,
                time_s: cur.t,
                ego: cur,
                history: &ego,
                agents: &agents[i],
                lights: log.lights_of(frames[i]),
                map,
                log,
                frame: frames[i],
                route_roadblocks: route,
                params: cfg.params,
            };
            traj = Some(planner(&input));
        }
        let cmd = traj
            .as_ref()
            .map(|t| track(&cur, t, &cfg.lqr, &cfg.params))
            .unwrap_or_default();
        // The devkit's sampling time: the difference of the two iterations' time points (µs).
        let dt = (log.frames[frames[i + 1]].timestamp_us - log.frames[frames[i]].timestamp_us)
            as f64
            * 1e-6;
        let mut next = step(&cur, cmd, dt, &cfg.params);
        next.t = times[i + 1];
        // Devkit order: the observation is updated with the ego state of this iteration
        // (the history's current state), then read for the next.
        if let Some(r) = reactive.as_mut() {
            r.propagate(map, log, frames[i + 1], &cur, &cfg.params, dt);
            agents.push(r.observation(log, frames[i + 1]));
        }
        ego.push(next);
    }
    // Devkit: the history records iterations 0..N-2 (the state reached at the last iteration is
    // never added), while the expert trajectory spans all N iterations.
    let scored = n - 1;
    let input = MetricInput {
        map,
        params: cfg.params,
        ego: &ego[..scored],
        expert: &expert,
        agents: &agents[..scored],
    };
    let report = evaluate(&input);
    let cls = report.scores.cls();
    Ok(ScenarioResult {
        log_name: log.meta.log_name.clone(),
        token: spec.token.clone(),
        scenario_type: spec.scenario_type.clone(),
        ego,
        expert,
        report,
        agents,
        idm_build,
        cls,
    })
}

/// One scenario to run in a batch.
#[derive(Debug, Clone, Copy)]
pub struct SimJob<'a> {
    /// Its log.
    pub log: &'a LogData,
    /// Its map.
    pub map: &'a MapQuery<'a>,
    /// Which scenario.
    pub spec: &'a ScenarioSpec,
}

/// Runs many scenarios in parallel (rayon); results come back in `jobs` order, each with a
/// fresh planner from `make_planner`, so the output does not depend on the thread count.
pub fn simulate_many<F, P>(
    jobs: &[SimJob<'_>],
    cfg: &SimConfig,
    make_planner: F,
) -> Vec<Result<ScenarioResult, EvalError>>
where
    F: Fn() -> P + Sync,
    P: FnMut(&PlannerInput<'_>) -> Trajectory,
{
    jobs.par_iter()
        .map(|j| {
            let mut p = make_planner();
            simulate(j.log, j.map, j.spec, &mut p, cfg)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use carp_ingest::Token;
    use carp_ingest::log::{Frame, Scene};

    #[test]
    fn route_is_the_tagged_frames_scene_not_the_first_iterations() {
        // Frames 0..50 at 10 Hz: 0..20 in scene 0 (route 1 2), 20.. in scene 1 (route 3 4 5).
        let scene = |n: u8, ids: &[i64]| Scene {
            token: Token(vec![n]),
            name: format!("s{n}"),
            goal: None,
            roadblock_ids: ids.to_vec(),
        };
        let log = LogData {
            scenes: vec![scene(0, &[1, 2]), scene(1, &[3, 4, 5])],
            frames: (0..50u8)
                .map(|i| Frame {
                    token: Token(vec![i]),
                    timestamp_us: i64::from(i) * 100_000,
                    scene: u32::from(i >= 20),
                    ego: Default::default(),
                })
                .collect(),
            ..Default::default()
        };
        // Tagged at 2.5 s, in scene 1; the window starts 3 s earlier (at the log's start), in
        // scene 0. The devkit's route is the tagged frame's scene's.
        let spec = ScenarioSpec::at_frame(&log, 25, "changing_lane");
        let frames = window_frames(&log, spec.frame, &SimConfig::default()).unwrap();
        assert_eq!(log.frames[frames[0]].scene, 0);
        assert_eq!(route_roadblocks(&log, &spec), &[3, 4, 5]);
        assert!(route_roadblocks(&log, &ScenarioSpec::at_frame(&log, 99, "x")).is_empty());
    }
}
