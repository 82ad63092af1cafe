//! The devkit's `LQRTracker` (nuplan `simulation/controller/tracker/lqr.py` with the
//! `lqr_tracker.yaml` parameters), reimplemented: two decoupled one-step LQR problems over a
//! look-ahead of `horizon · dt` (1 s).
//!
//! - The reference is resampled every `dt` from the trajectory's start to its end; a velocity
//!   profile is fitted to those poses by least squares with a jerk penalty, then a curvature
//!   profile with a curvature-rate penalty (`tracker_utils.py`). The trajectory's own speeds
//!   are never read.
//! - Longitudinal: the acceleration that best reaches the fitted speed at `now + 1 s` in one
//!   step of length 1 s (`x' = x + 1 s · a`); no acceleration feed-forward.
//! - Lateral: (lateral error, heading error, steering angle) propagated over the 10 steps
//!   linearised along the speed profile the chosen acceleration gives, with the fitted
//!   curvature only in the affine term; one steering rate held over all 10 steps minimises
//!   the cost of the state reached. No steering feed-forward.
//! - Below `stopping_velocity` (reference and ego) a P controller on the speed with zero
//!   steering rate replaces both.
//!
//! Devkit quirks reproduced: the errors are taken against the trajectory's state at the
//! current time (not the nearest point); the heading and steering errors of the propagated
//! state are wrapped to [−π, π); the steering-angle state includes the actual steering, so a
//! zero weight on it (the yaml's) leaves it free.

use crate::trajectory::Trajectory;
use crate::vehicle::{Command, VehicleParams, VehicleState, principal_value};

/// Tracker parameters (defaults: the devkit's `lqr_tracker.yaml`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqrConfig {
    /// Number of look-ahead steps (`tracking_horizon`).
    pub horizon: usize,
    /// Discretisation step, s (`discretization_time`).
    pub dt: f64,
    /// Weight on the speed error (`q_longitudinal`).
    pub q_lon: f64,
    /// Weight on the acceleration (`r_longitudinal`).
    pub r_lon: f64,
    /// Weights on lateral error, heading error, steering angle (`q_lateral`).
    pub q_lat: [f64; 3],
    /// Weight on the steering rate (`r_lateral`).
    pub r_lat: f64,
    /// Jerk penalty of the velocity fit.
    pub jerk_penalty: f64,
    /// Curvature-rate penalty of the curvature fit.
    pub curvature_rate_penalty: f64,
    /// Gain of the stopping P controller.
    pub stopping_gain: f64,
    /// Speed below which (reference and ego) the stopping controller is used, m/s.
    pub stopping_velocity: f64,
}

impl Default for LqrConfig {
    fn default() -> Self {
        LqrConfig {
            horizon: 10,
            dt: 0.1,
            q_lon: 10.0,
            r_lon: 1.0,
            q_lat: [1.0, 10.0, 0.0],
            r_lat: 1.0,
            jerk_penalty: 1e-4,
            curvature_rate_penalty: 1e-2,
            stopping_gain: 0.5,
            stopping_velocity: 0.2,
        }
    }
}

/// The devkit's `INITIAL_CURVATURE_PENALTY`: keeps the curvature fit solvable at zero speed.
const INITIAL_CURVATURE_PENALTY: f64 = 1e-10;

