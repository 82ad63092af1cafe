//! The synthetic road network: plain records for every GeoPackage layer (local metres around
//! the location's UTM anchor) plus the lane graph the traffic simulation drives on.
//!
//! - [`layout`]: the fixed street plan (junctions, roads, car park).
//! - [`build`]: turns the plan into lanes, connectors, roadblocks, polygons and signals.

pub mod build;
pub mod layout;

use crate::geom::{P, Polyline};

/// Lane width, metres.
pub const LANE_WIDTH: f64 = 3.5;

/// Turn class of a lane connector (`turn_type_fid`: 0 straight, 1 left, 2 right, 3 u-turn;
/// the generator's own convention, real codes are unverified).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Turn {
    /// Straight on.
    Straight = 0,
    /// Left turn.
    Left = 1,
    /// Right turn.
    Right = 2,
}

/// A lane (`lanes_polygons` + its baseline path and boundaries).
#[derive(Debug, Clone)]
pub struct LaneRec {
    /// fid == lane_fid.
    pub fid: i64,
    /// Parent roadblock fid.
    pub roadblock: i64,
    /// 0 = leftmost in travel direction.
    pub index: i32,
    /// Centreline in travel direction.
    pub center: Vec<P>,
    /// Left boundary fid and line.
    pub left_bnd: i64,
    /// Right boundary fid.
    pub right_bnd: i64,
    /// Left boundary line.
    pub left: Vec<P>,
    /// Right boundary line.
    pub right: Vec<P>,
    /// Speed limit, m/s.
    pub speed: f64,
    /// Baseline path fid.
    pub baseline_fid: i64,
}

/// A lane connector (`lane_connectors` + polygon + baseline path).
#[derive(Debug, Clone)]
pub struct ConnRec {
    /// fid.
    pub fid: i64,
    /// Parent roadblock connector fid.
    pub group: i64,
    /// Lane traffic comes from.
    pub exit_lane: i64,
    /// Roadblock of `exit_lane`.
    pub exit_group: i64,
    /// Lane traffic goes to.
    pub entry_lane: i64,
    /// Roadblock of `entry_lane`.
    pub entry_group: i64,
    /// Intersection fid, None for connectors between consecutive road segments.
    pub intersection: Option<i64>,
    /// Turn class.
    pub turn: Turn,
    /// Centreline.
    pub center: Vec<P>,
    /// Left boundary line.
    pub left: Vec<P>,
    /// Right boundary line.
    pub right: Vec<P>,
    /// Left boundary fid.
    pub left_bnd: i64,
    /// Right boundary fid.
    pub right_bnd: i64,
    /// Stop polygon fids governing it (signalised connectors only).
    pub stop_lines: Vec<i64>,
    /// (junction index, phase index) when signalised.
    pub signal: Option<(usize, usize)>,
    /// Speed limit, m/s.
    pub speed: f64,
    /// Baseline path fid.
    pub baseline_fid: i64,
    /// fid of its `gen_lane_connectors_scaled_width_polygons` row.
    pub poly_fid: i64,
}

/// A roadblock (`lane_groups_polygons`).
#[derive(Debug, Clone)]
pub struct RoadblockRec {
    /// fid.
    pub fid: i64,
    /// Lane fids by index.
    pub lanes: Vec<i64>,
    /// Outline.
    pub ring: Vec<P>,
    /// Left boundary fid (of lane 0).
    pub left_bnd: i64,
    /// Right boundary fid (of the last lane).
    pub right_bnd: i64,
}

/// A roadblock connector (`lane_group_connectors`).
#[derive(Debug, Clone)]
pub struct GroupConnRec {
    /// fid.
    pub fid: i64,
    /// From roadblock.
    pub from: i64,
    /// To roadblock.
    pub to: i64,
    /// Intersection fid.
    pub intersection: Option<i64>,
    /// Outline.
    pub ring: Vec<P>,
    /// Left boundary fid.
    pub left_bnd: i64,
    /// Right boundary fid.
    pub right_bnd: i64,
}

/// A `boundaries` row.
#[derive(Debug, Clone)]
pub struct BoundaryRec {
    /// fid.
    pub fid: i64,
    /// Line.
    pub line: Vec<P>,
    /// 0 dashed white, 2 solid white, 3 unknown.
    pub type_fid: i64,
}

/// A polygon row with one integer/text attribute bundle (used for the simpler layers).
#[derive(Debug, Clone)]
pub struct PolyRec {
    /// fid.
    pub fid: i64,
    /// Ring.
    pub ring: Vec<P>,
    /// Layer-specific integer (intersection_type_fid, stop_polygon_type_fid, ...).
    pub type_fid: i64,
    /// Layer-specific fid lists (lane_group_fids, lane_fids, ...), comma separated.
    pub lists: Vec<String>,
    /// Layer-specific real (carpark heading).
    pub value: f64,
}

/// A point feature (`traffic_lights`, `dubins_nodes`).
#[derive(Debug, Clone)]
pub struct PointRec {
    /// fid.
    pub fid: i64,
    /// Position.
    pub p: P,
    /// Heading / yaw, rad.
    pub heading: f64,
}

