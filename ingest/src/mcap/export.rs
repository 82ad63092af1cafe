//! MCAP export of a log (and later of rollouts): Foxglove well-known JSON messages for viewing
//! plus the carp convention topics so that an exported log can be ingested back.
//!
//! Files are written with zstd chunks, message indexes, chunk indexes and a summary with
//! statistics. Output is deterministic: channels and schemas are registered in first-use order,
//! JSON objects have sorted keys, nothing depends on the clock.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::{Value, json};

use super::convention::*;
use super::schemas;
use crate::error::{IngestError, Result};
use crate::log::{Category, LogData, Pose2};
use crate::map::{MapModel, Point2, TrafficLightStatus};

/// What an export wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ExportStats {
    /// Messages written, all topics.
    pub messages: u64,
    /// Messages per topic, sorted by topic.
    pub per_topic: BTreeMap<String, u64>,
    /// Size of the finished file, bytes.
    pub bytes: u64,
}

/// An MCAP file being written: log topics, trajectory topics and metrics share one file.
pub struct McapLogWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, u16>,
    sequence: BTreeMap<u16, u32>,
    stats: ExportStats,
}

fn mcap_err(path: &Path, topic: &str, e: mcap::McapError) -> IngestError {
    IngestError::Mcap {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        index: None,
        message: format!("write failed: {e}"),
    }
}

fn invalid(path: &Path, message: String) -> IngestError {
    IngestError::Invalid {
        path: path.to_path_buf(),
        message,
    }
}

