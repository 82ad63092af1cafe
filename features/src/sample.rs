//! One feature sample (SPEC §3 row) as computed, in the anchor frame, f32.
//!
//! Flat `Vec`s in row-major order with the shapes given per field, so the cache can write them
//! as fixed-size lists. Padding slots are zero with their mask false. The cache decides the
//! on-disk encoding; the loader expands these into the SPEC §4 tensors (cos/sin, t, category).

/// Channels stored per pose: x, y, heading, vx, vy (anchor frame; velocity rotated, not shifted).
pub const POSE_CH: usize = 5;
/// Channels stored per future pose: x, y, heading.
pub const FUT_CH: usize = 3;
/// Sentinel for "no map element" in id lists.
pub const NO_ELEMENT: u32 = u32::MAX;

/// Identity of a sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SampleId {
    /// Scenario token = anchor lidar_pc token, lowercase hex.
    pub token: String,
    /// Log name.
    pub log_name: String,
    /// Map location.
    pub location: String,
    /// Scenario type (alphabetically last tag, `unknown` if none).
    pub scenario_type: String,
    /// Anchor lidar_pc timestamp, µs.
    pub timestamp_us: i64,
    /// Anchor pose in the location frame: x, y, heading.
    pub anchor: [f64; 3],
}

/// All features of one sample. Shapes use H1 = history_frames, T = future_steps,
/// T10 = future_eval_steps, N = num_agents, S = num_static, M = num_map_lanes,
/// P = num_map_polygons, L = num_routes, R = route_points, E = route_max_elements,
/// Ka = knn_agents, Km = knn_map.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sample {
    /// Identity.
    pub id: SampleId,
    /// [H1, POSE_CH] ego rear axle, oldest first, present last.
    pub ego_history: Vec<f32>,
    /// [H1]
    pub ego_history_valid: Vec<bool>,
    /// [T, FUT_CH] ground-truth future at the training grid.
    pub ego_future: Vec<f32>,
    /// [T]
    pub ego_future_valid: Vec<bool>,
    /// [T10, FUT_CH] ground-truth future at 10 Hz.
    pub ego_future_eval: Vec<f32>,
    /// [T10]
    pub ego_future_eval_valid: Vec<bool>,
    /// [N, H1, POSE_CH] agents, nearest first (distance at the anchor time).
    pub agents_history: Vec<f32>,
    /// [N, H1]
    pub agents_history_valid: Vec<bool>,
    /// [N, 2] length, width.
    pub agents_size: Vec<f32>,
    /// [N] category (0 vehicle, 1 pedestrian, 2 bicycle); 0 for padding.
    pub agents_category: Vec<u8>,
    /// [N, T, FUT_CH] agents' futures at the training grid.
    pub agents_future: Vec<f32>,
    /// [N, T]
    pub agents_future_valid: Vec<bool>,
    /// [S, POSE_CH] static objects (x, y, heading, length, width) at the anchor time.
    pub static_objects: Vec<f32>,
    /// [S] category 3..=6.
    pub static_category: Vec<u8>,
    /// [S]
    pub static_valid: Vec<bool>,
    /// [M] map-pack ids of the nearest lanes/connectors, nearest first; NO_ELEMENT = padding.
    pub map_lane_ids: Vec<u32>,
    /// [M] traffic-light status of each selected element at the anchor (3 = unknown / lane).
    pub map_lane_traffic_light: Vec<u8>,
    /// [M] element lies on the scene's roadblock route.
    pub map_lane_on_route: Vec<bool>,
    /// [P] map-pack ids of the nearest polygons; NO_ELEMENT = padding.
    pub map_polygon_ids: Vec<u32>,
    /// [L, R, FUT_CH] candidate routes, x, y, heading in the anchor frame.
    pub routes: Vec<f32>,
    /// [L, R]
    pub routes_point_valid: Vec<bool>,
    /// [L] route exists.
    pub routes_valid: Vec<bool>,
    /// [L, E] map-pack ids the route follows in order; NO_ELEMENT = padding.
    pub route_element_ids: Vec<u32>,
    /// Lateral mode: route nearest the ground-truth endpoint, -1 when none.
    pub mode_lat: i32,
    /// Longitudinal mode: interval 0..N_lon-1 holding the ground-truth endpoint.
    pub mode_lon: i32,
    /// Combined mode id `mode_lat * N_lon + mode_lon`, -1 when `mode_lat` is -1.
    pub mode: i32,
    /// [T, Ka] per ground-truth future step, indices into the agent slots (0..N), nearest first;
    /// u16::MAX = padding.
    pub knn_agents: Vec<u16>,
    /// [T, Km] per ground-truth future step, indices into the concatenated map selection
    /// (0..M lanes, then M..M+P polygons), nearest first; u16::MAX = padding.
    pub knn_map: Vec<u16>,
}
