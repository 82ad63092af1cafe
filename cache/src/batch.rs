//! The tensors the loader delivers to the trainer (SPEC §4), as flat row-major buffers.
//!
//! Agent/ego channels (D_a = 10): x, y, cos h, sin h, vx, vy, length, width, t, category.
//! Map point channels (D_m = 9): x, y, cos h, sin h, speed limit, category, traffic light,
//! on-route, valid. Everything is in the sample's anchor frame.

use carp_features::FeatureConfig;

/// Agent pose channels D_a.
pub const D_A: usize = 10;
/// Map point channels D_m.
pub const D_M: usize = 9;
/// Category value used for the ego in agent channels (devkit `TrackedObjectType.EGO`).
pub const EGO_CATEGORY: f32 = 7.0;

/// Tensor dimensions derived from a feature config.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    /// H + 1 history frames.
    pub h1: usize,
    /// T training-grid future steps.
    pub t: usize,
    /// 10 Hz evaluation future steps.
    pub t10: usize,
    /// N agents.
    pub n: usize,
    /// S static objects.
    pub s: usize,
    /// N_m1 lanes/connectors.
    pub m: usize,
    /// N_m2 polygons.
    pub p: usize,
    /// N_p points per element.
    pub np: usize,
    /// N_lat routes.
    pub l: usize,
    /// N_r points per route.
    pub r: usize,
    /// N_lon longitudinal modes.
    pub lon: usize,
    /// K agents per step.
    pub ka: usize,
    /// K map elements per step.
    pub km: usize,
    /// K_r route points per step.
    pub kr: usize,
}

impl Dims {
    /// Dimensions for a feature config.
    pub fn from_config(c: &FeatureConfig) -> Self {
        Self {
            h1: c.history_frames,
            t: c.future_steps,
            t10: c.future_eval_steps,
            n: c.num_agents,
            s: c.num_static,
            m: c.num_map_lanes,
            p: c.num_map_polygons,
            np: c.points_per_element,
            l: c.num_routes,
            r: c.route_points,
            lon: c.num_lon_modes,
            ka: c.knn_agents,
            km: c.knn_map,
            kr: c.knn_route_points,
        }
    }
}

/// One batch of B samples. Shapes in the field docs; masks are true where data is valid.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Batch {
    /// B.
    pub size: usize,
    /// Scenario tokens (hex), one per sample.
    pub tokens: Vec<String>,
    /// Location of each sample.
    pub locations: Vec<String>,
    /// [B, 3] anchor pose in the location frame (x, y, heading).
    pub anchor: Vec<f64>,
    /// [B, H1, D_A]
    pub ego_history: Vec<f32>,
    /// [B, H1]
    pub ego_history_mask: Vec<bool>,
    /// [B, T, 3] x, y, heading.
    pub ego_future: Vec<f32>,
    /// [B, T]
    pub ego_future_mask: Vec<bool>,
    /// [B, T10, 3]
    pub ego_future_eval: Vec<f32>,
    /// [B, T10]
    pub ego_future_eval_mask: Vec<bool>,
    /// [B, N, H1, D_A]
    pub agents: Vec<f32>,
    /// [B, N, H1]
    pub agents_mask: Vec<bool>,
    /// [B, N, T, 3]
    pub agents_future: Vec<f32>,
    /// [B, N, T]
    pub agents_future_mask: Vec<bool>,
    /// [B, S, D_A] (static: zero velocity, t = 0)
    pub static_objects: Vec<f32>,
    /// [B, S]
    pub static_mask: Vec<bool>,
    /// [B, M, 3 * Np, D_M] centre points, then left boundary, then right boundary.
    pub map_lanes: Vec<f32>,
    /// [B, M]
    pub map_lanes_mask: Vec<bool>,
    /// [B, P, Np, D_M]
    pub map_polygons: Vec<f32>,
    /// [B, P]
    pub map_polygons_mask: Vec<bool>,
    /// [B, L, R, D_M]
    pub routes: Vec<f32>,
    /// [B, L, R]
    pub routes_point_mask: Vec<bool>,
    /// [B, L]
    pub routes_mask: Vec<bool>,
    /// [B] lateral mode, -1 = none.
    pub mode_lat: Vec<i64>,
    /// [B] longitudinal mode.
    pub mode_lon: Vec<i64>,
    /// [B] combined mode, -1 = none.
    pub mode: Vec<i64>,
    /// [B, T, Ka] agent slot indices (0 where padded).
    pub knn_agents: Vec<i64>,
    /// [B, T, Ka]
    pub knn_agents_mask: Vec<bool>,
    /// [B, T, Km] indices into lanes-then-polygons (0 where padded).
    pub knn_map: Vec<i64>,
    /// [B, T, Km]
    pub knn_map_mask: Vec<bool>,
}
