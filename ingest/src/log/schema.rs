//! The tables and columns the log reader needs, checked with `PRAGMA table_info` before any
//! query so that a file from another schema fails with `MissingTable` / `MissingColumn`.

use std::path::Path;

use rusqlite::Connection;

use crate::error::{IngestError, Result};

/// Columns the full reader ([`super::read_log`]) needs, per table.
pub const FULL_SCHEMA: &[(&str, &[&str])] = &[
    (
        "log",
        &[
            "token",
            "vehicle_name",
            "date",
            "timestamp",
            "logfile",
            "location",
            "map_version",
        ],
    ),
    (
        "scene",
        &["token", "name", "goal_ego_pose_token", "roadblock_ids"],
    ),
    (
        "ego_pose",
        &[
            "token",
            "x",
            "y",
            "qw",
            "qx",
            "qy",
            "qz",
            "vx",
            "vy",
            "acceleration_x",
            "acceleration_y",
            "angular_rate_z",
        ],
    ),
    (
        "lidar_pc",
        &["token", "ego_pose_token", "scene_token", "timestamp"],
    ),
    (
        "lidar_box",
        &[
            "token",
            "lidar_pc_token",
            "track_token",
            "x",
            "y",
            "yaw",
            "vx",
            "vy",
            "width",
            "length",
            "height",
        ],
    ),
    (
        "track",
        &["token", "category_token", "width", "length", "height"],
    ),
    ("category", &["token", "name"]),
    (
        "traffic_light_status",
        &["token", "lidar_pc_token", "lane_connector_id", "status"],
    ),
    ("scenario_tag", &["token", "lidar_pc_token", "type"]),
];

/// Columns the summary reader ([`super::read_log_summary`]) needs: no boxes, lights or poses
/// beyond the goal join.
pub const SUMMARY_SCHEMA: &[(&str, &[&str])] = &[
    (
        "log",
        &[
            "token",
            "vehicle_name",
            "date",
            "timestamp",
            "logfile",
            "location",
            "map_version",
        ],
    ),
    (
        "scene",
        &["token", "name", "goal_ego_pose_token", "roadblock_ids"],
    ),
    ("ego_pose", &["token", "x", "y", "qw", "qx", "qy", "qz"]),
    ("lidar_pc", &["token", "scene_token", "timestamp"]),
    ("scenario_tag", &["token", "lidar_pc_token", "type"]),
];

/// Checks that every table and column of `schema` exists in the open database.
///
/// Tables are checked in the order given, so the first missing one is reported.
pub fn check_schema(conn: &Connection, path: &Path, schema: &[(&str, &[&str])]) -> Result<()> {
    for (table, columns) in schema {
        let present = table_columns(conn, path, table)?;
        if present.is_empty() {
            return Err(IngestError::MissingTable {
                path: path.to_path_buf(),
                table: (*table).to_string(),
            });
        }
        for column in *columns {
            if !present.iter().any(|c| c.eq_ignore_ascii_case(column)) {
                return Err(IngestError::MissingColumn {
                    path: path.to_path_buf(),
                    table: (*table).to_string(),
                    column: (*column).to_string(),
                });
            }
        }
    }
    Ok(())
}

/// Column names of `table` (empty when the table does not exist).
fn table_columns(conn: &Connection, path: &Path, table: &str) -> Result<Vec<String>> {
    let err = |e: rusqlite::Error| IngestError::Sqlite {
        path: path.to_path_buf(),
        table: Some(table.to_string()),
        message: e.to_string(),
    };
    // `table` comes from the constant schema above, never from user input.
    let mut stmt = conn
        .prepare(&format!("PRAGMA table_info(\"{table}\")"))
        .map_err(err)?;
    let names = stmt
        .query_map([], |row| row.get::<_, String>(1))
        .map_err(err)?
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(err)?;
    Ok(names)
}
