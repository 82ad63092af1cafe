//! Feature configuration (SPEC §4 defaults); every value is a YAML key.

use serde::{Deserialize, Serialize};

/// Feature extraction settings. Defaults are the CarPlanner configuration of SPEC §4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeatureConfig {
    /// Take every n-th lidar_pc (20 Hz) as a sample; 10 = 0.5 s.
    pub sample_spacing: u32,
    /// History frames including the present (H + 1).
    pub history_frames: usize,
    /// History step in seconds.
    pub history_step_s: f64,
    /// Future steps T at the training grid.
    pub future_steps: usize,
    /// Training-grid step in seconds.
    pub future_step_s: f64,
    /// Future steps at 10 Hz for evaluation (T * future_step_s / 0.1).
    pub future_eval_steps: usize,
    /// Number of agents N (vehicles, pedestrians, bicycles).
    pub num_agents: usize,
    /// Number of static objects kept separately.
    pub num_static: usize,
    /// Agent selection radius, metres.
    pub agent_radius_m: f64,
    /// Lanes and lane connectors kept (N_m1).
    pub num_map_lanes: usize,
    /// Polygons kept (N_m2).
    pub num_map_polygons: usize,
    /// Map selection radius, metres.
    pub map_radius_m: f64,
    /// Points per map element (N_p).
    pub points_per_element: usize,
    /// Candidate routes (N_lat).
    pub num_routes: usize,
    /// Points per route (N_r).
    pub route_points: usize,
    /// Spacing of route points, metres.
    pub route_spacing_m: f64,
    /// Max map elements recorded per route.
    pub route_max_elements: usize,
    /// Longitudinal modes (N_lon).
    pub num_lon_modes: usize,
    /// Longitudinal space split into N_lon intervals over [0, lon_max_distance_m] of progress.
    pub lon_max_distance_m: f64,
    /// K nearest agents per rollout step (half of N).
    pub knn_agents: usize,
    /// K nearest map elements per rollout step (half of N_m1 + N_m2).
    pub knn_map: usize,
    /// Route points ahead of the ego fed per step (K_r = N_r / 4).
    pub knn_route_points: usize,
    /// Drivable raster cell size, metres.
    pub raster_cell_m: f64,
}

impl Default for FeatureConfig {
    fn default() -> Self {
        Self {
            sample_spacing: 10,
            history_frames: 21,
            history_step_s: 0.1,
            future_steps: 8,
            future_step_s: 1.0,
            future_eval_steps: 80,
            num_agents: 48,
            num_static: 16,
            agent_radius_m: 80.0,
            num_map_lanes: 64,
            num_map_polygons: 16,
            map_radius_m: 80.0,
            points_per_element: 20,
            num_routes: 5,
            route_points: 80,
            route_spacing_m: 1.5,
            route_max_elements: 16,
            num_lon_modes: 12,
            lon_max_distance_m: 120.0,
            knn_agents: 24,
            knn_map: 40,
            knn_route_points: 20,
            raster_cell_m: 0.5,
        }
    }
}

impl FeatureConfig {
    /// Stable hash of the config (blake3 of its canonical JSON), used to detect stale caches.
    pub fn hash_hex(&self) -> String {
        let json = serde_json::to_string(self).expect("config serialises");
        blake3::hash(json.as_bytes()).to_hex().to_string()
    }

    /// History step in lidar_pc rows (20 Hz).
    pub fn history_step_rows(&self) -> usize {
        (self.history_step_s / 0.05).round() as usize
    }

    /// Future step in lidar_pc rows (20 Hz).
    pub fn future_step_rows(&self) -> usize {
        (self.future_step_s / 0.05).round() as usize
    }

    /// Checks internal consistency; returns a message naming the offending key.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: usize| {
            if v == 0 {
                Err(format!("feature config: `{name}` must be > 0"))
            } else {
                Ok(())
            }
        };
        pos("sample_spacing", self.sample_spacing as usize)?;
        pos("history_frames", self.history_frames)?;
        pos("future_steps", self.future_steps)?;
        pos("num_agents", self.num_agents)?;
        pos("num_map_lanes", self.num_map_lanes)?;
        pos("points_per_element", self.points_per_element)?;
        pos("num_routes", self.num_routes)?;
        pos("route_points", self.route_points)?;
        pos("num_lon_modes", self.num_lon_modes)?;
        for (name, v) in [
            ("history_step_s", self.history_step_s),
            ("future_step_s", self.future_step_s),
            ("route_spacing_m", self.route_spacing_m),
            ("lon_max_distance_m", self.lon_max_distance_m),
            ("agent_radius_m", self.agent_radius_m),
            ("map_radius_m", self.map_radius_m),
            ("raster_cell_m", self.raster_cell_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "feature config: `{name}` must be a positive number, got {v}"
                ));
            }
        }
        if self.history_step_rows() as f64 * 0.05 - self.history_step_s > 1e-9
            || self.future_step_rows() == 0
        {
            return Err("feature config: steps must be multiples of 0.05 s".into());
        }
        if self.knn_agents > self.num_agents {
            return Err("feature config: `knn_agents` exceeds `num_agents`".into());
        }
        if self.knn_map > self.num_map_lanes + self.num_map_polygons {
            return Err(
                "feature config: `knn_map` exceeds `num_map_lanes + num_map_polygons`".into(),
            );
        }
        if self.knn_route_points > self.route_points {
            return Err("feature config: `knn_route_points` exceeds `route_points`".into());
        }
        Ok(())
    }
}
