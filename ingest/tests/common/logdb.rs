//! Test fixtures: nuPlan log DBs built with the exact 12-table DDL of nuplan-format §1.3.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use rusqlite::{Connection, params};

/// The 12 tables of a real nuPlan log DB, as reconstructed in nuplan-format §1.3.
pub const DDL: &str = "
CREATE TABLE log(
  token BLOB(8) PRIMARY KEY NOT NULL, vehicle_name VARCHAR(64), date VARCHAR(64),
  timestamp INTEGER, logfile VARCHAR(64), location VARCHAR(64), map_version VARCHAR(64));
CREATE TABLE ego_pose(
  token BLOB(8) PRIMARY KEY NOT NULL, timestamp INTEGER,
  x FLOAT, y FLOAT, z FLOAT, qw FLOAT, qx FLOAT, qy FLOAT, qz FLOAT,
  vx FLOAT, vy FLOAT, vz FLOAT,
  acceleration_x FLOAT, acceleration_y FLOAT, acceleration_z FLOAT,
  angular_rate_x FLOAT, angular_rate_y FLOAT, angular_rate_z FLOAT,
  epsg INTEGER, log_token BLOB(8) NOT NULL REFERENCES log(token));
CREATE TABLE lidar(
  token BLOB(8) PRIMARY KEY NOT NULL, log_token BLOB(8) NOT NULL REFERENCES log(token),
  channel VARCHAR(64), model VARCHAR(64), translation BLOB, rotation BLOB);
CREATE TABLE lidar_pc(
  token BLOB(8) PRIMARY KEY NOT NULL,
  next_token BLOB(8) REFERENCES lidar_pc(token), prev_token BLOB(8) REFERENCES lidar_pc(token),
  ego_pose_token BLOB(8) NOT NULL REFERENCES ego_pose(token),
  lidar_token BLOB(8) NOT NULL REFERENCES lidar(token),
  scene_token BLOB(8) NOT NULL REFERENCES scene(token),
  filename VARCHAR(128), timestamp INTEGER);
CREATE TABLE lidar_box(
  token BLOB(8) PRIMARY KEY NOT NULL,
  lidar_pc_token BLOB(8) NOT NULL REFERENCES lidar_pc(token),
  track_token BLOB(8) REFERENCES track(token),
  next_token BLOB(8) REFERENCES lidar_box(token), prev_token BLOB(8) REFERENCES lidar_box(token),
  x FLOAT, y FLOAT, z FLOAT, width FLOAT, length FLOAT, height FLOAT,
  vx FLOAT, vy FLOAT, vz FLOAT, yaw FLOAT, confidence FLOAT);
CREATE TABLE track(
  token BLOB(8) PRIMARY KEY NOT NULL,
  category_token BLOB(8) NOT NULL REFERENCES category(token),
  width FLOAT, length FLOAT, height FLOAT);
CREATE TABLE category(token BLOB(8) PRIMARY KEY NOT NULL, name VARCHAR(64), description TEXT);
CREATE TABLE scene(
  token BLOB(8) PRIMARY KEY NOT NULL, log_token BLOB(8) NOT NULL REFERENCES log(token),
  name TEXT, goal_ego_pose_token BLOB(8) REFERENCES ego_pose(token), roadblock_ids TEXT);
CREATE TABLE scenario_tag(
  token BLOB(8) PRIMARY KEY NOT NULL,
  lidar_pc_token BLOB(8) NOT NULL REFERENCES lidar_pc(token),
  type TEXT, agent_track_token BLOB(8) REFERENCES track(token));
CREATE TABLE traffic_light_status(
  token BLOB(8) PRIMARY KEY NOT NULL,
  lidar_pc_token BLOB(8) NOT NULL REFERENCES lidar_pc(token),
  lane_connector_id INTEGER, status VARCHAR(8));
CREATE TABLE camera(
  token BLOB(8) PRIMARY KEY NOT NULL, log_token BLOB(8) NOT NULL REFERENCES log(token),
  channel VARCHAR(64), model VARCHAR(64), translation BLOB, rotation BLOB,
  intrinsic BLOB, distortion BLOB, width INTEGER, height INTEGER);
