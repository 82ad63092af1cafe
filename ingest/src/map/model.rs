//! Plain map model types in the map's UTM frame (metres, f64), with the devkit's semantics.
//!
//! Direction rule (nuplan-format §2.4): traffic flows `exit_lane_fid` -> connector ->
//! `entry_lane_fid`. A lane's `outgoing` connectors are those whose `exit_lane_fid` is the lane;
//! its `incoming` connectors are those whose `entry_lane_fid` is the lane.

use std::collections::HashMap;

/// A 2-D point in UTM metres.
pub type Point2 = [f64; 2];

/// A simple polygon: exterior ring plus holes (rings without the closing duplicate vertex).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Polygon {
    /// Exterior ring, counter-clockwise or clockwise as stored.
    pub exterior: Vec<Point2>,
    /// Interior rings.
    pub holes: Vec<Vec<Point2>>,
}

/// Traffic-light status of a lane connector, devkit enum order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum TrafficLightStatus {
    /// "green"
    Green = 0,
    /// "yellow"
    Yellow = 1,
    /// "red"
    Red = 2,
    /// anything else, or no row
    Unknown = 3,
}

impl TrafficLightStatus {
    /// Devkit mapping of the status text; anything unrecognised is `Unknown`.
    pub fn from_text(s: &str) -> Self {
        match s {
            "green" => Self::Green,
            "yellow" => Self::Yellow,
            "red" => Self::Red,
            _ => Self::Unknown,
        }
    }

    /// The text nuPlan stores.
    pub fn as_text(&self) -> &'static str {
        match self {
            Self::Green => "green",
            Self::Yellow => "yellow",
            Self::Red => "red",
            Self::Unknown => "unknown",
        }
    }
}

/// A lane (`lanes_polygons` row; centreline from `baseline_paths.lane_fid`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Lane {
    /// `fid` (== `lane_fid`).
    pub fid: i64,
    /// Parent roadblock, `lane_group_fid`.
    pub roadblock_fid: i64,
    /// Position inside the roadblock, 0 = leftmost.
    pub lane_index: i32,
    /// Centreline (baseline path) in travel direction.
    pub centerline: Vec<Point2>,
    /// Left boundary polyline as stored (direction not guaranteed).
    pub left_boundary: Vec<Point2>,
    /// Right boundary polyline as stored.
    pub right_boundary: Vec<Point2>,
    /// Lane polygon.
    pub polygon: Polygon,
    /// `speed_limit_mps`, `None` when NULL/NaN.
    pub speed_limit_mps: Option<f64>,
    /// Connectors entering this lane (their `entry_lane_fid` == fid).
    pub incoming: Vec<i64>,
    /// Connectors leaving this lane (their `exit_lane_fid` == fid).
    pub outgoing: Vec<i64>,
    /// Lane in the same roadblock with `lane_index - 1`.
    pub left_neighbor: Option<i64>,
    /// Lane in the same roadblock with `lane_index + 1`.
    pub right_neighbor: Option<i64>,
}

/// A lane connector (`lane_connectors` row; polygon from
/// `gen_lane_connectors_scaled_width_polygons`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LaneConnector {
    /// `fid`; `traffic_light_status.lane_connector_id` refers to it.
    pub fid: i64,
    /// Parent roadblock connector, `lane_group_connector_fid`.
    pub roadblock_connector_fid: i64,
    /// Lane traffic comes from (`exit_lane_fid`, the devkit's "incoming edge").
    pub exit_lane_fid: i64,
    /// Lane traffic goes to (`entry_lane_fid`, the devkit's "outgoing edge").
    pub entry_lane_fid: i64,
    /// Centreline from `baseline_paths.lane_connector_fid`.
    pub centerline: Vec<Point2>,
    /// Left boundary.
    pub left_boundary: Vec<Point2>,
    /// Right boundary.
    pub right_boundary: Vec<Point2>,
    /// Scaled-width polygon.
    pub polygon: Polygon,
    /// `speed_limit_mps`, `None` when NULL/NaN.
    pub speed_limit_mps: Option<f64>,
    /// True iff `traffic_light_stop_line_fids` is non-empty.
    pub has_traffic_light: bool,
    /// `traffic_light_stop_line_fids`: the `stop_polygons` fids of its traffic light (the
    /// devkit's `LaneConnector.stop_lines` candidates), in stored order.
    pub stop_line_fids: Vec<i64>,
    /// `intersection_fid`, if any.
    pub intersection_fid: Option<i64>,
    /// `turn_type_fid`, if any.
    pub turn_type_fid: Option<i64>,
}

/// A roadblock (`lane_groups_polygons` row).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Roadblock {
    /// `fid`.
    pub fid: i64,
    /// Polygon.
    pub polygon: Polygon,
    /// Lanes with this `lane_group_fid`, ordered by lane_index.
    pub lane_fids: Vec<i64>,
    /// Roadblock connectors with `to_lane_group_fid` == fid.
    pub incoming: Vec<i64>,
    /// Roadblock connectors with `from_lane_group_fid` == fid.
    pub outgoing: Vec<i64>,
}

