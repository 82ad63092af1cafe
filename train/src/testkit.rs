//! Deterministic synthetic batches with a learnable structure, for tests, benchmarks and smoke runs:
//! a straight three-lane road along +x in the anchor frame, the ego driving at a constant speed and
//! drifting towards the lane of its route, agents driving straight at constant speeds.

use carp_cache::batch::{D_A, D_M, EGO_CATEGORY};
use carp_cache::{Batch, Dims};
use carp_features::FeatureConfig;

use crate::rng::Rng;

/// Lane width of the synthetic road, metres.
pub const LANE_WIDTH: f32 = 3.5;
/// Half width of the drivable strip |y| <= this (three lanes centred at -3.5, 0, 3.5).
pub const ROAD_HALF_WIDTH: f32 = 5.25;

/// Drivable oracle of the synthetic road (anchor frame): `|y| <= ROAD_HALF_WIDTH`.
pub fn drivable(_batch: &Batch, _b: usize, _x: f32, y: f32) -> bool {
    y.abs() <= ROAD_HALF_WIDTH
}

/// A tiny feature config for fast CPU tests (shapes only; values follow SPEC conventions).
pub fn tiny_features() -> FeatureConfig {
    FeatureConfig {
        history_frames: 4,
        history_step_s: 0.5,
        future_steps: 4,
        future_step_s: 1.0,
        future_eval_steps: 40,
        num_agents: 4,
        num_static: 2,
        num_map_lanes: 4,
        num_map_polygons: 2,
        points_per_element: 5,
        num_routes: 2,
        route_points: 16,
        route_spacing_m: 3.0,
        num_lon_modes: 3,
        lon_max_distance_m: 48.0,
        knn_agents: 2,
        knn_map: 3,
        knn_route_points: 4,
        ..FeatureConfig::default()
    }
}

fn lane_y(i: usize) -> f32 {
    [0.0, LANE_WIDTH, -LANE_WIDTH][i % 3] + (i / 3) as f32 * 100.0
}

fn push_point(v: &mut Vec<f32>, x: f32, y: f32, h: f32, cat: f32, on_route: f32) {
    v.extend_from_slice(&[x, y, h.cos(), h.sin(), 15.0, cat, 3.0, on_route, 1.0]);
}