CREATE TABLE image(
  token BLOB(8) PRIMARY KEY NOT NULL, next_token BLOB(8), prev_token BLOB(8),
  ego_pose_token BLOB(8) NOT NULL REFERENCES ego_pose(token),
  camera_token BLOB(8) NOT NULL REFERENCES camera(token),
  filename_jpg VARCHAR(128), timestamp INTEGER);
";

/// A token of `len` bytes encoding `kind` (first byte) and `n` (remaining bytes, big endian).
pub fn tok(len: usize, kind: u8, n: u32) -> Vec<u8> {
    let mut t = vec![0u8; len];
    t[0] = kind;
    let k = (len - 1).min(4);
    t[len - k..].copy_from_slice(&n.to_be_bytes()[4 - k..]);
    t
}

/// Token kinds (first byte).
pub mod kind {
    pub const LOG: u8 = 1;
    pub const SCENE: u8 = 2;
    pub const POSE: u8 = 3;
    pub const PC: u8 = 4;
    pub const BOX: u8 = 5;
    pub const TRACK: u8 = 6;
    pub const CAT: u8 = 7;
    pub const TAG: u8 = 8;
    pub const LIGHT: u8 = 9;
    pub const LIDAR: u8 = 10;
}

/// An open fixture DB being written.
pub struct Db {
    pub conn: Connection,
    pub path: PathBuf,
    pub len: usize,
}

impl Db {
    /// Creates `dir/name` with the DDL, a log row, a lidar row and the 7 categories.
    pub fn create(dir: &Path, name: &str, token_len: usize, map_version: &str) -> Db {
        let path = dir.join(name);
        let conn = Connection::open(&path).unwrap();
        // Fixtures insert rows in any order (and some tests need dangling keys).
        conn.execute_batch(
            "PRAGMA foreign_keys = OFF; PRAGMA synchronous = OFF; PRAGMA journal_mode = MEMORY",
        )
        .unwrap();
        conn.execute_batch(DDL).unwrap();
        let db = Db {
            conn,
            path,
            len: token_len,
        };
        db.conn
            .execute(
                "INSERT INTO log VALUES (?1, 'veh-35', '2021-05-12', 1620858198000000, \
                 'logfile-a', 'las_vegas', ?2)",
                params![db.t(kind::LOG, 0), map_version],
            )
            .unwrap();
        db.conn
            .execute(
                "INSERT INTO lidar VALUES (?1, ?2, 'MergedPointCloud', 'm', NULL, NULL)",
                params![db.t(kind::LIDAR, 0), db.t(kind::LOG, 0)],
            )
            .unwrap();
        for (i, n) in [
            "vehicle",
            "bicycle",
            "pedestrian",
            "traffic_cone",
            "barrier",
            "czone_sign",
            "generic_object",
        ]
        .iter()
        .enumerate()
        {
            db.conn
                .execute(
                    "INSERT INTO category VALUES (?1, ?2, '')",
                    params![db.t(kind::CAT, i as u32), n],
                )
                .unwrap();
        }
        db
    }

    /// A token of this DB's length.
    pub fn t(&self, k: u8, n: u32) -> Vec<u8> {
        tok(self.len, k, n)
    }

    /// Inserts a scene (goal = ego_pose number, if any).
    pub fn scene(&self, n: u32, name: &str, goal: Option<u32>, roadblocks: &str) {
        self.conn
            .execute(
                "INSERT INTO scene VALUES (?1, ?2, ?3, ?4, ?5)",
                params![
                    self.t(kind::SCENE, n),
                    self.t(kind::LOG, 0),
                    name,
                    goal.map(|g| self.t(kind::POSE, g)),
                    roadblocks
                ],
            )
            .unwrap();
    }

    /// Inserts an ego pose: position, quaternion (w, x, y, z), body velocity / acceleration,
    /// yaw rate.
    #[allow(clippy::too_many_arguments)]
    pub fn pose(
        &self,
        n: u32,
        ts: i64,
        xy: [f64; 2],
        q: [f64; 4],
        v: [f64; 2],
        a: [f64; 2],
        wz: f64,
    ) {
        self.conn
            .execute(
                "INSERT INTO ego_pose VALUES (?1, ?2, ?3, ?4, 0.5, ?5, ?6, ?7, ?8, ?9, ?10, 0.0, \
                 ?11, ?12, 0.0, 0.0, 0.0, ?13, 32611, ?14)",
                params![
                    self.t(kind::POSE, n),
                    ts,
                    xy[0],
                    xy[1],
                    q[0],
                    q[1],
                    q[2],
                    q[3],
                    v[0],
                    v[1],
                    a[0],
                    a[1],
                    wz,
                    self.t(kind::LOG, 0)
                ],
            )
            .unwrap();
    }