/// A roadblock connector (`lane_group_connectors` row).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RoadblockConnector {
    /// `fid`.
    pub fid: i64,
    /// Polygon.
    pub polygon: Polygon,
    /// `from_lane_group_fid`.
    pub from_roadblock_fid: i64,
    /// `to_lane_group_fid`.
    pub to_roadblock_fid: i64,
    /// Lane connectors with this `lane_group_connector_fid`.
    pub connector_fids: Vec<i64>,
    /// `intersection_fid`, if any.
    pub intersection_fid: Option<i64>,
}

/// Kinds of polygonal map elements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum PolygonKind {
    /// `crosswalks`
    Crosswalk = 0,
    /// `stop_polygons`
    StopLine = 1,
    /// `intersections`
    Intersection = 2,
    /// `carpark_areas`
    CarPark = 3,
    /// `walkways`
    Walkway = 4,
    /// `generic_drivable_areas`
    GenericDrivable = 5,
    /// `road_segments`
    RoadSegment = 6,
}

impl PolygonKind {
    /// All kinds, in layer order.
    pub const ALL: [PolygonKind; 7] = [
        PolygonKind::Crosswalk,
        PolygonKind::StopLine,
        PolygonKind::Intersection,
        PolygonKind::CarPark,
        PolygonKind::Walkway,
        PolygonKind::GenericDrivable,
        PolygonKind::RoadSegment,
    ];

    /// The GeoPackage layer this kind is read from.
    pub fn layer(&self) -> &'static str {
        match self {
            PolygonKind::Crosswalk => "crosswalks",
            PolygonKind::StopLine => "stop_polygons",
            PolygonKind::Intersection => "intersections",
            PolygonKind::CarPark => "carpark_areas",
            PolygonKind::Walkway => "walkways",
            PolygonKind::GenericDrivable => "generic_drivable_areas",
            PolygonKind::RoadSegment => "road_segments",
        }
    }

    /// True for the layers the devkit unions into the drivable area.
    pub fn is_drivable(&self) -> bool {
        matches!(
            self,
            PolygonKind::Intersection
                | PolygonKind::CarPark
                | PolygonKind::GenericDrivable
                | PolygonKind::RoadSegment
        )
    }

    /// True for the kinds that are selectable map elements in the features (SPEC §3).
    pub fn is_feature_element(&self) -> bool {
        matches!(
            self,
            PolygonKind::Crosswalk
                | PolygonKind::StopLine
                | PolygonKind::Intersection
                | PolygonKind::CarPark
                | PolygonKind::Walkway
        )
    }
}

/// A polygonal element (crosswalk, stop line, intersection, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct MapPolygon {
    /// Which layer it comes from.
    pub kind: PolygonKind,
    /// `fid` within that layer.
    pub fid: i64,
    /// Geometry.
    pub polygon: Polygon,
    /// `stop_polygon_type_fid` for stop lines, `intersection_type_fid` for intersections.
    pub type_fid: Option<i64>,
}

/// The whole vector map of one location, projected to its UTM zone.
#[derive(Debug, Clone, Default)]
pub struct MapModel {
    /// Location name, e.g. `us-nv-las-vegas-strip`.
    pub location: String,
    /// Map version folder, e.g. `9.15.1915`.
    pub version: String,
    /// Projected CRS (EPSG code of the UTM zone).
    pub epsg: u32,
    /// Lanes, sorted by fid.
    pub lanes: Vec<Lane>,
    /// Lane connectors, sorted by fid.
    pub connectors: Vec<LaneConnector>,
    /// Roadblocks, sorted by fid.
    pub roadblocks: Vec<Roadblock>,
    /// Roadblock connectors, sorted by fid.
    pub roadblock_connectors: Vec<RoadblockConnector>,
    /// Polygons of every kind, sorted by (kind, fid).
    pub polygons: Vec<MapPolygon>,
    /// fid -> index into `lanes`.
    pub lane_by_fid: HashMap<i64, usize>,
    /// fid -> index into `connectors`.
    pub connector_by_fid: HashMap<i64, usize>,
    /// fid -> index into `roadblocks`.
    pub roadblock_by_fid: HashMap<i64, usize>,
    /// fid -> index into `roadblock_connectors`.
    pub roadblock_connector_by_fid: HashMap<i64, usize>,
}

impl MapModel {
    /// Rebuilds the fid lookup tables after the vectors were filled or sorted.
    pub fn rebuild_lookups(&mut self) {
        self.lane_by_fid = self
            .lanes
            .iter()
            .enumerate()
            .map(|(i, l)| (l.fid, i))
            .collect();
        self.connector_by_fid = self
            .connectors
            .iter()
            .enumerate()
            .map(|(i, c)| (c.fid, i))
            .collect();
        self.roadblock_by_fid = self
            .roadblocks
            .iter()
            .enumerate()
            .map(|(i, r)| (r.fid, i))
            .collect();
        self.roadblock_connector_by_fid = self
            .roadblock_connectors
            .iter()
            .enumerate()
            .map(|(i, r)| (r.fid, i))
            .collect();
    }

    /// The lane with this fid.
    pub fn lane(&self, fid: i64) -> Option<&Lane> {
        self.lane_by_fid.get(&fid).map(|&i| &self.lanes[i])
    }

    /// The lane connector with this fid.
    pub fn connector(&self, fid: i64) -> Option<&LaneConnector> {
        self.connector_by_fid
            .get(&fid)
            .map(|&i| &self.connectors[i])
    }
}