/// Solves the dense system `a x = b` by Gaussian elimination with partial pivoting (the
/// devkit uses `pinv`; the normal matrices here are symmetric positive definite, where both
/// give the same solution up to round-off).
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for c in 0..n {
        let piv = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap_or(c);
        a.swap(c, piv);
        b.swap(c, piv);
        let d = a[c][c];
        if d == 0.0 {
            continue;
        }
        let (top, rest) = a.split_at_mut(c + 1);
        let pivot_row = &top[c];
        for (i, row) in rest.iter_mut().enumerate() {
            let f = row[c] / d;
            if f == 0.0 {
                continue;
            }
            for (x, p) in row[c..].iter_mut().zip(&pivot_row[c..]) {
                *x -= f * p;
            }
            b[c + 1 + i] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for c in (0..n).rev() {
        let s: f64 = (c + 1..n).map(|k| a[c][k] * x[k]).sum();
        x[c] = if a[c][c] == 0.0 {
            0.0
        } else {
            (b[c] - s) / a[c][c]
        };
    }
    x
}

/// Normal matrix and right-hand side of the devkit's two profile fits, which share one
/// design: row `k` of the model is `w_k · (dt, dt², …, dt² [k times], 0, …)` (one initial value
/// and `M−1` rates), observed as `obs_k`. Returns `(AᵀA, Aᵀy)` with `Σ w_k²` and `Σ w_k obs_k`
/// accumulated from the end (so each entry costs O(1)).
fn normal_equations(weight_sq: &[f64], weighted_obs: &[f64], dt: f64) -> (Vec<Vec<f64>>, Vec<f64>) {
    let m = weight_sq.len();
    // suffix[k] = Σ_{j ≥ k} weight_sq[j]; osuffix likewise for the observations.
    let mut suffix = vec![0.0; m + 1];
    let mut osuffix = vec![0.0; m + 1];
    for k in (0..m).rev() {
        suffix[k] = suffix[k + 1] + weight_sq[k];
        osuffix[k] = osuffix[k + 1] + weighted_obs[k];
    }
    let mut n = vec![vec![0.0; m]; m];
    let mut rhs = vec![0.0; m];
    n[0][0] = dt * dt * suffix[0];
    rhs[0] = dt * osuffix[0];
    for j in 1..m {
        n[0][j] = dt * dt * dt * suffix[j];
        n[j][0] = n[0][j];
        rhs[j] = dt * dt * osuffix[j];
        for i in 1..m {
            n[i][j] = dt.powi(4) * suffix[i.max(j)];
        }
    }
    (n, rhs)
}

/// `initial + [0, cumsum(rates · dt)]`, the devkit's
/// `_generate_profile_from_initial_condition_and_derivatives`.
fn integrate_profile(initial: f64, rates: &[f64], dt: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(rates.len() + 1);
    out.push(initial);
    let mut acc = 0.0;
    for r in rates {
        acc += r * dt;
        out.push(initial + acc);
    }
    out
}

/// Fitted velocity and curvature profiles (one value per displacement) of poses `(x, y,
/// heading)` sampled every `dt`: the devkit's
/// `get_velocity_curvature_profiles_with_derivatives_from_poses`. `None` below 3 poses.
pub fn velocity_curvature_profiles(
    poses: &[[f64; 3]],
    dt: f64,
    jerk_penalty: f64,
    curvature_rate_penalty: f64,
) -> Option<(Vec<f64>, Vec<f64>)> {
    let m = poses.len().checked_sub(1)?;
    if m < 2 {
        return None;
    }
    // Velocity: displacement k ≈ (cos h_k, sin h_k) · dt · (v0 + dt · Σ_{j<k} a_j).
    let mut wsq = Vec::with_capacity(m);
    let mut wobs = Vec::with_capacity(m);
    for k in 0..m {
        let (s, c) = poses[k][2].sin_cos();
        let (dx, dy) = (poses[k + 1][0] - poses[k][0], poses[k + 1][1] - poses[k][1]);
        wsq.push(c * c + s * s);
        wobs.push(c * dx + s * dy);
    }
    let (mut n, rhs) = normal_equations(&wsq, &wobs, dt);
    // Jerk penalty on consecutive acceleration differences (the devkit's banded matrix).
    for i in 0..m.saturating_sub(2) {
        let (a, b) = (i + 1, i + 2);
        n[a][a] += jerk_penalty;
        n[b][b] += jerk_penalty;
        n[a][b] -= jerk_penalty;
        n[b][a] -= jerk_penalty;
    }
    let x = solve(n, rhs);
    let velocity = integrate_profile(x[0], &x[1..], dt);

    // Curvature: heading change k ≈ v_k · dt · (κ0 + dt · Σ_{j<k} κ'_j).
    let mut wsq = Vec::with_capacity(m);
    let mut wobs = Vec::with_capacity(m);
    for k in 0..m {
        let dh = principal_value(poses[k + 1][2] - poses[k][2]);
        wsq.push(velocity[k] * velocity[k]);
        wobs.push(velocity[k] * dh);
    }
    let (mut n, rhs) = normal_equations(&wsq, &wobs, dt);
    n[0][0] += INITIAL_CURVATURE_PENALTY;
    for (i, row) in n.iter_mut().enumerate().skip(1) {
        row[i] += curvature_rate_penalty;
    }
    let x = solve(n, rhs);
    let curvature = integrate_profile(x[0], &x[1..], dt);
    Some((velocity, curvature))
}

/// `np.interp`: piecewise-linear through `(xs, ys)`, clamped to the end values outside.
fn interp(x: f64, xs: &[f64], ys: &[f64]) -> f64 {
    let (Some(&x0), Some(&xn)) = (xs.first(), xs.last()) else {
        return 0.0;
    };
    if x <= x0 {
        return ys[0];
    }
    if x >= xn {
        return ys[ys.len() - 1];
    }
    let i = xs.partition_point(|&v| v <= x);
    let w = (x - xs[i - 1]) / (xs[i] - xs[i - 1]);
    ys[i - 1] + w * (ys[i] - ys[i - 1])
}

/// Sample times of the devkit's `get_interpolated_reference_trajectory_poses`: every `dt`
/// from the start (integer microseconds, as the devkit's `TimePoint`s), the end included only
/// when it falls on the grid.
fn reference_times(start: f64, end: f64, dt: f64) -> Vec<f64> {
    let (s_us, e_us) = ((start * 1e6).round() as i64, (end * 1e6).round() as i64);
    let d_us = ((dt * 1e6) as i64).max(1);
    let mut out: Vec<i64> = (0..)
        .map(|k| s_us + k * d_us)
        .take_while(|&t| t < e_us)
        .collect();
    if let Some(&last) = out.last()
        && last + d_us <= e_us
    {
        out.push(last + d_us);
    }
    out.into_iter().map(|t| t as f64 * 1e-6).collect()
}

/// One-step LQR input for a scalar input: `−(BᵀQB + R)⁻¹ BᵀQ e`.
fn one_step_lqr(b: &[f64], q: &[f64], r: f64, e: &[f64]) -> f64 {
    let btqb: f64 = b.iter().zip(q).map(|(b, q)| b * q * b).sum();
    let btqe: f64 = b.iter().zip(q).zip(e).map(|((b, q), e)| b * q * e).sum();
    -btqe / (btqb + r)
}

/// Computes the devkit tracker's command (acceleration, steering rate) at `s.t` for `traj`.
pub fn track(s: &VehicleState, traj: &Trajectory, cfg: &LqrConfig, p: &VehicleParams) -> Command {
    let stop = |v_ref: f64| Command {
        accel: -cfg.stopping_gain * (s.v - v_ref),
        steer_rate: 0.0,
    };
    let (Some(start), Some(end)) = (traj.start_time(), traj.end_time()) else {
        return stop(0.0);
    };
    let n = cfg.horizon.max(1);
    let dt = cfg.dt;
    let times = reference_times(start, end, dt);
    let poses: Vec<[f64; 3]> = times
        .iter()
        .filter_map(|&t| traj.state_at(t))
        .map(|q| [q.x, q.y, q.heading])
        .collect();
    let Some((velocity, curvature)) =
        velocity_curvature_profiles(&poses, dt, cfg.jerk_penalty, cfg.curvature_rate_penalty)
    else {
        return stop(0.0);
    };
    let xp = &times[..times.len() - 1];
    let v_ref = interp(s.t + n as f64 * dt, xp, &velocity);
    if v_ref <= cfg.stopping_velocity && s.v <= cfg.stopping_velocity {
        return stop(v_ref);
    }
    // Longitudinal: x' = x + (n·dt)·a toward v_ref.
    let b_lon = n as f64 * dt;
    let accel = one_step_lqr(&[b_lon], &[cfg.q_lon], cfg.r_lon, &[s.v - v_ref]);

    // Initial lateral state against the trajectory's state at the current time.
    let r0 = traj.state_at(s.t).unwrap_or_default();
    let (sh, ch) = r0.heading.sin_cos();
    let lat = -(s.x - r0.x) * sh + (s.y - r0.y) * ch;
    let x0 = [lat, principal_value(s.heading - r0.heading), s.steer];

    // Propagate x' = S_k x + B u + g_k over the horizon (S, B, g accumulated as the devkit).
    let l = p.wheel_base;
    let mut a = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut b = [0.0; 3];
    let mut g = [0.0; 3];
    for k in 0..n {
        let v = s.v + k as f64 * accel * dt;
        let kappa = interp(s.t + k as f64 * dt, xp, &curvature);
        let (s01, s12) = (v * dt, v * dt / l);
        // S = [[1, s01, 0], [0, 1, s12], [0, 0, 1]].
        let mul = |m: [f64; 3]| [m[0] + s01 * m[1], m[1] + s12 * m[2], m[2]];
        // S·A, one column at a time.
        let cols = [0, 1, 2].map(|c| mul([a[0][c], a[1][c], a[2][c]]));
        a = std::array::from_fn(|r| std::array::from_fn(|c| cols[c][r]));
        b = mul(b);
        b[2] += dt;
        g = mul(g);
        g[1] -= v * kappa * dt;
    }
    let mut e: [f64; 3] =
        std::array::from_fn(|r| (0..3).map(|c| a[r][c] * x0[c]).sum::<f64>() + g[r]);
    e[1] = principal_value(e[1]);
    e[2] = principal_value(e[2]);
    let steer_rate = one_step_lqr(&b, &cfg.q_lat, cfg.r_lat, &e);
    Command { accel, steer_rate }
}