/// Builds a batch of `size` samples from `seed` at the shapes of `cfg`.
pub fn synthetic_batch(cfg: &FeatureConfig, size: usize, seed: u64) -> Batch {
    let d = Dims::from_config(cfg);
    let mut rng = Rng::new(seed);
    let mut b = Batch {
        size,
        ..Batch::default()
    };
    let hs = cfg.history_step_s as f32;
    let fs = cfg.future_step_s as f32;
    let horizon = d.t as f32 * fs;
    for s in 0..size {
        b.tokens.push(format!(
            "{:016x}",
            seed.wrapping_mul(1000).wrapping_add(s as u64)
        ));
        b.locations.push("synthetic".into());
        b.anchor.extend_from_slice(&[0.0, 0.0, 0.0]);
        let v = rng.range(2.0, 10.0);
        let n_routes = 1 + rng.below(d.l);
        let lat = rng.below(n_routes);
        let target_y = lane_y(lat);
        // Ego history: constant speed along x, in the own lane (y = 0).
        for k in 0..d.h1 {
            let tk = (k as f32 - (d.h1 - 1) as f32) * hs;
            b.ego_history.extend_from_slice(&[
                v * tk,
                0.0,
                1.0,
                0.0,
                v,
                0.0,
                4.0,
                2.0,
                tk,
                EGO_CATEGORY,
            ]);
            b.ego_history_mask.push(true);
        }
        let ego_at = |t: f32| -> (f32, f32, f32) {
            let frac = (t / horizon).min(1.0);
            (v * t, target_y * frac, (target_y / horizon).atan2(v))
        };
        for k in 0..d.t {
            let (x, y, h) = ego_at((k + 1) as f32 * fs);
            b.ego_future
                .extend_from_slice(&[x, y, if k == 0 { h * 0.5 } else { h }]);
            b.ego_future_mask.push(true);
        }
        for k in 0..d.t10 {
            let (x, y, h) = ego_at((k + 1) as f32 * horizon / d.t10 as f32);
            b.ego_future_eval.extend_from_slice(&[x, y, h]);
            b.ego_future_eval_mask.push(true);
        }
        // Agents: straight along x in a lane, constant speed; the last slot is padding.
        let n_valid = d.n.saturating_sub(1).max(1).min(d.n);
        let mut agent_xy_future = vec![(0.0f32, 0.0f32, false); d.n * d.t];
        for i in 0..d.n {
            let valid = i < n_valid;
            let y = lane_y(1 + i % 2) + rng.range(-0.3, 0.3);
            let x0 = rng.range(-20.0, 40.0);
            let u = rng.range(0.0, 12.0);
            for k in 0..d.h1 {
                let tk = (k as f32 - (d.h1 - 1) as f32) * hs;
                if valid {
                    b.agents.extend_from_slice(&[
                        x0 + u * tk,
                        y,
                        1.0,
                        0.0,
                        u,
                        0.0,
                        4.0,
                        2.0,
                        tk,
                        0.0,
                    ]);
                } else {
                    b.agents.extend_from_slice(&[0.0; D_A]);
                }
                b.agents_mask.push(valid);
            }
            for k in 0..d.t {
                let x = x0 + u * (k + 1) as f32 * fs;
                b.agents_future.extend_from_slice(&[
                    if valid { x } else { 0.0 },
                    if valid { y } else { 0.0 },
                    0.0,
                ]);
                b.agents_future_mask.push(valid);
                agent_xy_future[i * d.t + k] = (x, y, valid);
            }
        }
        for i in 0..d.s {
            let x = rng.range(0.0, 40.0);
            b.static_objects.extend_from_slice(&[
                x,
                if i % 2 == 0 { 8.0 } else { -8.0 },
                1.0,
                0.0,
                0.0,
                0.0,
                1.0,
                1.0,
                0.0,
                4.0,
            ]);
            b.static_mask.push(true);
        }
        // Map: lanes along x (centre, left, right boundaries), then crosswalk-like polygons.
        let mut elem_pts: Vec<Vec<(f32, f32)>> = Vec::new();
        for m in 0..d.m {
            let y = lane_y(m);
            let mut pts = Vec::new();
            for (off, cat) in [
                (0.0, 0.0),
                (LANE_WIDTH / 2.0, 0.0),
                (-LANE_WIDTH / 2.0, 0.0),
            ] {
                for p in 0..d.np {
                    let x = -20.0 + 100.0 * p as f32 / (d.np - 1).max(1) as f32;
                    push_point(
                        &mut b.map_lanes,
                        x,
                        y + off,
                        0.0,
                        cat,
                        if m < n_routes { 1.0 } else { 0.0 },
                    );
                    if off == 0.0 {
                        pts.push((x, y));
                    }
                }
            }
            b.map_lanes_mask.push(true);
            elem_pts.push(pts);
        }
        for p in 0..d.p {
            let cx = 15.0 + 30.0 * p as f32;
            let mut pts = Vec::new();
            for q in 0..d.np {
                let a = std::f32::consts::TAU * q as f32 / d.np as f32;
                let (x, y) = (cx + 2.0 * a.cos(), ROAD_HALF_WIDTH * a.sin());
                push_point(
                    &mut b.map_polygons,
                    x,
                    y,
                    a + std::f32::consts::FRAC_PI_2,
                    1.0,
                    0.0,
                );
                pts.push((x, y));
            }
            b.map_polygons_mask.push(true);
            elem_pts.push(pts);
        }
        // Routes: the centre lines of the first `n_routes` lanes ahead of the ego.
        for l in 0..d.l {
            let valid = l < n_routes;
            for r in 0..d.r {
                if valid {
                    push_point(
                        &mut b.routes,
                        r as f32 * cfg.route_spacing_m as f32,
                        lane_y(l),
                        0.0,
                        0.0,
                        1.0,
                    );
                } else {
                    b.routes.extend_from_slice(&[0.0; D_M]);
                }
                b.routes_point_mask.push(valid);
            }
            b.routes_mask.push(valid);
        }
        // Modes (features crate convention): lateral = route nearest the endpoint, longitudinal
        // = interval of the endpoint progress over [0, lon_max], combined = lat * N_lon + lon.
        let end_x = v * horizon;
        let lon = ((end_x / cfg.lon_max_distance_m as f32 * d.lon as f32) as usize).min(d.lon - 1);
        b.mode_lat.push(lat as i64);
        b.mode_lon.push(lon as i64);
        b.mode.push((lat * d.lon + lon) as i64);
        // KNN along the expert future.
        for k in 0..d.t {
            let (ex, ey, _) = ego_at((k + 1) as f32 * fs);
            let mut ag: Vec<(f32, usize)> = (0..d.n)
                .filter(|&i| agent_xy_future[i * d.t + k].2)
                .map(|i| {
                    let (x, y, _) = agent_xy_future[i * d.t + k];
                    ((x - ex).hypot(y - ey), i)
                })
                .collect();
            ag.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for j in 0..d.ka {
                b.knn_agents.push(ag.get(j).map_or(0, |a| a.1 as i64));
                b.knn_agents_mask.push(j < ag.len());
            }
            let mut mp: Vec<(f32, usize)> = elem_pts
                .iter()
                .enumerate()
                .map(|(i, pts)| {
                    (
                        pts.iter()
                            .map(|(x, y)| (x - ex).hypot(y - ey))
                            .fold(f32::MAX, f32::min),
                        i,
                    )
                })
                .collect();
            mp.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for j in 0..d.km {
                b.knn_map.push(mp.get(j).map_or(0, |a| a.1 as i64));
                b.knn_map_mask.push(j < mp.len());
            }
        }
    }
    b
}

