//! Two-stage LQR trajectory tracker in the style of the devkit's `LQRTracker`.
//!
//! - Longitudinal: speed error `e = v − v_ref` with `e' = e + dt·ũ`, where the acceleration is
//!   `ũ` plus the reference's own acceleration (feed-forward).
//! - Lateral: states (lateral error, heading error, steering − feed-forward steering) on the
//!   kinematic bicycle model linearised along the reference's speed and curvature profile;
//!   input = steering rate (minus its feed-forward part).
//!
//! Both use a finite-horizon discrete Riccati recursion over `horizon` steps of `dt`; the first
//! gain is applied (receding horizon).

use crate::geometry::wrap_angle;
use crate::trajectory::{Trajectory, TrajectoryPoint};
use crate::vehicle::{Command, VehicleParams, VehicleState};

/// Tracker weights and horizon (defaults from the devkit's LQR tracker config).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqrConfig {
    /// Number of look-ahead steps.
    pub horizon: usize,
    /// Step length, s.
    pub dt: f64,
    /// Weight on the speed error.
    pub q_lon: f64,
    /// Weight on the acceleration deviation.
    pub r_lon: f64,
    /// Weights on lateral error, heading error, steering deviation.
    pub q_lat: [f64; 3],
    /// Weight on the steering-rate deviation.
    pub r_lat: f64,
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
        }
    }
}

/// A 3×3 matrix, row-major.
pub type M3 = [[f64; 3]; 3];

fn mat_mul(a: &M3, b: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

fn transpose(a: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = a[j][i];
        }
    }
    r
}

/// Finite-horizon Riccati recursion for `x' = A_k x + B u` (one input) with stage cost
/// `xᵀQx + r u²` and terminal cost `xᵀQx`; returns the first-step gain `K_0` (`u = −K_0 x`).
pub fn lqr_gain_3(a_seq: &[M3], b: [f64; 3], q: [f64; 3], r: f64) -> [f64; 3] {
    let qm: M3 = [[q[0], 0.0, 0.0], [0.0, q[1], 0.0], [0.0, 0.0, q[2]]];
    let mut p = qm;
    let mut k = [0.0; 3];
    for a in a_seq.iter().rev() {
        // pb = P B; s = r + Bᵀ P B; K = s⁻¹ Bᵀ P A.
        let pb: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| p[i][j] * b[j]).sum());
        let s = r + (0..3).map(|i| b[i] * pb[i]).sum::<f64>();
        let pa = mat_mul(&p, a);
        k = std::array::from_fn(|j| (0..3).map(|i| b[i] * pa[i][j]).sum::<f64>() / s);
        // P = Q + Aᵀ P A − Aᵀ P B K.
        let at = transpose(a);
        let atpa = mat_mul(&at, &pa);
        let atpb: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| at[i][j] * pb[j]).sum());
        let mut np = qm;
        for i in 0..3 {
            for j in 0..3 {
                np[i][j] += atpa[i][j] - atpb[i] * k[j];
            }
        }
        // Keep P symmetric against round-off.
        p = std::array::from_fn(|i| std::array::from_fn(|j| 0.5 * (np[i][j] + np[j][i])));
    }
    k
}

/// Scalar finite-horizon Riccati for `x' = x + b u`, cost `q x² + r u²`; first-step gain.
pub fn lqr_gain_1(horizon: usize, b: f64, q: f64, r: f64) -> f64 {
    let mut p = q;
    let mut k = 0.0;
    for _ in 0..horizon {
        k = b * p / (r + b * b * p);
        p = q + p - p * b * k;
    }
    k
}

/// Signed lateral offset and heading of the nearest point of the reference polyline, with the
/// offset measured perpendicular to the foot segment's line (so a point before the start is
/// not penalised for its along-track gap).
fn lateral_reference(refs: &[TrajectoryPoint], x: f64, y: f64) -> (f64, f64, usize) {
    let mut best = (
        f64::INFINITY,
        0.0,
        refs.first().map_or(0.0, |p| p.heading),
        0usize,
    );
    for (i, w) in refs.windows(2).enumerate() {
        let (dx, dy) = (w[1].x - w[0].x, w[1].y - w[0].y);
        let l2 = dx * dx + dy * dy;
        if l2 < 1e-8 {
            continue;
        }
        let l = l2.sqrt();
        let t_raw = ((x - w[0].x) * dx + (y - w[0].y) * dy) / l2;
        let t = t_raw.clamp(0.0, 1.0);
        let d = (x - w[0].x - t * dx).hypot(y - w[0].y - t * dy);
        if d < best.0 {
            let lat = (dx * (y - w[0].y) - dy * (x - w[0].x)) / l;
            best = (d, lat, dy.atan2(dx), i);
        }
    }
    if best.0.is_infinite() {
        // Stationary reference: the reference heading is the first sample's.
        let p = refs.first().copied().unwrap_or_default();
        let h = p.heading;
        let lat = -(x - p.x) * h.sin() + (y - p.y) * h.cos();
        return (lat, h, 0);
    }
    (best.1, best.2, best.3)
}

/// Computes the command that tracks `traj` from `s` for one step of `cfg.dt`.
pub fn track(s: &VehicleState, traj: &Trajectory, cfg: &LqrConfig, p: &VehicleParams) -> Command {
    let n = cfg.horizon.max(1);
    let dt = cfg.dt;
    let refs = traj.resample(s.t, dt, n + 1);
    if refs.len() < n + 1 {
        return Command {
            accel: -s.v / dt,
            steer: s.steer,
        };
    }
    // Longitudinal.
    let k_lon = lqr_gain_1(n, dt, cfg.q_lon, cfg.r_lon);
    let a_ff = (refs[1].v - refs[0].v) / dt;
    let accel = a_ff - k_lon * (s.v - refs[0].v);

    // Curvature profile along the reference.
    let mut kappa = vec![0.0; n];
    let mut last_k = 0.0;
    for k in 0..n {
        let ds = (refs[k + 1].x - refs[k].x).hypot(refs[k + 1].y - refs[k].y);
        if ds > 0.05 {
            last_k = wrap_angle(refs[k + 1].heading - refs[k].heading) / ds;
        }
        kappa[k] = last_k;
    }
    let (lat_err, ref_heading, _) = lateral_reference(&refs, s.x, s.y);
    let head_err = wrap_angle(s.heading - ref_heading);
    let l = p.wheel_base;
    let d_ff: Vec<f64> = kappa
        .iter()
        .map(|k| {
            (l * k)
                .atan()
                .clamp(-p.max_steering_angle, p.max_steering_angle)
        })
        .collect();
    let a_seq: Vec<M3> = (0..n)
        .map(|k| {
            let v = refs[k].v.max(0.0);
            let c = d_ff[k].cos();
            [
                [1.0, v * dt, 0.0],
                [0.0, 1.0, v * dt / (l * c * c)],
                [0.0, 0.0, 1.0],
            ]
        })
        .collect();
    let gain = lqr_gain_3(&a_seq, [0.0, 0.0, dt], cfg.q_lat, cfg.r_lat);
    let x0 = [lat_err, head_err, s.steer - d_ff[0]];
    let u_fb = -(gain[0] * x0[0] + gain[1] * x0[1] + gain[2] * x0[2]);
    let rate_ff = if n > 1 { (d_ff[1] - d_ff[0]) / dt } else { 0.0 };
    let steer = s.steer + (u_fb + rate_ff) * dt;
    Command { accel, steer }
}
