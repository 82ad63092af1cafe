//! Writes one log DB with the 12 tables of nuplan-format §1.3 (exact column lists), 8-byte
//! BLOB tokens, µs timestamps, UTM coordinates; to `<name>.db.tmp`, then renamed.

use std::path::Path;

use carp_ingest::log::Category;
use rusqlite::{Connection, params};

use crate::error::SynthError;
use crate::geom::P;
use crate::names::Location;
use crate::pickle::{pickle_floats, pickle_matrix};
use crate::rng::TokenMint;
use crate::sim::SimLog;
use crate::truth::LogTruth;
use crate::world::Light;

/// The DDL of the 12 tables, in the column order of the format notes.
pub const SCHEMA: &str = "
CREATE TABLE log (token BLOB NOT NULL, vehicle_name VARCHAR(64), date VARCHAR(64), timestamp INTEGER, logfile VARCHAR(64), location VARCHAR(64), map_version VARCHAR(64), PRIMARY KEY (token));
CREATE TABLE ego_pose (token BLOB NOT NULL, timestamp INTEGER, x FLOAT, y FLOAT, z FLOAT, qw FLOAT, qx FLOAT, qy FLOAT, qz FLOAT, vx FLOAT, vy FLOAT, vz FLOAT, acceleration_x FLOAT, acceleration_y FLOAT, acceleration_z FLOAT, angular_rate_x FLOAT, angular_rate_y FLOAT, angular_rate_z FLOAT, epsg INTEGER, log_token BLOB NOT NULL, PRIMARY KEY (token), FOREIGN KEY(log_token) REFERENCES log (token));
CREATE TABLE lidar (token BLOB NOT NULL, log_token BLOB NOT NULL, channel VARCHAR(64), model VARCHAR(64), translation BLOB, rotation BLOB, PRIMARY KEY (token), FOREIGN KEY(log_token) REFERENCES log (token));
CREATE TABLE lidar_pc (token BLOB NOT NULL, next_token BLOB, prev_token BLOB, ego_pose_token BLOB NOT NULL, lidar_token BLOB NOT NULL, scene_token BLOB NOT NULL, filename VARCHAR(128), timestamp INTEGER, PRIMARY KEY (token), FOREIGN KEY(next_token) REFERENCES lidar_pc (token), FOREIGN KEY(prev_token) REFERENCES lidar_pc (token), FOREIGN KEY(ego_pose_token) REFERENCES ego_pose (token), FOREIGN KEY(lidar_token) REFERENCES lidar (token), FOREIGN KEY(scene_token) REFERENCES scene (token));
CREATE TABLE lidar_box (token BLOB NOT NULL, lidar_pc_token BLOB NOT NULL, track_token BLOB, next_token BLOB, prev_token BLOB, x FLOAT, y FLOAT, z FLOAT, width FLOAT, length FLOAT, height FLOAT, vx FLOAT, vy FLOAT, vz FLOAT, yaw FLOAT, confidence FLOAT, PRIMARY KEY (token), FOREIGN KEY(lidar_pc_token) REFERENCES lidar_pc (token), FOREIGN KEY(track_token) REFERENCES track (token), FOREIGN KEY(next_token) REFERENCES lidar_box (token), FOREIGN KEY(prev_token) REFERENCES lidar_box (token));
CREATE TABLE track (token BLOB NOT NULL, category_token BLOB NOT NULL, width FLOAT, length FLOAT, height FLOAT, PRIMARY KEY (token), FOREIGN KEY(category_token) REFERENCES category (token));
CREATE TABLE category (token BLOB NOT NULL, name VARCHAR(64), description TEXT, PRIMARY KEY (token));
CREATE TABLE scene (token BLOB NOT NULL, log_token BLOB NOT NULL, name TEXT, goal_ego_pose_token BLOB, roadblock_ids TEXT, PRIMARY KEY (token), FOREIGN KEY(log_token) REFERENCES log (token), FOREIGN KEY(goal_ego_pose_token) REFERENCES ego_pose (token));
CREATE TABLE scenario_tag (token BLOB NOT NULL, lidar_pc_token BLOB NOT NULL, type TEXT, agent_track_token BLOB, PRIMARY KEY (token), FOREIGN KEY(lidar_pc_token) REFERENCES lidar_pc (token), FOREIGN KEY(agent_track_token) REFERENCES track (token));
CREATE TABLE traffic_light_status (token BLOB NOT NULL, lidar_pc_token BLOB NOT NULL, lane_connector_id INTEGER, status VARCHAR(8), PRIMARY KEY (token), FOREIGN KEY(lidar_pc_token) REFERENCES lidar_pc (token));
CREATE TABLE camera (token BLOB NOT NULL, log_token BLOB NOT NULL, channel VARCHAR(64), model VARCHAR(64), translation BLOB, rotation BLOB, intrinsic BLOB, distortion BLOB, width INTEGER, height INTEGER, PRIMARY KEY (token), FOREIGN KEY(log_token) REFERENCES log (token));
CREATE TABLE image (token BLOB NOT NULL, next_token BLOB, prev_token BLOB, ego_pose_token BLOB NOT NULL, camera_token BLOB NOT NULL, filename_jpg VARCHAR(128), timestamp INTEGER, PRIMARY KEY (token), FOREIGN KEY(ego_pose_token) REFERENCES ego_pose (token), FOREIGN KEY(camera_token) REFERENCES camera (token));
";

