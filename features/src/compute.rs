//! [`compute_sample`]: one anchor frame of a log + the location's map pack -> one [`Sample`].

use carp_ingest::mappack::MapPack;

use crate::agents::{LogContext, agent_features};
use crate::config::FeatureConfig;
use crate::ego::ego_features;
use crate::error::{ErrCtx, FeatureError, all_finite};
use crate::frame::AnchorFrame;
use crate::knn::knn_indices;
use crate::map_select::{scene_route, select_map};
use crate::modes::assign_modes;
use crate::routes::{find_routes, write_routes};
use crate::sample::{Sample, SampleId};
use crate::spatial::MapIndex;

/// Computes the features of the sample anchored at lidar_pc row `frame` of `log`.
///
/// `log` carries the per-log lookups (build one [`LogContext`] per log, reuse it for all its
/// samples); `index` is the [`MapIndex`] of `pack` (build once per location). Log coordinates
/// are UTM and are shifted by `pack.origin` into the location frame first. Everything in the
/// sample is in the anchor frame (ego rear axle at `frame`).
pub fn compute_sample(
    log: &LogContext,
    frame: usize,
    scenario_type: &str,
    pack: &MapPack,
    index: &MapIndex,
    cfg: &FeatureConfig,
) -> Result<Sample, FeatureError> {
    cfg.validate().map_err(FeatureError::Config)?;
    let data = log.log;
    let log_name = data.meta.log_name.as_str();
    if frame >= data.frames.len() {
        return Err(FeatureError::FrameOutOfRange {
            log: log_name.to_string(),
            frame,
            len: data.frames.len(),
        });
    }
    if !all_finite(&pack.origin) {
        return Err(FeatureError::BadMap {
            location: pack.location.clone(),
            what: "non-finite origin".into(),
        });
    }
    if index.num_elements() != pack.elements.len() {
        return Err(FeatureError::BadMap {
            location: pack.location.clone(),
            what: format!(
                "map index built over {} elements, pack has {}",
                index.num_elements(),
                pack.elements.len()
            ),
        });
    }
    let f = &data.frames[frame];
    let ctx = ErrCtx {
        log: log_name,
        token: f.token.hex(),
    };
    let ego = f.ego;
    if !all_finite(&[ego.x, ego.y, ego.heading, ego.vx, ego.vy]) {
        return Err(ctx.non_finite(format!("ego_pose of lidar_pc row {frame}")));
    }
    let origin = pack.origin;
    let anchor = AnchorFrame::new(ego.x - origin[0], ego.y - origin[1], ego.heading);
    let mut s = Sample {
        id: SampleId {
            token: ctx.token.clone(),
            log_name: log_name.to_string(),
            location: pack.location.clone(),
            scenario_type: scenario_type.to_string(),
            timestamp_us: f.timestamp_us,
            anchor: [anchor.origin[0], anchor.origin[1], anchor.heading],
        },
        ..Sample::default()
    };
    let ego_future = ego_features(data, frame, &anchor, origin, cfg, &ctx, &mut s)?;
    let agents = agent_features(log, frame, &anchor, origin, cfg, &ctx, &mut s)?;
    let route = scene_route(data, frame, &ctx)?;
    let lights = data
        .frame_lights
        .get(frame)
        .and_then(|r| data.traffic_lights.get(r.start as usize..r.end as usize))
        .ok_or_else(|| ctx.bad_log(format!("no traffic-light range for frame {frame}")))?;
    let sel = select_map(lights, pack, index, anchor.origin, &route, cfg, &mut s);
    let routes = find_routes(pack, index, anchor.origin, anchor.heading, &route, cfg);
    write_routes(&routes, &anchor, cfg, &mut s);
    let route_pts: Vec<Vec<[f64; 2]>> = routes
        .iter()
        .map(|r| r.points.iter().map(|p| p.0).collect())
        .collect();
    let modes = assign_modes(anchor.origin, &ego_future, &route_pts, cfg);
    s.mode_lat = modes.lat;
    s.mode_lon = modes.lon;
    s.mode = modes.combined;
    let (ka, km) = knn_indices(&ego_future, &agents, &sel, index, cfg);
    s.knn_agents = ka;
    s.knn_map = km;
    Ok(s)
}
