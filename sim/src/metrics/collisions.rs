//! `no_ego_at_fault_collisions`: classify each first contact with a track and score the
//! at-fault ones per object group (nuplan-format §5.2).

use std::collections::BTreeSet;

use carp_ingest::log::Category;

use super::{EgoMapStatus, MetricInput};
use crate::geometry::segment_intersects_box;

/// Speed at or below which ego or a track counts as stopped, m/s.
pub const STOPPED_SPEED_THRESHOLD: f64 = 0.05;
/// Relative bearing above which a track is behind ego, degrees.
pub const BEHIND_ANGLE_DEG: f64 = 150.0;

/// Devkit collision classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CollisionType {
    /// Ego speed ≤ 0.05 m/s.
    StoppedEgo,
    /// Track speed ≤ 0.05 m/s.
    StoppedTrack,
    /// Track bearing from ego's rear axle more than 150° off ego's heading.
    ActiveRear,
    /// Ego's front edge touches the track.
    ActiveFront,
    /// Anything else.
    ActiveLateral,
}

/// Object groups with their own at-fault thresholds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CollisionGroup {
    /// Pedestrians and bicycles (threshold 0).
    Vru,
    /// Vehicles (threshold 0).
    Vehicle,
    /// Static objects (threshold 1).
    Object,
}

impl CollisionGroup {
    /// Group of a category.
    pub fn of(c: Category) -> Self {
        match c {
            Category::Pedestrian | Category::Bicycle => Self::Vru,
            Category::Vehicle => Self::Vehicle,
            _ => Self::Object,
        }
    }

    /// Number of at-fault collisions tolerated before the score reaches 0 (exclusive).
    pub fn threshold(&self) -> f64 {
        match self {
            Self::Vru | Self::Vehicle => 0.0,
            Self::Object => 1.0,
        }
    }
}

/// One first contact between ego and a track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Collision {
    /// Step index.
    pub step: usize,
    /// Track index.
    pub track: u32,
    /// Category of the track.
    pub category: Category,
    /// Class.
    pub kind: CollisionType,
    /// At-fault verdict.
    pub at_fault: bool,
}

/// All first contacts of a run and the metric score.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionReport {
    /// First contacts, in step then track order.
    pub collisions: Vec<Collision>,
    /// Steps with at least one at-fault collision (ascending).
    pub at_fault_steps: Vec<usize>,
    /// Score ∈ {0, 0.5, 1}.
    pub score: f64,
}

/// At-fault rule: front and stopped-track always; lateral only off a single/connected lane.
pub fn is_at_fault(kind: CollisionType, multiple_lanes_or_off_lane: bool) -> bool {
    match kind {
        CollisionType::ActiveFront | CollisionType::StoppedTrack => true,
        CollisionType::ActiveLateral => multiple_lanes_or_off_lane,
        CollisionType::StoppedEgo | CollisionType::ActiveRear => false,
    }
}

/// Score from at-fault collisions: ∏ over groups of max(0, 1 − n/(threshold + 1)).
pub fn group_score(at_fault: &[Collision]) -> f64 {
    let mut score = 1.0;
    for g in [
        CollisionGroup::Vru,
        CollisionGroup::Vehicle,
        CollisionGroup::Object,
    ] {
        let n = at_fault
            .iter()
            .filter(|c| c.at_fault && CollisionGroup::of(c.category) == g)
            .count() as f64;
        score *= (1.0 - n / (g.threshold() + 1.0)).max(0.0);
    }
    score
}

/// Runs the metric; `status[i]` is the ego lane status at step i.
pub fn no_at_fault_collisions(input: &MetricInput<'_>, status: &[EgoMapStatus]) -> CollisionReport {
    let mut seen = BTreeSet::new();
    let mut collisions = Vec::new();
    for (i, ego) in input.ego.iter().enumerate() {
        let fp = ego.footprint(&input.params);
        // Devkit `DynamicCarState.speed`: the rear-axle speed.
        let ego_speed = ego.v.abs();
        let mut agents: Vec<_> = input.agents.get(i).map_or(&[][..], |a| a).iter().collect();
        agents.sort_by_key(|a| a.track);
        for a in agents {
            if seen.contains(&a.track) || !fp.intersects(&a.bx) {
                continue;
            }
            seen.insert(a.track);
            // Devkit `is_track_stopped`: objects that are not agents always count as stopped.
            let agent = matches!(
                a.category,
                Category::Vehicle | Category::Pedestrian | Category::Bicycle
            );
            let (dx, dy) = (a.bx.x - ego.x, a.bx.y - ego.y);
            let n = dx.hypot(dy);
            let angle = (ego.heading.cos() * dx / n + ego.heading.sin() * dy / n).acos();
            let kind = if ego_speed <= STOPPED_SPEED_THRESHOLD {
                CollisionType::StoppedEgo
            } else if !agent || a.speed <= STOPPED_SPEED_THRESHOLD {
                CollisionType::StoppedTrack
            } else if angle > BEHIND_ANGLE_DEG.to_radians() {
                CollisionType::ActiveRear
            } else {
                let [f0, f1] = fp.front_edge();
                if segment_intersects_box(f0, f1, &a.bx) {
                    CollisionType::ActiveFront
                } else {
                    CollisionType::ActiveLateral
                }
            };
            let off = status.get(i).is_some_and(|s| s.multiple_lanes_or_off_lane);
            collisions.push(Collision {
                step: i,
                track: a.track,
                category: a.category,
                kind,
                at_fault: is_at_fault(kind, off),
            });
        }
    }
    let mut at_fault_steps: Vec<usize> = collisions
        .iter()
        .filter(|c| c.at_fault)
        .map(|c| c.step)
        .collect();
    at_fault_steps.dedup();
    let score = group_score(&collisions);
    CollisionReport {
        collisions,
        at_fault_steps,
        score,
    }
}
