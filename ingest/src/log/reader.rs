//! The nuPlan log DB reader: one set-based query per table, token BLOBs mapped to dense indices
//! with hash maps, results sorted into [`LogData`]'s documented orders.

use std::collections::HashMap;
use std::path::Path;

use rusqlite::{Connection, OpenFlags, Row};

use super::model::*;
use super::quat::yaw_from_quaternion;
use super::schema::{FULL_SCHEMA, SUMMARY_SCHEMA, check_schema};
use super::values::{RowCtx, sqlite_err};
use crate::error::{IngestError, Result};
use crate::map::TrafficLightStatus;
use crate::token::Token;

/// Token bytes → dense index.
type TokenMap = HashMap<Vec<u8>, u32>;

/// Counters of rows the reader accepted but did not turn into data.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReadStats {
    /// `lidar_box` rows with a NULL `track_token` (skipped: they belong to no track).
    pub boxes_without_track: u64,
    /// `scenario_tag` rows with a NULL `type` (skipped, as SQL `MAX` ignores them).
    pub tags_without_type: u64,
}

/// One lidar_pc of a [`LogSummary`]: the sample clock without the ego state.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameStamp {
    /// `lidar_pc.token`.
    pub token: Token,
    /// `lidar_pc.timestamp` (µs).
    pub timestamp_us: i64,
    /// Index into `LogSummary::scenes`.
    pub scene: u32,
}

/// What the scenario index needs from a log, read without touching boxes or ego states.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LogSummary {
    /// The log row.
    pub meta: LogMeta,
    /// Scenes ordered by name (with goals and route roadblocks).
    pub scenes: Vec<Scene>,
    /// lidar_pc rows ordered by timestamp (ties by token).
    pub frames: Vec<FrameStamp>,
    /// Scenario tags sorted by (frame, kind); frame indexes `frames`.
    pub tags: Vec<ScenarioTag>,
}

/// Reads a whole log DB (see [`read_log_with_stats`]).
pub fn read_log(db: &Path) -> Result<LogData> {
    read_log_with_stats(db).map(|(log, _)| log)
}

/// Reads a whole log DB into [`LogData`] and reports the rows it skipped.
///
/// Frames are lidar_pc rows ordered by (timestamp, token), each joined to its ego_pose by
/// `ego_pose_token`; boxes are joined to tracks and frames by token; tracks are numbered by first
/// appearance in boxes sorted by (frame, track token).
pub fn read_log_with_stats(db: &Path) -> Result<(LogData, ReadStats)> {
    let conn = open_log_db(db)?;
    check_schema(&conn, db, FULL_SCHEMA)?;
    let mut stats = ReadStats::default();
    let meta = read_meta(&conn, db)?;
    let (scenes, scene_map) = read_scenes(&conn, db)?;
    let frames = read_frames(&conn, db, &scene_map)?;
    let frame_map = token_map(db, "lidar_pc", frames.iter().map(|f| &f.token))?;
    let (tracks, track_map) = read_tracks(&conn, db)?;
    let (tracks, boxes) = read_boxes(&conn, db, &frame_map, &track_map, tracks, &mut stats)?;
    let traffic_lights = read_lights(&conn, db, &frame_map)?;
    let tags = read_tags(&conn, db, &frame_map, &mut stats)?;
    let mut log = LogData {
        meta,
        scenes,
        frames,
        tracks,
        boxes,
        frame_boxes: Vec::new(),
        traffic_lights,
        frame_lights: Vec::new(),
        tags,
    };
    log.rebuild_ranges();
    Ok((log, stats))
}

/// Reads the log row, scenes, lidar_pc clock and tags only (no boxes, no ego states).
pub fn read_log_summary(db: &Path) -> Result<LogSummary> {
    let conn = open_log_db(db)?;
    check_schema(&conn, db, SUMMARY_SCHEMA)?;
    let meta = read_meta(&conn, db)?;
    let (scenes, scene_map) = read_scenes(&conn, db)?;
    let frames = read_stamps(&conn, db, &scene_map)?;
    let frame_map = token_map(db, "lidar_pc", frames.iter().map(|f| &f.token))?;
    let mut stats = ReadStats::default();
    let tags = read_tags(&conn, db, &frame_map, &mut stats)?;
    Ok(LogSummary {
        meta,
        scenes,
        frames,
        tags,
    })
}