/// Signal plan of a junction: phases with green durations; a pedestrian scramble at the end.
#[derive(Debug, Clone)]
pub struct Junction {
    /// Centre.
    pub center: P,
    /// Half size of the square intersection.
    pub half: f64,
    /// Intersection fid.
    pub fid: i64,
    /// Green seconds per phase.
    pub greens: Vec<f64>,
    /// Cycle offset, seconds.
    pub offset: f64,
    /// Crosswalk lines (from, to) pedestrians walk on, with the sidewalk direction outward.
    pub crossings: Vec<(P, P, P)>,
}

/// Yellow time, seconds.
pub const YELLOW_S: f64 = 3.0;
/// All-red clearance after each phase, seconds.
pub const ALL_RED_S: f64 = 1.0;
/// Pedestrian scramble duration at the end of the cycle, seconds.
pub const WALK_S: f64 = 12.0;

/// Light state of a movement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Light {
    /// Go.
    Green,
    /// Clear.
    Yellow,
    /// Stop.
    Red,
}

impl Junction {
    /// Cycle length, seconds.
    pub fn cycle(&self) -> f64 {
        self.greens
            .iter()
            .map(|g| g + YELLOW_S + ALL_RED_S)
            .sum::<f64>()
            + WALK_S
    }

    /// State of phase `phase` at time `t` (seconds since log start).
    pub fn light(&self, phase: usize, t: f64) -> Light {
        let c = self.cycle();
        let tc = (t + self.offset).rem_euclid(c);
        let mut start = 0.0;
        for (i, g) in self.greens.iter().enumerate() {
            if i == phase {
                let dt = tc - start;
                return if (0.0..*g).contains(&dt) {
                    Light::Green
                } else if (*g..g + YELLOW_S).contains(&dt) {
                    Light::Yellow
                } else {
                    Light::Red
                };
            }
            start += g + YELLOW_S + ALL_RED_S;
        }
        Light::Red
    }

    /// Seconds since the pedestrian scramble began, if it is running at `t`.
    pub fn walk_elapsed(&self, t: f64) -> Option<f64> {
        let c = self.cycle();
        let tc = (t + self.offset).rem_euclid(c);
        let start = c - WALK_S;
        (tc >= start).then_some(tc - start)
    }
}

/// What a simulation element is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElemKind {
    /// Index into `World::lanes`.
    Lane(usize),
    /// Index into `World::connectors`.
    Conn(usize),
}

/// A drivable path element of the lane graph (lane or connector).
#[derive(Debug, Clone)]
pub struct Elem {
    /// Which record.
    pub kind: ElemKind,
    /// Centreline.
    pub line: Polyline,
    /// Successor elements.
    pub succ: Vec<usize>,
    /// Speed limit, m/s.
    pub speed: f64,
    /// Comfortable speed from curvature, m/s.
    pub curve_speed: f64,
    /// Left neighbour lane element.
    pub left: Option<usize>,
    /// Right neighbour lane element.
    pub right: Option<usize>,
    /// Roadblock or roadblock-connector fid.
    pub block: i64,
    /// Junction index when inside an intersection.
    pub junction: Option<usize>,
    /// Signal (junction, phase) for signalised connectors.
    pub signal: Option<(usize, usize)>,
    /// Turn class (connectors; Straight for lanes).
    pub turn: Turn,
    /// The element's fid.
    pub fid: i64,
}

/// The whole generated map.
#[derive(Debug, Clone, Default)]
pub struct World {
    /// Lanes, fid order.
    pub lanes: Vec<LaneRec>,
    /// Lane connectors, fid order.
    pub connectors: Vec<ConnRec>,
    /// Roadblocks.
    pub roadblocks: Vec<RoadblockRec>,
    /// Roadblock connectors.
    pub group_connectors: Vec<GroupConnRec>,
    /// Boundaries.
    pub boundaries: Vec<BoundaryRec>,
    /// Intersections (type_fid = intersection_type_fid).
    pub intersections: Vec<PolyRec>,
    /// Crosswalks (lists: intersection_fids, lane_fids).
    pub crosswalks: Vec<PolyRec>,
    /// Stop polygons (type_fid; lists: lane_group_fid, lane_fids, lane_connector_fids,
    /// traffic_light_fids, crosswalk_fids, precedence_area_fids).
    pub stop_polygons: Vec<PolyRec>,
    /// Walkways.
    pub walkways: Vec<PolyRec>,
    /// Car parks (value = heading).
    pub carparks: Vec<PolyRec>,
    /// Generic drivable areas.
    pub generic: Vec<PolyRec>,
    /// Road segments (lists: lane_group_fids).
    pub road_segments: Vec<PolyRec>,
    /// Traffic light points.
    pub traffic_lights: Vec<PointRec>,
    /// Dubins nodes.
    pub dubins: Vec<PointRec>,
    /// Signalised junctions (index = junction id in `Elem::junction`).
    pub junctions: Vec<Junction>,
    /// Simulation elements: lanes first (same order), then connectors.
    pub elems: Vec<Elem>,
    /// Parking slots in the car park: (centre, heading).
    pub parking: Vec<(P, f64)>,
    /// Sidewalk centre lines pedestrians stroll on.
    pub sidewalks: Vec<Vec<P>>,
    /// Spots beside the carriageway for cones/signs: (position, heading).
    pub roadside: Vec<(P, f64)>,
}

impl World {
    /// Element index of lane fid / connector fid.
    pub fn elem_of_fid(&self, fid: i64) -> Option<usize> {
        self.elems.iter().position(|e| e.fid == fid)
    }
}
