//! Reading an MCAP recording that follows the carp convention ([`super::convention`]) into the
//! same [`LogData`] the DB reader builds.
//!
//! - frames = `/ego/pose` messages (strictly increasing stamps), tokens from the `ego`
//!   extension or derived with blake3 (`log_name:timestamp_us`, 8 bytes);
//! - scenes = `/scenes` messages (frames join them by the ego `scene_token`, else by the latest
//!   scene stamp ≤ the frame), or 20 s slices from the first frame when there is no `/scenes`;
//! - boxes from `/objects`, lights from `/traffic_lights`, tags from `/scenario_tags`, each
//!   joined to the frame with the same stamp; tracks by stable id, numbered like the DB reader
//!   (first appearance in boxes sorted by frame and track token).
//!
//! Unknown topics are skipped and counted in [`McapReadStats::ignored_topics`].

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use mcap::records::Record;
use serde::de::DeserializeOwned;

use super::convention::*;
use super::schemas;
use crate::error::{IngestError, Result};
use crate::log::{
    Category, EgoState, Frame, FrameStamp, LogData, LogMeta, LogSummary, Pose2, ScenarioTag, Scene,
    Track, TrackedBox, TrafficLight, log_name_of, yaw_from_quaternion,
};
use crate::map::TrafficLightStatus;
use crate::token::Token;

/// Scene length when a recording has no `/scenes` topic, µs (nuPlan scenes are 20 s).
pub const DERIVED_SCENE_US: i64 = 20_000_000;

/// What the MCAP reader skipped.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct McapReadStats {
    /// Messages read, all topics.
    pub messages: u64,
    /// Messages on topics outside the convention, per topic.
    pub ignored_topics: BTreeMap<String, u64>,
}

struct ChannelInfo {
    topic: String,
    schema: String,
    encoding: String,
}

struct EgoRec {
    ts: i64,
    token: Option<Token>,
    scene_token: Option<Token>,
    ego: EgoState,
}

#[derive(Default)]
struct Raw {
    egos: Vec<EgoRec>,
    objects: Vec<(u64, TrackedObjectsMsg)>,
    lights: Vec<(u64, TrafficLightsMsg)>,
    tags: Vec<(u64, ScenarioTagsMsg)>,
    scenes: Vec<(u64, SceneMsg)>,
    meta: Option<BTreeMap<String, String>>,
    ego_channel_seen: bool,
}

/// Reads a carp-convention MCAP recording into [`LogData`] (see [`read_mcap_log_with_stats`]).
pub fn read_mcap_log(path: &Path) -> Result<LogData> {
    read_mcap_log_with_stats(path).map(|(l, _)| l)
}

/// Reads a carp-convention MCAP recording and reports the topics it ignored.
pub fn read_mcap_log_with_stats(path: &Path) -> Result<(LogData, McapReadStats)> {
    let (raw, stats) = scan(path, true)?;
    Ok((build(path, raw)?, stats))
}

/// The index's view of a recording (log row, scenes, frame clock, tags); skips boxes and lights.
pub fn read_mcap_summary(path: &Path) -> Result<LogSummary> {
    let (raw, _) = scan(path, false)?;
    let log = build(path, raw)?;
    Ok(LogSummary {
        meta: log.meta,
        scenes: log.scenes,
        frames: log
            .frames
            .iter()
            .map(|f| FrameStamp {
                token: f.token.clone(),
                timestamp_us: f.timestamp_us,
                scene: f.scene,
            })
            .collect(),
        tags: log.tags,
    })
}

fn err(path: &Path, topic: &str, index: Option<u64>, message: impl Into<String>) -> IngestError {
    IngestError::Mcap {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        index,
        message: message.into(),
    }
}

fn parse<T: DeserializeOwned>(path: &Path, ch: &ChannelInfo, i: u64, data: &[u8]) -> Result<T> {
    serde_json::from_slice(data).map_err(|e| {
        err(
            path,
            &ch.topic,
            Some(i),
            format!("not a valid `{}` JSON message: {e}", ch.schema),
        )
    })
}