/// Opens a log DB read-only. A missing file is an `Io` error; a file SQLite cannot read is a
/// `Sqlite` error naming the file (reported by the first query for corrupt files).
pub fn open_log_db(db: &Path) -> Result<Connection> {
    let meta = std::fs::metadata(db).map_err(|e| IngestError::Io {
        path: db.to_path_buf(),
        message: e.to_string(),
    })?;
    if !meta.is_file() {
        return Err(IngestError::Io {
            path: db.to_path_buf(),
            message: "not a regular file".into(),
        });
    }
    let flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX;
    Connection::open_with_flags(db, flags).map_err(|e| IngestError::Sqlite {
        path: db.to_path_buf(),
        table: None,
        message: e.to_string(),
    })
}

/// Log name = DB file stem (devkit `absolute_path_to_log_name`).
pub fn log_name_of(db: &Path) -> String {
    db.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Runs `sql` and calls `f` for every row with its 0-based ordinal.
fn for_each_row(
    conn: &Connection,
    db: &Path,
    table: &str,
    sql: &str,
    mut f: impl FnMut(&Row<'_>, usize) -> Result<()>,
) -> Result<()> {
    let err = sqlite_err(db, table);
    let mut stmt = conn.prepare(sql).map_err(&err)?;
    let mut rows = stmt.query([]).map_err(&err)?;
    let mut i = 0usize;
    while let Some(row) = rows.next().map_err(&err)? {
        f(row, i)?;
        i += 1;
    }
    Ok(())
}

/// Builds a token → index map, rejecting duplicate tokens.
fn token_map<'a>(
    db: &Path,
    table: &'static str,
    tokens: impl Iterator<Item = &'a Token>,
) -> Result<TokenMap> {
    let mut map = TokenMap::new();
    for (i, t) in tokens.enumerate() {
        if map.insert(t.0.clone(), i as u32).is_some() {
            return Err(IngestError::BadValue {
                path: db.to_path_buf(),
                table: table.into(),
                row: format!("token {}", t.hex()),
                field: "token".into(),
                message: "duplicate token".into(),
            });
        }
    }
    Ok(map)
}

/// Cell `i` of `row`; allocates only on error (this runs for every cell of ~1M box rows).
#[inline]
fn get<'r>(
    row: &'r Row<'_>,
    i: usize,
    db: &Path,
    table: &str,
) -> Result<rusqlite::types::ValueRef<'r>> {
    row.get_ref(i).map_err(|e| IngestError::Sqlite {
        path: db.to_path_buf(),
        table: Some(table.to_string()),
        message: e.to_string(),
    })
}

fn read_meta(conn: &Connection, db: &Path) -> Result<LogMeta> {
    let sql =
        "SELECT token, vehicle_name, date, timestamp, logfile, location, map_version FROM log";
    let mut metas = Vec::new();
    for_each_row(conn, db, "log", sql, |row, i| {
        let c = RowCtx {
            path: db,
            table: "log",
            key: get(row, 0, db, "log")?,
            ordinal: i,
        };
        let text = |j: usize, f: &str| -> Result<String> {
            Ok(c.opt_text(get(row, j, db, "log")?, f)?
                .unwrap_or("")
                .to_string())
        };
        let map_version = c
            .opt_text(get(row, 6, db, "log")?, "map_version")?
            .ok_or_else(|| c.bad("map_version", "NULL (the map location is required)"))?;
        metas.push(LogMeta {
            token: Token(c.token(c.key, "token")?.to_vec()),
            log_name: log_name_of(db),
            vehicle_name: text(1, "vehicle_name")?,
            date: text(2, "date")?,
            timestamp_us: c.int(get(row, 3, db, "log")?, "timestamp")?,
            logfile: text(4, "logfile")?,
            location: text(5, "location")?,
            map_name: map_version
                .strip_suffix(".gpkg")
                .unwrap_or(map_version)
                .to_string(),
        });
        Ok(())
    })?;
    match metas.len() {
        1 => Ok(metas.pop().unwrap_or_default()),
        n => Err(IngestError::Invalid {
            path: db.to_path_buf(),
            message: format!("table `log` has {n} rows, expected exactly 1"),
        }),
    }
}

/// Splits `scene.roadblock_ids` on whitespace and commas (code uses spaces, docs commas).
pub fn parse_roadblock_ids(s: &str) -> std::result::Result<Vec<i64>, String> {
    s.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|p| !p.is_empty())
        .map(|p| {
            p.parse::<i64>()
                .map_err(|_| format!("`{p}` is not an integer id"))
        })
        .collect()
}

