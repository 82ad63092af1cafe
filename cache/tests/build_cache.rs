//! Build: determinism across thread counts, resume after a crash, stale-cache refusal,
//! failure recording, partitions merged equal a single build.

mod common;

use std::fs;

use carp_cache::manifest::{LogRecord, Manifest};
use carp_cache::merge::merge_caches;
use carp_cache::{CacheError, Partition, build_with};
use common::*;

#[test]
fn one_and_two_threads_give_identical_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let (src, index) = fixture(dir.path());
    let a = dir.path().join("cache1");
    let b = dir.path().join("cache2");
    let ra = build_with(&options(&index, &a, 4, 1), &src).unwrap();
    let rb = build_with(&options(&index, &b, 4, 2), &src).unwrap();
    assert_eq!(ra, rb);
    let total: usize = LOGS.iter().map(|l| l.2).sum();
    assert_eq!(ra.samples as usize, total);
    // Shards: ceil(n / 4) per log.
    let shards: usize = LOGS.iter().map(|l| l.2.div_ceil(4)).sum();
    assert_eq!(ra.shards, shards);
    let (ha, hb) = (tree_hashes(&a), tree_hashes(&b));
    assert_eq!(ha, hb);
    assert!(ha.contains_key("manifest.json"));
    assert!(
        ha.contains_key("shards/shard-00002-0002.arrow"),
        "{:?}",
        ha.keys()
    );
}

#[test]
fn resume_after_crash_is_identical_to_uninterrupted_build() {
    let dir = tempfile::tempdir().unwrap();
    let (src, index) = fixture(dir.path());
    let full = dir.path().join("full");
    build_with(&options(&index, &full, 4, 2), &src).unwrap();

    let crashed = dir.path().join("crashed");
    build_with(&options(&index, &crashed, 4, 2), &src).unwrap();
    // Simulate kill -9: no manifest, two logs without progress record (one of them with a
    // shard already renamed into place), a half-written temp shard and a temp record.
    fs::remove_file(crashed.join("manifest.json")).unwrap();
    fs::remove_file(LogRecord::path(&crashed, 2)).unwrap();
    fs::remove_file(LogRecord::path(&crashed, 5)).unwrap();
    fs::remove_file(crashed.join("shards/shard-00005-0001.arrow")).unwrap();
    fs::write(
        crashed.join("shards/.shard-00005-0001.arrow.tmp"),
        b"ARROW1 partial",
    )
    .unwrap();
    fs::write(crashed.join(".progress/.log-00005.json.tmp"), b"{").unwrap();
    let r = build_with(&options(&index, &crashed, 4, 1), &src).unwrap();
    assert_eq!(r.logs_built, 2);
    assert_eq!(r.logs_resumed, LOGS.len() - 2);
    assert_eq!(tree_hashes(&full), tree_hashes(&crashed));
    // A record whose shard vanished is recomputed too.
    fs::remove_file(crashed.join("shards/shard-00000-0000.arrow")).unwrap();
    let r = build_with(&options(&index, &crashed, 4, 1), &src).unwrap();
    assert_eq!(r.logs_built, 1);
    assert_eq!(tree_hashes(&full), tree_hashes(&crashed));
}

#[test]
fn changed_config_is_refused_naming_the_keys_unless_rebuild() {
    let dir = tempfile::tempdir().unwrap();
    let (src, index) = fixture(dir.path());
    let cache = dir.path().join("cache");
    build_with(&options(&index, &cache, 4, 1), &src).unwrap();
    let mut o = options(&index, &cache, 4, 1);
    o.config.num_agents = 5;
    o.config.map_radius_m = 60.0;
    let err = build_with(&o, &src).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, CacheError::Stale { .. }), "{msg}");
    assert!(msg.contains("feature_config.num_agents: 6 -> 5"), "{msg}");
    assert!(
        msg.contains("feature_config.map_radius_m: 80.0 -> 60.0"),
        "{msg}"
    );
    assert!(!msg.contains("num_static"), "{msg}");
    // Shard size is part of the identity too.
    let err = build_with(&options(&index, &cache, 3, 1), &src)
        .unwrap_err()
        .to_string();
    assert!(err.contains("shard_size: 4 -> 3"), "{err}");
    o.rebuild = true;
    let r = build_with(&o, &src).unwrap();
    assert_eq!(r.logs_resumed, 0);
    let m = Manifest::read(&cache).unwrap();
    assert_eq!(m.identity.feature_config.num_agents, 5);
}

