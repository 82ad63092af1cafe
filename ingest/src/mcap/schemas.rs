//! JSON Schema texts (schema encoding `jsonschema`) for the Foxglove well-known messages and the
//! carp recording messages this module writes and reads.
//!
//! The Foxglove schemas follow the field names and types of Foxglove's published JSON schemas
//! (`foxglove.SceneUpdate`, `foxglove.FrameTransform`, `foxglove.PoseInFrame`,
//! `foxglove.PosesInFrame`); `SceneEntity` lists only the primitive arrays carp writes (`cubes`,
//! `lines`) in full and the others as arrays of objects. Every schema names its `required`
//! top-level fields so an independent reader can check messages against it.

use serde_json::{Value, json};

/// Schema name of the Foxglove scene update (entities with cubes and lines).
pub const SCENE_UPDATE: &str = "foxglove.SceneUpdate";
/// Schema name of the Foxglove frame transform (`/tf`).
pub const FRAME_TRANSFORM: &str = "foxglove.FrameTransform";
/// Schema name of the Foxglove timestamped pose (`/ego/pose`).
pub const POSE_IN_FRAME: &str = "foxglove.PoseInFrame";
/// Schema name of the Foxglove pose list (trajectory topics).
pub const POSES_IN_FRAME: &str = "foxglove.PosesInFrame";
/// Schema name of the carp ego state (alternative schema for `/ego/pose`).
pub const CARP_EGO_STATE: &str = "carp.EgoState";
/// Schema name of the carp tracked-object list (`/objects`).
pub const CARP_TRACKED_OBJECTS: &str = "carp.TrackedObjects";
/// Schema name of the carp traffic-light list (`/traffic_lights`).
pub const CARP_TRAFFIC_LIGHTS: &str = "carp.TrafficLights";
/// Schema name of the carp scenario tags (`/scenario_tags`).
pub const CARP_SCENARIO_TAGS: &str = "carp.ScenarioTags";
/// Schema name of the carp scene record (`/scenes`).
pub const CARP_SCENE: &str = "carp.Scene";
/// Schema name of the carp metrics record (`/metrics`).
pub const CARP_METRICS: &str = "carp.Metrics";

fn number(desc: &str) -> Value {
    json!({"type": "number", "description": desc})
}

fn integer(desc: &str) -> Value {
    json!({"type": "integer", "description": desc})
}

fn string(desc: &str) -> Value {
    json!({"type": "string", "description": desc})
}

fn time(title: &str, desc: &str) -> Value {
    json!({
        "type": "object", "title": title, "description": desc,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
        }
    })
}

fn timestamp() -> Value {
    time("time", "Timestamp of the message (log time, ns precision)")
}

fn vector3(desc: &str) -> Value {
    json!({
        "title": "foxglove.Vector3", "description": desc, "type": "object",
        "properties": {"x": number("x coordinate length"), "y": number("y coordinate length"),
                       "z": number("z coordinate length")}
    })
}

fn quaternion(desc: &str) -> Value {
    json!({
        "title": "foxglove.Quaternion", "description": desc, "type": "object",
        "properties": {"x": number("x value"), "y": number("y value"), "z": number("z value"),
                       "w": number("w value")}
    })
}

fn pose(desc: &str) -> Value {
    json!({
        "title": "foxglove.Pose", "description": desc, "type": "object",
        "properties": {
            "position": vector3("Point denoting position in 3D space"),
            "orientation": quaternion("Quaternion denoting orientation in 3D space")
        }
    })
}

fn color(desc: &str) -> Value {
    json!({
        "title": "foxglove.Color", "description": desc, "type": "object",
        "properties": {"r": number("Red value between 0 and 1"),
                       "g": number("Green value between 0 and 1"),
                       "b": number("Blue value between 0 and 1"),
                       "a": number("Alpha value between 0 and 1")}
    })
}