fn read_scenes(conn: &Connection, db: &Path) -> Result<(Vec<Scene>, TokenMap)> {
    let sql = "SELECT s.token, s.name, s.roadblock_ids, s.goal_ego_pose_token, \
               ep.token, ep.x, ep.y, ep.qw, ep.qx, ep.qy, ep.qz \
               FROM scene AS s LEFT JOIN ego_pose AS ep ON ep.token = s.goal_ego_pose_token \
               ORDER BY s.name, s.token";
    let mut scenes: Vec<Scene> = Vec::new();
    for_each_row(conn, db, "scene", sql, |row, i| {
        let v = |j| get(row, j, db, "scene");
        let c = RowCtx {
            path: db,
            table: "scene",
            key: v(0)?,
            ordinal: i,
        };
        let token = c.token(c.key, "token")?;
        if scenes.last().is_some_and(|s| s.token.0 == token) {
            return Ok(()); // duplicate ego_pose token in the goal join: same scene again
        }
        let name = c
            .opt_text(v(1)?, "name")?
            .ok_or_else(|| c.bad("name", "NULL scene name"))?;
        let roadblock_ids = match c.opt_text(v(2)?, "roadblock_ids")? {
            Some(s) => parse_roadblock_ids(s).map_err(|m| c.bad("roadblock_ids", m))?,
            None => Vec::new(),
        };
        c.opt_token(v(3)?, "goal_ego_pose_token")?;
        let goal = match v(4)? {
            rusqlite::types::ValueRef::Null => None, // NULL or dangling goal
            key => {
                let e = RowCtx {
                    path: db,
                    table: "ego_pose",
                    key,
                    ordinal: i,
                };
                let q = [
                    e.real(v(7)?, "qw")?,
                    e.real(v(8)?, "qx")?,
                    e.real(v(9)?, "qy")?,
                    e.real(v(10)?, "qz")?,
                ];
                Some(Pose2 {
                    x: e.real(v(5)?, "x")?,
                    y: e.real(v(6)?, "y")?,
                    heading: yaw_from_quaternion(q[0], q[1], q[2], q[3])
                        .ok_or_else(|| e.bad("qw", "zero quaternion"))?,
                })
            }
        };
        scenes.push(Scene {
            token: Token(token.to_vec()),
            name: name.to_string(),
            goal,
            roadblock_ids,
        });
        Ok(())
    })?;
    let map = token_map(db, "scene", scenes.iter().map(|s| &s.token))?;
    Ok((scenes, map))
}

/// Resolves a lidar_pc's scene token to a scene index.
fn scene_of(c: &RowCtx<'_>, v: rusqlite::types::ValueRef<'_>, scenes: &TokenMap) -> Result<u32> {
    let t = c.token(v, "scene_token")?;
    scenes.get(t).copied().ok_or_else(|| {
        c.bad(
            "scene_token",
            format!("{} matches no scene row", hex::encode(t)),
        )
    })
}

fn empty_log(db: &Path) -> IngestError {
    IngestError::Invalid {
        path: db.to_path_buf(),
        message: "empty log: table `lidar_pc` has no rows".into(),
    }
}

fn read_frames(conn: &Connection, db: &Path, scenes: &TokenMap) -> Result<Vec<Frame>> {
    let sql = "SELECT lp.token, lp.timestamp, lp.scene_token, lp.ego_pose_token, \
               ep.token, ep.x, ep.y, ep.qw, ep.qx, ep.qy, ep.qz, ep.vx, ep.vy, \
               ep.acceleration_x, ep.acceleration_y, ep.angular_rate_z \
               FROM lidar_pc AS lp LEFT JOIN ego_pose AS ep ON ep.token = lp.ego_pose_token \
               ORDER BY lp.timestamp, lp.token";
    let mut frames: Vec<Frame> = Vec::new();
    for_each_row(conn, db, "lidar_pc", sql, |row, i| {
        let v = |j| get(row, j, db, "lidar_pc");
        let c = RowCtx {
            path: db,
            table: "lidar_pc",
            key: v(0)?,
            ordinal: i,
        };
        let token = c.token(c.key, "token")?;
        let pose_token = c.token(v(3)?, "ego_pose_token")?;
        let key = v(4)?;
        if matches!(key, rusqlite::types::ValueRef::Null) {
            return Err(c.bad(
                "ego_pose_token",
                format!("{} matches no ego_pose row", hex::encode(pose_token)),
            ));
        }
        let e = RowCtx {
            path: db,
            table: "ego_pose",
            key,
            ordinal: i,
        };
        let (qw, qx, qy, qz) = (
            e.real(v(7)?, "qw")?,
            e.real(v(8)?, "qx")?,
            e.real(v(9)?, "qy")?,
            e.real(v(10)?, "qz")?,
        );
        let ego = EgoState {
            x: e.real(v(5)?, "x")?,
            y: e.real(v(6)?, "y")?,
            heading: yaw_from_quaternion(qw, qx, qy, qz)
                .ok_or_else(|| e.bad("qw", "zero quaternion"))?,
            vx: e.real(v(11)?, "vx")?,
            vy: e.real(v(12)?, "vy")?,
            ax: e.real(v(13)?, "acceleration_x")?,
            ay: e.real(v(14)?, "acceleration_y")?,
            yaw_rate: e.real(v(15)?, "angular_rate_z")?,
        };
        frames.push(Frame {
            token: Token(token.to_vec()),
            timestamp_us: c.int(v(1)?, "timestamp")?,
            scene: scene_of(&c, v(2)?, scenes)?,
            ego,
        });
        Ok(())
    })?;
    if frames.is_empty() {
        return Err(empty_log(db));
    }
    Ok(frames)
}

