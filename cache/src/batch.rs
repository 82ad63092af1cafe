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

impl Batch {
    /// The samples `range` of this batch as a batch of their own (every per-sample array cut at
    /// its per-sample stride): what a loss part built on its own thread takes.
    pub fn samples(&self, range: std::ops::Range<usize>) -> Batch {
        let b = self.size.max(1);
        fn part<T: Clone>(v: &[T], b: usize, r: &std::ops::Range<usize>) -> Vec<T> {
            let stride = v.len() / b;
            v[r.start * stride..r.end * stride].to_vec()
        }
        Batch {
            size: range.len(),
            tokens: part(&self.tokens, b, &range),
            locations: part(&self.locations, b, &range),
            anchor: part(&self.anchor, b, &range),
            ego_history: part(&self.ego_history, b, &range),
            ego_history_mask: part(&self.ego_history_mask, b, &range),
            ego_future: part(&self.ego_future, b, &range),
            ego_future_mask: part(&self.ego_future_mask, b, &range),
            ego_future_eval: part(&self.ego_future_eval, b, &range),
            ego_future_eval_mask: part(&self.ego_future_eval_mask, b, &range),
            agents: part(&self.agents, b, &range),
            agents_mask: part(&self.agents_mask, b, &range),
            agents_future: part(&self.agents_future, b, &range),
            agents_future_mask: part(&self.agents_future_mask, b, &range),
            static_objects: part(&self.static_objects, b, &range),
            static_mask: part(&self.static_mask, b, &range),
            map_lanes: part(&self.map_lanes, b, &range),
            map_lanes_mask: part(&self.map_lanes_mask, b, &range),
            map_polygons: part(&self.map_polygons, b, &range),
            map_polygons_mask: part(&self.map_polygons_mask, b, &range),
            routes: part(&self.routes, b, &range),
            routes_point_mask: part(&self.routes_point_mask, b, &range),
            routes_mask: part(&self.routes_mask, b, &range),
            mode_lat: part(&self.mode_lat, b, &range),
            mode_lon: part(&self.mode_lon, b, &range),
            mode: part(&self.mode, b, &range),
            knn_agents: part(&self.knn_agents, b, &range),
            knn_agents_mask: part(&self.knn_agents_mask, b, &range),
            knn_map: part(&self.knn_map, b, &range),
            knn_map_mask: part(&self.knn_map_mask, b, &range),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `samples` cuts every array at its own per-sample stride, and two adjacent cuts
    /// concatenate back to the whole.
    #[test]
    fn samples_cut_each_array_at_its_stride() {
        let b = Batch {
            size: 3,
            tokens: vec!["a".into(), "b".into(), "c".into()],
            anchor: (0..9).map(f64::from).collect(),
            agents: (0..12).map(|v| v as f32).collect(),
            mode: vec![4, 5, 6],
            knn_map_mask: vec![true, false, true, true, false, false],
            ..Default::default()
        };
        let s = b.samples(1..3);
        assert_eq!(s.size, 2);
        assert_eq!(s.tokens, vec!["b".to_string(), "c".into()]);
        assert_eq!(s.anchor, vec![3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
        assert_eq!(s.agents, vec![4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0]);
        assert_eq!(s.mode, vec![5, 6]);
        assert_eq!(s.knn_map_mask, vec![true, true, false, false]);
        assert!(s.routes.is_empty());
        let head = b.samples(0..1);
        let mut joined = head.agents.clone();
        joined.extend(&s.agents);
        assert_eq!(joined, b.agents);
        assert_eq!(head.knn_map_mask, vec![true, false]);
    }
}
