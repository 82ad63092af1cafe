//! `CACHE/manifest.json`: everything needed to open, trust and reproduce a cache. It holds no
//! wall-clock time or other run-dependent value, so an interrupted-and-resumed build, a
//! partitioned-and-merged build and a single build all write the same bytes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use carp_features::FeatureConfig;
use serde::{Deserialize, Serialize};

use carp_ingest::index::resolve_stored_path;

use crate::error::{CacheError, Result};
use crate::schema::{CODE_VERSION, SCHEMA_VERSION};
use crate::shard::write_atomic;

/// File name of the manifest inside a cache directory.
pub const MANIFEST_FILE: &str = "manifest.json";
/// Directory of per-log progress records (resume state) inside a cache directory.
pub const PROGRESS_DIR: &str = ".progress";
/// Directory of shard files inside a cache directory.
pub const SHARDS_DIR: &str = "shards";
/// Directory of map packs inside a cache directory.
pub const MAPS_DIR: &str = "maps";

/// Which part of a partitioned build a cache holds (`0/1` = everything).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Partition {
    /// Part index, 0-based.
    pub index: usize,
    /// Number of parts.
    pub count: usize,
}

impl Partition {
    /// The whole dataset.
    pub const WHOLE: Partition = Partition { index: 0, count: 1 };

    /// True when log `ordinal` (position in the sorted list of log names) belongs to this part.
    pub fn owns(&self, ordinal: usize) -> bool {
        ordinal % self.count == self.index
    }
}

/// A source file with its size and content hash.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceFile {
    /// Path as given to the build.
    pub path: String,
    /// Size in bytes.
    pub bytes: u64,
    /// blake3, lowercase hex.
    pub blake3: String,
}

/// One log of the index assigned to this cache.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LogEntry {
    /// Position of the log in the sorted list of all log names of the index (global, so it
    /// does not depend on partitioning).
    pub ordinal: usize,
    /// Log name.
    pub log_name: String,
    /// Map location.
    pub location: String,
    /// The log DB (size and hash absent when it could not be read).
    pub db_path: String,
    /// Size of the DB in bytes.
    pub bytes: Option<u64>,
    /// blake3 of the DB.
    pub blake3: Option<String>,
    /// Index rows of this log.
    pub rows: u64,
    /// Samples written.
    pub samples: u64,
    /// Samples that failed (or all rows when the log failed).
    pub failed: u64,
}

/// A map pack copied into the cache.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MapEntry {
    /// Location name.
    pub location: String,
    /// File relative to the cache directory (`maps/<location>.arrow`).
    pub file: String,
    /// Size in bytes.
    pub bytes: u64,
    /// blake3.
    pub blake3: String,
}

/// One shard file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardEntry {
    /// File relative to the cache directory (`shards/shard-LLLLL-CCCC.arrow`).
    pub file: String,
    /// Ordinal of the log the rows come from.
    pub log_ordinal: usize,
    /// Chunk number within the log.
    pub chunk: usize,
    /// Log name.
    pub log_name: String,
    /// Location of every row.
    pub location: String,
    /// Rows (samples).
    pub rows: u64,
    /// File size.
    pub bytes: u64,
    /// blake3 of the file.
    pub blake3: String,
    /// Token of the first row.
    pub first_token: String,
    /// Token of the last row.
    pub last_token: String,
    /// Rows per scenario type.
    pub scenario_types: BTreeMap<String, u64>,
}

/// A sample or log that could not be cached.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Failure {
    /// Scenario token; `None` when the whole log failed.
    pub token: Option<String>,
    /// Log name.
    pub log_name: String,
    /// Machine-readable reason code.
    pub reason: String,
    /// Human-readable message.
    pub message: String,
}

/// What makes two caches (or a cache and a build request) compatible.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identity {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// carp-cache crate version.
    pub crate_version: String,
    /// [`CODE_VERSION`].
    pub code_version: u32,
    /// `FeatureConfig::hash_hex`.
    pub feature_config_hash: String,
    /// The feature config.
    pub feature_config: FeatureConfig,
    /// Samples per shard file.
    pub shard_size: usize,
    /// The scenario index the cache was built from.
    pub index: SourceFile,
}

