//! `build_cache`: index → samples → shards + manifest, parallel over logs, resumable,
//! partitionable, with output bytes independent of the thread count.
//!
//! Work unit = one log. Logs are numbered by their position in the sorted list of all log
//! names of the index (the ordinal); partition `i/N` owns the logs with `ordinal % N == i`.
//! A log's samples (sorted by timestamp, token) go to `shards/shard-LLLLL-CCCC.arrow`
//! (ordinal, chunk of `shard_size` rows), then its progress record
//! `.progress/log-LLLLL.json`. A rerun skips logs whose record and shards are present, and the
//! manifest is assembled from the records, so resumed, partitioned+merged and single builds
//! produce the same bytes.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use carp_features::{FeatureConfig, Sample};
use carp_ingest::index::IndexRow;
use rayon::prelude::*;

use crate::encode::{encode_samples, quantize_sample};
use crate::error::{CacheError, Result};
use crate::manifest::{
    Failure, Identity, LogEntry, LogRecord, MAPS_DIR, Manifest, MapEntry, PROGRESS_DIR, Partition,
    SHARDS_DIR, ShardEntry, SourceFile, identity_path, shard_file,
};
use crate::schema::Layout;
use crate::shard::{TMP_SUFFIX, blake3_hex, hash_file, ipc_bytes, write_atomic};
use crate::source::{SampleSource, UpstreamSource};

/// Default samples per shard file.
pub const DEFAULT_SHARD_SIZE: usize = 2048;

/// Progress of a running build, passed to the progress callback after every log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// Logs finished (built or skipped) so far.
    pub logs_done: usize,
    /// Logs this build owns.
    pub logs_total: usize,
    /// Samples written by this run.
    pub samples: u64,
    /// Failures recorded by this run.
    pub failures: u64,
}

/// Progress callback.
pub type ProgressFn = Arc<dyn Fn(Progress) + Send + Sync>;

/// Options of [`build_cache`].
#[derive(Clone)]
pub struct BuildOptions {
    /// Scenario index written by `carp ingest`.
    pub index: PathBuf,
    /// Cache directory (created).
    pub cache_dir: PathBuf,
    /// Directory holding `<location>.arrow` map packs; `None` = `cache_dir/maps`. Packs found
    /// elsewhere are copied into `cache_dir/maps`.
    pub maps_dir: Option<PathBuf>,
    /// Feature config.
    pub config: FeatureConfig,
    /// Worker threads (0 = one per core).
    pub threads: usize,
    /// Samples per shard file.
    pub shard_size: usize,
    /// Which part of the logs to build.
    pub partition: Partition,
    /// Start from scratch: delete the manifest, shards and progress records of an existing cache
    /// (needed to replace a cache whose identity differs, which is otherwise refused). Map packs
    /// in `cache_dir/maps` are kept.
    pub rebuild: bool,
    /// Called after every finished log.
    pub progress: Option<ProgressFn>,
}

impl BuildOptions {
    /// Options with the defaults: all cores, [`DEFAULT_SHARD_SIZE`], whole dataset, no rebuild.
    pub fn new(
        index: impl Into<PathBuf>,
        cache_dir: impl Into<PathBuf>,
        config: FeatureConfig,
    ) -> Self {
        Self {
            index: index.into(),
            cache_dir: cache_dir.into(),
            maps_dir: None,
            config,
            threads: 0,
            shard_size: DEFAULT_SHARD_SIZE,
            partition: Partition::WHOLE,
            rebuild: false,
            progress: None,
        }
    }
}

/// What a build did.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct BuildReport {
    /// Logs owned by this build.
    pub logs: usize,
    /// Logs computed by this run.
    pub logs_built: usize,
    /// Logs skipped because a previous run finished them.
    pub logs_resumed: usize,
    /// Samples in the cache (all owned logs).
    pub samples: u64,
    /// Failures in the cache.
    pub failures: u64,
    /// Shard files.
    pub shards: usize,
    /// Total shard bytes.
    pub shard_bytes: u64,
}

/// Builds (or resumes) the cache with the real upstream pipeline.
pub fn build_cache(opts: &BuildOptions) -> Result<BuildReport> {
    build_with(opts, &UpstreamSource::new())
}

