//! The shard schema: column names, Arrow types, fixed-size list lengths and the quantisation
//! scales that are part of the on-disk format (bump [`SCHEMA_VERSION`] when any of it changes).
//!
//! Quantisation (stored → delivered): positions and sizes are i16 centimetres (±327.67 m),
//! headings i16 at 1e-4 rad (values outside ±3.1416 are first wrapped to (−π, π], so the
//! stored range is ±31416 and decoding then re-encoding is the identity), velocities i16 cm/s. Masks are Arrow
//! boolean bitmaps, categories u8, ids u32, KNN indices u16. Derived channels (cos/sin, t,
//! category expansion, map geometry) are not stored; the loader computes them.

use std::sync::Arc;

use arrow_schema::{DataType, Field, Schema};
use carp_features::FeatureConfig;

use crate::batch::Dims;

/// Version of the shard layout; a cache with another version is refused.
pub const SCHEMA_VERSION: u32 = 1;
/// Bump when feature semantics or the encoding change without a config change.
pub const CODE_VERSION: u32 = 1;
/// Schema metadata key carrying [`SCHEMA_VERSION`].
pub const SCHEMA_VERSION_KEY: &str = "carp.schema_version";

/// Scale of positions and sizes: stored value = round(metres × 100).
pub const POS_SCALE: f64 = 100.0;
/// Scale of headings: stored value = round(radians × 10⁴) after wrapping to (−π, π].
pub const HEADING_SCALE: f64 = 10_000.0;
/// Scale of velocities: stored value = round(m/s × 100).
pub const VEL_SCALE: f64 = 100.0;
/// Largest stored heading magnitude (round(π × 10⁴)).
pub const MAX_HEADING_Q: i16 = 31_416;

/// Per-channel scales of a stored pose (x, y, heading, vx, vy).
pub const POSE_SCALES: [f64; 5] = [POS_SCALE, POS_SCALE, HEADING_SCALE, VEL_SCALE, VEL_SCALE];
/// Per-channel scales of a static object (x, y, heading, length, width).
pub const STATIC_SCALES: [f64; 5] = [POS_SCALE, POS_SCALE, HEADING_SCALE, POS_SCALE, POS_SCALE];
/// Per-channel scales of a future pose / route point (x, y, heading).
pub const FUT_SCALES: [f64; 3] = [POS_SCALE, POS_SCALE, HEADING_SCALE];
/// Per-channel scales of an agent size (length, width).
pub const SIZE_SCALES: [f64; 2] = [POS_SCALE, POS_SCALE];

/// Column names, in schema order.
pub mod col {
    /// Scenario token (hex).
    pub const TOKEN: &str = "token";
    /// Log name.
    pub const LOG_NAME: &str = "log_name";
    /// Map location.
    pub const LOCATION: &str = "location";
    /// Scenario type.
    pub const SCENARIO_TYPE: &str = "scenario_type";
    /// Anchor timestamp, µs.
    pub const TIMESTAMP_US: &str = "timestamp_us";
    /// Anchor pose (f64 x, y, heading).
    pub const ANCHOR: &str = "anchor";
    /// [H1, 5] i16.
    pub const EGO_HISTORY: &str = "ego_history";
    /// [H1] bool.
    pub const EGO_HISTORY_VALID: &str = "ego_history_valid";
    /// [T, 3] i16.
    pub const EGO_FUTURE: &str = "ego_future";
    /// [T] bool.
    pub const EGO_FUTURE_VALID: &str = "ego_future_valid";
    /// [T10, 3] i16.
    pub const EGO_FUTURE_EVAL: &str = "ego_future_eval";
    /// [T10] bool.
    pub const EGO_FUTURE_EVAL_VALID: &str = "ego_future_eval_valid";
    /// [N, H1, 5] i16.
    pub const AGENTS_HISTORY: &str = "agents_history";
    /// [N, H1] bool.
    pub const AGENTS_HISTORY_VALID: &str = "agents_history_valid";
    /// [N, 2] i16.
    pub const AGENTS_SIZE: &str = "agents_size";
    /// [N] u8.
    pub const AGENTS_CATEGORY: &str = "agents_category";
    /// [N, T, 3] i16.
    pub const AGENTS_FUTURE: &str = "agents_future";
    /// [N, T] bool.
    pub const AGENTS_FUTURE_VALID: &str = "agents_future_valid";
    /// [S, 5] i16.
    pub const STATIC_OBJECTS: &str = "static_objects";
    /// [S] u8.
    pub const STATIC_CATEGORY: &str = "static_category";
    /// [S] bool.
    pub const STATIC_VALID: &str = "static_valid";
    /// [M] u32.
    pub const MAP_LANE_IDS: &str = "map_lane_ids";
    /// [M] u8.
    pub const MAP_LANE_TRAFFIC_LIGHT: &str = "map_lane_traffic_light";
    /// [M] bool.
    pub const MAP_LANE_ON_ROUTE: &str = "map_lane_on_route";
    /// [P] u32.
    pub const MAP_POLYGON_IDS: &str = "map_polygon_ids";
    /// [L, R, 3] i16.
    pub const ROUTES: &str = "routes";
    /// [L, R] bool.
    pub const ROUTES_POINT_VALID: &str = "routes_point_valid";
    /// [L] bool.
    pub const ROUTES_VALID: &str = "routes_valid";
    /// [L, E] u32.
    pub const ROUTE_ELEMENT_IDS: &str = "route_element_ids";
    /// i16.
    pub const MODE_LAT: &str = "mode_lat";
    /// i16.
    pub const MODE_LON: &str = "mode_lon";
    /// i16.
    pub const MODE: &str = "mode";
    /// [T, Ka] u16.
    pub const KNN_AGENTS: &str = "knn_agents";
    /// [T, Km] u16.
    pub const KNN_MAP: &str = "knn_map";
}

