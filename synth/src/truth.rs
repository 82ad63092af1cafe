//! Ground truth returned by [`crate::synth`]: what the generator believes it wrote, in the
//! units a reader reports (UTM metres, µs, raw token bytes).

use crate::geom::{BASELINE_STEP_M, densify};
use crate::names::Location;
use crate::world::World;

/// Truth of one log DB.
#[derive(Debug, Clone, PartialEq)]
pub struct LogTruth {
    /// Log name (DB file stem).
    pub log_name: String,
    /// lidar_pc tokens in time order.
    pub lidar_tokens: Vec<Vec<u8>>,
    /// lidar_pc timestamps (µs), time order.
    pub lidar_timestamps: Vec<i64>,
    /// Per lidar_pc: (x, y, heading) of the linked ego_pose (rear axle, UTM).
    pub ego: Vec<[f64; 3]>,
    /// Per lidar_pc: number of lidar_box rows.
    pub boxes_per_frame: Vec<u32>,
    /// Scene names in time order.
    pub scene_names: Vec<String>,
    /// (frame index, tag type) of every scenario_tag row, sorted.
    pub tags: Vec<(usize, String)>,
    /// Number of ego_pose rows.
    pub ego_pose_count: usize,
    /// Number of tracks per category name (sorted by name).
    pub tracks_per_category: Vec<(String, usize)>,
}

/// Truth of the map GeoPackage.
#[derive(Debug, Clone, PartialEq)]
pub struct MapTruth {
    /// Location name.
    pub location: String,
    /// Projected CRS.
    pub epsg: u32,
    /// UTM anchor of the local frame.
    pub origin_utm: [f64; 2],
    /// Lane fid -> lane fid via a connector, sorted, deduplicated.
    pub lane_successor_edges: Vec<(i64, i64)>,
    /// (exit lane, connector, entry lane), sorted.
    pub connector_edges: Vec<(i64, i64, i64)>,
    /// Per lane fid: baseline vertices in UTM metres (before the WGS84 round trip).
    pub utm_points: Vec<(i64, Vec<[f64; 2]>)>,
    /// Fids of connectors with a traffic light, sorted.
    pub signalised_connectors: Vec<i64>,
    /// Roadblock fids, sorted.
    pub roadblocks: Vec<i64>,
    /// Roadblock-connector fids, sorted.
    pub roadblock_connectors: Vec<i64>,
}

/// Collects the map truth from the world.
pub fn map_truth(w: &World, loc: &Location, origin: [f64; 2]) -> MapTruth {
    let mut succ: Vec<(i64, i64)> = w
        .connectors
        .iter()
        .map(|c| (c.exit_lane, c.entry_lane))
        .collect();
    succ.sort();
    succ.dedup();
    let mut edges: Vec<(i64, i64, i64)> = w
        .connectors
        .iter()
        .map(|c| (c.exit_lane, c.fid, c.entry_lane))
        .collect();
    edges.sort();
    let mut sig: Vec<i64> = w
        .connectors
        .iter()
        .filter(|c| c.signal.is_some())
        .map(|c| c.fid)
        .collect();
    sig.sort();
    let mut rbs: Vec<i64> = w.roadblocks.iter().map(|r| r.fid).collect();
    rbs.sort();
    let mut rbcs: Vec<i64> = w.group_connectors.iter().map(|r| r.fid).collect();
    rbcs.sort();
    MapTruth {
        location: loc.name.to_string(),
        epsg: loc.epsg,
        origin_utm: origin,
        lane_successor_edges: succ,
        connector_edges: edges,
        utm_points: w
            .lanes
            .iter()
            .map(|l| {
                (
                    l.fid,
                    densify(&l.center, BASELINE_STEP_M)
                        .iter()
                        .map(|p| [p[0] + origin[0], p[1] + origin[1]])
                        .collect(),
                )
            })
            .collect(),
        signalised_connectors: sig,
        roadblocks: rbs,
        roadblock_connectors: rbcs,
    }
}
