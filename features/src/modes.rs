//! Ground-truth mode assignment (paper §3, "Mode assignment").
//!
//! Rule, with the endpoint = the last valid training-grid future pose of the ego:
//! - lateral: the candidate route whose resampled polyline (valid points) is closest to the
//!   endpoint (lowest route index on ties); −1 when there is no route or no valid future;
//! - longitudinal: progress p = arc length, from the route start (the ego's projection), of the
//!   endpoint's projection onto the assigned route; without a route, the length of the
//!   ground-truth path (anchor position, then every valid training-grid pose up to the
//!   endpoint). The mode is `floor(p / lon_max_distance_m * N_lon)` clamped to `0..N_lon−1`
//!   (0 without a valid future);
//! - combined: `lat * N_lon + lon`, −1 when `lat` is −1.

use crate::config::FeatureConfig;
use crate::geom::{Pt, dist, polyline_dist, project_polyline};

/// The three mode ids of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Modes {
    /// Lateral mode (route index) or −1.
    pub lat: i32,
    /// Longitudinal interval 0..N_lon−1.
    pub lon: i32,
    /// `lat * N_lon + lon`, or −1.
    pub combined: i32,
}

/// Longitudinal interval of a progress value (metres), clamped to `0..N_lon−1`.
pub fn lon_interval(progress: f64, cfg: &FeatureConfig) -> i32 {
    let n = cfg.num_lon_modes as f64;
    let k = (progress / cfg.lon_max_distance_m * n).floor();
    k.clamp(0.0, n - 1.0) as i32
}

/// Assigns the modes. `start` is the ego position at the anchor time, `future` the
/// training-grid ground truth (`None` = missing), `routes` each route's valid points; all in one
/// frame.
pub fn assign_modes(
    start: Pt,
    future: &[Option<Pt>],
    routes: &[Vec<Pt>],
    cfg: &FeatureConfig,
) -> Modes {
    let Some(end_idx) = future.iter().rposition(|p| p.is_some()) else {
        return Modes {
            lat: -1,
            lon: 0,
            combined: -1,
        };
    };
    let end = future[end_idx].expect("position found above");
    let mut best: Option<(f64, usize)> = None;
    for (i, r) in routes.iter().enumerate() {
        let d = polyline_dist(end, r);
        if d.is_finite() && best.is_none_or(|b| d < b.0) {
            best = Some((d, i));
        }
    }
    let (lat, progress) = match best {
        Some((_, i)) => {
            let r = &routes[i];
            let s = project_polyline(end, r).map_or(0.0, |p| p.s);
            (i as i32, s)
        }
        None => {
            let mut len = 0.0;
            let mut prev = start;
            for p in future[..=end_idx].iter().flatten() {
                len += dist(prev, *p);
                prev = *p;
            }
            (-1, len)
        }
    };
    let lon = lon_interval(progress, cfg);
    let combined = if lat < 0 {
        -1
    } else {
        lat * cfg.num_lon_modes as i32 + lon
    };
    Modes { lat, lon, combined }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lon_intervals_by_hand() {
        let cfg = FeatureConfig::default();
        // 120 m / 12 intervals = 10 m each.
        assert_eq!(lon_interval(80.0, &cfg), 8);
        assert_eq!(lon_interval(79.99, &cfg), 7);
        assert_eq!(lon_interval(0.0, &cfg), 0);
        assert_eq!(lon_interval(-3.0, &cfg), 0);
        assert_eq!(lon_interval(500.0, &cfg), 11);
    }

    #[test]
    fn lateral_is_nearest_route_and_lon_is_progress_on_it() {
        let cfg = FeatureConfig::default();
        let r0: Vec<Pt> = (0..80).map(|i| [i as f64 * 1.5, 0.0]).collect();
        let r1: Vec<Pt> = (0..80).map(|i| [i as f64 * 1.5, 3.5]).collect();
        let fut = [Some([20.0, 3.0]), Some([45.0, 3.2]), None];
        let m = assign_modes([0.0, 0.0], &fut, &[r0, r1], &cfg);
        // Endpoint (45, 3.2) is 0.3 m from route 1, progress 45 m -> interval 4.
        assert_eq!(
            m,
            Modes {
                lat: 1,
                lon: 4,
                combined: 16
            }
        );
    }

    #[test]
    fn no_route_uses_path_length() {
        let cfg = FeatureConfig::default();
        // Path (0,0) -> (30,40) -> (30,65): 50 + 25 = 75 m -> interval 7 (the straight-line
        // distance to the endpoint, ~72.3 m, would give the same; 95 m would not).
        let fut = [Some([30.0, 40.0]), Some([30.0, 65.0])];
        let m = assign_modes([0.0, 0.0], &fut, &[], &cfg);
        assert_eq!(
            m,
            Modes {
                lat: -1,
                lon: 7,
                combined: -1
            }
        );
        let fut2 = [Some([30.0, 40.0]), Some([-15.0, 40.0])];
        // 50 + 45 = 95 m -> 9, while the direct distance (~42.7 m) would give 4.
        assert_eq!(assign_modes([0.0, 0.0], &fut2, &[], &cfg).lon, 9);
        let none = assign_modes([0.0, 0.0], &[None, None], &[], &cfg);
        assert_eq!(
            none,
            Modes {
                lat: -1,
                lon: 0,
                combined: -1
            }
        );
    }
}