/// Sizes of every stored array, derived from a feature config.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Tensor dims.
    pub dims: Dims,
    /// E = route_max_elements.
    pub route_elements: usize,
}

impl Layout {
    /// Layout for a feature config.
    pub fn new(cfg: &FeatureConfig) -> Self {
        Self {
            dims: Dims::from_config(cfg),
            route_elements: cfg.route_max_elements,
        }
    }
}

/// The element field of every fixed-size list column (non-nullable `item`).
pub fn item_field(dt: DataType) -> Arc<Field> {
    Arc::new(Field::new("item", dt, false))
}

fn fsl(name: &str, dt: DataType, len: usize) -> Field {
    Field::new(
        name,
        DataType::FixedSizeList(item_field(dt), len as i32),
        false,
    )
}

/// The Arrow schema of a shard for this layout. The schema carries [`SCHEMA_VERSION`] as metadata.
pub fn shard_schema(l: &Layout) -> Schema {
    use DataType::*;
    let d = &l.dims;
    let fields = vec![
        Field::new(col::TOKEN, Utf8, false),
        Field::new(col::LOG_NAME, Utf8, false),
        Field::new(col::LOCATION, Utf8, false),
        Field::new(col::SCENARIO_TYPE, Utf8, false),
        Field::new(col::TIMESTAMP_US, Int64, false),
        fsl(col::ANCHOR, Float64, 3),
        fsl(col::EGO_HISTORY, Int16, d.h1 * 5),
        fsl(col::EGO_HISTORY_VALID, Boolean, d.h1),
        fsl(col::EGO_FUTURE, Int16, d.t * 3),
        fsl(col::EGO_FUTURE_VALID, Boolean, d.t),
        fsl(col::EGO_FUTURE_EVAL, Int16, d.t10 * 3),
        fsl(col::EGO_FUTURE_EVAL_VALID, Boolean, d.t10),
        fsl(col::AGENTS_HISTORY, Int16, d.n * d.h1 * 5),
        fsl(col::AGENTS_HISTORY_VALID, Boolean, d.n * d.h1),
        fsl(col::AGENTS_SIZE, Int16, d.n * 2),
        fsl(col::AGENTS_CATEGORY, UInt8, d.n),
        fsl(col::AGENTS_FUTURE, Int16, d.n * d.t * 3),
        fsl(col::AGENTS_FUTURE_VALID, Boolean, d.n * d.t),
        fsl(col::STATIC_OBJECTS, Int16, d.s * 5),
        fsl(col::STATIC_CATEGORY, UInt8, d.s),
        fsl(col::STATIC_VALID, Boolean, d.s),
        fsl(col::MAP_LANE_IDS, UInt32, d.m),
        fsl(col::MAP_LANE_TRAFFIC_LIGHT, UInt8, d.m),
        fsl(col::MAP_LANE_ON_ROUTE, Boolean, d.m),
        fsl(col::MAP_POLYGON_IDS, UInt32, d.p),
        fsl(col::ROUTES, Int16, d.l * d.r * 3),
        fsl(col::ROUTES_POINT_VALID, Boolean, d.l * d.r),
        fsl(col::ROUTES_VALID, Boolean, d.l),
        fsl(col::ROUTE_ELEMENT_IDS, UInt32, d.l * l.route_elements),
        Field::new(col::MODE_LAT, Int16, false),
        Field::new(col::MODE_LON, Int16, false),
        Field::new(col::MODE, Int16, false),
        fsl(col::KNN_AGENTS, UInt16, d.t * d.ka),
        fsl(col::KNN_MAP, UInt16, d.t * d.km),
    ];
    let meta: std::collections::HashMap<String, String> =
        [(SCHEMA_VERSION_KEY.to_string(), SCHEMA_VERSION.to_string())]
            .into_iter()
            .collect();
    Schema::new_with_metadata(fields, meta)
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(h: f64) -> f64 {
    use std::f64::consts::PI;
    let mut a = (h + PI).rem_euclid(2.0 * PI) - PI;
    if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

/// Quantises one value to i16 at `scale`; `None` when not finite or out of range.
pub fn quantize(v: f32, scale: f64) -> Option<i16> {
    let q = (v as f64 * scale).round();
    if q.is_finite() && q >= i16::MIN as f64 && q <= i16::MAX as f64 {
        Some(q as i16)
    } else {
        None
    }
}

/// The delivered value of a stored i16 at `scale`.
pub fn dequantize(q: i16, scale: f64) -> f32 {
    (q as f64 / scale) as f32
}
