//! nuPlan closed-loop metrics (nuplan-format §5.2), one module per metric, over a simulated
//! ego history sampled at the simulation step.

pub mod aggregate;
pub mod collisions;
pub mod comfort;
pub mod drivable_area;
pub mod driving_direction;
pub mod lanes;
pub mod open_loop;
pub mod progress;
pub mod speed_limit;
pub mod ttc;

use carp_ingest::log::Category;

use super::geometry::OrientedBox;
use super::map_query::{LaneRef, MapQuery};
use super::vehicle::{VehicleParams, VehicleState};

/// One observed object at one simulation step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentBox {
    /// Track index (`LogData::tracks`), the identity used to count a collision once.
    pub track: u32,
    /// Category.
    pub category: Category,
    /// Footprint.
    pub bx: OrientedBox,
    /// Speed (magnitude of the global velocity).
    pub speed: f64,
}

/// Everything the metrics read: the map, the ego run, the expert run and the agents per step.
#[derive(Debug, Clone, Copy)]
pub struct MetricInput<'a> {
    /// Map queries.
    pub map: &'a MapQuery<'a>,
    /// Ego geometry.
    pub params: VehicleParams,
    /// Simulated ego states, one per step.
    pub ego: &'a [VehicleState],
    /// Expert (log) ego states at the same steps.
    pub expert: &'a [VehicleState],
    /// Agents per step (same length as `ego`).
    pub agents: &'a [Vec<AgentBox>],
}

/// Where the ego footprint lies on the lane graph at one step.
#[derive(Debug, Clone, PartialEq)]
pub struct EgoMapStatus {
    /// Lane/connector under the box centre best aligned with the heading.
    pub center_lane: Option<LaneRef>,
    /// True when the corners lie in lanes that are not one lane or directly connected, or a
    /// corner is on no lane/connector ("multiple lanes or non-drivable area").
    pub multiple_lanes_or_off_lane: bool,
    /// True when the rear axle lies in an intersection polygon.
    pub in_intersection: bool,
}

/// Computes the lane status of one ego state.
pub fn ego_map_status(map: &MapQuery<'_>, p: &VehicleParams, s: &VehicleState) -> EgoMapStatus {
    let center = s.center(p);
    let fp = s.footprint(p);
    let mut corner_sets = Vec::with_capacity(4);
    let mut off = false;
    for c in fp.corners() {
        let l = map.lanes_at(c);
        if l.is_empty() {
            off = true;
        }
        corner_sets.push(l);
    }
    // Multiple lanes: no single element or connected pair covers all corners.
    let mut multiple = off;
    if !off {
        let candidates: Vec<LaneRef> = corner_sets[0].clone();
        let covered_by = |a: LaneRef| {
            corner_sets
                .iter()
                .all(|set| set.iter().any(|b| map.connected(a, *b)))
        };
        multiple = !candidates.iter().any(|a| covered_by(*a));
    }
    EgoMapStatus {
        center_lane: map.best_lane_at(center, s.heading),
        multiple_lanes_or_off_lane: multiple,
        in_intersection: map.in_intersection([s.x, s.y]),
    }
}

/// Mean step of a series of times (0 for fewer than two).
pub(crate) fn mean_dt(ego: &[VehicleState]) -> f64 {
    if ego.len() < 2 {
        return 0.0;
    }
    (ego[ego.len() - 1].t - ego[0].t) / (ego.len() - 1) as f64
}

/// Full per-metric detail of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricReport {
    /// Collision detail.
    pub collisions: collisions::CollisionReport,
    /// Drivable-area detail.
    pub drivable_area: drivable_area::DrivableAreaReport,
    /// Driving-direction detail.
    pub driving_direction: driving_direction::DrivingDirectionReport,
    /// Progress detail.
    pub progress: progress::ProgressReport,
    /// TTC detail.
    pub ttc: ttc::TtcReport,
    /// Speed-limit detail.
    pub speed_limit: speed_limit::SpeedLimitReport,
    /// Comfort signals.
    pub comfort: comfort::ComfortSignals,
    /// The eight scores.
    pub scores: aggregate::MetricScores,
}

/// Runs all eight metrics on one run.
pub fn evaluate(input: &MetricInput<'_>) -> MetricReport {
    let common = lanes::in_common_or_connected(input);
    let status: Vec<EgoMapStatus> = input
        .ego
        .iter()
        .zip(&common)
        .map(|(s, c)| EgoMapStatus {
            // Devkit: "in multiple lanes or non-drivable area" = not in common/connected lanes.
            multiple_lanes_or_off_lane: !c,
            ..ego_map_status(input.map, &input.params, s)
        })
        .collect();
    let dt = mean_dt(input.ego).max(1e-6);
    let col = collisions::no_at_fault_collisions(input, &status);
    let da = drivable_area::drivable_area_compliance(input);
    let dd = driving_direction::driving_direction_compliance(input, &status, dt);
    let pr = progress::progress_metrics(input);
    let contacts: Vec<(usize, u32)> = col.collisions.iter().map(|c| (c.step, c.track)).collect();
    let tt = ttc::time_to_collision_within_bound(input, &status, &col.at_fault_steps, &contacts);
    let sl = speed_limit::speed_limit_compliance(input, &status);
    let (cs, comfort_score) = comfort::ego_is_comfortable(input);
    let scores = aggregate::MetricScores {
        no_ego_at_fault_collisions: col.score,
        drivable_area_compliance: da.score,
        ego_is_making_progress: pr.making_progress,
        driving_direction_compliance: dd.score,
        ego_progress_along_expert_route: pr.ratio,
        time_to_collision_within_bound: tt.score,
        speed_limit_compliance: sl.score,
        ego_is_comfortable: comfort_score,
    };
    MetricReport {
        collisions: col,
        drivable_area: da,
        driving_direction: dd,
        progress: pr,
        ttc: tt,
        speed_limit: sl,
        comfort: cs,
        scores,
    }
}
