//! Verify: intact cache passes; each kind of damage is reported naming the file.

mod common;

use std::fs;
use std::path::{Path, PathBuf};

use carp_cache::testkit::TestSource;
use carp_cache::verify::{VerifyOptions, VerifyReport, verify_with};
use carp_cache::{build_with, inspect};
use common::*;

fn built() -> (tempfile::TempDir, TestSource, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let (src, index) = fixture(dir.path());
    let cache = dir.path().join("cache");
    build_with(&options(&index, &cache, 4, 2), &src).unwrap();
    (dir, src, cache)
}

fn check(cache: &Path, src: &TestSource, deep: Option<usize>) -> VerifyReport {
    let np = small_config().points_per_element;
    verify_with(
        cache,
        VerifyOptions {
            deep,
            seed: 7,
            ..Default::default()
        },
        src,
        &read_test_pack(np),
    )
}

fn has(rep: &VerifyReport, needles: &[&str]) -> bool {
    rep.problems
        .iter()
        .any(|p| needles.iter().all(|n| p.contains(n)))
}

#[test]
fn intact_cache_verifies_clean_including_deep() {
    let (_d, src, cache) = built();
    let rep = check(&cache, &src, Some(10));
    assert!(rep.ok(), "{:#?}", rep.problems);
    assert_eq!(
        rep.rows_checked,
        LOGS.iter().map(|l| l.2 as u64).sum::<u64>()
    );
    assert!(rep.deep_checked >= 5, "{}", rep.deep_checked);
}

#[test]
fn flipped_byte_is_detected() {
    let (_d, src, cache) = built();
    let f = cache.join("shards/shard-00002-0001.arrow");
    let mut b = fs::read(&f).unwrap();
    let mid = b.len() / 2;
    b[mid] ^= 0x40;
    fs::write(&f, b).unwrap();
    let rep = check(&cache, &src, None);
    assert!(
        has(&rep, &["shards/shard-00002-0001.arrow", "blake3"]),
        "{:#?}",
        rep.problems
    );
    assert_eq!(rep.problems.len(), 1, "{:#?}", rep.problems);
}

#[test]
fn truncated_and_deleted_shards_are_detected() {
    let (_d, src, cache) = built();
    let f = cache.join("shards/shard-00000-0001.arrow");
    let b = fs::read(&f).unwrap();
    fs::write(&f, &b[..b.len() - 10]).unwrap();
    fs::remove_file(cache.join("shards/shard-00004-0000.arrow")).unwrap();
    let rep = check(&cache, &src, None);
    assert!(
        has(
            &rep,
            &[
                "shards/shard-00000-0001.arrow",
                "size",
                &format!("{}", b.len())
            ]
        ),
        "{:#?}",
        rep.problems
    );
    assert!(
        has(&rep, &["shards/shard-00004-0000.arrow", "cannot read"]),
        "{:#?}",
        rep.problems
    );
}

#[test]
fn edited_manifest_and_orphans_are_detected() {
    let (_d, src, cache) = built();
    let m = cache.join("manifest.json");
    let text = fs::read_to_string(&m).unwrap();
    // Claim one more row in the first shard.
    let edited = text.replacen(
        "\"rows\": 4,\n      \"bytes\"",
        "\"rows\": 5,\n      \"bytes\"",
        1,
    );
    assert_ne!(edited, text);
    fs::write(&m, edited).unwrap();
    fs::write(cache.join("shards/.shard-00009-0000.arrow.tmp"), b"x").unwrap();
    let rep = check(&cache, &src, None);
    assert!(
        has(&rep, &["manifest.json", "samples ="]),
        "{:#?}",
        rep.problems
    );
    assert!(
        has(
            &rep,
            &[
                "shards/shard-00000-0000.arrow",
                "4 rows, the manifest says 5"
            ]
        ),
        "{:#?}",
        rep.problems
    );
    assert!(
        has(
            &rep,
            &["shards/.shard-00009-0000.arrow.tmp", "interrupted write"]
        ),
        "{:#?}",
        rep.problems
    );
    fs::write(&m, "{ not json").unwrap();
    let rep = check(&cache, &src, None);
    assert!(
        has(&rep, &["manifest.json", "manifest"]),
        "{:#?}",
        rep.problems
    );
}

#[test]
fn changed_source_config_is_detected_by_the_deep_check() {
    let (_d, mut src, cache) = built();
    // The source now computes different values for one log: deep verify names the column.
    for r in src.rows.iter_mut() {
        r.location = "us-ma-boston".into();
    }
    let rep = check(&cache, &src, Some(40));
    assert!(
        has(
            &rep,
            &["shards/shard-", "row", "column `location`", "differs"]
        ),
        "{:#?}",
        rep.problems
    );
}

#[test]
fn inspect_counts_from_manifest() {
    let (_d, src, cache) = built();
    let rep = inspect(&cache).unwrap();
    let total: u64 = LOGS.iter().map(|l| l.2 as u64).sum();
    assert_eq!(rep.samples, total);
    assert_eq!(rep.by_location["us-ma-boston"], 9 + 4 + 6 + 3);
    assert_eq!(rep.by_location["us-nv-las-vegas-strip"], 12 + 1 + 7);
    // Scenario types recounted independently from the index rows.
    let mut types = std::collections::BTreeMap::new();
    for r in &src.rows {
        *types.entry(r.scenario_type.clone()).or_insert(0u64) += 1;
    }
    assert_eq!(rep.by_scenario_type, types);
    assert!(rep.bytes_per_sample > 0.0);
}

#[test]
fn config_edited_in_the_manifest_is_detected() {
    let (_d, src, cache) = built();
    let m = cache.join("manifest.json");
    let text = fs::read_to_string(&m).unwrap();
    let edited = text.replacen("\"num_agents\": 6", "\"num_agents\": 7", 1);
    assert_ne!(edited, text);
    fs::write(&m, edited).unwrap();
    let rep = check(&cache, &src, None);
    assert!(
        has(
            &rep,
            &["manifest.json", "feature_config_hash does not match"]
        ),
        "{:#?}",
        rep.problems
    );
    // The shards no longer fit the claimed layout: named per file and column.
    assert!(
        has(
            &rep,
            &[
                "shards/shard-00000-0000.arrow",
                "agents_history",
                "list size"
            ]
        ),
        "{:#?}",
        rep.problems
    );
}
