//! The devkit's open-loop score (OLS): its `simulation_open_loop_boxes` metric set — average
//! and final displacement error, average and final heading error, miss rate, each over the
//! comparison horizons 3, 5 and 8 s at 1 Hz — and the `open_loop_boxes_weighted_average`
//! aggregator's scenario score (miss rate as multiplier × weighted mean 1:2:1:2 of ADE, AHE,
//! FDE, FHE scores).
//!
//! What is compared, as the devkit's `PlannerExpertAverageL2ErrorStatistics` does it: every
//! `1 / comparison_frequency` seconds of the scenario (every 10th iteration at 10 Hz) the
//! planner's trajectory is interpolated at the expert's timestamps of the next 8 s and its
//! box centres compared with the expert's box centres. The expert list is the expert state at
//! each sampled iteration followed by 8 log states at 1 Hz after the last sampled iteration.

use carp_ingest::log::LogData;

use super::super::error::EvalError;
use super::super::geometry::wrap_angle;
use super::super::trajectory::{Trajectory, TrajectoryPoint};
use super::super::vehicle::VehicleParams;

/// Parameters of the open-loop metric set (devkit `simulation_open_loop_boxes` configs).
#[derive(Debug, Clone, PartialEq)]
pub struct OlsConfig {
    /// Comparison horizons, s (`comparison_horizon`).
    pub horizons_s: Vec<usize>,
    /// Comparison frequency, Hz (`comparison_frequency`).
    pub frequency_hz: usize,
    /// `max_average_l2_error_threshold`, m.
    pub max_average_l2: f64,
    /// `max_final_l2_error_threshold`, m.
    pub max_final_l2: f64,
    /// `max_average_heading_error_threshold`, rad.
    pub max_average_heading: f64,
    /// `max_final_heading_error_threshold`, rad.
    pub max_final_heading: f64,
    /// `max_displacement_threshold` per horizon, m (miss rate).
    pub miss_thresholds: Vec<f64>,
    /// `max_miss_rate_threshold`.
    pub max_miss_rate: f64,
    /// Aggregator weights of (ADE, AHE, FDE, FHE).
    pub weights: [f64; 4],
}

impl Default for OlsConfig {
    fn default() -> Self {
        Self {
            horizons_s: vec![3, 5, 8],
            frequency_hz: 1,
            max_average_l2: 8.0,
            max_final_l2: 8.0,
            max_average_heading: 0.8,
            max_final_heading: 0.8,
            miss_thresholds: vec![6.0, 8.0, 16.0],
            max_miss_rate: 0.3,
            weights: [1.0, 2.0, 1.0, 2.0],
        }
    }
}

/// One scenario's open-loop metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct OlsScores {
    /// Mean over frames of the ADE per horizon, m (`planner_expert_ADE_horizon_<h>`).
    pub ade: Vec<f64>,
    /// Mean over frames of the FDE per horizon, m.
    pub fde: Vec<f64>,
    /// Mean over frames of the average heading error per horizon, rad.
    pub ahe: Vec<f64>,
    /// Mean over frames of the final heading error per horizon, rad.
    pub fhe: Vec<f64>,
    /// Fraction of frames whose largest displacement within the horizon exceeds its threshold.
    pub miss_rate: Vec<f64>,
    /// `planner_expert_average_l2_error_within_bound` score.
    pub average_l2_score: f64,
    /// `planner_expert_final_l2_error_within_bound` score.
    pub final_l2_score: f64,
    /// `planner_expert_average_heading_error_within_bound` score.
    pub average_heading_score: f64,
    /// `planner_expert_final_heading_error_within_bound` score.
    pub final_heading_score: f64,
    /// `planner_miss_rate_within_bound` score ∈ {0, 1}.
    pub miss_rate_score: f64,
    /// The aggregator's scenario score.
    pub score: f64,
}