fn point3() -> Value {
    json!({
        "title": "foxglove.Point3", "description": "A point in 3D space", "type": "object",
        "properties": {"x": number("x coordinate position"), "y": number("y coordinate position"),
                       "z": number("z coordinate position")}
    })
}

fn cube_primitive() -> Value {
    json!({
        "title": "foxglove.CubePrimitive", "description": "A primitive representing a cube or rectangular prism",
        "type": "object",
        "properties": {
            "pose": pose("Position of the center of the cube and orientation of the cube"),
            "size": vector3("Size of the cube along each axis"),
            "color": color("Color of the cube")
        }
    })
}

fn line_primitive() -> Value {
    json!({
        "title": "foxglove.LinePrimitive", "description": "A primitive representing a series of points connected by lines",
        "type": "object",
        "properties": {
            "type": {"title": "foxglove.LineType", "description": "Drawing primitive to use for lines",
                     "oneOf": [{"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1},
                               {"title": "LINE_LIST", "const": 2}]},
            "pose": pose("Origin of lines relative to reference frame"),
            "thickness": {"type": "number", "minimum": 0, "description": "Line thickness"},
            "scale_invariant": {"type": "boolean", "description": "Indicates whether `thickness` is a fixed size in screen pixels (true), or specified in world coordinates and scales with distance from the camera (false)"},
            "points": {"type": "array", "items": point3(), "description": "Points along the line"},
            "color": color("Solid color to use for the whole line. One of `color` or `colors` must be provided."),
            "colors": {"type": "array", "items": color("Color"), "description": "Per-point colors"},
            "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}, "description": "Indices into the `points` and `colors` attribute arrays"}
        }
    })
}

fn other_primitives(desc: &str) -> Value {
    json!({"type": "array", "items": {"type": "object"}, "description": desc})
}

fn scene_entity() -> Value {
    json!({
        "title": "foxglove.SceneEntity", "description": "A visual element in a 3D scene. An entity may be composed of multiple primitives which all share the same frame of reference.",
        "type": "object",
        "properties": {
            "timestamp": timestamp(),
            "frame_id": string("Frame of reference"),
            "id": string("Identifier for the entity. A entity will replace any prior entity on the same topic with the same `id`."),
            "lifetime": time("duration", "Length of time (relative to `timestamp`) after which the entity should be automatically removed. Zero value indicates the entity should remain visible until it is replaced or deleted."),
            "frame_locked": {"type": "boolean", "description": "Whether the entity should keep its location in the fixed frame (false) or follow the frame specified in `frame_id` as it moves relative to the fixed frame (true)"},
            "metadata": {"type": "array", "description": "Additional user-provided metadata associated with the entity. Keys must be unique.",
                         "items": {"title": "foxglove.KeyValuePair", "type": "object",
                                   "properties": {"key": string("Key"), "value": string("Value")}}},
            "arrows": other_primitives("Arrow primitives"),
            "cubes": {"type": "array", "items": cube_primitive(), "description": "Cube primitives"},
            "spheres": other_primitives("Sphere primitives"),
            "cylinders": other_primitives("Cylinder primitives"),
            "lines": {"type": "array", "items": line_primitive(), "description": "Line primitives"},
            "triangles": other_primitives("Triangle list primitives"),
            "texts": other_primitives("Text primitives"),
            "models": other_primitives("Model primitives")
        }
    })
}

fn object(title: &str, desc: &str, required: &[&str], properties: Value) -> Value {
    json!({"title": title, "description": desc, "$comment": "Generated by carp (ingest/src/mcap/schemas.rs)",
           "type": "object", "properties": properties, "required": required})
}

/// `foxglove.SceneUpdate`: entity deletions and entities to add or replace.
pub fn scene_update() -> Value {
    object(
        SCENE_UPDATE,
        "An update to the entities displayed in a 3D scene",
        &["deletions", "entities"],
        json!({
            "deletions": {"type": "array", "description": "Scene entities to delete",
                "items": {"title": "foxglove.SceneEntityDeletion", "type": "object",
                    "properties": {
                        "timestamp": timestamp(),
                        "type": {"title": "foxglove.SceneEntityDeletionType",
                                 "oneOf": [{"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]},
                        "id": string("Identifier which must match if `type` is `MATCHING_ID`.")
                    }}},
            "entities": {"type": "array", "items": scene_entity(), "description": "Scene entities to add or replace"}
        }),
    )
}

/// `foxglove.FrameTransform`: a transform between two frames (here map → ego).
pub fn frame_transform() -> Value {
    object(
        FRAME_TRANSFORM,
        "A transform between two reference frames in 3D space",
        &[
            "timestamp",
            "parent_frame_id",
            "child_frame_id",
            "translation",
            "rotation",
        ],
        json!({
            "timestamp": timestamp(),
            "parent_frame_id": string("Name of the parent frame"),
            "child_frame_id": string("Name of the child frame"),
            "translation": vector3("Translation component of the transform"),
            "rotation": quaternion("Rotation component of the transform")
        }),
    )
}

fn ego_fields() -> Value {
    json!({
        "token": string("lidar_pc token (lowercase hex), optional"),
        "scene_token": string("scene token (lowercase hex), optional"),
        "heading": number("Heading of the rear axle in the map frame, rad"),
        "vx": number("Body-frame longitudinal velocity, m/s"),
        "vy": number("Body-frame lateral velocity, m/s"),
        "ax": number("Body-frame longitudinal acceleration, m/s^2"),
        "ay": number("Body-frame lateral acceleration, m/s^2"),
        "yaw_rate": number("Yaw rate, rad/s")
    })
}

/// `foxglove.PoseInFrame` with carp's optional `ego` extension (velocities, accelerations,
/// exact heading and tokens) so that one `/ego/pose` topic serves Foxglove and ingest.
pub fn pose_in_frame() -> Value {
    object(
        POSE_IN_FRAME,
        "A timestamped pose for an object or reference frame in 3D space",
        &["timestamp", "frame_id", "pose"],
        json!({
            "timestamp": timestamp(),
            "frame_id": string("Frame of reference for pose position and orientation"),
            "pose": pose("Pose in 3D space"),
            "ego": {"type": "object", "description": "carp extension: full ego state (rear axle, nuPlan conventions)",
                    "properties": ego_fields()}
        }),
    )
}

/// `foxglove.PosesInFrame`: one trajectory (list of poses) at one time.
pub fn poses_in_frame() -> Value {
    object(
        POSES_IN_FRAME,
        "An array of timestamped poses for an object or reference frame in 3D space",
        &["timestamp", "frame_id", "poses"],
        json!({
            "timestamp": timestamp(),
            "frame_id": string("Frame of reference for pose position and orientation"),
            "poses": {"type": "array", "items": pose("Pose in 3D space"), "description": "Poses in 3D space"}
        }),
    )
}

/// `carp.EgoState`: the ego state in the map (UTM) frame, an alternative to the extended pose.
pub fn carp_ego_state() -> Value {
    let mut props = ego_fields();
    props["timestamp"] = timestamp();
    props["x"] = number("UTM easting of the rear axle, m");
    props["y"] = number("UTM northing of the rear axle, m");
    object(
        CARP_EGO_STATE,
        "Ego state (rear axle) in the map frame",
        &[
            "timestamp",
            "x",
            "y",
            "heading",
            "vx",
            "vy",
            "ax",
            "ay",
            "yaw_rate",
        ],
        props,
    )
}

/// `carp.TrackedObjects`: every tracked object of one frame.
pub fn carp_tracked_objects() -> Value {
    object(
        CARP_TRACKED_OBJECTS,
        "Tracked object boxes of one frame, map (UTM) frame",
        &["timestamp", "objects"],
        json!({
            "timestamp": timestamp(),
            "objects": {"type": "array", "items": {"type": "object",
                "required": ["id", "class", "x", "y", "yaw", "vx", "vy", "length", "width", "height"],
                "properties": {
                    "id": string("Stable track id (a lowercase-hex nuPlan track token when exported from a DB)"),
                    "class": {"type": "string", "enum": ["vehicle", "pedestrian", "bicycle", "traffic_cone", "barrier", "czone_sign", "generic_object"]},
                    "x": number("Box centre easting, m"), "y": number("Box centre northing, m"),
                    "yaw": number("Global yaw, rad"),
                    "vx": number("Global velocity x, m/s"), "vy": number("Global velocity y, m/s"),
                    "length": number("Box length, m"), "width": number("Box width, m"), "height": number("Box height, m"),
                    "track_size": {"type": "object", "description": "Optional track-level size (nuPlan `track` row)",
                                   "properties": {"length": number("m"), "width": number("m"), "height": number("m")}}
                }}}
        }),
    )
}

/// `carp.TrafficLights`: lane-connector traffic-light states of one frame.
pub fn carp_traffic_lights() -> Value {
    object(
        CARP_TRAFFIC_LIGHTS,
        "Traffic-light states of one frame",
        &["timestamp", "lights"],
        json!({
            "timestamp": timestamp(),
            "lights": {"type": "array", "items": {"type": "object", "required": ["lane_connector_id", "status"],
                "properties": {
                    "lane_connector_id": integer("lane_connectors.fid of the map"),
                    "status": {"type": "string", "enum": ["green", "yellow", "red", "unknown"]}
                }}}
        }),
    )
}

/// `carp.ScenarioTags`: scenario tags attached to one frame.
pub fn carp_scenario_tags() -> Value {
    object(
        CARP_SCENARIO_TAGS,
        "Scenario tags of one frame",
        &["timestamp", "tags"],
        json!({
            "timestamp": timestamp(),
            "tags": {"type": "array", "items": {"type": "string"}, "description": "nuPlan scenario_tag types"}
        }),
    )
}

/// `carp.Scene`: one nuPlan scene (route and goal), stamped at its first frame.
pub fn carp_scene() -> Value {
    object(
        CARP_SCENE,
        "A scene: route roadblocks and goal",
        &["timestamp", "token", "name", "roadblock_ids"],
        json!({
            "timestamp": timestamp(),
            "token": string("scene token, lowercase hex"),
            "name": string("scene name"),
            "goal": {"type": ["object", "null"], "properties": {"x": number("m"), "y": number("m"), "heading": number("rad")}},
            "roadblock_ids": {"type": "array", "items": {"type": "integer"}}
        }),
    )
}

/// `carp.Metrics`: named scalar metrics at one time (closed-loop evaluation output).
pub fn carp_metrics() -> Value {
    object(
        CARP_METRICS,
        "Named scalar metrics of a rollout at one time",
        &["timestamp", "scenario", "values"],
        json!({
            "timestamp": timestamp(),
            "scenario": string("Scenario token or name the metrics belong to"),
            "values": {"type": "object", "additionalProperties": {"type": "number"},
                       "description": "Metric name -> value"}
        }),
    )
}

/// The schema text (compact JSON) for a schema name, `None` for names carp does not know.
pub fn schema_text(name: &str) -> Option<String> {
    let v = match name {
        SCENE_UPDATE => scene_update(),
        FRAME_TRANSFORM => frame_transform(),
        POSE_IN_FRAME => pose_in_frame(),
        POSES_IN_FRAME => poses_in_frame(),
        CARP_EGO_STATE => carp_ego_state(),
        CARP_TRACKED_OBJECTS => carp_tracked_objects(),
        CARP_TRAFFIC_LIGHTS => carp_traffic_lights(),
        CARP_SCENARIO_TAGS => carp_scenario_tags(),
        CARP_SCENE => carp_scene(),
        CARP_METRICS => carp_metrics(),
        _ => return None,
    };
    Some(v.to_string())
}