fn expect_schema(path: &Path, ch: &ChannelInfo, i: u64, allowed: &[&str]) -> Result<()> {
    if ch.encoding != "json" {
        return Err(err(
            path,
            &ch.topic,
            Some(i),
            format!("message encoding `{}`, expected `json`", ch.encoding),
        ));
    }
    if !allowed.contains(&ch.schema.as_str()) {
        return Err(err(
            path,
            &ch.topic,
            Some(i),
            format!(
                "unknown schema `{}` (expected {})",
                ch.schema,
                allowed.join(" or ")
            ),
        ));
    }
    Ok(())
}

fn stamp_us(path: &Path, topic: &str, i: u64, s: Stamp) -> Result<i64> {
    s.to_us().ok_or_else(|| {
        err(
            path,
            topic,
            Some(i),
            format!("invalid timestamp {}.{:09}", s.sec, s.nsec),
        )
    })
}

fn hex_token(
    path: &Path,
    topic: &str,
    i: u64,
    field: &str,
    s: &Option<String>,
) -> Result<Option<Token>> {
    match s {
        None => Ok(None),
        Some(h) => Token::from_hex(h).map(Some).ok_or_else(|| {
            err(
                path,
                topic,
                Some(i),
                format!("field `{field}`: `{h}` is not hex"),
            )
        }),
    }
}