impl OlsScores {
    /// `(devkit metric name, score)` of the five metrics.
    pub fn named(&self) -> [(&'static str, f64); 5] {
        [
            (
                "planner_expert_average_l2_error_within_bound",
                self.average_l2_score,
            ),
            (
                "planner_expert_final_l2_error_within_bound",
                self.final_l2_score,
            ),
            ("planner_miss_rate_within_bound", self.miss_rate_score),
            (
                "planner_expert_final_heading_error_within_bound",
                self.final_heading_score,
            ),
            (
                "planner_expert_average_heading_error_within_bound",
                self.average_heading_score,
            ),
        ]
    }
}

/// nuPlan's log row interval, s (20 Hz lidar_pc rows; the devkit's `_database_row_interval`).
pub const LOG_ROW_INTERVAL_S: f64 = 0.05;

/// The iterations the open-loop metrics sample and the expert states they compare with, from
/// the log: `frames` are the scenario iterations' log frames, `recorded` how many of them the
/// history holds (the devkit records N − 1), `iteration_dt` their spacing in s. The sampled
/// iterations are every `1 / (iteration_dt · frequency)`-th recorded one; the expert list is
/// the log state at every such iteration of the whole window, then the states `k / frequency` s (k = 1..max horizon) after the last,
/// found `k · rows_per_step` log rows further on as the devkit's `get_ego_future_trajectory`
/// does. States carry scenario time (s since the first iteration).
pub fn open_loop_expert(
    log: &LogData,
    frames: &[usize],
    recorded: usize,
    iteration_dt: f64,
    cfg: &OlsConfig,
) -> Result<(Vec<usize>, Vec<TrajectoryPoint>), EvalError> {
    let step = ((1.0 / iteration_dt) / cfg.frequency_hz as f64)
        .round()
        .max(1.0) as usize;
    let recorded = recorded.min(frames.len());
    if recorded == 0 {
        return Err(EvalError::OpenLoop(format!(
            "log {}: scenario has no recorded iterations",
            log.meta.log_name
        )));
    }
    let sampled: Vec<usize> = (0..recorded).step_by(step).collect();
    let t0 = log.frames[frames[0]].timestamp_us;
    let point = |frame: usize| {
        let e = log.frames[frame].ego;
        TrajectoryPoint {
            t: (log.frames[frame].timestamp_us - t0) as f64 * 1e-6,
            x: e.x,
            y: e.y,
            heading: e.heading,
            v: e.vx,
        }
    };
    // Devkit quirk: the expert list starts with every step-th state of *all* N iterations, not
    // only of the N − 1 recorded ones, so when N − 1 is a multiple of the step (N = 151 at
    // 10 Hz) it holds one extra state and the last frame is compared with an expert list
    // shifted by one (its +1 s state appears twice).
    let mut expert: Vec<TrajectoryPoint> = frames.iter().step_by(step).map(|&f| point(f)).collect();
    let hmax = cfg.horizons_s.iter().copied().max().unwrap_or(0);
    let rows = ((1.0 / cfg.frequency_hz as f64) / LOG_ROW_INTERVAL_S).round() as usize;
    let last = frames[*sampled.last().unwrap_or(&0)];
    for k in 1..=hmax {
        let f = last + k * rows;
        if f >= log.frames.len() {
            return Err(EvalError::OpenLoop(format!(
                "log {}: the expert's {hmax} s future after the last sampled iteration runs past \
                 the log's end ({} frames)",
                log.meta.log_name,
                log.frames.len()
            )));
        }
        expert.push(point(f));
    }
    Ok((sampled, expert))
}

/// Box-centre pose of a rear-axle state.
fn centre(p: &TrajectoryPoint, params: &VehicleParams) -> [f64; 3] {
    [
        p.x + params.rear_axle_to_center * p.heading.cos(),
        p.y + params.rear_axle_to_center * p.heading.sin(),
        p.heading,
    ]
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Scores the planner's trajectories `plans` (one per sampled frame, rear-axle states) against
/// the expert's rear-axle states `expert` (each sampled frame's state, then the log states at
/// 1/`frequency_hz` s steps after the last sampled one: [`open_loop_expert`]).
///
/// Devkit quirks reproduced: a trajectory that ends before a comparison timestamp is compared
/// up to its end and then padded with its last sample against the expert interpolated at that
/// end time; `np.mean` of all frames and horizons is what each score thresholds.
pub fn open_loop_scores(
    expert: &[TrajectoryPoint],
    plans: &[Trajectory],
    params: &VehicleParams,
    cfg: &OlsConfig,
) -> Result<OlsScores, EvalError> {
    let steps: Vec<usize> = cfg
        .horizons_s
        .iter()
        .map(|h| h * cfg.frequency_hz)
        .collect();
    let hmax = steps.iter().copied().max().unwrap_or(0);
    let frames = plans.len();
    if frames == 0 || hmax == 0 {
        return Err(EvalError::OpenLoop("no sampled frames or horizons".into()));
    }
    if expert.len() < frames + hmax {
        // (The devkit's list may hold one more: see `open_loop_expert`.)
        return Err(EvalError::OpenLoop(format!(
            "{} expert states for {frames} frames and an {hmax}-step horizon",
            expert.len()
        )));
    }
    let expert_traj = Trajectory::new(expert.to_vec());
    let expert_c: Vec<[f64; 3]> = expert.iter().map(|e| centre(e, params)).collect();
    let nh = steps.len();
    // [horizon][frame]
    let mut ade = vec![vec![0.0; frames]; nh];
    let mut maxde = vec![vec![0.0; frames]; nh];
    let mut fde = vec![vec![0.0; frames]; nh];
    let mut ahe = vec![vec![0.0; frames]; nh];
    let mut fhe = vec![vec![0.0; frames]; nh];
    for (f, plan) in plans.iter().enumerate() {
        let end = plan
            .end_time()
            .ok_or_else(|| EvalError::OpenLoop(format!("empty trajectory at frame {f}")))?;
        let mut planned: Vec<[f64; 3]> = expert[f..=f + hmax]
            .iter()
            .filter(|e| e.t <= end)
            .filter_map(|e| plan.state_at(e.t))
            .map(|s| centre(&s, params))
            .collect();
        let target: Vec<[f64; 3]> = if planned.len() < hmax + 1 {
            // Devkit: pad with the trajectory's last sample, and compare it with the expert
            // interpolated at the trajectory's end time.
            let last = plan.points.last().copied().unwrap_or_default();
            planned.push(centre(&last, params));
            let at_end = expert_traj.state_at(end).unwrap_or_default();
            let mut t: Vec<[f64; 3]> = expert_c[f + 1..f + hmax].to_vec();
            t.push(centre(&at_end, params));
            t
        } else {
            expert_c[f + 1..=f + hmax].to_vec()
        };
        let ego = &planned[1..];
        if ego.is_empty() || !(ego.len() == target.len() || ego.len() + 1 == target.len()) {
            return Err(EvalError::OpenLoop(format!(
                "frame {f}: trajectory covers {} of {} comparison steps",
                ego.len(),
                target.len()
            )));
        }
        let de: Vec<f64> = ego
            .iter()
            .zip(&target)
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .collect();
        let he: Vec<f64> = ego
            .iter()
            .zip(&target)
            .map(|(a, b)| wrap_angle(a[2] - b[2]).abs())
            .collect();
        for (k, &h) in steps.iter().enumerate() {
            if de.len() < h {
                return Err(EvalError::OpenLoop(format!(
                    "frame {f}: trajectory shorter than the {h}-step horizon"
                )));
            }
            ade[k][f] = mean(&de[..h]);
            maxde[k][f] = de[..h].iter().copied().fold(f64::MIN, f64::max);
            fde[k][f] = de[h - 1];
            ahe[k][f] = mean(&he[..h]);
            fhe[k][f] = he[h - 1];
        }
    }
    let per_h = |m: &[Vec<f64>]| m.iter().map(|r| mean(r)).collect::<Vec<f64>>();
    let all = |m: &[Vec<f64>]| mean(&m.iter().flatten().copied().collect::<Vec<f64>>());
    let score = |m: &[Vec<f64>], thr: f64| (1.0 - all(m) / thr).max(0.0);
    let miss_rate: Vec<f64> = maxde
        .iter()
        .zip(&cfg.miss_thresholds)
        .map(|(r, &thr)| r.iter().filter(|&&d| d > thr).count() as f64 / frames as f64)
        .collect();
    let miss_rate_score = if miss_rate.iter().all(|&m| m <= cfg.max_miss_rate) {
        1.0
    } else {
        0.0
    };
    let average_l2_score = score(&ade, cfg.max_average_l2);
    let final_l2_score = score(&fde, cfg.max_final_l2);
    let average_heading_score = score(&ahe, cfg.max_average_heading);
    let final_heading_score = score(&fhe, cfg.max_final_heading);
    let w = cfg.weights;
    let weighted = (w[0] * average_l2_score
        + w[1] * average_heading_score
        + w[2] * final_l2_score
        + w[3] * final_heading_score)
        / w.iter().sum::<f64>();
    Ok(OlsScores {
        ade: per_h(&ade),
        fde: per_h(&fde),
        ahe: per_h(&ahe),
        fhe: per_h(&fhe),
        miss_rate,
        average_l2_score,
        final_l2_score,
        average_heading_score,
        final_heading_score,
        miss_rate_score,
        score: miss_rate_score * weighted,
    })
}
