//! The carp topic convention for MCAP recordings (see `docs/mcap-convention.md`).
//!
//! All carp messages are JSON (`message encoding json`, `schema encoding jsonschema`), in the map
//! frame `map` = the location's UTM zone (metres), stamped in log time with a Foxglove-style
//! `timestamp {sec, nsec}`; the MCAP `log_time` of every message equals that timestamp in ns.
//!
//! | topic | schema | content |
//! |---|---|---|
//! | `/ego/pose` (required) | `foxglove.PoseInFrame` + `ego` extension, or `carp.EgoState` | one per frame, 20 Hz, strictly increasing time |
//! | `/objects` | `carp.TrackedObjects` | boxes of one frame (stamp = an ego stamp) |
//! | `/traffic_lights` | `carp.TrafficLights` | connector states of one frame |
//! | `/scenario_tags` | `carp.ScenarioTags` | tags of one frame (optional) |
//! | `/scenes` | `carp.Scene` | scene token, name, goal, route (optional) |
//! | metadata `carp.log` | MCAP metadata record | log_name, log_token, vehicle_name, date, timestamp_us, logfile, location, map_name |
//!
//! Visual topics the export adds (`/map`, `/agents`, `/tf`, `/traffic_lights/markers`,
//! trajectories, `/metrics`) are ignored by ingest (counted in the read stats).

use serde::{Deserialize, Serialize};

/// Required ego topic.
pub const TOPIC_EGO: &str = "/ego/pose";
/// Tracked objects topic.
pub const TOPIC_OBJECTS: &str = "/objects";
/// Traffic-light states topic.
pub const TOPIC_TRAFFIC_LIGHTS: &str = "/traffic_lights";
/// Scenario tags topic (optional).
pub const TOPIC_TAGS: &str = "/scenario_tags";
/// Scene records topic (optional).
pub const TOPIC_SCENES: &str = "/scenes";
/// Latched map scene (visual only).
pub const TOPIC_MAP: &str = "/map";
/// Map → ego transform (visual only).
pub const TOPIC_TF: &str = "/tf";
/// Agent cubes (visual only).
pub const TOPIC_AGENTS: &str = "/agents";
/// Coloured traffic-light connectors (visual only, needs the map).
pub const TOPIC_LIGHT_MARKERS: &str = "/traffic_lights/markers";
/// Rollout metrics (`carp.Metrics`).
pub const TOPIC_METRICS: &str = "/metrics";
/// Name of the MCAP metadata record carrying the log row.
pub const METADATA_LOG: &str = "carp.log";
/// Fixed frame id of the map (UTM).
pub const FRAME_MAP: &str = "map";
/// Frame id of the ego rear axle.
pub const FRAME_EGO: &str = "ego";

/// Foxglove `time` / carp `timestamp`: seconds and nanoseconds since the epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Stamp {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds, 0..1e9.
    pub nsec: u32,
}

impl Stamp {
    /// From nuPlan microseconds; `None` for negative times (MCAP log time is unsigned).
    pub fn from_us(us: i64) -> Option<Stamp> {
        (us >= 0).then(|| Stamp {
            sec: (us / 1_000_000) as u64,
            nsec: (us % 1_000_000) as u32 * 1000,
        })
    }

    /// To microseconds (sub-µs nanoseconds are floored); `None` on overflow or nsec ≥ 1e9.
    pub fn to_us(self) -> Option<i64> {
        if self.nsec >= 1_000_000_000 {
            return None;
        }
        let s = i64::try_from(self.sec).ok()?.checked_mul(1_000_000)?;
        s.checked_add(i64::from(self.nsec / 1000))
    }

    /// MCAP log time in nanoseconds.
    pub fn to_ns(self) -> u64 {
        self.sec * 1_000_000_000 + u64::from(self.nsec)
    }
}

/// Foxglove `Vector3` / `Point3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Vec3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// Foxglove `Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quat {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quat {
    /// Rotation about +z by `yaw` radians.
    pub fn from_yaw(yaw: f64) -> Quat {
        let (s, c) = (yaw / 2.0).sin_cos();
        Quat {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }
}

/// Foxglove `Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose3 {
    /// Position.
    pub position: Vec3,
    /// Orientation.
    pub orientation: Quat,
}

impl Pose3 {
    /// A planar pose at height 0.
    pub fn planar(x: f64, y: f64, yaw: f64) -> Pose3 {
        Pose3 {
            position: Vec3 { x, y, z: 0.0 },
            orientation: Quat::from_yaw(yaw),
        }
    }
}

