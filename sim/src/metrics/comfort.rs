//! `ego_is_comfortable` as the devkit computes it (`ego_is_comfortable.py` and
//! `metrics/utils/state_extractors.py`, devkit commit e9241677): six Savitzky–Golay signals
//! must stay strictly inside the devkit bounds (nuplan-format §5.2).
//!
//! Devkit quirks reproduced here (see [`ego_is_comfortable`]):
//! - accelerations are `DynamicCarState.center_acceleration_2d`: the rear-axle acceleration
//!   plus `d·(ω² + α)` on the longitudinal axis only (not the rigid-body `a − ω²d`, `vω + αd`);
//!   in simulation the rear-axle lateral acceleration is 0, so the lateral signal is 0;
//! - the jerk magnitude differentiates the smoothed *rear-axle* acceleration magnitude;
//! - accelerations use an even window (8) that scipy evaluates at the half-sample window
//!   centre in the interior; the yaw rate and yaw acceleration use the default window 5
//!   (the extractor's `window_length=15` argument is never passed on).
//!
//! [`savgol`] is scipy's `savgol_filter` with `mode='interp'`: interior samples use the
//! window's least-squares polynomial at its centre, the first and last `window // 2` samples
//! the polynomial of the first/last window at the sample.

use super::MetricInput;

/// Longitudinal acceleration bounds (exclusive), m/s².
pub const LON_ACCEL: (f64, f64) = (-4.05, 2.40);
/// |lateral acceleration| bound, m/s².
pub const MAX_LAT_ACCEL: f64 = 4.89;
/// |jerk magnitude| bound, m/s³.
pub const MAX_JERK: f64 = 8.37;
/// |longitudinal jerk| bound, m/s³.
pub const MAX_LON_JERK: f64 = 4.13;
/// |yaw rate| bound, rad/s.
pub const MAX_YAW_RATE: f64 = 0.95;
/// |yaw acceleration| bound, rad/s².
pub const MAX_YAW_ACCEL: f64 = 1.93;

/// scipy `savgol_filter(y, window.min(len), poly, deriv, delta=dx, mode='interp')`.
pub fn savgol(y: &[f64], window: usize, poly: usize, deriv: usize, dx: f64) -> Vec<f64> {
    let n = y.len();
    if n == 0 {
        return Vec::new();
    }
    let w = window.min(n).max(1);
    let p = poly.min(w - 1);
    if deriv > p {
        return vec![0.0; n];
    }
    let half = w / 2;
    let fact: f64 = (1..=deriv).map(|k| k as f64).product();
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        // (window start, evaluation abscissa relative to the window start)
        let (start, pos) = if i < half {
            (0, i as f64)
        } else if i + half >= n {
            (n - w, (i - (n - w)) as f64)
        } else if w % 2 == 1 {
            (i - half, half as f64)
        } else {
            // Even window: scipy's coefficients sit at the half-sample centre.
            (i + 1 - half, half as f64 - 0.5)
        };
        let xs: Vec<f64> = (0..w).map(|j| j as f64 - pos).collect();
        let coef = polyfit(&xs, &y[start..start + w], p);
        out.push(coef[deriv] * fact / dx.powi(deriv as i32));
    }
    out
}

/// Least-squares polynomial coefficients (ascending powers) by normal equations.
fn polyfit(xs: &[f64], ys: &[f64], p: usize) -> Vec<f64> {
    let m = p + 1;
    let mut a = vec![vec![0.0; m + 1]; m];
    for (x, y) in xs.iter().zip(ys) {
        let pw: Vec<f64> = (0..2 * m).map(|k| x.powi(k as i32)).collect();
        for r in 0..m {
            for c in 0..m {
                a[r][c] += pw[r + c];
            }
            a[r][m] += pw[r] * y;
        }
    }
    // Gaussian elimination with partial pivoting.
    for col in 0..m {
        let piv = (col..m)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap_or(col);
        a.swap(col, piv);
        let d = a[col][col];
        if d.abs() < 1e-300 {
            continue;
        }
        let pivot_row = a[col].clone();
        for (r, row) in a.iter_mut().enumerate() {
            if r != col {
                let f = row[col] / d;
                for (x, pv) in row.iter_mut().zip(&pivot_row).skip(col) {
                    *x -= f * pv;
                }
            }
        }
    }
    (0..m)
        .map(|r| {
            if a[r][r].abs() < 1e-300 {
                0.0
            } else {
                a[r][m] / a[r][r]
            }
        })
        .collect()
}

fn round8(v: Vec<f64>) -> Vec<f64> {
    v.into_iter().map(|x| (x * 1e8).round() / 1e8).collect()
}

