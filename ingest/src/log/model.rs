//! Plain data read from one nuPlan log DB, indexed for fast feature computation.
//!
//! All positions are in the map's UTM frame (metres); times are integer microseconds; the
//! sample clock is `lidar_pc.timestamp` (nuplan-format §1.4).

use crate::map::TrafficLightStatus;
use crate::token::Token;

/// Track categories, devkit `TrackedObjectType` order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Category {
    /// `vehicle`
    Vehicle = 0,
    /// `pedestrian`
    Pedestrian = 1,
    /// `bicycle`
    Bicycle = 2,
    /// `traffic_cone`
    TrafficCone = 3,
    /// `barrier`
    Barrier = 4,
    /// `czone_sign`
    CzoneSign = 5,
    /// `generic_object`
    GenericObject = 6,
}

impl Category {
    /// The seven nuPlan category names in enum order.
    pub const ALL: [Category; 7] = [
        Category::Vehicle,
        Category::Pedestrian,
        Category::Bicycle,
        Category::TrafficCone,
        Category::Barrier,
        Category::CzoneSign,
        Category::GenericObject,
    ];

    /// Parses a `category.name`.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|c| c.name() == s)
    }

    /// The `category.name` text.
    pub fn name(&self) -> &'static str {
        match self {
            Category::Vehicle => "vehicle",
            Category::Pedestrian => "pedestrian",
            Category::Bicycle => "bicycle",
            Category::TrafficCone => "traffic_cone",
            Category::Barrier => "barrier",
            Category::CzoneSign => "czone_sign",
            Category::GenericObject => "generic_object",
        }
    }

    /// Vehicles, pedestrians and bicycles move and get futures; the rest are static objects.
    pub fn is_agent(&self) -> bool {
        matches!(
            self,
            Category::Vehicle | Category::Pedestrian | Category::Bicycle
        )
    }
}

/// The `log` row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LogMeta {
    /// `log.token`.
    pub token: Token,
    /// Log name = DB file stem.
    pub log_name: String,
    /// `vehicle_name`.
    pub vehicle_name: String,
    /// `date`.
    pub date: String,
    /// `timestamp` (µs).
    pub timestamp_us: i64,
    /// `logfile`.
    pub logfile: String,
    /// `location` (city label).
    pub location: String,
    /// Map location name from `map_version` with any `.gpkg` suffix stripped.
    pub map_name: String,
}

/// An ego state as the devkit builds it for one lidar_pc (rear axle, nuplan-format §1.5).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EgoState {
    /// UTM x of the rear axle.
    pub x: f64,
    /// UTM y of the rear axle.
    pub y: f64,
    /// Heading from the quaternion with pyquaternion's yaw formula.
    pub heading: f64,
    /// Body-frame longitudinal velocity.
    pub vx: f64,
    /// Body-frame lateral velocity.
    pub vy: f64,
    /// Body-frame longitudinal acceleration.
    pub ax: f64,
    /// Body-frame lateral acceleration.
    pub ay: f64,
    /// Yaw rate (`angular_rate_z`).
    pub yaw_rate: f64,
}

/// One lidar_pc row (the 20 Hz sample clock) with its linked ego pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// `lidar_pc.token`.
    pub token: Token,
    /// `lidar_pc.timestamp` (µs), the sample time.
    pub timestamp_us: i64,
    /// Index into `LogData::scenes`.
    pub scene: u32,
    /// Ego state from the joined `ego_pose` row.
    pub ego: EgoState,
}

/// A 2-D pose.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Pose2 {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// heading, radians.
    pub heading: f64,
}

/// One scene row.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// `scene.token`.
    pub token: Token,
    /// `scene.name`; scenes are ordered by it.
    pub name: String,
    /// Goal from `goal_ego_pose_token`, `None` when NULL or dangling.
    pub goal: Option<Pose2>,
    /// `roadblock_ids` split on whitespace and commas.
    pub roadblock_ids: Vec<i64>,
}