/// Indexes for the devkit's hot queries (their presence in real files is unverified).
const INDEXES: &str = "
CREATE INDEX ix_lidar_pc_timestamp ON lidar_pc (timestamp);
CREATE INDEX ix_lidar_box_lidar_pc_token ON lidar_box (lidar_pc_token);
CREATE INDEX ix_lidar_box_track_token ON lidar_box (track_token);
CREATE INDEX ix_scenario_tag_lidar_pc_token ON scenario_tag (lidar_pc_token);
CREATE INDEX ix_traffic_light_status_lidar_pc_token ON traffic_light_status (lidar_pc_token);
";

/// The eight nuPlan camera channels.
const CAMERAS: [&str; 8] = [
    "CAM_F0", "CAM_L0", "CAM_L1", "CAM_L2", "CAM_R0", "CAM_R1", "CAM_R2", "CAM_B0",
];

/// Category tokens are the same in every log (minted from a fixed salt).
pub fn category_tokens() -> Vec<(Category, [u8; 8])> {
    let mut m = TokenMint::new(0xCA7E_6021);
    Category::ALL.iter().map(|&c| (c, m.mint())).collect()
}

fn light_text(l: Light) -> &'static str {
    match l {
        Light::Green => "green",
        Light::Yellow => "yellow",
        Light::Red => "red",
    }
}