fn read_stamps(conn: &Connection, db: &Path, scenes: &TokenMap) -> Result<Vec<FrameStamp>> {
    let sql = "SELECT token, timestamp, scene_token FROM lidar_pc ORDER BY timestamp, token";
    let mut frames = Vec::new();
    for_each_row(conn, db, "lidar_pc", sql, |row, i| {
        let v = |j| get(row, j, db, "lidar_pc");
        let c = RowCtx {
            path: db,
            table: "lidar_pc",
            key: v(0)?,
            ordinal: i,
        };
        frames.push(FrameStamp {
            token: Token(c.token(c.key, "token")?.to_vec()),
            timestamp_us: c.int(v(1)?, "timestamp")?,
            scene: scene_of(&c, v(2)?, scenes)?,
        });
        Ok(())
    })?;
    if frames.is_empty() {
        return Err(empty_log(db));
    }
    Ok(frames)
}

/// Tracks sorted by token (so indices do not depend on insertion order), with categories.
fn read_tracks(conn: &Connection, db: &Path) -> Result<(Vec<Track>, TokenMap)> {
    let sql = "SELECT t.token, t.category_token, c.token, c.name, t.width, t.length, t.height \
               FROM track AS t LEFT JOIN category AS c ON c.token = t.category_token";
    let mut tracks = Vec::new();
    for_each_row(conn, db, "track", sql, |row, i| {
        let v = |j| get(row, j, db, "track");
        let c = RowCtx {
            path: db,
            table: "track",
            key: v(0)?,
            ordinal: i,
        };
        let token = c.token(c.key, "token")?;
        let cat_token = c.token(v(1)?, "category_token")?;
        let cat_key = v(2)?;
        if matches!(cat_key, rusqlite::types::ValueRef::Null) {
            return Err(c.bad(
                "category_token",
                format!("{} matches no category row", hex::encode(cat_token)),
            ));
        }
        let cat = RowCtx {
            path: db,
            table: "category",
            key: cat_key,
            ordinal: i,
        };
        let name = cat.opt_text(v(3)?, "name")?.unwrap_or("NULL");
        let category = Category::from_name(name).ok_or_else(|| {
            cat.bad(
                "name",
                format!(
                    "unknown category name `{name}` (used by track {})",
                    hex::encode(token)
                ),
            )
        })?;
        tracks.push(Track {
            token: Token(token.to_vec()),
            category,
            width: c.real(v(4)?, "width")?,
            length: c.real(v(5)?, "length")?,
            height: c.real(v(6)?, "height")?,
        });
        Ok(())
    })?;
    tracks.sort_by(|a, b| a.token.cmp(&b.token));
    let map = token_map(db, "track", tracks.iter().map(|t| &t.token))?;
    Ok((tracks, map))
}

/// Resolves a `lidar_pc_token` foreign key to a frame index.
fn frame_of(c: &RowCtx<'_>, v: rusqlite::types::ValueRef<'_>, frames: &TokenMap) -> Result<u32> {
    let t = c.token(v, "lidar_pc_token")?;
    frames.get(t).copied().ok_or_else(|| {
        c.bad(
            "lidar_pc_token",
            format!("{} matches no lidar_pc row", hex::encode(t)),
        )
    })
}