/// One track (object identity across frames).
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// `track.token`.
    pub token: Token,
    /// Category from `track.category_token -> category.name`.
    pub category: Category,
    /// `track.width`.
    pub width: f64,
    /// `track.length`.
    pub length: f64,
    /// `track.height`.
    pub height: f64,
}

/// One lidar_box row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedBox {
    /// Index into `LogData::frames`.
    pub frame: u32,
    /// Index into `LogData::tracks`.
    pub track: u32,
    /// Box centre x (UTM).
    pub x: f64,
    /// Box centre y (UTM).
    pub y: f64,
    /// Global yaw.
    pub yaw: f64,
    /// Global velocity x.
    pub vx: f64,
    /// Global velocity y.
    pub vy: f64,
    /// Box width.
    pub width: f64,
    /// Box length.
    pub length: f64,
    /// Box height.
    pub height: f64,
    /// Rank of the row in `lidar_box` scan (rowid) order: the order SQLite returns a frame's
    /// objects to the devkit, which its IDM agents are built and updated in.
    pub row: u32,
}

/// One traffic_light_status row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrafficLight {
    /// Index into `LogData::frames`.
    pub frame: u32,
    /// `lane_connector_id` = `lane_connectors.fid`.
    pub connector_fid: i64,
    /// Status.
    pub status: TrafficLightStatus,
}

/// One scenario_tag row.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioTag {
    /// Index into `LogData::frames`.
    pub frame: u32,
    /// Tag type text.
    pub kind: String,
}

/// Everything the pipeline needs from one log, sorted and indexed.
///
/// `frames` are sorted by timestamp; `boxes` and `traffic_lights` are sorted by frame and
/// `frame_boxes[i]` / `frame_lights[i]` give the half-open range of frame i.
#[derive(Debug, Clone, Default)]
pub struct LogData {
    /// The log row.
    pub meta: LogMeta,
    /// Scenes ordered by name.
    pub scenes: Vec<Scene>,
    /// lidar_pc frames ordered by timestamp.
    pub frames: Vec<Frame>,
    /// Tracks (order = first appearance in `boxes`).
    pub tracks: Vec<Track>,
    /// Boxes sorted by (frame, track).
    pub boxes: Vec<TrackedBox>,
    /// Per frame, range into `boxes`.
    pub frame_boxes: Vec<std::ops::Range<u32>>,
    /// Traffic-light rows sorted by (frame, connector fid).
    pub traffic_lights: Vec<TrafficLight>,
    /// Per frame, range into `traffic_lights`.
    pub frame_lights: Vec<std::ops::Range<u32>>,
    /// Scenario tags sorted by (frame, kind).
    pub tags: Vec<ScenarioTag>,
}

impl LogData {
    /// Boxes of frame `i`.
    pub fn boxes_of(&self, frame: usize) -> &[TrackedBox] {
        let r = &self.frame_boxes[frame];
        &self.boxes[r.start as usize..r.end as usize]
    }

    /// Traffic-light rows of frame `i`.
    pub fn lights_of(&self, frame: usize) -> &[TrafficLight] {
        let r = &self.frame_lights[frame];
        &self.traffic_lights[r.start as usize..r.end as usize]
    }

    /// Index of the frame with this lidar_pc token.
    pub fn frame_index(&self, token: &Token) -> Option<usize> {
        self.frames.iter().position(|f| &f.token == token)
    }

    /// Recomputes `frame_boxes` and `frame_lights` from sorted `boxes` / `traffic_lights`.
    pub fn rebuild_ranges(&mut self) {
        self.frame_boxes = ranges(self.frames.len(), self.boxes.iter().map(|b| b.frame));
        self.frame_lights = ranges(
            self.frames.len(),
            self.traffic_lights.iter().map(|l| l.frame),
        );
    }
}

fn ranges(n: usize, keys: impl Iterator<Item = u32>) -> Vec<std::ops::Range<u32>> {
    let mut out = vec![0..0; n];
    let mut count = vec![0u32; n];
    for k in keys {
        count[k as usize] += 1;
    }
    let mut start = 0u32;
    for (i, c) in count.iter().enumerate() {
        out[i] = start..start + c;
        start += c;
    }
    out
}