/// carp's `ego` extension of `foxglove.PoseInFrame` (fields of `carp.EgoState` without x, y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EgoExt {
    /// lidar_pc token, lowercase hex.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub token: Option<String>,
    /// Scene token, lowercase hex.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene_token: Option<String>,
    /// Heading, rad.
    pub heading: f64,
    /// Body-frame longitudinal velocity.
    pub vx: f64,
    /// Body-frame lateral velocity.
    pub vy: f64,
    /// Body-frame longitudinal acceleration.
    pub ax: f64,
    /// Body-frame lateral acceleration.
    pub ay: f64,
    /// Yaw rate.
    pub yaw_rate: f64,
}

/// `foxglove.PoseInFrame` message with the optional carp `ego` extension.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseInFrameMsg {
    /// Log time.
    pub timestamp: Stamp,
    /// Frame of the pose (`map`).
    pub frame_id: String,
    /// Rear-axle pose.
    pub pose: Pose3,
    /// Full ego state, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ego: Option<EgoExt>,
}

/// `carp.EgoState` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EgoStateMsg {
    /// Log time.
    pub timestamp: Stamp,
    /// UTM x of the rear axle.
    pub x: f64,
    /// UTM y of the rear axle.
    pub y: f64,
    /// Heading, velocities, accelerations and tokens.
    #[serde(flatten)]
    pub state: EgoExt,
}

/// Track-level size of an object (the nuPlan `track` row).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackSize {
    /// Length, m.
    pub length: f64,
    /// Width, m.
    pub width: f64,
    /// Height, m.
    pub height: f64,
}

/// One object of `carp.TrackedObjects`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectMsg {
    /// Stable track id.
    pub id: String,
    /// One of the seven nuPlan category names.
    pub class: String,
    /// Box centre x.
    pub x: f64,
    /// Box centre y.
    pub y: f64,
    /// Global yaw.
    pub yaw: f64,
    /// Global velocity x.
    pub vx: f64,
    /// Global velocity y.
    pub vy: f64,
    /// Box length.
    pub length: f64,
    /// Box width.
    pub width: f64,
    /// Box height.
    pub height: f64,
    /// Track-level size, when it differs from or should override the box size.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track_size: Option<TrackSize>,
}

/// `carp.TrackedObjects` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackedObjectsMsg {
    /// Frame time (must equal an `/ego/pose` stamp).
    pub timestamp: Stamp,
    /// Objects of the frame.
    pub objects: Vec<ObjectMsg>,
}

/// One entry of `carp.TrafficLights`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LightMsg {
    /// `lane_connectors.fid`.
    pub lane_connector_id: i64,
    /// `green`, `yellow`, `red` or `unknown`.
    pub status: String,
}

/// `carp.TrafficLights` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrafficLightsMsg {
    /// Frame time (must equal an `/ego/pose` stamp).
    pub timestamp: Stamp,
    /// Connector states.
    pub lights: Vec<LightMsg>,
}

/// `carp.ScenarioTags` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioTagsMsg {
    /// Frame time (must equal an `/ego/pose` stamp).
    pub timestamp: Stamp,
    /// Tag types.
    pub tags: Vec<String>,
}

/// Goal of a `carp.Scene`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GoalMsg {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// heading, rad.
    pub heading: f64,
}

/// `carp.Scene` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneMsg {
    /// Time of the scene's first frame.
    pub timestamp: Stamp,
    /// Scene token, lowercase hex.
    pub token: String,
    /// Scene name.
    pub name: String,
    /// Goal pose, `null` when the scene has none.
    #[serde(default)]
    pub goal: Option<GoalMsg>,
    /// Route roadblock ids.
    pub roadblock_ids: Vec<i64>,
}

/// `carp.Metrics` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsMsg {
    /// Time the metrics refer to.
    pub timestamp: Stamp,
    /// Scenario token or name.
    pub scenario: String,
    /// Metric name → value (sorted by name).
    pub values: std::collections::BTreeMap<String, f64>,
}

/// Deterministic 8-byte token for recordings that carry none: blake3 of the parts joined by `:`.
pub fn derived_token(parts: &[&str]) -> crate::token::Token {
    let h = blake3::hash(parts.join(":").as_bytes());
    crate::token::Token(h.as_bytes()[..8].to_vec())
}

/// Track token of an object id: the decoded bytes when the id is non-empty lowercase hex of even
/// length (ids exported from a DB are track tokens), else [`derived_token`] of `track:<id>`.
pub fn track_token(id: &str) -> crate::token::Token {
    let is_hex = !id.is_empty()
        && id.len().is_multiple_of(2)
        && id
            .bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
    match is_hex {
        true => crate::token::Token::from_hex(id).unwrap_or_default(),
        false => derived_token(&["track", id]),
    }
}
