//! No silent failure, through the `carp` binary: a corpus of damaged nuPlan files (every table
//! missing in turn, truncations, wrong types, NULLs in NOT NULL columns, dangling tokens, a
//! broken WKB) is ingested and cached beside good logs: no panic, an error naming the file and
//! table for every bad file, every good log cached, a non-zero exit that says how many failed
//! and why. And a build run from another working directory than ingest finds its logs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use carp_ingest::log::schema::FULL_SCHEMA;
use rusqlite::Connection;

fn carp(cwd: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_carp"));
    c.current_dir(cwd);
    c
}

fn text(o: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn run(cwd: &Path, args: &[&str]) -> Output {
    carp(cwd).args(args).output().expect("spawn carp")
}

fn run_ok(cwd: &Path, args: &[&str]) -> String {
    let o = run(cwd, args);
    assert!(o.status.success(), "carp {args:?} failed:\n{}", text(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A panic in Rust exits with 101 and prints "panicked"; a clean failure exits with 1.
fn assert_clean_failure(o: &Output, what: &str) {
    let all = text(o);
    assert!(!o.status.success(), "{what}: expected failure\n{all}");
    assert_eq!(o.status.code(), Some(1), "{what}: exit code\n{all}");
    assert!(!all.contains("panicked"), "{what}: panicked\n{all}");
}

/// Generates one 2-minute log (5+ scenes, so it has candidates) and its map.
fn synth(dir: &Path) -> (PathBuf, PathBuf) {
    let out = dir.join("synth");
    run_ok(
        dir,
        &[
            "synth",
            "--out",
            out.to_str().unwrap(),
            "--logs",
            "1",
            "--minutes",
            "2",
            "--seed",
            "5",
        ],
    );
    let db = find_file(&out.join("data"), "db").expect("a generated db");
    (db, out.join("maps"))
}

/// The first file with extension `ext` under `dir` (depth first, sorted).
fn find_file(dir: &Path, ext: &str) -> Option<PathBuf> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    entries.into_iter().find_map(|p| {
        if p.is_dir() {
            find_file(&p, ext)
        } else {
            p.extension().is_some_and(|e| e == ext).then_some(p)
        }
    })
}

/// SQL that rebuilds `table` without its constraints (so NOT NULL columns can hold NULL).
fn without_constraints(table: &str) -> String {
    format!(
        "CREATE TABLE tmp_copy AS SELECT * FROM {table}; DROP TABLE {table}; \
         ALTER TABLE tmp_copy RENAME TO {table};"
    )
}

/// A damaged copy of `good`: name (the file stem, which is the log name) → what must appear in
/// its error besides the file name.
struct Damage {
    name: String,
    expect: Vec<String>,
}

fn damaged_copy(good: &Path, data: &Path, name: &str, sql: &str) {
    let p = data.join(format!("{name}.db"));
    std::fs::copy(good, &p).unwrap();
    let conn = Connection::open(&p).unwrap();
    conn.execute_batch(&format!("PRAGMA foreign_keys = OFF; {sql}"))
        .unwrap_or_else(|e| panic!("{name}: {e}"));
}

fn make_corpus(good: &Path, data: &Path) -> Vec<Damage> {
    let mut out = Vec::new();
    let mut add = |name: &str, sql: &str, expect: &[&str]| {
        damaged_copy(good, data, name, sql);
        out.push(Damage {
            name: name.to_string(),
            expect: expect.iter().map(|s| s.to_string()).collect(),
        });
    };
    for (table, _) in FULL_SCHEMA {
        add(
            &format!("missing_{table}"),
            &format!("DROP TABLE {table};"),
            &[&format!("`{table}`")],
        );
    }
    add(
        "wrongtype_ego_x",
        "UPDATE ego_pose SET x = 'east' WHERE token = \
         (SELECT ego_pose_token FROM lidar_pc ORDER BY timestamp LIMIT 1 OFFSET 700);",
        &["ego_pose", "`x`"],
    );
    add(
        "wrongtype_lidar_pc_timestamp",
        "UPDATE lidar_pc SET timestamp = 'noon' WHERE rowid = (SELECT MIN(rowid) + 3 FROM lidar_pc);",
        &["lidar_pc", "`timestamp`"],
    );
    add(
        "wrongtype_box_yaw",
        "UPDATE lidar_box SET yaw = X'0102' WHERE rowid = (SELECT MIN(rowid) + 11 FROM lidar_box);",
        &["lidar_box", "`yaw`"],
    );
    // NULLs in NOT NULL columns: the table is rebuilt without constraints first.
    add(
        "null_lidar_pc_ego_pose_token",
        &format!(
            "{} UPDATE lidar_pc SET ego_pose_token = NULL WHERE rowid = (SELECT MIN(rowid) + 40 FROM lidar_pc);",
            without_constraints("lidar_pc")
        ),
        &["lidar_pc", "ego_pose_token"],
    );
    add(
        "null_box_lidar_pc_token",
        &format!(
            "{} UPDATE lidar_box SET lidar_pc_token = NULL WHERE rowid = (SELECT MIN(rowid) + 5 FROM lidar_box);",
            without_constraints("lidar_box")
        ),
        &["lidar_box", "lidar_pc_token"],
    );
    add(
        "dangling_lidar_pc_ego_pose",
        "UPDATE lidar_pc SET ego_pose_token = X'deadbeefdeadbeef' WHERE rowid = (SELECT MIN(rowid) + 60 FROM lidar_pc);",
        &["lidar_pc", "ego_pose_token"],
    );
    add(
        "dangling_lidar_pc_scene",
        "UPDATE lidar_pc SET scene_token = X'deadbeefdeadbeef' WHERE rowid = (SELECT MIN(rowid) + 60 FROM lidar_pc);",
        &["lidar_pc", "scene_token"],
    );
    add(
        "dangling_box_track",
        "UPDATE lidar_box SET track_token = X'deadbeefdeadbeef' WHERE rowid = (SELECT MIN(rowid) + 9 FROM lidar_box);",
        &["lidar_box", "track_token"],
    );
    // Truncations at several offsets (page-aligned and not).
    let len = std::fs::metadata(good).unwrap().len();
    for (tag, at) in [
        ("10", len / 10),
        ("50", len / 2 + 123),
        ("90", len * 9 / 10),
    ] {
        let name = format!("truncated_{tag}");
        let p = data.join(format!("{name}.db"));
        std::fs::copy(good, &p).unwrap();
        let f = std::fs::OpenOptions::new().write(true).open(&p).unwrap();
        f.set_len(at).unwrap();
        out.push(Damage {
            name,
            expect: vec![],
        });
    }
    out
}

/// Every message in ingest's JSON `skipped` list and the manifest's `failures`, by log name.
fn errors_by_log(ingest_json: &str, cache: &Path) -> BTreeMap<String, Vec<String>> {
    let mut out: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let v: serde_json::Value = serde_json::from_str(ingest_json).expect("ingest --json");
    for s in v["skipped"].as_array().unwrap() {
        let path = PathBuf::from(s["path"].as_str().unwrap());
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        out.entry(name)
            .or_default()
            .push(s["message"].as_str().unwrap().to_string());
    }
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cache.join("manifest.json")).unwrap()).unwrap();
    for f in m["failures"].as_array().unwrap() {
        out.entry(f["log_name"].as_str().unwrap().to_string())
            .or_default()
            .push(f["message"].as_str().unwrap().to_string());
    }
    out
}

#[test]
fn damaged_corpus_is_reported_file_by_file_and_good_logs_are_cached() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (good, maps) = synth(dir);
    let data = dir.join("data");
    std::fs::create_dir_all(&data).unwrap();
    for name in ["good_a", "good_b"] {
        std::fs::copy(&good, data.join(format!("{name}.db"))).unwrap();
    }
    let corpus = make_corpus(&good, &data);
    let cache = dir.join("cache");
    let ingest = run(
        dir,
        &[
            "ingest",
            "--data",
            data.to_str().unwrap(),
            "--maps",
            maps.to_str().unwrap(),
            "--out",
            cache.to_str().unwrap(),
            "--json",
        ],
    );
    let ingest_out = String::from_utf8_lossy(&ingest.stdout).into_owned();
    // Logs that cannot be indexed make ingest fail after it wrote the good logs' index.
    assert_clean_failure(&ingest, "ingest over a damaged corpus");
    assert!(
        text(&ingest).contains("allowed (--allow-failures N)"),
        "{}",
        text(&ingest)
    );
    let build = run(
        dir,
        &[
            "cache",
            "build",
            "--index",
            cache.join("index.arrow").to_str().unwrap(),
            "--out",
            cache.to_str().unwrap(),
        ],
    );
    assert_clean_failure(&build, "cache build over a damaged corpus");
    let all = text(&build);
    assert!(all.contains("failures by reason"), "{all}");
    assert!(all.contains("allowed (--allow-failures N)"), "{all}");

    let errors = errors_by_log(&ingest_out, &cache);
    let mut missing = Vec::new();
    for d in &corpus {
        let Some(msgs) = errors.get(&d.name) else {
            missing.push(format!("{}: no error reported for a damaged file", d.name));
            continue;
        };
        if msgs.len() != 1 {
            missing.push(format!(
                "{}: {} errors, want one: {msgs:?}",
                d.name,
                msgs.len()
            ));
        }
        for m in msgs {
            if !m.contains(&format!("{}.db", d.name)) {
                missing.push(format!("{}: the error does not name the file: {m}", d.name));
            }
            for e in &d.expect {
                if !m.contains(e.as_str()) {
                    missing.push(format!("{}: `{e}` not in: {m}", d.name));
                }
            }
        }
    }
    assert!(missing.is_empty(), "{}", missing.join("\n"));
    for name in ["good_a", "good_b"] {
        assert!(!errors.contains_key(name), "{name}: {:?}", errors.get(name));
    }
    // Both good logs are cached in full: samples == index rows, and the cache verifies when
    // exactly the recorded failures are allowed, not one fewer.
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cache.join("manifest.json")).unwrap()).unwrap();
    for name in ["good_a", "good_b"] {
        let log = m["logs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|l| l["log_name"] == name)
            .unwrap_or_else(|| panic!("{name} not in the manifest"));
        assert!(log["samples"].as_u64().unwrap() > 0, "{name}");
        assert_eq!(log["samples"], log["rows"], "{name}");
        assert_eq!(log["failed"], 0, "{name}");
    }
    let n_fail = m["failures"].as_array().unwrap().len();
    assert!(n_fail > 0);
    let c = cache.to_str().unwrap();
    let v = run(dir, &["verify", c]);
    assert_clean_failure(&v, "verify of a cache with failures");
    assert!(text(&v).contains("failure(s) recorded"), "{}", text(&v));
    let fewer = (n_fail - 1).to_string();
    assert_clean_failure(
        &run(dir, &["verify", c, "--allow-failures", &fewer]),
        "verify allowing one failure fewer than recorded",
    );
    run_ok(dir, &["verify", c, "--allow-failures", &n_fail.to_string()]);
}