/// Writes the log DB of `log` at `path` and returns its truth.
pub fn write_log_db(
    path: &Path,
    loc: &Location,
    origin: P,
    log: &SimLog,
) -> Result<LogTruth, SynthError> {
    let tmp = path.with_extension("db.tmp");
    if tmp.exists() {
        std::fs::remove_file(&tmp).map_err(|e| SynthError::io(&tmp, e))?;
    }
    let conn = Connection::open(&tmp).map_err(|e| SynthError::sqlite(&tmp, "-", e))?;
    let err = |table: &'static str| {
        let tmp = tmp.clone();
        move |e: rusqlite::Error| SynthError::sqlite(&tmp, table, e)
    };
    conn.execute_batch(
        "PRAGMA foreign_keys = OFF; PRAGMA journal_mode = OFF; PRAGMA synchronous = OFF;",
    )
    .map_err(err("-"))?;
    conn.execute_batch(SCHEMA).map_err(err("schema"))?;
    let mut mint = TokenMint::new(crate::rng::mix64(log.start_us as u64) ^ log.name.len() as u64);
    let log_tok = mint.mint();

    conn.execute_batch("BEGIN").map_err(err("-"))?;
    conn.execute(
        "INSERT INTO log VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
        params![
            &log_tok[..],
            log.clock.vehicle,
            log.clock.date(),
            log.start_us,
            log.name,
            loc.city,
            loc.name
        ],
    )
    .map_err(err("log"))?;
    let cats = category_tokens();
    {
        let mut st = conn
            .prepare("INSERT INTO category VALUES (?1, ?2, ?3)")
            .map_err(err("category"))?;
        for (c, tok) in &cats {
            st.execute(params![
                &tok[..],
                c.name(),
                format!("synthetic {}", c.name())
            ])
            .map_err(err("category"))?;
        }
    }
    let lidar_tok = mint.mint();
    conn.execute(
        "INSERT INTO lidar VALUES (?1, ?2, 'MergedPointCloud', 'synthetic-merged', ?3, ?4)",
        params![
            &lidar_tok[..],
            &log_tok[..],
            pickle_floats(&[1.5, 0.0, 1.9]),
            pickle_floats(&[1.0, 0.0, 0.0, 0.0])
        ],
    )
    .map_err(err("lidar"))?;
    let mut cam_toks = vec![];
    {
        let mut st = conn
            .prepare("INSERT INTO camera VALUES (?1, ?2, ?3, 'synthetic-cam', ?4, ?5, ?6, ?7, 1920, 1080)")
            .map_err(err("camera"))?;
        for (i, ch) in CAMERAS.iter().enumerate() {
            let tok = mint.mint();
            let yaw = -(i as f64) * std::f64::consts::TAU / 8.0;
            let intr = pickle_matrix(&[
                vec![1545.0, 0.0, 960.0],
                vec![0.0, 1545.0, 560.0],
                vec![0.0, 0.0, 1.0],
            ]);
            st.execute(params![
                &tok[..],
                &log_tok[..],
                ch,
                pickle_floats(&[1.6, 0.0, 1.6]),
                pickle_floats(&[(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()]),
                intr,
                pickle_floats(&[-0.35, 0.15, 0.0, 0.0, -0.03]),
            ])
            .map_err(err("camera"))?;
            cam_toks.push(tok);
        }
    }
    // ego_pose
    let pose_toks: Vec<[u8; 8]> = (0..log.poses.len()).map(|_| mint.mint()).collect();
    {
        let mut st = conn
            .prepare("INSERT INTO ego_pose VALUES (?1, ?2, ?3, ?4, ?5, ?6, 0.0, 0.0, ?7, ?8, ?9, 0.0, ?10, ?11, 0.0, 0.0, 0.0, ?12, ?13, ?14)")
            .map_err(err("ego_pose"))?;
        for (p, tok) in log.poses.iter().zip(&pose_toks) {
            st.execute(params![
                &tok[..],
                p.t_us,
                p.x + origin[0],
                p.y + origin[1],
                loc.elevation,
                (p.h / 2.0).cos(),
                (p.h / 2.0).sin(),
                p.vx,
                p.vy,
                p.ax,
                p.ay,
                p.yaw_rate,
                loc.epsg,
                &log_tok[..],
            ])
            .map_err(err("ego_pose"))?;
        }
    }
    // scenes
    let scene_toks: Vec<[u8; 8]> = log.scenes.iter().map(|_| mint.mint()).collect();
    let scene_names: Vec<String> = (0..log.scenes.len())
        .map(|i| format!("{}-scene-{i:04}", log.name))
        .collect();
    {
        let mut st = conn
            .prepare("INSERT INTO scene VALUES (?1, ?2, ?3, ?4, ?5)")
            .map_err(err("scene"))?;
        for (i, sc) in log.scenes.iter().enumerate() {
            let goal = pose_toks[log.frame_pose[sc.goal_frame]];
            let ids: Vec<String> = sc.roadblocks.iter().map(|r| r.to_string()).collect();
            st.execute(params![
                &scene_toks[i][..],
                &log_tok[..],
                scene_names[i],
                &goal[..],
                ids.join(" ")
            ])
            .map_err(err("scene"))?;
        }
    }
    // lidar_pc
    let n = log.lidar_us.len();
    let pc_toks: Vec<[u8; 8]> = (0..n).map(|_| mint.mint()).collect();
    let mut frame_scene = vec![0usize; n];
    for (i, sc) in log.scenes.iter().enumerate() {
        for fs in &mut frame_scene[sc.first..sc.end] {
            *fs = i;
        }
    }
    {
        let mut st = conn
            .prepare("INSERT INTO lidar_pc VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)")
            .map_err(err("lidar_pc"))?;
        for f in 0..n {
            let next = (f + 1 < n).then(|| pc_toks[f + 1].to_vec());
            let prev = (f > 0).then(|| pc_toks[f - 1].to_vec());
            st.execute(params![
                &pc_toks[f][..],
                next,
                prev,
                &pose_toks[log.frame_pose[f]][..],
                &lidar_tok[..],
                &scene_toks[frame_scene[f]][..],
                format!(
                    "{}/MergedPointCloud/{}.pcd",
                    log.name,
                    hex::encode(pc_toks[f])
                ),
                log.lidar_us[f],
            ])
            .map_err(err("lidar_pc"))?;
        }
    }
    // tracks
    let track_toks: Vec<[u8; 8]> = log.tracks.iter().map(|_| mint.mint()).collect();
    {
        let mut st = conn
            .prepare("INSERT INTO track VALUES (?1, ?2, ?3, ?4, ?5)")
            .map_err(err("track"))?;
        for (tr, tok) in log.tracks.iter().zip(&track_toks) {
            let cat = cats
                .iter()
                .find(|(c, _)| *c == tr.cat)
                .map(|(_, t)| *t)
                .unwrap_or(cats[0].1);
            st.execute(params![
                &tok[..],
                &cat[..],
                tr.size[1],
                tr.size[0],
                tr.size[2]
            ])
            .map_err(err("track"))?;
        }
    }
    // lidar_box with per-track prev/next chains
    let box_toks: Vec<Vec<[u8; 8]>> = log
        .boxes
        .iter()
        .map(|fb| fb.iter().map(|_| mint.mint()).collect())
        .collect();
    let mut last_of_track: Vec<Option<(usize, usize)>> = vec![None; log.tracks.len()];
    let mut prev_of: Vec<Vec<Option<(usize, usize)>>> =
        log.boxes.iter().map(|fb| vec![None; fb.len()]).collect();
    let mut next_of: Vec<Vec<Option<(usize, usize)>>> = prev_of.clone();
    for (f, fb) in log.boxes.iter().enumerate() {
        for (i, b) in fb.iter().enumerate() {
            if let Some((pf, pi)) = last_of_track[b.track as usize] {
                prev_of[f][i] = Some((pf, pi));
                next_of[pf][pi] = Some((f, i));
            }
            last_of_track[b.track as usize] = Some((f, i));
        }
    }
    {
        let mut st = conn
            .prepare("INSERT INTO lidar_box VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, 0.0, ?14, ?15)")
            .map_err(err("lidar_box"))?;
        for (f, fb) in log.boxes.iter().enumerate() {
            for (i, b) in fb.iter().enumerate() {
                let tr = &log.tracks[b.track as usize];
                let tok = |o: Option<(usize, usize)>| o.map(|(ff, ii)| box_toks[ff][ii].to_vec());
                st.execute(params![
                    &box_toks[f][i][..],
                    &pc_toks[f][..],
                    &track_toks[b.track as usize][..],
                    tok(next_of[f][i]),
                    tok(prev_of[f][i]),
                    b.x + origin[0],
                    b.y + origin[1],
                    loc.elevation + tr.size[2] / 2.0,
                    tr.size[1],
                    tr.size[0],
                    tr.size[2],
                    b.vx,
                    b.vy,
                    b.yaw,
                    1.0,
                ])
                .map_err(err("lidar_box"))?;
            }
        }
    }
    // scenario tags
    {
        let mut st = conn
            .prepare("INSERT INTO scenario_tag VALUES (?1, ?2, ?3, NULL)")
            .map_err(err("scenario_tag"))?;
        for &(f, tag) in &log.tags {
            let tok = mint.mint();
            st.execute(params![&tok[..], &pc_toks[f][..], tag])
                .map_err(err("scenario_tag"))?;
        }
    }
    // traffic lights
    {
        let mut st = conn
            .prepare("INSERT INTO traffic_light_status VALUES (?1, ?2, ?3, ?4)")
            .map_err(err("traffic_light_status"))?;
        for (f, fl) in log.lights.iter().enumerate() {
            for &(fid, l) in fl {
                let tok = mint.mint();
                st.execute(params![&tok[..], &pc_toks[f][..], fid, light_text(l)])
                    .map_err(err("traffic_light_status"))?;
            }
        }
    }
    // front-camera images at 10 Hz, sharing the lidar_pc's ego pose
    {
        let frames: Vec<usize> = (0..n).step_by(2).collect();
        let toks: Vec<[u8; 8]> = frames.iter().map(|_| mint.mint()).collect();
        let mut st = conn
            .prepare("INSERT INTO image VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)")
            .map_err(err("image"))?;
        for (k, &f) in frames.iter().enumerate() {
            let next = toks.get(k + 1).map(|t| t.to_vec());
            let prev = (k > 0).then(|| toks[k - 1].to_vec());
            st.execute(params![
                &toks[k][..],
                next,
                prev,
                &pose_toks[log.frame_pose[f]][..],
                &cam_toks[0][..],
                format!("{}/CAM_F0/{}.jpg", log.name, hex::encode(toks[k])),
                log.lidar_us[f] + 3_000,
            ])
            .map_err(err("image"))?;
        }
    }
    conn.execute_batch(INDEXES).map_err(err("index"))?;
    conn.execute_batch("COMMIT").map_err(err("-"))?;
    drop(conn);
    std::fs::rename(&tmp, path).map_err(|e| SynthError::io(path, e))?;

    let mut per_cat: Vec<(String, usize)> = Category::ALL
        .iter()
        .map(|c| {
            (
                c.name().to_string(),
                log.tracks.iter().filter(|t| t.cat == *c).count(),
            )
        })
        .collect();
    per_cat.sort();
    Ok(LogTruth {
        log_name: log.name.clone(),
        lidar_tokens: pc_toks.iter().map(|t| t.to_vec()).collect(),
        lidar_timestamps: log.lidar_us.clone(),
        ego: log
            .frame_pose
            .iter()
            .map(|&j| {
                let p = &log.poses[j];
                [p.x + origin[0], p.y + origin[1], p.h]
            })
            .collect(),
        boxes_per_frame: log.boxes.iter().map(|b| b.len() as u32).collect(),
        scene_names,
        tags: log.tags.iter().map(|&(f, t)| (f, t.to_string())).collect(),
        ego_pose_count: log.poses.len(),
        tracks_per_category: per_cat,
    })
}