impl Identity {
    /// Identity of a build with this config, shard size and index, at the current code version.
    pub fn current(cfg: &FeatureConfig, shard_size: usize, index: SourceFile) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            code_version: CODE_VERSION,
            feature_config_hash: cfg.hash_hex(),
            feature_config: cfg.clone(),
            shard_size,
            index,
        }
    }

    /// Every difference between `self` (existing) and `other` (requested), one line each;
    /// config differences name the key.
    pub fn differences(&self, other: &Identity) -> Vec<String> {
        let mut d = Vec::new();
        if self.schema_version != other.schema_version {
            d.push(format!(
                "schema_version: {} -> {}",
                self.schema_version, other.schema_version
            ));
        }
        if self.crate_version != other.crate_version {
            d.push(format!(
                "crate_version: {} -> {}",
                self.crate_version, other.crate_version
            ));
        }
        if self.code_version != other.code_version {
            d.push(format!(
                "code_version: {} -> {}",
                self.code_version, other.code_version
            ));
        }
        d.extend(config_differences(
            &self.feature_config,
            &other.feature_config,
        ));
        if d.is_empty() && self.feature_config_hash != other.feature_config_hash {
            d.push(format!(
                "feature_config_hash: {} -> {}",
                self.feature_config_hash, other.feature_config_hash
            ));
        }
        if self.shard_size != other.shard_size {
            d.push(format!(
                "shard_size: {} -> {}",
                self.shard_size, other.shard_size
            ));
        }
        if self.index.blake3 != other.index.blake3 {
            d.push(format!(
                "index {}: blake3 {} -> {}",
                other.index.path, self.index.blake3, other.index.blake3
            ));
        }
        d
    }
}

/// Differences between two feature configs, one `feature_config.<key>: old -> new` per key.
pub fn config_differences(a: &FeatureConfig, b: &FeatureConfig) -> Vec<String> {
    let to_map = |c: &FeatureConfig| -> BTreeMap<String, serde_json::Value> {
        match serde_json::to_value(c) {
            Ok(serde_json::Value::Object(m)) => m.into_iter().collect(),
            _ => BTreeMap::new(),
        }
    };
    let (ma, mb) = (to_map(a), to_map(b));
    let mut keys: Vec<&String> = ma.keys().chain(mb.keys()).collect();
    keys.sort();
    keys.dedup();
    let none = serde_json::Value::Null;
    keys.into_iter()
        .filter_map(|k| {
            let (va, vb) = (ma.get(k).unwrap_or(&none), mb.get(k).unwrap_or(&none));
            (va != vb).then(|| format!("feature_config.{k}: {va} -> {vb}"))
        })
        .collect()
}

/// The manifest of a cache.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Compatibility identity (versions, config, shard size, index).
    #[serde(flatten)]
    pub identity: Identity,
    /// Which part this cache holds (`0/1` after a merge or a single build).
    pub partition: Partition,
    /// Samples in all shards.
    pub samples: u64,
    /// Logs, by ordinal.
    pub logs: Vec<LogEntry>,
    /// Map packs, by location.
    pub maps: Vec<MapEntry>,
    /// Shards, by (log ordinal, chunk).
    pub shards: Vec<ShardEntry>,
    /// Failures, by log ordinal then row order.
    pub failures: Vec<Failure>,
}

/// The failures of one reason code, for summaries (`carp cache build`, `carp verify`).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
pub struct FailureGroup {
    /// How many samples or logs failed for this reason.
    pub count: u64,
    /// Of those, how many were whole logs.
    pub logs: u64,
    /// The first failure's message (names file, table, row or field).
    pub example: String,
}

/// Failures grouped by reason code, sorted by code.
pub fn failures_by_reason(failures: &[Failure]) -> BTreeMap<String, FailureGroup> {
    let mut out: BTreeMap<String, FailureGroup> = BTreeMap::new();
    for f in failures {
        let g = out.entry(f.reason.clone()).or_default();
        if g.count == 0 {
            g.example = match &f.token {
                Some(t) => format!("log {} sample {t}: {}", f.log_name, f.message),
                None => format!("log {}: {}", f.log_name, f.message),
            };
        }
        g.count += 1;
        g.logs += u64::from(f.token.is_none());
    }
    out
}

