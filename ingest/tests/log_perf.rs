//! Reader speed on a 10-minute-sized log (12,000 lidar_pc rows, 960,000 boxes). Ignored by
//! default (it builds a ~150 MB DB); run with
//! `cargo test -p carp-ingest --release --test log_perf -- --ignored --nocapture`.

#[path = "common/logdb.rs"]
mod logdb;

use carp_ingest::log::read_log;
use logdb::{grid_log, kind};

#[test]
#[ignore]
fn ten_minute_log_reads_fast() {
    let dir = tempfile::tempdir().unwrap();
    let db = grid_log(dir.path(), "big.db", 60, 200);
    db.conn.execute_batch("BEGIN").unwrap();
    for k in 0..200 {
        db.track(k, k % 7, [2.0, 4.5, 1.6]);
    }
    {
        let mut stmt = db
            .conn
            .prepare(
                "INSERT INTO lidar_box VALUES (?1, ?2, ?3, NULL, NULL, ?4, 1.0, 0.0, 2.0, 4.5, \
                 1.6, 1.5, -0.5, 0.0, 0.1, 0.9)",
            )
            .unwrap();
        let mut n = 0u32;
        for pc in 0..12_000u32 {
            for k in 0..80u32 {
                let track = (pc / 100 + k) % 200;
                stmt.execute(rusqlite::params![
                    db.t(kind::BOX, n),
                    db.t(kind::PC, pc),
                    db.t(kind::TRACK, track),
                    k as f64
                ])
                .unwrap();
                n += 1;
            }
        }
    }
    db.conn.execute_batch("COMMIT").unwrap();
    let t = std::time::Instant::now();
    let log = read_log(&db.path).unwrap();
    let dt = t.elapsed();
    eprintln!(
        "read {} frames, {} boxes in {:?}",
        log.frames.len(),
        log.boxes.len(),
        dt
    );
    assert_eq!(log.frames.len(), 12_000);
    assert_eq!(log.boxes.len(), 960_000);
    assert!(
        log.frames
            .iter()
            .enumerate()
            .all(|(i, f)| log.boxes_of(i).len() == 80 && f.scene == i as u32 / 200)
    );
}