/// One log of the index with its rows sorted by (timestamp, token).
struct LogTask {
    ordinal: usize,
    name: String,
    rows: Vec<IndexRow>,
}

/// Groups index rows by log name; ordinals follow the sorted names.
fn group_logs(rows: Vec<IndexRow>) -> Vec<LogTask> {
    let mut by_log: BTreeMap<String, Vec<IndexRow>> = BTreeMap::new();
    for r in rows {
        by_log.entry(r.log_name.clone()).or_default().push(r);
    }
    by_log
        .into_iter()
        .enumerate()
        .map(|(ordinal, (name, mut rows))| {
            rows.sort_by(|a, b| (a.timestamp_us, &a.token).cmp(&(b.timestamp_us, &b.token)));
            LogTask {
                ordinal,
                name,
                rows,
            }
        })
        .collect()
}

fn validate(opts: &BuildOptions) -> Result<()> {
    opts.config.validate().map_err(CacheError::Options)?;
    if opts.shard_size == 0 {
        return Err(CacheError::Options("shard_size must be > 0".into()));
    }
    let p = opts.partition;
    if p.count == 0 || p.index >= p.count {
        return Err(CacheError::Options(format!(
            "partition {}/{} is invalid (need index < count)",
            p.index, p.count
        )));
    }
    Ok(())
}

/// Removes leftovers of interrupted writes (`*.tmp`) in the cache's directories.
fn clean_temp_files(cache_dir: &Path) -> Result<()> {
    for dir in [
        cache_dir.to_path_buf(),
        cache_dir.join(SHARDS_DIR),
        cache_dir.join(PROGRESS_DIR),
        cache_dir.join(MAPS_DIR),
    ] {
        let Ok(entries) = fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.ends_with(TMP_SUFFIX) {
                fs::remove_file(e.path()).map_err(|err| CacheError::io(e.path(), err))?;
            }
        }
    }
    Ok(())
}

/// Path of the partition record of a build in progress (`.progress/partition.json`).
fn partition_path(cache_dir: &Path) -> PathBuf {
    cache_dir.join(PROGRESS_DIR).join("partition.json")
}

/// Partitions recorded by an earlier build in `cache_dir` (progress record and manifest).
fn existing_partitions(cache_dir: &Path) -> Result<Vec<Partition>> {
    let mut out = Vec::new();
    let p = partition_path(cache_dir);
    if let Ok(b) = fs::read(&p) {
        out.push(
            serde_json::from_slice(&b).map_err(|e| CacheError::Manifest {
                path: p.clone(),
                message: e.to_string(),
            })?,
        );
    }
    if let Ok(m) = Manifest::read(cache_dir) {
        out.push(m.partition);
    }
    Ok(out)
}

/// Refuses an existing cache whose identity differs; with `rebuild`, wipes any existing cache.
fn check_identity(
    cache_dir: &Path,
    want: &Identity,
    partition: Partition,
    rebuild: bool,
) -> Result<()> {
    let mut existing: Vec<Identity> = Vec::new();
    let id_path = identity_path(cache_dir);
    if id_path.exists() {
        let b = fs::read(&id_path).map_err(|e| CacheError::io(&id_path, e))?;
        let id: Identity = serde_json::from_slice(&b).map_err(|e| CacheError::Manifest {
            path: id_path.clone(),
            message: e.to_string(),
        })?;
        existing.push(id);
    }
    let man_path = Manifest::path(cache_dir);
    if man_path.exists() {
        match Manifest::read(cache_dir) {
            Ok(m) => existing.push(m.identity),
            Err(e) if !rebuild => return Err(e),
            Err(_) => existing.push(Identity {
                schema_version: 0,
                ..want.clone()
            }),
        }
    }
    let mut diffs: Vec<String> = Vec::new();
    for found in existing_partitions(cache_dir)? {
        if found != partition {
            diffs.push(format!(
                "partition: {}/{} -> {}/{}",
                found.index, found.count, partition.index, partition.count
            ));
        }
    }
    for id in &existing {
        for d in id.differences(want) {
            if !diffs.contains(&d) {
                diffs.push(d);
            }
        }
    }
    if diffs.is_empty() && !rebuild {
        return Ok(());
    }
    if !rebuild {
        return Err(CacheError::Stale {
            path: cache_dir.to_path_buf(),
            differences: diffs,
        });
    }
    if !diffs.is_empty() {
        tracing::warn!(cache = %cache_dir.display(), "rebuilding stale cache: {}", diffs.join("; "));
    }
    for p in [man_path] {
        if p.exists() {
            fs::remove_file(&p).map_err(|e| CacheError::io(&p, e))?;
        }
    }
    for d in [cache_dir.join(SHARDS_DIR), cache_dir.join(PROGRESS_DIR)] {
        if d.exists() {
            fs::remove_dir_all(&d).map_err(|e| CacheError::io(&d, e))?;
        }
    }
    Ok(())
}

