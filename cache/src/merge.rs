//! `merge_caches`: joins partition caches (`--partition i/N`, every i once) into one cache whose
//! manifest and shards are byte-identical to a single build: shard names depend only on the
//! global log ordinal, and the manifest is assembled from per-log records in ordinal order.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use crate::build::assemble;
use crate::error::{CacheError, Result};
use crate::manifest::{LogRecord, Manifest, MapEntry, Partition};
use crate::shard::{blake3_hex, write_atomic};

/// What a merge did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MergeReport {
    /// Parts merged.
    pub parts: usize,
    /// Samples in the merged cache.
    pub samples: u64,
    /// Shards copied.
    pub shards: usize,
}

/// Copies `rel` from `from` to `to` atomically, checking the bytes against `blake3`.
fn copy_checked(from: &Path, to: &Path, rel: &str, blake3: &str) -> Result<()> {
    let src = from.join(rel);
    let bytes = fs::read(&src).map_err(|e| CacheError::io(&src, e))?;
    let got = blake3_hex(&bytes);
    if got != blake3 {
        return Err(CacheError::Merge(format!(
            "{}: blake3 {got} differs from the manifest's {blake3}",
            src.display()
        )));
    }
    write_atomic(&to.join(rel), &bytes)
}

/// Merges the partition caches `parts` into `out` (created).
pub fn merge_caches(parts: &[PathBuf], out: &Path) -> Result<MergeReport> {
    if parts.is_empty() {
        return Err(CacheError::Merge("no partition caches given".into()));
    }
    if let Ok(o) = fs::canonicalize(out)
        && let Some(p) = parts
            .iter()
            .find(|p| fs::canonicalize(p).is_ok_and(|c| c == o))
    {
        return Err(CacheError::Merge(format!(
            "output {} is one of the parts ({}); merge into a new directory",
            out.display(),
            p.display()
        )));
    }
    let manifests: Vec<Manifest> = parts
        .iter()
        .map(|p| Manifest::read(p))
        .collect::<Result<_>>()?;
    let first = &manifests[0];
    let count = first.partition.count;
    let mut seen = vec![None::<&Path>; count];
    for (m, p) in manifests.iter().zip(parts) {
        let d = first.identity.differences(&m.identity);
        if !d.is_empty() {
            return Err(CacheError::Merge(format!(
                "{} is incompatible with {}: {}",
                p.display(),
                parts[0].display(),
                d.join("; ")
            )));
        }
        let pi = m.partition;
        if pi.count != count || pi.index >= count {
            return Err(CacheError::Merge(format!(
                "{}: partition {}/{} does not belong to a {count}-part build",
                p.display(),
                pi.index,
                pi.count
            )));
        }
        if let Some(other) = seen[pi.index] {
            return Err(CacheError::Merge(format!(
                "{} and {} both hold partition {}/{count}",
                other.display(),
                p.display(),
                pi.index
            )));
        }
        seen[pi.index] = Some(p.as_path());
    }
    if let Some(missing) = seen.iter().position(|s| s.is_none()) {
        return Err(CacheError::Merge(format!(
            "partition {missing}/{count} is missing"
        )));
    }
    let mut maps: BTreeMap<String, MapEntry> = BTreeMap::new();
    let mut records = Vec::new();
    let mut shards = 0;
    for (m, p) in manifests.iter().zip(parts) {
        for e in &m.maps {
            if let Some(prev) = maps.get(&e.location) {
                if prev.blake3 != e.blake3 {
                    return Err(CacheError::Merge(format!(
                        "{}: map pack of `{}` differs between parts",
                        p.join(&e.file).display(),
                        e.location
                    )));
                }
                continue;
            }
            copy_checked(p, out, &e.file, &e.blake3)?;
            maps.insert(e.location.clone(), e.clone());
        }
        for log in &m.logs {
            let log_shards: Vec<_> = m
                .shards
                .iter()
                .filter(|s| s.log_ordinal == log.ordinal)
                .cloned()
                .collect();
            for s in &log_shards {
                copy_checked(p, out, &s.file, &s.blake3)?;
                shards += 1;
            }
            records.push(LogRecord {
                log: log.clone(),
                shards: log_shards,
                failures: m
                    .failures
                    .iter()
                    .filter(|f| f.log_name == log.log_name)
                    .cloned()
                    .collect(),
            });
        }
    }
    let merged = assemble(
        first.identity.clone(),
        Partition::WHOLE,
        records,
        maps.into_values().collect(),
    );
    merged.write(out)?;
    Ok(MergeReport {
        parts: parts.len(),
        samples: merged.samples,
        shards,
    })
}