#[test]
fn broken_wkb_is_reported_with_layer_and_fid() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (good, maps) = synth(dir);
    let gpkg = find_file(&maps, "gpkg").expect("a generated map.gpkg");
    let conn = Connection::open(&gpkg).unwrap();
    let fid: i64 = conn
        .query_row("SELECT MIN(fid) FROM lanes_polygons", [], |r| r.get(0))
        .unwrap();
    // A valid GeoPackage header followed by a WKB polygon whose ring claims 1,000,000 points.
    let mut blob: Vec<u8> = conn
        .query_row(
            "SELECT geom FROM lanes_polygons WHERE fid = ?1",
            [fid],
            |r| r.get(0),
        )
        .unwrap();
    let header_len = 8 + match (blob[3] >> 1) & 0x7 {
        0 => 0,
        1 => 32,
        2 | 3 => 48,
        _ => 64,
    };
    blob.truncate(header_len);
    blob.extend_from_slice(&[1, 3, 0, 0, 0, 1, 0, 0, 0, 0x40, 0x42, 0x0f, 0]);
    conn.execute(
        "UPDATE lanes_polygons SET geom = ?1 WHERE fid = ?2",
        rusqlite::params![blob, fid],
    )
    .unwrap();
    drop(conn);
    let data = good.parent().unwrap().to_path_buf();
    let o = run(
        dir,
        &[
            "ingest",
            "--data",
            data.to_str().unwrap(),
            "--maps",
            maps.to_str().unwrap(),
            "--out",
            dir.join("cache").to_str().unwrap(),
        ],
    );
    assert_clean_failure(&o, "ingest with a broken map");
    let all = text(&o);
    assert!(all.contains("map.gpkg"), "{all}");
    assert!(all.contains("lanes_polygons"), "{all}");
    assert!(all.contains(&format!("fid {fid}")), "{all}");
}