/// One pass over every record of the file (chunks decompressed), collecting convention topics.
fn scan(path: &Path, full: bool) -> Result<(Raw, McapReadStats)> {
    let buf = std::fs::read(path).map_err(|e| IngestError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut stats = McapReadStats::default();
    let mut raw = Raw::default();
    let mut schema_names: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
    let mut per_topic: BTreeMap<u16, u64> = BTreeMap::new();
    let reader = mcap::read::ChunkFlattener::new_with_options(
        &buf,
        mcap::read::Options::ValidateChunkCrcs.into(),
    )
    .map_err(|e| err(path, "", None, format!("not an MCAP file: {e}")))?;
    for rec in reader {
        let rec = rec.map_err(|e| {
            err(
                path,
                "",
                Some(stats.messages),
                format!(
                    "corrupt or truncated MCAP after {} messages: {e}",
                    stats.messages
                ),
            )
        })?;
        match rec {
            Record::Schema { header, .. } => {
                schema_names.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let schema = match c.schema_id {
                    0 => String::new(),
                    id => schema_names.get(&id).cloned().ok_or_else(|| {
                        err(
                            path,
                            &c.topic,
                            None,
                            format!("channel refers to unknown schema id {id}"),
                        )
                    })?,
                };
                raw.ego_channel_seen |= c.topic == TOPIC_EGO;
                channels.insert(
                    c.id,
                    ChannelInfo {
                        topic: c.topic,
                        schema,
                        encoding: c.message_encoding,
                    },
                );
            }
            Record::Metadata(m) if m.name == METADATA_LOG => raw.meta = Some(m.metadata),
            Record::Message { header, data } => {
                let ch = channels.get(&header.channel_id).ok_or_else(|| {
                    err(
                        path,
                        "",
                        Some(stats.messages),
                        format!("message refers to unknown channel id {}", header.channel_id),
                    )
                })?;
                let counter = per_topic.entry(header.channel_id).or_insert(0);
                let i = *counter;
                *counter += 1;
                stats.messages += 1;
                on_message(path, ch, i, &data, full, &mut raw, &mut stats)?;
            }
            _ => {}
        }
    }
    Ok((raw, stats))
}

fn on_message(
    path: &Path,
    ch: &ChannelInfo,
    i: u64,
    data: &[u8],
    full: bool,
    raw: &mut Raw,
    stats: &mut McapReadStats,
) -> Result<()> {
    let topic = ch.topic.as_str();
    match topic {
        TOPIC_EGO => {
            expect_schema(
                path,
                ch,
                i,
                &[schemas::POSE_IN_FRAME, schemas::CARP_EGO_STATE],
            )?;
            let rec = if ch.schema == schemas::POSE_IN_FRAME {
                let m: PoseInFrameMsg = parse(path, ch, i, data)?;
                let o = m.pose.orientation;
                let ext = m.ego.unwrap_or(EgoExt {
                    token: None,
                    scene_token: None,
                    heading: yaw_from_quaternion(o.w, o.x, o.y, o.z).ok_or_else(|| {
                        err(
                            path,
                            topic,
                            Some(i),
                            "field `pose.orientation`: zero quaternion",
                        )
                    })?,
                    vx: 0.0,
                    vy: 0.0,
                    ax: 0.0,
                    ay: 0.0,
                    yaw_rate: 0.0,
                });
                ego_rec(
                    path,
                    topic,
                    i,
                    m.timestamp,
                    m.pose.position.x,
                    m.pose.position.y,
                    ext,
                )?
            } else {
                let m: EgoStateMsg = parse(path, ch, i, data)?;
                ego_rec(path, topic, i, m.timestamp, m.x, m.y, m.state)?
            };
            if let Some(prev) = raw.egos.last()
                && rec.ts <= prev.ts
            {
                return Err(err(
                    path,
                    topic,
                    Some(i),
                    format!(
                        "timestamp {} µs is not after the previous ego timestamp {} µs",
                        rec.ts, prev.ts
                    ),
                ));
            }
            raw.egos.push(rec);
        }
        TOPIC_OBJECTS => {
            expect_schema(path, ch, i, &[schemas::CARP_TRACKED_OBJECTS])?;
            if full {
                raw.objects.push((i, parse(path, ch, i, data)?));
            }
        }
        TOPIC_TRAFFIC_LIGHTS => {
            expect_schema(path, ch, i, &[schemas::CARP_TRAFFIC_LIGHTS])?;
            if full {
                raw.lights.push((i, parse(path, ch, i, data)?));
            }
        }
        TOPIC_TAGS => {
            expect_schema(path, ch, i, &[schemas::CARP_SCENARIO_TAGS])?;
            raw.tags.push((i, parse(path, ch, i, data)?));
        }
        TOPIC_SCENES => {
            expect_schema(path, ch, i, &[schemas::CARP_SCENE])?;
            raw.scenes.push((i, parse(path, ch, i, data)?));
        }
        _ => *stats.ignored_topics.entry(topic.to_string()).or_insert(0) += 1,
    }
    Ok(())
}

fn ego_rec(
    path: &Path,
    topic: &str,
    i: u64,
    s: Stamp,
    x: f64,
    y: f64,
    e: EgoExt,
) -> Result<EgoRec> {
    Ok(EgoRec {
        ts: stamp_us(path, topic, i, s)?,
        token: hex_token(path, topic, i, "ego.token", &e.token)?,
        scene_token: hex_token(path, topic, i, "ego.scene_token", &e.scene_token)?,
        ego: EgoState {
            x,
            y,
            heading: e.heading,
            vx: e.vx,
            vy: e.vy,
            ax: e.ax,
            ay: e.ay,
            yaw_rate: e.yaw_rate,
        },
    })
}

fn build_meta(path: &Path, m: Option<BTreeMap<String, String>>, first_ts: i64) -> Result<LogMeta> {
    let m = m.unwrap_or_default();
    let get = |k: &str| m.get(k).cloned().unwrap_or_default();
    let log_name = m
        .get("log_name")
        .cloned()
        .unwrap_or_else(|| log_name_of(path));
    let token = match m.get("log_token") {
        Some(h) => Token::from_hex(h).ok_or_else(|| {
            err(
                path,
                "",
                None,
                format!("metadata `{METADATA_LOG}` field `log_token`: `{h}` is not hex"),
            )
        })?,
        None => derived_token(&["log", &log_name]),
    };
    let timestamp_us = match m.get("timestamp_us") {
        Some(t) => t.parse().map_err(|_| {
            err(
                path,
                "",
                None,
                format!("metadata `{METADATA_LOG}` field `timestamp_us`: `{t}` is not an integer"),
            )
        })?,
        None => first_ts,
    };
    Ok(LogMeta {
        token,
        log_name,
        vehicle_name: get("vehicle_name"),
        date: get("date"),
        timestamp_us,
        logfile: get("logfile"),
        location: get("location"),
        map_name: get("map_name"),
    })
}

/// Scenes sorted by (name, token) with their start stamps, and a token → index map.
fn build_scenes(path: &Path, raw: &Raw, log_name: &str) -> Result<(Vec<(Scene, i64)>, bool)> {
    if raw.scenes.is_empty() {
        let t0 = raw.egos[0].ts;
        let ks: BTreeSet<i64> = raw
            .egos
            .iter()
            .map(|e| (e.ts - t0) / DERIVED_SCENE_US)
            .collect();
        let scenes = ks
            .into_iter()
            .map(|k| {
                let scene = Scene {
                    token: derived_token(&["scene", log_name, &k.to_string()]),
                    name: format!("{log_name}-scene-{k:06}"),
                    goal: None,
                    roadblock_ids: Vec::new(),
                };
                (scene, t0 + k * DERIVED_SCENE_US)
            })
            .collect();
        return Ok((scenes, false));
    }
    let mut scenes = Vec::new();
    let mut seen = BTreeSet::new();
    for (i, s) in &raw.scenes {
        let token = Token::from_hex(&s.token).ok_or_else(|| {
            err(
                path,
                TOPIC_SCENES,
                Some(*i),
                format!("field `token`: `{}` is not hex", s.token),
            )
        })?;
        if !seen.insert(token.clone()) {
            continue; // the same scene again (e.g. re-sent): first message wins
        }
        let start = stamp_us(path, TOPIC_SCENES, *i, s.timestamp)?;
        scenes.push((
            Scene {
                token,
                name: s.name.clone(),
                goal: s.goal.map(|g| Pose2 {
                    x: g.x,
                    y: g.y,
                    heading: g.heading,
                }),
                roadblock_ids: s.roadblock_ids.clone(),
            },
            start,
        ));
    }
    scenes.sort_by(|a, b| (&a.0.name, &a.0.token).cmp(&(&b.0.name, &b.0.token)));
    Ok((scenes, true))
}

fn frame_at(path: &Path, topic: &str, i: u64, frames: &[Frame], s: Stamp) -> Result<u32> {
    let ts = stamp_us(path, topic, i, s)?;
    frames
        .binary_search_by_key(&ts, |f| f.timestamp_us)
        .map(|f| f as u32)
        .map_err(|_| {
            err(
                path,
                topic,
                Some(i),
                format!("timestamp {ts} µs matches no `{TOPIC_EGO}` message"),
            )
        })
}

fn build(path: &Path, raw: Raw) -> Result<LogData> {
    if raw.egos.is_empty() {
        let why = match raw.ego_channel_seen {
            true => "required topic has no messages",
            false => "required topic is missing",
        };
        return Err(err(path, TOPIC_EGO, None, why));
    }
    let meta = build_meta(path, raw.meta.clone(), raw.egos[0].ts)?;
    let (scenes, carried) = build_scenes(path, &raw, &meta.log_name)?;
    let scene_idx: BTreeMap<&Token, u32> = scenes
        .iter()
        .enumerate()
        .map(|(i, (s, _))| (&s.token, i as u32))
        .collect();
    // Scenes by start stamp for frames without a scene token (ties: sorted order).
    let mut by_start: Vec<(i64, u32)> = scenes
        .iter()
        .enumerate()
        .map(|(i, (_, t))| (*t, i as u32))
        .collect();
    by_start.sort();
    let mut frames = Vec::with_capacity(raw.egos.len());
    let mut tokens = BTreeSet::new();
    for (i, e) in raw.egos.iter().enumerate() {
        let i = i as u64;
        let token = e
            .token
            .clone()
            .unwrap_or_else(|| derived_token(&[&meta.log_name, &e.ts.to_string()]));
        if !tokens.insert(token.clone()) {
            return Err(err(
                path,
                TOPIC_EGO,
                Some(i),
                format!("duplicate frame token {token}"),
            ));
        }
        let scene = match (&e.scene_token, carried) {
            (Some(t), true) => *scene_idx.get(t).ok_or_else(|| {
                err(
                    path,
                    TOPIC_EGO,
                    Some(i),
                    format!("field `ego.scene_token`: {t} matches no `{TOPIC_SCENES}` message"),
                )
            })?,
            _ => {
                let n = by_start.partition_point(|(t, _)| *t <= e.ts);
                by_start[n.saturating_sub(1)].1
            }
        };
        frames.push(Frame {
            token,
            timestamp_us: e.ts,
            scene,
            ego: e.ego,
        });
    }
    let (tracks, boxes) = build_boxes(path, &raw, &frames)?;
    let mut traffic_lights = Vec::new();
    for (i, m) in &raw.lights {
        let frame = frame_at(path, TOPIC_TRAFFIC_LIGHTS, *i, &frames, m.timestamp)?;
        traffic_lights.extend(m.lights.iter().map(|l| TrafficLight {
            frame,
            connector_fid: l.lane_connector_id,
            status: TrafficLightStatus::from_text(&l.status),
        }));
    }
    traffic_lights.sort_by_key(|l| (l.frame, l.connector_fid, l.status as u8));
    let mut tags = Vec::new();
    for (i, m) in &raw.tags {
        let frame = frame_at(path, TOPIC_TAGS, *i, &frames, m.timestamp)?;
        tags.extend(m.tags.iter().map(|k| ScenarioTag {
            frame,
            kind: k.clone(),
        }));
    }
    tags.sort_by(|a, b| (a.frame, &a.kind).cmp(&(b.frame, &b.kind)));
    let mut log = LogData {
        meta,
        scenes: scenes.into_iter().map(|(s, _)| s).collect(),
        frames,
        tracks,
        boxes,
        frame_boxes: Vec::new(),
        traffic_lights,
        frame_lights: Vec::new(),
        tags,
    };
    log.rebuild_ranges();
    Ok(log)
}

/// Boxes joined to frames and tracks, numbered exactly like the DB reader does.
fn build_boxes(path: &Path, raw: &Raw, frames: &[Frame]) -> Result<(Vec<Track>, Vec<TrackedBox>)> {
    // (box with track = index into `by_token` later, token, track row)
    let mut pending: Vec<(TrackedBox, Token, Track)> = Vec::new();
    for (i, m) in &raw.objects {
        let frame = frame_at(path, TOPIC_OBJECTS, *i, frames, m.timestamp)?;
        for (j, o) in m.objects.iter().enumerate() {
            let category = Category::from_name(&o.class).ok_or_else(|| {
                err(
                    path,
                    TOPIC_OBJECTS,
                    Some(*i),
                    format!(
                        "object {j} (id `{}`): field `class`: unknown class `{}`",
                        o.id, o.class
                    ),
                )
            })?;
            let size = o.track_size.unwrap_or(TrackSize {
                length: o.length,
                width: o.width,
                height: o.height,
            });
            let token = track_token(&o.id);
            let track = Track {
                token: token.clone(),
                category,
                width: size.width,
                length: size.length,
                height: size.height,
            };
            let b = TrackedBox {
                frame,
                track: 0,
                x: o.x,
                y: o.y,
                yaw: o.yaw,
                vx: o.vx,
                vy: o.vy,
                width: o.width,
                length: o.length,
                height: o.height,
                row: pending.len() as u32,
            };
            pending.push((b, token, track));
        }
    }
    pending.sort_by(|a, b| (a.0.frame, &a.1).cmp(&(b.0.frame, &b.1)));
    let mut index: BTreeMap<Token, u32> = BTreeMap::new();
    let mut tracks = Vec::new();
    let mut boxes = Vec::with_capacity(pending.len());
    for (mut b, token, track) in pending {
        let n = index.len() as u32;
        let id = *index.entry(token).or_insert_with(|| {
            tracks.push(track);
            n
        });
        b.track = id;
        boxes.push(b);
    }
    boxes.sort_by_key(|b| (b.frame, b.track));
    Ok((tracks, boxes))
}