/// The tiny batch (one sample) with map element 0 turned into a connector along y = 0 from
/// x = 10 to 30 (5 centre points 5 m apart) whose traffic light is `light` (2 = red), and no
/// agents; returns the batch and its (agents, history frames, future steps).
pub fn batch_with_connector(light: f32) -> (Batch, (usize, usize, usize)) {
    let cfg = tiny_features();
    let mut batch = synthetic_batch(&cfg, 1, 4);
    batch.agents_mask.iter_mut().for_each(|m| *m = false);
    let np = cfg.points_per_element;
    for p in 0..3 * np {
        let o = p * D_M;
        if p < np {
            batch.map_lanes[o] = 10.0 + 5.0 * p as f32;
            batch.map_lanes[o + 1] = 0.0;
        }
        batch.map_lanes[o + 5] = 1.0;
        batch.map_lanes[o + 6] = light;
    }
    (
        batch,
        (cfg.num_agents, cfg.history_frames, cfg.future_steps),
    )
}

/// Serialises tests that touch burn's process-global device RNG (model construction, dropout),
/// so a determinism test is not disturbed by tests running beside it.
#[cfg(test)]
pub(crate) fn rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_modes_and_determinism() {
        let cfg = tiny_features();
        let d = Dims::from_config(&cfg);
        let b = synthetic_batch(&cfg, 3, 11);
        assert_eq!(b.ego_history.len(), 3 * d.h1 * D_A);
        assert_eq!(b.agents.len(), 3 * d.n * d.h1 * D_A);
        assert_eq!(b.map_lanes.len(), 3 * d.m * 3 * d.np * D_M);
        assert_eq!(b.map_polygons.len(), 3 * d.p * d.np * D_M);
        assert_eq!(b.routes.len(), 3 * d.l * d.r * D_M);
        assert_eq!(b.knn_map.len(), 3 * d.t * d.km);
        assert_eq!(b, synthetic_batch(&cfg, 3, 11));
        assert_ne!(b, synthetic_batch(&cfg, 3, 12));
        for s in 0..3 {
            // Endpoint progress v * 4 s lies in the interval named by mode_lon (16 m each).
            let end_x = b.ego_future[(s * d.t + d.t - 1) * 3];
            assert_eq!(b.mode_lon[s], (end_x / 16.0) as i64);
            assert_eq!(b.mode[s], b.mode_lat[s] * 3 + b.mode_lon[s]);
            let end_y = b.ego_future[(s * d.t + d.t - 1) * 3 + 1];
            assert_eq!(end_y, lane_y(b.mode_lat[s] as usize));
        }
    }
}
