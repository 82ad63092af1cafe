//! `ego_is_comfortable`: Savitzky–Golay smoothed accelerations, jerks, yaw rate and yaw
//! acceleration must stay strictly inside the devkit bounds (nuplan-format §5.2).
//!
//! The Savitzky–Golay filter here fits a least-squares polynomial to each window of uniformly
//! spaced samples and evaluates it (or its derivative) at the sample itself. Windows are
//! clipped to the series length, the polynomial order to window − 1, and near the ends the
//! window is shifted inside the series (scipy's `mode='interp'`). For odd windows this is
//! exactly scipy's `savgol_filter`; for the even window 8 scipy evaluates at the half-sample
//! window centre, this evaluates at the sample (same smoothing, no half-step shift).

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

/// Savitzky–Golay estimate of the `deriv`-th derivative of `y` (uniform step `dx`) with a
/// `window`-point, `poly`-order fit.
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
    let half = (w - 1) / 2;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let start = i.saturating_sub(half).min(n - w);
        // Local abscissa in samples, centred on i.
        let xs: Vec<f64> = (start..start + w).map(|j| j as f64 - i as f64).collect();
        let coef = polyfit(&xs, &y[start..start + w], p);
        // d^k/dx^k of Σ c_m x^m at x = 0 is k!·c_k; convert from samples to units of dx.
        let fact: f64 = (1..=deriv).map(|k| k as f64).product();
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
            out.push(prev + crate::eval::geometry::wrap_angle(x - prev));
        }
    }
    out
}

/// Computes the signals from raw body-frame centre accelerations and headings at step `dt`.
pub fn comfort_signals(lon: &[f64], lat: &[f64], heading: &[f64], dt: f64) -> ComfortSignals {
    let lon_s = savgol(lon, 8, 2, 0, dt);
    let lat_s = savgol(lat, 8, 2, 0, dt);
    let mag_raw: Vec<f64> = lon.iter().zip(lat).map(|(a, b)| a.hypot(*b)).collect();
    let mag_s = savgol(&mag_raw, 8, 2, 0, dt);
    let h = unwrap(heading);
    ComfortSignals {
        jerk: round8(savgol(&mag_s, 15, 2, 1, dt)),
        lon_jerk: round8(savgol(&lon_s, 15, 2, 1, dt)),
        lon_accel: round8(lon_s),
        lat_accel: round8(lat_s),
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

/// Runs the metric on the ego run; returns (signals, score).
pub fn ego_is_comfortable(input: &MetricInput<'_>) -> (ComfortSignals, f64) {
    let acc: Vec<[f64; 2]> = input
        .ego
        .iter()
        .map(|s| s.center_accel(&input.params))
        .collect();
    let lon: Vec<f64> = acc.iter().map(|a| a[0]).collect();
    let lat: Vec<f64> = acc.iter().map(|a| a[1]).collect();
    let heading: Vec<f64> = input.ego.iter().map(|s| s.heading).collect();
    let dt = super::mean_dt(input.ego).max(1e-6);
    let sig = comfort_signals(&lon, &lat, &heading, dt);
    let score = if signals_comfortable(&sig) { 1.0 } else { 0.0 };
    (sig, score)
}