/// Copies the map pack of every location into `cache_dir/maps` (when it lives elsewhere) and
/// returns its manifest entry; locations without a pack are absent from the result.
fn prepare_maps(
    cache_dir: &Path,
    maps_dir: &Path,
    locations: &BTreeSet<String>,
) -> Result<BTreeMap<String, MapEntry>> {
    let mut out = BTreeMap::new();
    let dst_dir = cache_dir.join(MAPS_DIR);
    for loc in locations {
        let file = format!("{MAPS_DIR}/{loc}.arrow");
        let src = maps_dir.join(format!("{loc}.arrow"));
        let dst = cache_dir.join(&file);
        if !src.exists() {
            continue;
        }
        let same = fs::canonicalize(&src).ok().is_some_and(|s| {
            fs::canonicalize(&dst_dir)
                .ok()
                .is_some_and(|d| s == d.join(format!("{loc}.arrow")))
        });
        if !same {
            let bytes = fs::read(&src).map_err(|e| CacheError::io(&src, e))?;
            let differs = fs::read(&dst).map(|d| d != bytes).unwrap_or(true);
            if differs {
                write_atomic(&dst, &bytes)?;
            }
        }
        let (bytes, blake3) = hash_file(&dst)?;
        out.insert(
            loc.clone(),
            MapEntry {
                location: loc.clone(),
                file,
                bytes,
                blake3,
            },
        );
    }
    Ok(out)
}

/// True when a progress record's shards are all present with their recorded size.
fn record_complete(cache_dir: &Path, rec: &LogRecord) -> bool {
    rec.shards
        .iter()
        .all(|s| fs::metadata(cache_dir.join(&s.file)).is_ok_and(|m| m.len() == s.bytes))
}