/// The six comfort signals of a run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ComfortSignals {
    /// Smoothed longitudinal acceleration.
    pub lon_accel: Vec<f64>,
    /// Smoothed lateral acceleration.
    pub lat_accel: Vec<f64>,
    /// Derivative of the smoothed acceleration magnitude.
    pub jerk: Vec<f64>,
    /// Derivative of the smoothed longitudinal acceleration.
    pub lon_jerk: Vec<f64>,
    /// First derivative of the unwrapped heading.
    pub yaw_rate: Vec<f64>,
    /// Second derivative of the unwrapped heading.
    pub yaw_accel: Vec<f64>,
}

/// Unwraps a heading series (removes 2π jumps).
pub fn unwrap(h: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(h.len());
    for (i, &x) in h.iter().enumerate() {
        if i == 0 {
            out.push(x);
        } else {
            let prev: f64 = out[i - 1];
            out.push(prev + crate::geometry::wrap_angle(x - prev));
        }
    }
    out
}

/// Computes the signals from the devkit's raw accelerations (centre longitudinal, centre
/// lateral, rear-axle magnitude) and headings at mean step `dt`.
pub fn comfort_signals(
    lon: &[f64],
    lat: &[f64],
    mag: &[f64],
    heading: &[f64],
    dt: f64,
) -> ComfortSignals {
    let lon_s = round8(savgol(lon, 8, 2, 0, dt));
    let lat_s = round8(savgol(lat, 8, 2, 0, dt));
    let mag_s = round8(savgol(mag, 8, 2, 0, dt));
    let h = unwrap(heading);
    ComfortSignals {
        jerk: round8(savgol(&mag_s, 15, 2, 1, dt)),
        lon_jerk: round8(savgol(&lon_s, 15, 2, 1, dt)),
        lon_accel: lon_s,
        lat_accel: lat_s,
        yaw_rate: round8(savgol(&h, 5, 2, 1, dt)),
        yaw_accel: round8(savgol(&h, 5, 3, 2, dt)),
    }
}

/// 1 iff every signal stays strictly inside its bound.
pub fn signals_comfortable(s: &ComfortSignals) -> bool {
    s.lon_accel
        .iter()
        .all(|a| *a > LON_ACCEL.0 && *a < LON_ACCEL.1)
        && s.lat_accel.iter().all(|a| a.abs() < MAX_LAT_ACCEL)
        && s.jerk.iter().all(|a| a.abs() < MAX_JERK)
        && s.lon_jerk.iter().all(|a| a.abs() < MAX_LON_JERK)
        && s.yaw_rate.iter().all(|a| a.abs() < MAX_YAW_RATE)
        && s.yaw_accel.iter().all(|a| a.abs() < MAX_YAW_ACCEL)
}

/// Names of the signals that leave their bound somewhere (empty iff [`signals_comfortable`]),
/// in the devkit's order: which comfort check a planner fails, for diagnostics.
pub fn failing_signals(s: &ComfortSignals) -> Vec<&'static str> {
    let checks: [(&'static str, bool); 6] = [
        (
            "lon_accel",
            s.lon_accel
                .iter()
                .all(|a| *a > LON_ACCEL.0 && *a < LON_ACCEL.1),
        ),
        (
            "lat_accel",
            s.lat_accel.iter().all(|a| a.abs() < MAX_LAT_ACCEL),
        ),
        ("jerk", s.jerk.iter().all(|a| a.abs() < MAX_JERK)),
        (
            "lon_jerk",
            s.lon_jerk.iter().all(|a| a.abs() < MAX_LON_JERK),
        ),
        (
            "yaw_rate",
            s.yaw_rate.iter().all(|a| a.abs() < MAX_YAW_RATE),
        ),
        (
            "yaw_accel",
            s.yaw_accel.iter().all(|a| a.abs() < MAX_YAW_ACCEL),
        ),
    ];
    checks
        .into_iter()
        .filter(|(_, ok)| !ok)
        .map(|(n, _)| n)
        .collect()
}

/// Runs the metric on the ego run; returns (signals, score). Devkit quirk: the longitudinal
/// acceleration is `a + d·(ω² + α)` (its `center_acceleration_2d`), the lateral one the
/// rear-axle lateral acceleration (0 for carp's bicycle states) and the jerk magnitude comes
/// from the rear-axle acceleration `|a|`.
pub fn ego_is_comfortable(input: &MetricInput<'_>) -> (ComfortSignals, f64) {
    let d = input.params.rear_axle_to_center;
    let lon: Vec<f64> = input
        .ego
        .iter()
        .map(|s| s.accel + d * (s.yaw_rate * s.yaw_rate + s.yaw_accel))
        .collect();
    let lat: Vec<f64> = vec![0.0; input.ego.len()];
    let mag: Vec<f64> = input.ego.iter().map(|s| s.accel.abs()).collect();
    let heading: Vec<f64> = input.ego.iter().map(|s| s.heading).collect();
    let dt = super::mean_dt(input.ego).max(1e-6);
    let sig = comfort_signals(&lon, &lat, &mag, &heading, dt);
    let score = if signals_comfortable(&sig) { 1.0 } else { 0.0 };
    (sig, score)
}
