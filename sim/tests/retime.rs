//! The re-timed plan in the devkit's tracker: a learned planner's plan that starts faster than
//! the ego (as one from standstill does) makes the LQR + bicycle accelerate past the comfort
//! bound; re-timed at 2 m/s² along the same path, the tracked run stays comfortable.

use carp_sim::controller::{LqrConfig, track};
use carp_sim::metrics::comfort::{comfort_signals, failing_signals};
use carp_sim::retime::limit_acceleration;
use carp_sim::{Trajectory, TrajectoryPoint, VehicleParams, VehicleState};

/// 15 s at 0.1 s from standstill, replanning at 1 Hz: each plan goes straight ahead of the
/// current pose at `plan_v` (8 poses 1 s apart), re-timed when `max_accel > 0`. Returns the
/// comfort checks the run fails and the distance covered.
fn run(plan_v: f64, max_accel: f64) -> (Vec<&'static str>, f64) {
    let p = VehicleParams::PACIFICA;
    let cfg = LqrConfig::default();
    let mut s = VehicleState::default();
    let mut states = vec![s];
    let mut traj = Trajectory::default();
    for i in 0..150 {
        if i % 10 == 0 {
            let poses: Vec<[f64; 3]> = (1..=8)
                .map(|k| [s.x + plan_v * k as f64, s.y, 0.0])
                .collect();
            let poses = limit_acceleration([s.x, s.y, 0.0], &poses, s.v, 1.0, max_accel);
            let start = TrajectoryPoint {
                t: s.t,
                x: s.x,
                y: s.y,
                heading: 0.0,
                v: s.v,
            };
            traj = Trajectory::from_poses(s.t, start, &poses, 1.0);
        }
        let cmd = track(&s, &traj, &cfg, &p);
        s = carp_sim::vehicle::step(&s, cmd, 0.1, &p);
        states.push(s);
    }
    // Straight ahead: yaw terms are 0, so the devkit's longitudinal acceleration is `accel`.
    let lon: Vec<f64> = states.iter().map(|s| s.accel).collect();
    let mag: Vec<f64> = lon.iter().map(|a| a.abs()).collect();
    let zeros = vec![0.0; states.len()];
    let heading: Vec<f64> = states.iter().map(|s| s.heading).collect();
    let sig = comfort_signals(&lon, &zeros, &mag, &heading, 0.1);
    (failing_signals(&sig), s.x)
}

#[test]
fn a_plan_from_standstill_is_comfortable_only_when_retimed() {
    let (raw, raw_x) = run(6.0, 0.0);
    assert!(raw.contains(&"lon_accel"), "raw plan: {raw:?}");
    let (rt, rt_x) = run(6.0, 2.0);
    assert!(rt.is_empty(), "re-timed plan: {rt:?}");
    // It still gets going: at 2 m/s² to 6 m/s and on at ~6 m/s, well over half the raw distance.
    assert!(rt_x > 0.6 * raw_x && rt_x > 50.0, "{rt_x} vs {raw_x}");
}
