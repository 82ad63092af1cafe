//! Map selection: the N_m1 nearest lanes/connectors and N_m2 nearest polygons within the map
//! radius (nearest first, ties by id), each lane's traffic-light status at the anchor frame and
//! its on-route flag (roadblock fid in the scene's roadblock route).

use carp_ingest::log::{LogData, TrafficLight};
use carp_ingest::map::TrafficLightStatus;
use carp_ingest::mappack::{ElementKind, MapPack};

use crate::config::FeatureConfig;
use crate::error::{ErrCtx, FeatureError};
use crate::geom::Pt;
use crate::sample::{NO_ELEMENT, Sample};
use crate::spatial::MapIndex;

/// The selected element ids (unpadded), nearest first.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct MapSelection {
    /// Lanes and connectors.
    pub lanes: Vec<u32>,
    /// Polygons.
    pub polygons: Vec<u32>,
}

/// Traffic-light status of `connector_fid` at `frame`: the first row with that fid, else unknown.
pub fn light_status(log: &LogData, frame: usize, connector_fid: i64) -> TrafficLightStatus {
    let Some(r) = log.frame_lights.get(frame) else {
        return TrafficLightStatus::Unknown;
    };
    let Some(rows) = log.traffic_lights.get(r.start as usize..r.end as usize) else {
        return TrafficLightStatus::Unknown;
    };
    status_in(rows, connector_fid)
}

/// Status of `connector_fid` among one frame's rows (sorted by fid), unknown without a row.
fn status_in(rows: &[TrafficLight], connector_fid: i64) -> TrafficLightStatus {
    let i = rows.partition_point(|l| l.connector_fid < connector_fid);
    match rows.get(i) {
        Some(l) if l.connector_fid == connector_fid => l.status,
        _ => TrafficLightStatus::Unknown,
    }
}

/// The scene's roadblock route at `frame`, sorted (for binary search).
pub(crate) fn scene_route(
    log: &LogData,
    frame: usize,
    ctx: &ErrCtx,
) -> Result<Vec<i64>, FeatureError> {
    let scene = log.frames[frame].scene as usize;
    let sc = log
        .scenes
        .get(scene)
        .ok_or_else(|| ctx.bad_log(format!("lidar_pc row {frame}: unknown scene index {scene}")))?;
    let mut ids = sc.roadblock_ids.clone();
    ids.sort_unstable();
    ids.dedup();
    Ok(ids)
}

/// Fills the map-selection fields of `s`; `lights` are the anchor frame's traffic-light rows.
pub(crate) fn select_map(
    lights: &[TrafficLight],
    pack: &MapPack,
    index: &MapIndex,
    anchor: Pt,
    route: &[i64],
    cfg: &FeatureConfig,
    s: &mut Sample,
) -> MapSelection {
    let mut lanes = index.lanes_within(anchor, cfg.map_radius_m);
    lanes.truncate(cfg.num_map_lanes);
    let mut polys = index.polygons_within(anchor, cfg.map_radius_m);
    polys.truncate(cfg.num_map_polygons);
    let m = cfg.num_map_lanes;
    s.map_lane_ids = vec![NO_ELEMENT; m];
    s.map_lane_traffic_light = vec![TrafficLightStatus::Unknown as u8; m];
    s.map_lane_on_route = vec![false; m];
    for (slot, &(_, id)) in lanes.iter().enumerate() {
        let e = &pack.elements[id as usize];
        s.map_lane_ids[slot] = id;
        if e.kind == ElementKind::LaneConnector {
            s.map_lane_traffic_light[slot] = status_in(lights, e.fid) as u8;
        }
        s.map_lane_on_route[slot] = route.binary_search(&e.roadblock_fid).is_ok();
    }
    s.map_polygon_ids = vec![NO_ELEMENT; cfg.num_map_polygons];
    for (slot, &(_, id)) in polys.iter().enumerate() {
        s.map_polygon_ids[slot] = id;
    }
    MapSelection {
        lanes: lanes.into_iter().map(|x| x.1).collect(),
        polygons: polys.into_iter().map(|x| x.1).collect(),
    }
}