/// Builds (or resumes) the cache with a given sample source.
pub fn build_with(opts: &BuildOptions, source: &dyn SampleSource) -> Result<BuildReport> {
    validate(opts)?;
    let cache_dir = opts.cache_dir.as_path();
    let (ibytes, iblake3) = hash_file(&opts.index)?;
    let index = SourceFile {
        // Absolute, so the manifest names the index whatever the reader's working directory.
        path: carp_ingest::index::absolute_path(&opts.index.to_string_lossy()),
        bytes: ibytes,
        blake3: iblake3,
    };
    let identity = Identity::current(&opts.config, opts.shard_size, index);
    check_identity(cache_dir, &identity, opts.partition, opts.rebuild)?;
    for d in [SHARDS_DIR, PROGRESS_DIR] {
        let p = cache_dir.join(d);
        fs::create_dir_all(&p).map_err(|e| CacheError::io(&p, e))?;
    }
    clean_temp_files(cache_dir)?;
    let id_path = identity_path(cache_dir);
    if !id_path.exists() {
        let b = serde_json::to_vec_pretty(&identity).unwrap_or_default();
        write_atomic(&id_path, &b)?;
    }
    let part_path = partition_path(cache_dir);
    if !part_path.exists() {
        let b = serde_json::to_vec_pretty(&opts.partition).unwrap_or_default();
        write_atomic(&part_path, &b)?;
    }

    let rows = source.read_index(&opts.index)?;
    let tasks: Vec<LogTask> = group_logs(rows)
        .into_iter()
        .filter(|t| opts.partition.owns(t.ordinal))
        .collect();
    let locations: BTreeSet<String> = tasks
        .iter()
        .filter_map(|t| t.rows.first().map(|r| r.location.clone()))
        .collect();
    let maps_dir = opts
        .maps_dir
        .clone()
        .unwrap_or_else(|| cache_dir.join(MAPS_DIR));
    let maps = prepare_maps(cache_dir, &maps_dir, &locations)?;

    // Resume: keep records whose shards are intact.
    let mut records: BTreeMap<usize, LogRecord> = BTreeMap::new();
    for t in &tasks {
        if let Ok(Some(rec)) = LogRecord::read(cache_dir, t.ordinal)
            && rec.log.log_name == t.name
            && record_complete(cache_dir, &rec)
        {
            records.insert(t.ordinal, rec);
        }
    }
    let pending: Vec<&LogTask> = tasks
        .iter()
        .filter(|t| !records.contains_key(&t.ordinal))
        .collect();
    let logs_resumed = records.len();
    let done = AtomicUsize::new(logs_resumed);
    let samples = AtomicU64::new(0);
    let failures = AtomicU64::new(0);
    let layout = Layout::new(&opts.config);
    let ctx = LogCtx {
        cache_dir,
        maps_dir: &cache_dir.join(MAPS_DIR),
        cfg: &opts.config,
        layout: &layout,
        shard_size: opts.shard_size,
        maps: &maps,
        source,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads)
        .build()
        .map_err(|e| CacheError::Options(format!("thread pool: {e}")))?;
    let built: Vec<LogRecord> = pool.install(|| {
        pending
            .par_iter()
            .map(|t| {
                let rec = process_log(&ctx, t)?;
                let d = done.fetch_add(1, Ordering::SeqCst) + 1;
                let s = samples.fetch_add(rec.log.samples, Ordering::SeqCst) + rec.log.samples;
                let f = failures.fetch_add(rec.failures.len() as u64, Ordering::SeqCst)
                    + rec.failures.len() as u64;
                if let Some(cb) = &opts.progress {
                    cb(Progress {
                        logs_done: d,
                        logs_total: tasks.len(),
                        samples: s,
                        failures: f,
                    });
                }
                Ok(rec)
            })
            .collect::<Result<Vec<_>>>()
    })?;
    let logs_built = built.len();
    for rec in built {
        records.insert(rec.log.ordinal, rec);
    }
    let manifest = assemble(
        identity,
        opts.partition,
        records.into_values(),
        maps.into_values().collect(),
    );
    manifest.write(cache_dir)?;
    Ok(BuildReport {
        logs: tasks.len(),
        logs_built,
        logs_resumed,
        samples: manifest.samples,
        failures: manifest.failures.len() as u64,
        shards: manifest.shards.len(),
        shard_bytes: manifest.shards.iter().map(|s| s.bytes).sum(),
    })
}

/// Assembles a manifest from per-log records (any order; sorted here by ordinal).
pub fn assemble(
    identity: Identity,
    partition: Partition,
    records: impl IntoIterator<Item = LogRecord>,
    mut maps: Vec<MapEntry>,
) -> Manifest {
    let mut recs: Vec<LogRecord> = records.into_iter().collect();
    recs.sort_by_key(|r| r.log.ordinal);
    maps.sort_by(|a, b| a.location.cmp(&b.location));
    maps.dedup();
    let mut m = Manifest {
        identity,
        partition,
        samples: 0,
        logs: Vec::new(),
        maps,
        shards: Vec::new(),
        failures: Vec::new(),
    };
    for r in recs {
        m.samples += r.log.samples;
        m.logs.push(r.log);
        m.shards.extend(r.shards);
        m.failures.extend(r.failures);
    }
    m
}

struct LogCtx<'a> {
    cache_dir: &'a Path,
    maps_dir: &'a Path,
    cfg: &'a FeatureConfig,
    layout: &'a Layout,
    shard_size: usize,
    maps: &'a BTreeMap<String, MapEntry>,
    source: &'a dyn SampleSource,
}

fn log_failure(log: &str, reason: &str, message: String) -> Failure {
    Failure {
        token: None,
        log_name: log.to_string(),
        reason: reason.to_string(),
        message,
    }
}