impl McapLogWriter {
    /// Creates (truncates) `out` and writes the MCAP header.
    pub fn create(out: &Path) -> Result<Self> {
        let file = File::create(out).map_err(|e| IngestError::Io {
            path: out.to_path_buf(),
            message: e.to_string(),
        })?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library("carp-ingest")
            .emit_statistics(true)
            .emit_message_indexes(true)
            .emit_chunk_indexes(true)
            .emit_summary_records(true)
            .emit_summary_offsets(true)
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err(out, "", e))?;
        Ok(McapLogWriter {
            path: out.to_path_buf(),
            writer,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            sequence: BTreeMap::new(),
            stats: ExportStats::default(),
        })
    }

    fn channel(&mut self, topic: &str, schema: &'static str, latched: bool) -> Result<u16> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema_id = match self.schemas.get(schema) {
            Some(&id) => id,
            None => {
                let text = schemas::schema_text(schema).unwrap_or_default();
                let id = self
                    .writer
                    .add_schema(schema, "jsonschema", text.as_bytes())
                    .map_err(|e| mcap_err(&self.path, topic, e))?;
                self.schemas.insert(schema, id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        if latched {
            meta.insert("latching".to_string(), "1".to_string());
        }
        let id = self
            .writer
            .add_channel(schema_id, topic, "json", &meta)
            .map_err(|e| mcap_err(&self.path, topic, e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    fn write_json<T: Serialize>(
        &mut self,
        topic: &str,
        schema: &'static str,
        latched: bool,
        stamp: Stamp,
        msg: &T,
    ) -> Result<()> {
        let channel_id = self.channel(topic, schema, latched)?;
        let data = serde_json::to_vec(msg).map_err(|e| {
            invalid(
                &self.path,
                format!("topic `{topic}`: cannot encode JSON: {e}"),
            )
        })?;
        let seq = self.sequence.entry(channel_id).or_insert(0);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: *seq,
            log_time: stamp.to_ns(),
            publish_time: stamp.to_ns(),
        };
        *seq += 1;
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| mcap_err(&self.path, topic, e))?;
        self.stats.messages += 1;
        *self.stats.per_topic.entry(topic.to_string()).or_insert(0) += 1;
        Ok(())
    }

    fn stamp(&self, topic: &str, us: i64) -> Result<Stamp> {
        Stamp::from_us(us).ok_or_else(|| {
            invalid(
                &self.path,
                format!("topic `{topic}`: negative timestamp {us} µs cannot be an MCAP log time"),
            )
        })
    }

    /// Writes frames `frames` of `log` (and the map once, latched at the first frame, when
    /// given): `/map`, `/tf`, `/ego/pose`, `/objects`, `/agents`, `/traffic_lights`,
    /// `/traffic_lights/markers`, `/scenario_tags`, `/scenes` and the `carp.log` metadata.
    pub fn write_log(
        &mut self,
        log: &LogData,
        map: Option<&MapModel>,
        frames: Range<usize>,
    ) -> Result<()> {
        if frames.is_empty() || frames.end > log.frames.len() {
            return Err(invalid(
                &self.path,
                format!(
                    "frame range {frames:?} is empty or outside the log's {} frames",
                    log.frames.len()
                ),
            ));
        }
        self.write_log_metadata(log)?;
        let scene_start = scene_first_frames(log, &frames);
        let mut tags_by_frame: BTreeMap<u32, Vec<String>> = BTreeMap::new();
        for t in &log.tags {
            tags_by_frame
                .entry(t.frame)
                .or_default()
                .push(t.kind.clone());
        }
        let mut last_lights = None;
        for fi in frames.clone() {
            let frame = &log.frames[fi];
            let stamp = self.stamp(TOPIC_EGO, frame.timestamp_us)?;
            if fi == frames.start
                && let Some(map) = map
            {
                self.write_json(
                    TOPIC_MAP,
                    schemas::SCENE_UPDATE,
                    true,
                    stamp,
                    &map_scene(map, stamp),
                )?;
            }
            for (si, _) in scene_start.iter().enumerate().filter(|(_, f)| **f == fi) {
                let s = &log.scenes[si];
                let msg = SceneMsg {
                    timestamp: stamp,
                    token: s.token.hex(),
                    name: s.name.clone(),
                    goal: s.goal.map(|g| GoalMsg {
                        x: g.x,
                        y: g.y,
                        heading: g.heading,
                    }),
                    roadblock_ids: s.roadblock_ids.clone(),
                };
                self.write_json(TOPIC_SCENES, schemas::CARP_SCENE, false, stamp, &msg)?;
            }
            let e = frame.ego;
            let tf = json!({
                "timestamp": stamp, "parent_frame_id": FRAME_MAP, "child_frame_id": FRAME_EGO,
                "translation": Vec3 { x: e.x, y: e.y, z: 0.0 },
                "rotation": Quat::from_yaw(e.heading),
            });
            self.write_json(TOPIC_TF, schemas::FRAME_TRANSFORM, false, stamp, &tf)?;
            let pose = PoseInFrameMsg {
                timestamp: stamp,
                frame_id: FRAME_MAP.to_string(),
                pose: Pose3::planar(e.x, e.y, e.heading),
                ego: Some(EgoExt {
                    token: Some(frame.token.hex()),
                    scene_token: log.scenes.get(frame.scene as usize).map(|s| s.token.hex()),
                    heading: e.heading,
                    vx: e.vx,
                    vy: e.vy,
                    ax: e.ax,
                    ay: e.ay,
                    yaw_rate: e.yaw_rate,
                }),
            };
            self.write_json(TOPIC_EGO, schemas::POSE_IN_FRAME, false, stamp, &pose)?;
            let objects = objects_msg(log, fi, stamp);
            self.write_json(
                TOPIC_AGENTS,
                schemas::SCENE_UPDATE,
                false,
                stamp,
                &agents_scene(&objects, stamp),
            )?;
            self.write_json(
                TOPIC_OBJECTS,
                schemas::CARP_TRACKED_OBJECTS,
                false,
                stamp,
                &objects,
            )?;
            let lights = TrafficLightsMsg {
                timestamp: stamp,
                lights: log
                    .lights_of(fi)
                    .iter()
                    .map(|l| LightMsg {
                        lane_connector_id: l.connector_fid,
                        status: l.status.as_text().to_string(),
                    })
                    .collect(),
            };
            self.write_json(
                TOPIC_TRAFFIC_LIGHTS,
                schemas::CARP_TRAFFIC_LIGHTS,
                false,
                stamp,
                &lights,
            )?;
            // markers persist in Foxglove until deleted, so only changes are sent
            let state: Vec<_> = log
                .lights_of(fi)
                .iter()
                .map(|l| (l.connector_fid, l.status))
                .collect();
            if let Some(map) = map
                && last_lights.as_ref() != Some(&state)
            {
                let markers = light_markers(map, log, fi, stamp);
                self.write_json(
                    TOPIC_LIGHT_MARKERS,
                    schemas::SCENE_UPDATE,
                    false,
                    stamp,
                    &markers,
                )?;
                last_lights = Some(state);
            }
            if let Some(tags) = tags_by_frame.get(&(fi as u32)) {
                let msg = ScenarioTagsMsg {
                    timestamp: stamp,
                    tags: tags.clone(),
                };
                self.write_json(TOPIC_TAGS, schemas::CARP_SCENARIO_TAGS, false, stamp, &msg)?;
            }
        }
        Ok(())
    }

    fn write_log_metadata(&mut self, log: &LogData) -> Result<()> {
        let m = &log.meta;
        let metadata: BTreeMap<String, String> = [
            ("log_name", m.log_name.clone()),
            ("log_token", m.token.hex()),
            ("vehicle_name", m.vehicle_name.clone()),
            ("date", m.date.clone()),
            ("timestamp_us", m.timestamp_us.to_string()),
            ("logfile", m.logfile.clone()),
            ("location", m.location.clone()),
            ("map_name", m.map_name.clone()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_LOG.to_string(),
                metadata,
            })
            .map_err(|e| mcap_err(&self.path, "", e))
    }

    /// Writes one `foxglove.PosesInFrame` per stamp on `topic` (e.g. `/plan`, `/ground_truth`,
    /// `/routes`): `trajectories[i]` is the list of map-frame poses valid at `stamps_us[i]`.
    pub fn write_trajectory_topic(
        &mut self,
        topic: &str,
        stamps_us: &[i64],
        trajectories: &[Vec<Pose2>],
    ) -> Result<()> {
        if stamps_us.len() != trajectories.len() {
            return Err(invalid(
                &self.path,
                format!(
                    "topic `{topic}`: {} stamps but {} trajectories",
                    stamps_us.len(),
                    trajectories.len()
                ),
            ));
        }
        for (&us, traj) in stamps_us.iter().zip(trajectories) {
            let stamp = self.stamp(topic, us)?;
            let poses: Vec<Pose3> = traj
                .iter()
                .map(|p| Pose3::planar(p.x, p.y, p.heading))
                .collect();
            let msg = json!({"timestamp": stamp, "frame_id": FRAME_MAP, "poses": poses});
            self.write_json(topic, schemas::POSES_IN_FRAME, false, stamp, &msg)?;
        }
        Ok(())
    }

    /// Writes one `carp.Metrics` message on `/metrics`.
    pub fn write_metrics(
        &mut self,
        stamp_us: i64,
        scenario: &str,
        values: &BTreeMap<String, f64>,
    ) -> Result<()> {
        let stamp = self.stamp(TOPIC_METRICS, stamp_us)?;
        if let Some((k, v)) = values.iter().find(|(_, v)| !v.is_finite()) {
            return Err(invalid(
                &self.path,
                format!("topic `/metrics`: metric `{k}` = {v} is not finite (JSON has no NaN)"),
            ));
        }
        let msg = MetricsMsg {
            timestamp: stamp,
            scenario: scenario.to_string(),
            values: values.clone(),
        };
        self.write_json(TOPIC_METRICS, schemas::CARP_METRICS, false, stamp, &msg)
    }

    /// Writes the summary section (statistics, indexes) and closes the file.
    pub fn finish(mut self) -> Result<ExportStats> {
        self.writer
            .finish()
            .map_err(|e| mcap_err(&self.path, "", e))?;
        let mut inner = self.writer.into_inner();
        let io = |e: std::io::Error| IngestError::Io {
            path: self.path.clone(),
            message: e.to_string(),
        };
        inner.flush().map_err(io)?;
        drop(inner);
        self.stats.bytes = std::fs::metadata(&self.path).map_err(io)?.len();
        Ok(self.stats)
    }
}

/// Exports frames `frames` of `log` (with the map when given) to a new MCAP file `out`.
pub fn export_log_mcap(
    log: &LogData,
    map: Option<&MapModel>,
    frames: Range<usize>,
    out: &Path,
) -> Result<ExportStats> {
    let mut w = McapLogWriter::create(out)?;
    w.write_log(log, map, frames)?;
    w.finish()
}

/// Per scene, the exported frame its `/scenes` message is stamped at: its first frame inside
/// `frames`, else the first exported frame (scenes without exported frames still travel).
fn scene_first_frames(log: &LogData, frames: &Range<usize>) -> Vec<usize> {
    let mut first = vec![usize::MAX; log.scenes.len()];
    for fi in frames.clone() {
        let s = log.frames[fi].scene as usize;
        if s < first.len() && first[s] == usize::MAX {
            first[s] = fi;
        }
    }
    first
        .into_iter()
        .map(|f| if f == usize::MAX { frames.start } else { f })
        .collect()
}

fn objects_msg(log: &LogData, fi: usize, stamp: Stamp) -> TrackedObjectsMsg {
    let objects = log
        .boxes_of(fi)
        .iter()
        .map(|b| {
            let t = &log.tracks[b.track as usize];
            let same = t.length == b.length && t.width == b.width && t.height == b.height;
            ObjectMsg {
                id: t.token.hex(),
                class: t.category.name().to_string(),
                x: b.x,
                y: b.y,
                yaw: b.yaw,
                vx: b.vx,
                vy: b.vy,
                length: b.length,
                width: b.width,
                height: b.height,
                track_size: (!same).then_some(TrackSize {
                    length: t.length,
                    width: t.width,
                    height: t.height,
                }),
            }
        })
        .collect();
    TrackedObjectsMsg {
        timestamp: stamp,
        objects,
    }
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn category_color(c: Category) -> Value {
    match c {
        Category::Vehicle => rgba(0.2, 0.5, 1.0, 0.8),
        Category::Pedestrian => rgba(1.0, 0.6, 0.1, 0.9),
        Category::Bicycle => rgba(0.1, 0.9, 0.9, 0.9),
        Category::TrafficCone => rgba(1.0, 0.4, 0.0, 0.9),
        Category::Barrier => rgba(0.6, 0.6, 0.6, 0.9),
        Category::CzoneSign => rgba(1.0, 1.0, 0.0, 0.9),
        Category::GenericObject => rgba(0.8, 0.3, 0.8, 0.9),
    }
}

fn light_color(s: TrafficLightStatus) -> Value {
    match s {
        TrafficLightStatus::Green => rgba(0.0, 0.9, 0.0, 1.0),
        TrafficLightStatus::Yellow => rgba(1.0, 0.85, 0.0, 1.0),
        TrafficLightStatus::Red => rgba(1.0, 0.0, 0.0, 1.0),
        TrafficLightStatus::Unknown => rgba(0.5, 0.5, 0.5, 1.0),
    }
}

const ZERO_DURATION: Stamp = Stamp { sec: 0, nsec: 0 };

/// A `SceneEntity` in the map frame that lives until replaced or deleted; empty primitive
/// arrays are left out (Foxglove treats absent arrays as empty) to keep per-frame topics small.
fn entity(
    stamp: Stamp,
    id: String,
    cubes: Vec<Value>,
    lines: Vec<Value>,
    meta: Vec<Value>,
) -> Value {
    let mut e = json!({
        "timestamp": stamp, "frame_id": FRAME_MAP, "id": id, "lifetime": ZERO_DURATION,
        "frame_locked": false,
    });
    for (k, v) in [("metadata", meta), ("cubes", cubes), ("lines", lines)] {
        if !v.is_empty() {
            e[k] = Value::Array(v);
        }
    }
    e
}

/// A `LinePrimitive` (type 0 = LINE_STRIP, 1 = LINE_LOOP) through 2-D points at z = 0.
fn line(kind: u8, pts: &[Point2], thickness: f64, color: Value) -> Value {
    let points: Vec<Vec3> = pts
        .iter()
        .map(|p| Vec3 {
            x: p[0],
            y: p[1],
            z: 0.0,
        })
        .collect();
    json!({
        "type": kind, "pose": Pose3::planar(0.0, 0.0, 0.0), "thickness": thickness,
        "scale_invariant": false, "points": points, "color": color
    })
}

fn delete_all(stamp: Stamp) -> Value {
    json!([{"timestamp": stamp, "type": 1, "id": ""}])
}

fn agents_scene(objects: &TrackedObjectsMsg, stamp: Stamp) -> Value {
    let entities: Vec<Value> = objects
        .objects
        .iter()
        .map(|o| {
            let class = Category::from_name(&o.class).unwrap_or(Category::GenericObject);
            let mut pose = Pose3::planar(o.x, o.y, o.yaw);
            pose.position.z = o.height / 2.0;
            let cube = json!({
                "pose": pose, "size": Vec3 { x: o.length, y: o.width, z: o.height },
                "color": category_color(class)
            });
            let meta = vec![json!({"key": "class", "value": o.class})];
            entity(stamp, format!("agent/{}", o.id), vec![cube], vec![], meta)
        })
        .collect();
    json!({"deletions": delete_all(stamp), "entities": entities})
}

fn map_scene(map: &MapModel, stamp: Stamp) -> Value {
    let lane_color = rgba(0.55, 0.55, 0.55, 1.0);
    let edge_color = rgba(0.85, 0.85, 0.85, 1.0);
    let conn_color = rgba(0.4, 0.4, 0.7, 1.0);
    let poly_color = rgba(0.9, 0.8, 0.3, 1.0);
    let mut entities = Vec::new();
    for l in &map.lanes {
        let lines = vec![
            line(0, &l.centerline, 0.1, lane_color.clone()),
            line(0, &l.left_boundary, 0.15, edge_color.clone()),
            line(0, &l.right_boundary, 0.15, edge_color.clone()),
        ];
        entities.push(entity(
            stamp,
            format!("lane/{}", l.fid),
            vec![],
            lines,
            vec![],
        ));
    }
    for c in &map.connectors {
        let lines = vec![line(0, &c.centerline, 0.1, conn_color.clone())];
        entities.push(entity(
            stamp,
            format!("connector/{}", c.fid),
            vec![],
            lines,
            vec![],
        ));
    }
    for p in map.polygons.iter().filter(|p| p.kind.is_feature_element()) {
        let lines = vec![line(1, &p.polygon.exterior, 0.1, poly_color.clone())];
        let id = format!("{}/{}", p.kind.layer(), p.fid);
        entities.push(entity(stamp, id, vec![], lines, vec![]));
    }
    json!({"deletions": [], "entities": entities})
}

fn light_markers(map: &MapModel, log: &LogData, fi: usize, stamp: Stamp) -> Value {
    let entities: Vec<Value> = log
        .lights_of(fi)
        .iter()
        .filter_map(|l| {
            let c = map.connector(l.connector_fid)?;
            let lines = vec![line(0, &c.centerline, 0.4, light_color(l.status))];
            let meta = vec![json!({"key": "status", "value": l.status.as_text()})];
            Some(entity(
                stamp,
                format!("light/{}", l.connector_fid),
                vec![],
                lines,
                meta,
            ))
        })
        .collect();
    json!({"deletions": delete_all(stamp), "entities": entities})
}
