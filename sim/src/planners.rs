//! Baseline planners: expert log replay (the devkit's `LogFuturePlanner`), constant velocity,
//! and the devkit's `IDMPlanner` ([`IdmPlanner`], in `idm_planner.rs`).

use crate::sim::PlannerInput;
use crate::trajectory::{Trajectory, TrajectoryPoint};

/// Planning horizon of the baselines, s.
pub const HORIZON_S: f64 = 8.0;
/// Output step of the synthetic baselines, s.
pub const STEP_S: f64 = 0.1;

/// Poses of the expert's plan (the devkit `log_future_planner.yaml`: `num_poses`).
pub const EXPERT_POSES: usize = 16;
/// Database rows between two expert poses: the devkit's `sample_indices_with_time_horizon`
/// for 16 samples over 8 s at its nominal 0.05 s row interval (`int(8 / 0.05) + 1` intervals
/// `// 16` = 10 rows, i.e. every 0.5 s at 20 Hz).
pub const EXPERT_ROW_STEP: usize = 10;

/// Expert replay as the devkit's `LogFuturePlanner`: the log's ego state at this iteration's
/// frame followed by the log's states every 10th lidar_pc row after it (16 of them, 8 s at
/// 20 Hz), at their log timestamps. Near the log's end it keeps the rows that exist (the
/// devkit would then fall back to its previous trajectory, which the scenario choice avoids).
/// The tracker reads only the poses, interpolated linearly in time (the devkit's
/// `InterpolatedTrajectory`); the speeds are the log's.
pub fn log_replay(input: &PlannerInput<'_>) -> Trajectory {
    let log = input.log;
    let t0 = log.frames[input.frame].timestamp_us;
    let pts = (0..=EXPERT_POSES)
        .map_while(|k| log.frames.get(input.frame + k * EXPERT_ROW_STEP))
        .map(|f| TrajectoryPoint {
            t: input.time_s + (f.timestamp_us - t0) as f64 * 1e-6,
            x: f.ego.x,
            y: f.ego.y,
            heading: f.ego.heading,
            v: f.ego.vx,
        })
        .collect();
    Trajectory::new(pts)
}

/// Constant velocity: straight ahead along the current heading at the current speed.
pub fn constant_velocity(input: &PlannerInput<'_>) -> Trajectory {
    let e = input.ego;
    let n = (HORIZON_S / STEP_S).round() as usize;
    let pts = (0..=n)
        .map(|k| {
            let t = k as f64 * STEP_S;
            TrajectoryPoint {
                t: input.time_s + t,
                x: e.x + e.v * t * e.heading.cos(),
                y: e.y + e.v * t * e.heading.sin(),
                heading: e.heading,
                v: e.v,
            }
        })
        .collect();
    Trajectory::new(pts)
}

pub use crate::idm_planner::{IdmConfig, IdmFailure, IdmPlanner};