impl Manifest {
    /// Path of the manifest of `cache_dir`.
    pub fn path(cache_dir: &Path) -> PathBuf {
        cache_dir.join(MANIFEST_FILE)
    }

    /// Reads and parses `cache_dir/manifest.json` (the only file read to open a cache).
    /// Builds store source paths absolute; a relative one (hand-edited or older) is resolved
    /// against `cache_dir`, the folder of the manifest, never against the current directory.
    pub fn read(cache_dir: &Path) -> Result<Self> {
        let path = Self::path(cache_dir);
        let bytes = std::fs::read(&path).map_err(|e| CacheError::io(&path, e))?;
        let mut m: Manifest = serde_json::from_slice(&bytes).map_err(|e| CacheError::Manifest {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let base = std::path::absolute(cache_dir).unwrap_or_else(|_| cache_dir.to_path_buf());
        m.identity.index.path = resolve_stored_path(&m.identity.index.path, &base);
        for l in &mut m.logs {
            l.db_path = resolve_stored_path(&l.db_path, &base);
        }
        Ok(m)
    }

    /// The canonical bytes of the manifest (pretty JSON + newline).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = serde_json::to_vec_pretty(self).unwrap_or_default();
        v.push(b'\n');
        v
    }

    /// Writes the manifest atomically.
    pub fn write(&self, cache_dir: &Path) -> Result<()> {
        write_atomic(&Self::path(cache_dir), &self.to_bytes())
    }

    /// Checks the versions against this code; returns one message per mismatch.
    pub fn version_problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        if self.identity.schema_version != SCHEMA_VERSION {
            p.push(format!(
                "schema_version {} but this code reads {SCHEMA_VERSION}",
                self.identity.schema_version
            ));
        }
        if self.identity.code_version != CODE_VERSION {
            p.push(format!(
                "code_version {} but this code is {CODE_VERSION}",
                self.identity.code_version
            ));
        }
        if self.identity.feature_config_hash != self.identity.feature_config.hash_hex() {
            p.push("feature_config_hash does not match feature_config".to_string());
        }
        p
    }
}

/// Per-log resume record (`CACHE/.progress/log-LLLLL.json`), written after the log's shards.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogRecord {
    /// The log.
    pub log: LogEntry,
    /// Its shards.
    pub shards: Vec<ShardEntry>,
    /// Its failures.
    pub failures: Vec<Failure>,
}

impl LogRecord {
    /// Path of the record of log `ordinal`.
    pub fn path(cache_dir: &Path, ordinal: usize) -> PathBuf {
        cache_dir
            .join(PROGRESS_DIR)
            .join(format!("log-{ordinal:05}.json"))
    }

    /// Reads a record; `Ok(None)` when absent.
    pub fn read(cache_dir: &Path, ordinal: usize) -> Result<Option<Self>> {
        let path = Self::path(cache_dir, ordinal);
        match std::fs::read(&path) {
            Ok(b) => serde_json::from_slice(&b)
                .map(Some)
                .map_err(|e| CacheError::Manifest {
                    path,
                    message: e.to_string(),
                }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(CacheError::io(&path, e)),
        }
    }

    /// Writes the record atomically.
    pub fn write(&self, cache_dir: &Path) -> Result<()> {
        let bytes = serde_json::to_vec_pretty(self).unwrap_or_default();
        write_atomic(&Self::path(cache_dir, self.log.ordinal), &bytes)
    }
}

/// Path of the build identity record (`CACHE/.progress/identity.json`).
pub fn identity_path(cache_dir: &Path) -> PathBuf {
    cache_dir.join(PROGRESS_DIR).join("identity.json")
}

/// Shard file name (relative to the cache) of chunk `chunk` of log `ordinal`.
pub fn shard_file(ordinal: usize, chunk: usize) -> String {
    format!("{SHARDS_DIR}/shard-{ordinal:05}-{chunk:04}.arrow")
}
