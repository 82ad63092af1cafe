//! `inspect`: a summary of a cache from its manifest alone (no shard is read).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::error::Result;
use crate::manifest::{Manifest, Partition};

/// Summary of a cache, serialisable for `--json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InspectReport {
    /// Samples in all shards.
    pub samples: u64,
    /// Shard files.
    pub shards: usize,
    /// Logs (including failed ones).
    pub logs: usize,
    /// Total shard bytes.
    pub shard_bytes: u64,
    /// shard_bytes / samples (0 for an empty cache).
    pub bytes_per_sample: f64,
    /// Samples per scenario type.
    pub by_scenario_type: BTreeMap<String, u64>,
    /// Samples per location.
    pub by_location: BTreeMap<String, u64>,
    /// Failures per reason code.
    pub failures_by_reason: BTreeMap<String, u64>,
    /// Failures that concern a whole log.
    pub failed_logs: u64,
    /// Schema version.
    pub schema_version: u32,
    /// Code version.
    pub code_version: u32,
    /// Feature config hash.
    pub feature_config_hash: String,
    /// Partition held.
    pub partition: Partition,
}

/// Summarises the cache in `cache_dir`.
pub fn inspect(cache_dir: &Path) -> Result<InspectReport> {
    Ok(summarize(&Manifest::read(cache_dir)?))
}

/// Summarises a manifest.
pub fn summarize(m: &Manifest) -> InspectReport {
    let mut by_scenario_type = BTreeMap::new();
    let mut by_location = BTreeMap::new();
    for s in &m.shards {
        for (k, v) in &s.scenario_types {
            *by_scenario_type.entry(k.clone()).or_insert(0) += v;
        }
        *by_location.entry(s.location.clone()).or_insert(0) += s.rows;
    }
    let failures_by_reason: BTreeMap<String, u64> =
        crate::manifest::failures_by_reason(&m.failures)
            .into_iter()
            .map(|(k, g)| (k, g.count))
            .collect();
    let shard_bytes: u64 = m.shards.iter().map(|s| s.bytes).sum();
    InspectReport {
        samples: m.samples,
        shards: m.shards.len(),
        logs: m.logs.len(),
        shard_bytes,
        bytes_per_sample: if m.samples == 0 {
            0.0
        } else {
            shard_bytes as f64 / m.samples as f64
        },
        by_scenario_type,
        by_location,
        failures_by_reason,
        failed_logs: m.failures.iter().filter(|f| f.token.is_none()).count() as u64,
        schema_version: m.identity.schema_version,
        code_version: m.identity.code_version,
        feature_config_hash: m.identity.feature_config_hash.clone(),
        partition: m.partition,
    }
}
