//! Bad input: one test per failure mode; each error must name the file and what is wrong.

#[path = "common/logdb.rs"]
mod logdb;

use carp_ingest::IngestError;
use carp_ingest::log::{read_log, read_log_summary};
use logdb::{Db, grid_log, kind};

/// A small valid log: 5 scenes × 4 frames with one vehicle box per frame.
fn valid(dir: &std::path::Path, name: &str) -> Db {
    let db = grid_log(dir, name, 5, 4);
    db.track(0, 0, [2.0, 4.5, 1.6]);
    for i in 0..20 {
        db.bbox(i, i, Some(0), i as f64, 1.0, 0.0);
    }
    db
}

#[test]
fn missing_file_is_io_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("nope.db");
    let e = read_log(&p).unwrap_err();
    assert!(
        matches!(e, IngestError::Io { ref path, .. } if path == &p),
        "{e}"
    );
}

#[test]
fn truncated_file_is_sqlite_error_naming_file() {
    let dir = tempfile::tempdir().unwrap();
    let db = grid_log(dir.path(), "trunc.db", 5, 40);
    db.track(0, 0, [2.0, 4.5, 1.6]);
    db.conn.execute_batch("BEGIN").unwrap();
    for i in 0..4000 {
        db.bbox(i, i % 200, Some(0), i as f64, 1.0, 0.0);
    }
    db.conn.execute_batch("COMMIT").unwrap();
    let path = db.path.clone();
    drop(db);
    assert!(read_log(&path).is_ok(), "the untruncated file must read");
    let len = std::fs::metadata(&path).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
    f.set_len(len / 2).unwrap();
    drop(f);
    let e = read_log(&path).unwrap_err();
    assert!(matches!(e, IngestError::Sqlite { .. }), "{e:?}");
    assert!(e.to_string().contains("trunc.db"), "{e}");
}

#[test]
fn garbage_file_is_sqlite_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("garbage.db");
    std::fs::write(
        &p,
        b"this is not a database at all, just text\n".repeat(200),
    )
    .unwrap();
    let e = read_log(&p).unwrap_err();
    match &e {
        IngestError::Sqlite { path, message, .. } => {
            assert_eq!(path, &p);
            assert!(message.contains("not a database"), "{message}");
        }
        other => panic!("expected Sqlite, got {other:?}"),
    }
    assert_eq!(e.reason_code(), "sqlite");
}

#[test]
fn missing_table_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let db = valid(dir.path(), "a.db");
    db.conn
        .execute_batch("DROP TABLE traffic_light_status")
        .unwrap();
    let e = read_log(&db.path).unwrap_err();
    assert!(
        matches!(&e, IngestError::MissingTable { table, path } if table == "traffic_light_status" && path == &db.path),
        "{e:?}"
    );
    // The summary does not need that table.
    assert_eq!(read_log_summary(&db.path).unwrap().frames.len(), 20);
}

#[test]
fn missing_column_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let db = valid(dir.path(), "a.db");
    db.conn
        .execute_batch("ALTER TABLE ego_pose DROP COLUMN angular_rate_z")
        .unwrap();
    let e = read_log(&db.path).unwrap_err();
    assert!(
        matches!(&e, IngestError::MissingColumn { table, column, .. } if table == "ego_pose" && column == "angular_rate_z"),
        "{e:?}"
    );
}

#[test]
fn text_token_is_a_bad_value_naming_table_row_column() {
    let dir = tempfile::tempdir().unwrap();
    let db = valid(dir.path(), "a.db");
    // lidar_pc 3 points at its ego pose with a hex TEXT token instead of a BLOB.
    let hex_text = hex::encode(db.t(kind::POSE, 3));
    db.conn
        .execute(
            "UPDATE lidar_pc SET ego_pose_token = ?1 WHERE token = ?2",
            rusqlite::params![hex_text, db.t(kind::PC, 3)],
        )
        .unwrap();
    let e = read_log(&db.path).unwrap_err();
    match &e {
        IngestError::BadValue {
            table,
            row,
            field,
            message,
            ..
        } => {
            assert_eq!(table, "lidar_pc");
            assert_eq!(row, &format!("token {}", hex::encode(db.t(kind::PC, 3))));
            assert_eq!(field, "ego_pose_token");
            assert!(message.contains("unexpected type TEXT"), "{message}");
        }
        other => panic!("expected BadValue, got {other:?}"),
    }
}