/// Reads boxes, drops unused tracks and renumbers tracks by first appearance.
fn read_boxes(
    conn: &Connection,
    db: &Path,
    frames: &TokenMap,
    track_map: &TokenMap,
    tracks: Vec<Track>,
    stats: &mut ReadStats,
) -> Result<(Vec<Track>, Vec<TrackedBox>)> {
    let sql = "SELECT token, lidar_pc_token, track_token, x, y, yaw, vx, vy, width, length, height \
               FROM lidar_box";
    let mut boxes = Vec::new();
    for_each_row(conn, db, "lidar_box", sql, |row, i| {
        let v = |j| get(row, j, db, "lidar_box");
        let c = RowCtx {
            path: db,
            table: "lidar_box",
            key: v(0)?,
            ordinal: i,
        };
        c.token(c.key, "token")?;
        let frame = frame_of(&c, v(1)?, frames)?;
        let Some(track_token) = c.opt_token(v(2)?, "track_token")? else {
            stats.boxes_without_track += 1;
            return Ok(());
        };
        let track = *track_map.get(track_token).ok_or_else(|| {
            c.bad(
                "track_token",
                format!("{} matches no track row", hex::encode(track_token)),
            )
        })?;
        boxes.push(TrackedBox {
            frame,
            track,
            x: c.real(v(3)?, "x")?,
            y: c.real(v(4)?, "y")?,
            yaw: c.real(v(5)?, "yaw")?,
            vx: c.real(v(6)?, "vx")?,
            vy: c.real(v(7)?, "vy")?,
            width: c.real(v(8)?, "width")?,
            length: c.real(v(9)?, "length")?,
            height: c.real(v(10)?, "height")?,
            row: i as u32,
        });
        Ok(())
    })?;
    // Sorted by (frame, track token); number tracks by first appearance; re-sort by new index.
    boxes.sort_by_key(|b| (b.frame, b.track));
    let mut renum = vec![u32::MAX; tracks.len()];
    let mut kept = Vec::new();
    for b in &mut boxes {
        let r = &mut renum[b.track as usize];
        if *r == u32::MAX {
            *r = kept.len() as u32;
            kept.push(tracks[b.track as usize].clone());
        }
        b.track = *r;
    }
    boxes.sort_by_key(|b| (b.frame, b.track));
    Ok((kept, boxes))
}

fn read_lights(conn: &Connection, db: &Path, frames: &TokenMap) -> Result<Vec<TrafficLight>> {
    let sql = "SELECT token, lidar_pc_token, lane_connector_id, status FROM traffic_light_status";
    let mut lights = Vec::new();
    for_each_row(conn, db, "traffic_light_status", sql, |row, i| {
        let v = |j| get(row, j, db, "traffic_light_status");
        let c = RowCtx {
            path: db,
            table: "traffic_light_status",
            key: v(0)?,
            ordinal: i,
        };
        c.token(c.key, "token")?;
        lights.push(TrafficLight {
            frame: frame_of(&c, v(1)?, frames)?,
            connector_fid: c.int(v(2)?, "lane_connector_id")?,
            status: c
                .opt_text(v(3)?, "status")?
                .map(TrafficLightStatus::from_text)
                .unwrap_or(TrafficLightStatus::Unknown),
        });
        Ok(())
    })?;
    lights.sort_by_key(|l| (l.frame, l.connector_fid, l.status as u8));
    Ok(lights)
}

fn read_tags(
    conn: &Connection,
    db: &Path,
    frames: &TokenMap,
    stats: &mut ReadStats,
) -> Result<Vec<ScenarioTag>> {
    let sql = "SELECT token, lidar_pc_token, type FROM scenario_tag";
    let mut tags = Vec::new();
    for_each_row(conn, db, "scenario_tag", sql, |row, i| {
        let v = |j| get(row, j, db, "scenario_tag");
        let c = RowCtx {
            path: db,
            table: "scenario_tag",
            key: v(0)?,
            ordinal: i,
        };
        c.token(c.key, "token")?;
        let frame = frame_of(&c, v(1)?, frames)?;
        match c.opt_text(v(2)?, "type")? {
            Some(kind) => tags.push(ScenarioTag {
                frame,
                kind: kind.to_string(),
            }),
            None => stats.tags_without_type += 1,
        }
        Ok(())
    })?;
    tags.sort_by(|a, b| (a.frame, &a.kind).cmp(&(b.frame, &b.kind)));
    Ok(tags)
}