    /// Inserts a lidar_pc linked to ego pose `pose` and scene `scene`.
    pub fn pc(&self, n: u32, ts: i64, scene: u32, pose: u32) {
        self.conn
            .execute(
                "INSERT INTO lidar_pc VALUES (?1, NULL, NULL, ?2, ?3, ?4, 'f.pcd', ?5)",
                params![
                    self.t(kind::PC, n),
                    self.t(kind::POSE, pose),
                    self.t(kind::LIDAR, 0),
                    self.t(kind::SCENE, scene),
                    ts
                ],
            )
            .unwrap();
    }

    /// Inserts a track of category index `cat` (order of [`Db::create`]).
    pub fn track(&self, n: u32, cat: u32, wlh: [f64; 3]) {
        self.conn
            .execute(
                "INSERT INTO track VALUES (?1, ?2, ?3, ?4, ?5)",
                params![
                    self.t(kind::TRACK, n),
                    self.t(kind::CAT, cat),
                    wlh[0],
                    wlh[1],
                    wlh[2]
                ],
            )
            .unwrap();
    }

    /// Inserts a box on lidar_pc `pc` of track `track` (None = NULL track token).
    pub fn bbox(&self, n: u32, pc: u32, track: Option<u32>, x: f64, y: f64, yaw: f64) {
        self.conn
            .execute(
                "INSERT INTO lidar_box VALUES (?1, ?2, ?3, NULL, NULL, ?4, ?5, 0.0, 2.0, 4.5, 1.6, \
                 1.5, -0.5, 0.0, ?6, 0.9)",
                params![
                    self.t(kind::BOX, n),
                    self.t(kind::PC, pc),
                    track.map(|k| self.t(kind::TRACK, k)),
                    x,
                    y,
                    yaw
                ],
            )
            .unwrap();
    }

    /// Inserts a scenario tag on lidar_pc `pc`.
    pub fn tag(&self, n: u32, pc: u32, ty: &str) {
        self.conn
            .execute(
                "INSERT INTO scenario_tag VALUES (?1, ?2, ?3, NULL)",
                params![self.t(kind::TAG, n), self.t(kind::PC, pc), ty],
            )
            .unwrap();
    }

    /// Inserts a traffic light status row.
    pub fn light(&self, n: u32, pc: u32, fid: i64, status: &str) {
        self.conn
            .execute(
                "INSERT INTO traffic_light_status VALUES (?1, ?2, ?3, ?4)",
                params![self.t(kind::LIGHT, n), self.t(kind::PC, pc), fid, status],
            )
            .unwrap();
    }
}

/// Timestamp of lidar_pc row `i` of a [`grid_log`]: 20 Hz from 1.6e15 µs.
pub fn grid_ts(i: u32) -> i64 {
    1_600_000_000_000_000 + i as i64 * 50_000
}

/// A regular log: `scenes` scenes named `scene-000`.. (inserted in REVERSE name order), each with
/// `per_scene` lidar_pcs at 20 Hz; pc `i` uses pose `i` (pose at x = i, heading 0, vx = 1) and
/// scene `i / per_scene`; scene `s` has goal pose 0 and roadblocks `"{s}"`.
pub fn grid_log(dir: &Path, name: &str, scenes: u32, per_scene: u32) -> Db {
    let db = Db::create(dir, name, 8, "us-nv-las-vegas-strip");
    db.conn.execute_batch("BEGIN").unwrap();
    for s in (0..scenes).rev() {
        db.scene(s, &format!("scene-{s:03}"), Some(0), &format!("{s}"));
    }
    for i in 0..scenes * per_scene {
        db.pose(
            i,
            grid_ts(i) + 7,
            [i as f64, 0.0],
            [1.0, 0.0, 0.0, 0.0],
            [1.0, 0.0],
            [0.0, 0.0],
            0.0,
        );
        db.pc(i, grid_ts(i), i / per_scene, i);
    }
    db.conn.execute_batch("COMMIT").unwrap();
    db
}