#[test]
fn integer_token_in_box_is_a_bad_value() {
    let dir = tempfile::tempdir().unwrap();
    let db = valid(dir.path(), "a.db");
    db.conn
        .execute(
            "UPDATE lidar_box SET lidar_pc_token = 42 WHERE token = ?1",
            [db.t(kind::BOX, 7)],
        )
        .unwrap();
    let e = read_log(&db.path).unwrap_err();
    assert!(
        matches!(&e, IngestError::BadValue { table, field, message, .. }
            if table == "lidar_box" && field == "lidar_pc_token" && message.contains("INTEGER")),
        "{e:?}"
    );
}

#[test]
fn null_and_dangling_goals_are_accepted_as_none() {
    let dir = tempfile::tempdir().unwrap();
    let db = valid(dir.path(), "a.db");
    db.conn
        .execute(
            "UPDATE scene SET goal_ego_pose_token = NULL WHERE token = ?1",
            [db.t(kind::SCENE, 1)],
        )
        .unwrap();
    db.conn
        .execute(
            "UPDATE scene SET goal_ego_pose_token = ?1 WHERE token = ?2",
            [db.t(kind::POSE, 999), db.t(kind::SCENE, 2)],
        )
        .unwrap();
    let log = read_log(&db.path).unwrap();
    let goals: Vec<bool> = log.scenes.iter().map(|s| s.goal.is_some()).collect();
    assert_eq!(goals, [true, false, false, true, true]);
}

#[test]
fn nan_pose_is_a_bad_value_naming_the_ego_pose_row() {
    let dir = tempfile::tempdir().unwrap();
    let db = valid(dir.path(), "a.db");
    // SQLite stores a bound NaN as NULL.
    db.conn
        .execute(
            "UPDATE ego_pose SET x = ?1 WHERE token = ?2",
            rusqlite::params![f64::NAN, db.t(kind::POSE, 5)],
        )
        .unwrap();
    let e = read_log(&db.path).unwrap_err();
    match &e {
        IngestError::BadValue {
            table, row, field, ..
        } => {
            assert_eq!(table, "ego_pose");
            assert_eq!(row, &format!("token {}", hex::encode(db.t(kind::POSE, 5))));
            assert_eq!(field, "x");
        }
        other => panic!("expected BadValue, got {other:?}"),
    }
}

#[test]
fn infinite_quaternion_is_a_bad_value() {
    let dir = tempfile::tempdir().unwrap();
    let db = valid(dir.path(), "a.db");
    db.conn
        .execute(
            "UPDATE ego_pose SET qz = ?1 WHERE token = ?2",
            rusqlite::params![f64::INFINITY, db.t(kind::POSE, 2)],
        )
        .unwrap();
    let e = read_log(&db.path).unwrap_err();
    assert!(
        matches!(&e, IngestError::BadValue { table, field, message, .. }
            if table == "ego_pose" && field == "qz" && message.contains("non-finite")),
        "{e:?}"
    );
}

#[test]
fn empty_log_is_invalid() {
    let dir = tempfile::tempdir().unwrap();
    let db = valid(dir.path(), "a.db");
    db.conn
        .execute_batch("DELETE FROM lidar_box; DELETE FROM lidar_pc")
        .unwrap();
    let e = read_log(&db.path).unwrap_err();
    assert!(
        matches!(&e, IngestError::Invalid { message, .. } if message.contains("empty log")),
        "{e:?}"
    );
    let e = read_log_summary(&db.path).unwrap_err();
    assert_eq!(e.reason_code(), "invalid");
}

#[test]
fn unknown_category_is_a_bad_value_naming_the_row() {
    let dir = tempfile::tempdir().unwrap();
    let db = valid(dir.path(), "a.db");
    db.conn
        .execute(
            "UPDATE category SET name = 'unicorn' WHERE token = ?1",
            [db.t(kind::CAT, 0)],
        )
        .unwrap();
    let e = read_log(&db.path).unwrap_err();
    match &e {
        IngestError::BadValue {
            table,
            row,
            field,
            message,
            ..
        } => {
            assert_eq!(table, "category");
            assert_eq!(row, &format!("token {}", hex::encode(db.t(kind::CAT, 0))));
            assert_eq!(field, "name");
            assert!(message.contains("unicorn"), "{message}");
        }
        other => panic!("expected BadValue, got {other:?}"),
    }
}

#[test]
fn bad_roadblock_id_names_the_scene() {
    let dir = tempfile::tempdir().unwrap();
    let db = valid(dir.path(), "a.db");
    db.conn
        .execute(
            "UPDATE scene SET roadblock_ids = '1 x2' WHERE token = ?1",
            [db.t(kind::SCENE, 0)],
        )
        .unwrap();
    let e = read_log(&db.path).unwrap_err();
    assert!(
        matches!(&e, IngestError::BadValue { table, field, message, .. }
            if table == "scene" && field == "roadblock_ids" && message.contains("x2")),
        "{e:?}"
    );
}