#[test]
fn build_verify_and_export_from_other_working_directories() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    let (a, b, c) = (root.join("a"), root.join("b"), root.join("c"));
    for d in [&a, &b, &c] {
        std::fs::create_dir_all(d).unwrap();
    }
    // Ingest from `a` with relative paths only.
    run_ok(
        &a,
        &[
            "synth",
            "--out",
            "synth",
            "--logs",
            "1",
            "--minutes",
            "2",
            "--seed",
            "5",
        ],
    );
    run_ok(
        &a,
        &[
            "ingest",
            "--data",
            "synth/data",
            "--maps",
            "synth/maps",
            "--out",
            "cache",
        ],
    );
    // Build from `b`, naming the index relative to `b`.
    let out = run_ok(
        &b,
        &[
            "cache",
            "build",
            "--index",
            "../a/cache/index.arrow",
            "--out",
            "../a/cache",
        ],
    );
    assert!(out.contains("0 failures"), "{out}");
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("cache/manifest.json")).unwrap()).unwrap();
    assert!(m["samples"].as_u64().unwrap() > 0);
    assert!(Path::new(m["index"]["path"].as_str().unwrap()).is_absolute());
    for l in m["logs"].as_array().unwrap() {
        assert!(
            Path::new(l["db_path"].as_str().unwrap()).is_absolute(),
            "{l}"
        );
    }
    // Verify (deep: re-reads the logs) and export from `c`.
    run_ok(&c, &["verify", "../a/cache", "--deep", "2"]);
    let token = carp_ingest::index::read_index(&a.join("cache/index.arrow")).unwrap()[0]
        .token
        .clone();
    run_ok(
        &c,
        &[
            "export",
            "mcap",
            "--cache",
            "../a/cache",
            "--token",
            &token,
            "--maps",
            "../a/synth/maps",
            "-o",
            "x.mcap",
        ],
    );
    assert!(c.join("x.mcap").metadata().unwrap().len() > 0);
}

#[test]
fn an_empty_cache_fails_build_and_verify() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (good, maps) = synth(dir);
    // A filter that keeps nothing: the index is empty, so is the cache.
    let filter = dir.join("none.yaml");
    std::fs::write(&filter, "scenario_tokens: [\"00\"]\n").unwrap();
    let cache = dir.join("cache");
    run_ok(
        dir,
        &[
            "ingest",
            "--data",
            good.parent().unwrap().to_str().unwrap(),
            "--maps",
            maps.to_str().unwrap(),
            "--out",
            cache.to_str().unwrap(),
            "--filter",
            filter.to_str().unwrap(),
        ],
    );
    let b = run(
        dir,
        &[
            "cache",
            "build",
            "--index",
            cache.join("index.arrow").to_str().unwrap(),
            "--out",
            cache.to_str().unwrap(),
        ],
    );
    assert_clean_failure(&b, "cache build of an empty index");
    assert!(text(&b).contains("0 samples"), "{}", text(&b));
    let v = run(dir, &["verify", cache.to_str().unwrap()]);
    assert_clean_failure(&v, "verify of an empty cache");
    assert!(text(&v).contains("holds 0 samples"), "{}", text(&v));
}