#[test]
fn failing_samples_and_logs_are_recorded_and_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let (mut src, index) = fixture(dir.path());
    let victim = src.rows[3].token.clone();
    src.fail_tokens.insert(victim.clone());
    // An unreadable log: its DB is gone.
    let gone = src
        .rows
        .iter()
        .find(|r| r.log_name == LOGS[6].0)
        .unwrap()
        .db_path
        .clone();
    fs::remove_file(&gone).unwrap();
    let cache = dir.path().join("cache");
    let r = build_with(&options(&index, &cache, 4, 2), &src).unwrap();
    let total: usize = LOGS.iter().map(|l| l.2).sum();
    assert_eq!(r.samples as usize, total - 1 - LOGS[6].2);
    let m = Manifest::read(&cache).unwrap();
    assert_eq!(m.failures.len(), 2);
    assert_eq!(m.failures[0].token.as_deref(), Some(victim.as_str()));
    assert_eq!(m.failures[0].reason, "test_failure");
    assert_eq!(m.failures[1].token, None);
    assert_eq!(m.failures[1].reason, "log_unreadable");
    assert!(
        m.failures[1].message.contains(&gone),
        "{}",
        m.failures[1].message
    );
    let log6 = m.logs.iter().find(|l| l.log_name == LOGS[6].0).unwrap();
    assert_eq!(
        (log6.samples, log6.failed, log6.blake3.clone()),
        (0, 3, None)
    );
}

#[test]
fn three_partitions_merged_equal_a_single_build() {
    let dir = tempfile::tempdir().unwrap();
    let (src, index) = fixture(dir.path());
    let single = dir.path().join("single");
    build_with(&options(&index, &single, 4, 2), &src).unwrap();
    let mut parts = Vec::new();
    for i in 0..3 {
        let p = dir.path().join(format!("part{i}"));
        let mut o = options(&index, &p, 4, 1);
        o.partition = Partition { index: i, count: 3 };
        let r = build_with(&o, &src).unwrap();
        // Logs k with k % 3 == i.
        assert_eq!(r.logs, (0..LOGS.len()).filter(|k| k % 3 == i).count());
        parts.push(p);
    }
    let merged = dir.path().join("merged");
    let rep = merge_caches(
        &[parts[2].clone(), parts[0].clone(), parts[1].clone()],
        &merged,
    )
    .unwrap();
    assert_eq!(rep.parts, 3);
    assert_eq!(tree_hashes(&single), tree_hashes(&merged));
    // A missing part is refused.
    let err = merge_caches(&parts[..2], &dir.path().join("m2"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("partition 2/3 is missing"), "{err}");
}

#[test]
fn building_another_partition_into_the_same_directory_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (src, index) = fixture(dir.path());
    let cache = dir.path().join("cache");
    let mut o = options(&index, &cache, 4, 1);
    o.partition = Partition { index: 0, count: 3 };
    build_with(&o, &src).unwrap();
    o.partition = Partition { index: 1, count: 3 };
    let err = build_with(&o, &src).unwrap_err().to_string();
    assert!(err.contains("partition: 0/3 -> 1/3"), "{err}");
}

/// A source that panics (like a process killed mid-build) on one log.
struct CrashingSource {
    inner: carp_cache::testkit::TestSource,
    crash_log: String,
}

impl carp_cache::source::SampleSource for CrashingSource {
    fn read_index(
        &self,
        p: &std::path::Path,
    ) -> carp_cache::Result<Vec<carp_ingest::index::IndexRow>> {
        self.inner.read_index(p)
    }
    fn compute_log(
        &self,
        db: &std::path::Path,
        rows: &[carp_ingest::index::IndexRow],
        cfg: &carp_features::FeatureConfig,
        maps: &std::path::Path,
    ) -> Result<
        Vec<Result<carp_features::Sample, carp_cache::source::SourceFailure>>,
        carp_cache::source::SourceFailure,
    > {
        if rows[0].log_name == self.crash_log {
            panic!("simulated crash");
        }
        self.inner.compute_log(db, rows, cfg, maps)
    }
}

#[test]
fn rerun_after_a_crash_mid_build_completes_identically() {
    let dir = tempfile::tempdir().unwrap();
    let (src, index) = fixture(dir.path());
    let full = dir.path().join("full");
    build_with(&options(&index, &full, 4, 2), &src).unwrap();
    for crash in [0, 3, 6] {
        let cache = dir.path().join(format!("crash{crash}"));
        let crashing = CrashingSource {
            inner: src.clone(),
            crash_log: LOGS[crash].0.to_string(),
        };
        let o = options(&index, &cache, 4, 2);
        let r =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| build_with(&o, &crashing)));
        assert!(r.is_err());
        assert!(!cache.join("manifest.json").exists());
        let r = build_with(&o, &src).unwrap();
        assert!(r.logs_built >= 1);
        assert_eq!(
            tree_hashes(&full),
            tree_hashes(&cache),
            "crash in log {crash}"
        );
    }
}

#[test]
fn rebuild_recomputes_everything() {
    let dir = tempfile::tempdir().unwrap();
    let (src, index) = fixture(dir.path());
    let cache = dir.path().join("cache");
    build_with(&options(&index, &cache, 4, 1), &src).unwrap();
    let before = tree_hashes(&cache);
    let mut o = options(&index, &cache, 4, 1);
    assert_eq!(build_with(&o, &src).unwrap().logs_built, 0);
    o.rebuild = true;
    let r = build_with(&o, &src).unwrap();
    assert_eq!((r.logs_built, r.logs_resumed), (LOGS.len(), 0));
    assert_eq!(before, tree_hashes(&cache));
    let err = merge_caches(std::slice::from_ref(&cache), &cache)
        .unwrap_err()
        .to_string();
    assert!(err.contains("is one of the parts"), "{err}");
}