/// Computes, writes and records one log. Per-sample and per-log problems are recorded;
/// only I/O errors on the cache itself abort.
fn process_log(ctx: &LogCtx<'_>, task: &LogTask) -> Result<LogRecord> {
    let first = &task.rows[0];
    let mut entry = LogEntry {
        ordinal: task.ordinal,
        log_name: task.name.clone(),
        location: first.location.clone(),
        db_path: first.db_path.clone(),
        bytes: None,
        blake3: None,
        rows: task.rows.len() as u64,
        samples: 0,
        failed: task.rows.len() as u64,
    };
    let fail_log = |entry: LogEntry, reason: &str, message: String| LogRecord {
        failures: vec![log_failure(&task.name, reason, message)],
        log: entry,
        shards: Vec::new(),
    };
    let db = PathBuf::from(&first.db_path);
    match hash_file(&db) {
        Ok((bytes, h)) => {
            entry.bytes = Some(bytes);
            entry.blake3 = Some(h);
        }
        Err(e) => {
            let rec = fail_log(entry, "log_unreadable", e.to_string());
            rec.write(ctx.cache_dir)?;
            return Ok(rec);
        }
    }
    if !ctx.maps.contains_key(&first.location) {
        let msg = format!(
            "{}: no map pack for location `{}`",
            ctx.maps_dir
                .join(format!("{}.arrow", first.location))
                .display(),
            first.location
        );
        let rec = fail_log(entry, "missing_map_pack", msg);
        rec.write(ctx.cache_dir)?;
        return Ok(rec);
    }
    let results = match ctx
        .source
        .compute_log(&db, &task.rows, ctx.cfg, ctx.maps_dir)
    {
        Ok(r) => r,
        Err(f) => {
            let rec = fail_log(entry, &format!("log_{}", f.reason), f.message);
            rec.write(ctx.cache_dir)?;
            return Ok(rec);
        }
    };
    let mut failures = Vec::new();
    let mut ok: Vec<Sample> = Vec::with_capacity(results.len());
    let mut results = results.into_iter();
    for row in &task.rows {
        let fail = |reason: &str, message: String| Failure {
            token: Some(row.token.clone()),
            log_name: task.name.clone(),
            reason: reason.to_string(),
            message,
        };
        match results.next() {
            None => failures.push(fail(
                "missing_result",
                "the source returned no result".into(),
            )),
            Some(Err(f)) => failures.push(fail(&f.reason, f.message)),
            Some(Ok(s)) if s.id.token != row.token => failures.push(fail(
                "token_mismatch",
                format!(
                    "the source returned sample {} for row {}",
                    s.id.token, row.token
                ),
            )),
            Some(Ok(s)) => match quantize_sample(&s, ctx.layout) {
                Ok(_) => ok.push(s),
                Err(e) => failures.push(fail(e.reason_code(), e.to_string())),
            },
        }
    }
    ok.sort_by(|a, b| (a.id.timestamp_us, &a.id.token).cmp(&(b.id.timestamp_us, &b.id.token)));
    let mut shards = Vec::new();
    for (chunk, part) in ok.chunks(ctx.shard_size).enumerate() {
        let file = shard_file(task.ordinal, chunk);
        let path = ctx.cache_dir.join(&file);
        let batch = encode_samples(part, ctx.layout)?;
        let bytes = ipc_bytes(&[batch], &path)?;
        write_atomic(&path, &bytes)?;
        let mut scenario_types = BTreeMap::new();
        for s in part {
            *scenario_types
                .entry(s.id.scenario_type.clone())
                .or_insert(0u64) += 1;
        }
        shards.push(ShardEntry {
            file,
            log_ordinal: task.ordinal,
            chunk,
            log_name: task.name.clone(),
            location: first.location.clone(),
            rows: part.len() as u64,
            bytes: bytes.len() as u64,
            blake3: blake3_hex(&bytes),
            first_token: part[0].id.token.clone(),
            last_token: part[part.len() - 1].id.token.clone(),
            scenario_types,
        });
    }
    entry.samples = ok.len() as u64;
    entry.failed = failures.len() as u64;
    let rec = LogRecord {
        log: entry,
        shards,
        failures,
    };
    rec.write(ctx.cache_dir)?;
    Ok(rec)
}
