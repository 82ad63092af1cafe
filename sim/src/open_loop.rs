//! Open-loop simulation for the OLS score, as the devkit's `open_loop_boxes` experiment: the ego
//! replays the log (`LogPlaybackController`), agents are the log's, and the planner is asked for
//! a trajectory from the logged ego state; the open-loop metrics
//! ([`super::metrics::open_loop`]) compare those trajectories with the expert's future.
//!
//! The devkit queries the planner at every iteration but its metrics read only every 10th
//! (1 Hz); carp queries it only at those, which is the same for planners without state.

use carp_ingest::log::LogData;

use super::error::EvalError;
use super::map_query::MapQuery;
use super::metrics::AgentBox;
use super::metrics::open_loop::{OlsConfig, OlsScores, open_loop_expert, open_loop_scores};
use super::sim::{
    PlannerInput, ScenarioSpec, SimConfig, expert_state, frame_agents, route_roadblocks,
    window_frames,
};
use super::trajectory::Trajectory;
use super::vehicle::VehicleState;

/// One scenario's open-loop result.
#[derive(Debug, Clone)]
pub struct OpenLoopResult {
    /// Log name.
    pub log_name: String,
    /// Scenario token.
    pub token: String,
    /// Scenario type.
    pub scenario_type: String,
    /// The iterations the planner was queried at.
    pub sampled: Vec<usize>,
    /// Its trajectory at each (scenario clock: s since the first iteration's log timestamp).
    pub plans: Vec<Trajectory>,
    /// The metrics and the OLS scenario score.
    pub scores: OlsScores,
}

/// Runs `planner` open loop on one scenario and scores it with the devkit's open-loop metrics.
/// The ego at each iteration is the log's, on the log's clock (the devkit's time points).
pub fn open_loop(
    log: &LogData,
    map: &MapQuery<'_>,
    spec: &ScenarioSpec,
    planner: &mut dyn FnMut(&PlannerInput<'_>) -> Trajectory,
    cfg: &SimConfig,
    ols: &OlsConfig,
) -> Result<OpenLoopResult, EvalError> {
    let frames = window_frames(log, spec.frame, cfg)?;
    if frames.len() < 2 {
        return Err(EvalError::WindowTooShort {
            log: log.meta.log_name.clone(),
            token: spec.token.clone(),
            iterations: frames.len(),
        });
    }
    // The devkit's history holds N − 1 iterations.
    let (sampled, expert_pts) = open_loop_expert(log, &frames, frames.len() - 1, cfg.dt, ols)?;
    let t0 = log.frames[frames[0]].timestamp_us;
    let states: Vec<VehicleState> = frames
        .iter()
        .map(|&f| expert_state(log, f, (log.frames[f].timestamp_us - t0) as f64 * 1e-6))
        .collect();
    let route = route_roadblocks(log, spec);
    let mut plans = Vec::with_capacity(sampled.len());
    for &i in &sampled {
        let agents: Vec<AgentBox> = frame_agents(log, frames[i]);
        let input = PlannerInput {
            iteration: i,
            time_s: states[i].t,
            ego: states[i],
            history: &states[..=i],
            agents: &agents,
            lights: log.lights_of(frames[i]),
            map,
            log,
            frame: frames[i],
            route_roadblocks: route,
            params: cfg.params,
        };
        plans.push(planner(&input));
    }
    let scores = open_loop_scores(&expert_pts, &plans, &cfg.params, ols).map_err(|e| match e {
        EvalError::OpenLoop(m) => EvalError::OpenLoop(format!(
            "log {} scenario {}: {m}",
            log.meta.log_name, spec.token
        )),
        other => other,
    })?;
    Ok(OpenLoopResult {
        log_name: log.meta.log_name.clone(),
        token: spec.token.clone(),
        scenario_type: spec.scenario_type.clone(),
        sampled,
        plans,
        scores,
    })
}
