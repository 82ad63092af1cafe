//! The only module that calls upstream stages (ingest's index and map-pack readers, the log
//! reader and feature computation). Everything else in this crate works on [`Sample`]s, so it
//! can be tested with [`crate::testkit`] samples.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use carp_features::{FeatureConfig, FeatureError, LogContext, MapIndex, Sample, compute_sample};
use carp_ingest::Token;
use carp_ingest::index::IndexRow;
use carp_ingest::mappack::MapPack;

use crate::error::{CacheError, Result};

/// Why one sample (or one whole log) could not be computed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceFailure {
    /// Machine-readable reason code (e.g. `sqlite`, `no_ego_pose`).
    pub reason: String,
    /// Human-readable message naming file/table/row where known.
    pub message: String,
}

/// Computes samples for the build and the deep verify. One implementation calls upstream
/// ([`UpstreamSource`]); the testkit has a deterministic synthetic one.
pub trait SampleSource: Sync {
    /// Reads the scenario index.
    fn read_index(&self, path: &Path) -> Result<Vec<IndexRow>>;

    /// Computes the samples of `rows` (all of one log, DB `db`), one result per row, in order.
    /// `maps_dir` holds `<location>.arrow` map packs. `Err` = the whole log is unusable.
    fn compute_log(
        &self,
        db: &Path,
        rows: &[IndexRow],
        cfg: &FeatureConfig,
        maps_dir: &Path,
    ) -> std::result::Result<Vec<std::result::Result<Sample, SourceFailure>>, SourceFailure>;
}

/// The real pipeline: `carp_ingest` readers and `carp_features::compute_sample`. Map packs
/// are read once per location and shared by all workers.
#[derive(Default)]
pub struct UpstreamSource {
    packs: Mutex<BTreeMap<PathBuf, Arc<(MapPack, MapIndex)>>>,
}

impl UpstreamSource {
    /// A source with an empty pack cache.
    pub fn new() -> Self {
        Self::default()
    }

    fn pack(&self, path: &Path) -> std::result::Result<Arc<(MapPack, MapIndex)>, SourceFailure> {
        let mut packs = self.packs.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(p) = packs.get(path) {
            return Ok(Arc::clone(p));
        }
        let pack = carp_ingest::mappack::read_pack(path).map_err(|e| SourceFailure {
            reason: format!("map_{}", e.reason_code()),
            message: e.to_string(),
        })?;
        let index = MapIndex::new(&pack);
        let entry = Arc::new((pack, index));
        packs.insert(path.to_path_buf(), Arc::clone(&entry));
        Ok(entry)
    }
}

/// Machine-readable reason code of a feature error.
pub fn feature_reason(e: &FeatureError) -> &'static str {
    match e {
        FeatureError::FrameOutOfRange { .. } => "frame_out_of_range",
        FeatureError::NonFinite { .. } => "non_finite",
        FeatureError::BadLog { .. } => "bad_log",
        FeatureError::BadMap { .. } => "bad_map",
        FeatureError::Config(_) => "config",
    }
}

impl SampleSource for UpstreamSource {
    fn read_index(&self, path: &Path) -> Result<Vec<IndexRow>> {
        read_index(path)
    }

    fn compute_log(
        &self,
        db: &Path,
        rows: &[IndexRow],
        cfg: &FeatureConfig,
        maps_dir: &Path,
    ) -> std::result::Result<Vec<std::result::Result<Sample, SourceFailure>>, SourceFailure> {
        let Some(first) = rows.first() else {
            return Ok(Vec::new());
        };
        let pack = self.pack(&maps_dir.join(format!("{}.arrow", first.location)))?;
        let log = carp_ingest::log::read_any(db).map_err(|e| SourceFailure {
            reason: e.reason_code().to_string(),
            message: e.to_string(),
        })?;
        let frames: BTreeMap<&[u8], usize> = log
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| (f.token.0.as_slice(), i))
            .collect();
        let ctx = LogContext::new(&log);
        let (pack, index) = (&pack.0, &pack.1);
        Ok(rows
            .iter()
            .map(|r| {
                let frame = Token::from_hex(&r.token)
                    .and_then(|t| frames.get(t.0.as_slice()).copied())
                    .ok_or_else(|| SourceFailure {
                        reason: "token_not_in_log".into(),
                        message: format!(
                            "{}: table `lidar_pc`: no row with token {}",
                            db.display(),
                            r.token
                        ),
                    })?;
                compute_sample(&ctx, frame, &r.scenario_type, pack, index, cfg).map_err(|e| {
                    SourceFailure {
                        reason: feature_reason(&e).to_string(),
                        message: e.to_string(),
                    }
                })
            })
            .collect())
    }
}

/// Reads the scenario index written by `carp ingest`.
pub fn read_index(path: &Path) -> Result<Vec<IndexRow>> {
    carp_ingest::index::read_index(path).map_err(|e| CacheError::Upstream {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Reads a compiled map pack (`CACHE/maps/<location>.arrow`).
pub fn read_pack(path: &Path) -> Result<MapPack> {
    carp_ingest::mappack::read_pack(path).map_err(|e| CacheError::Upstream {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}
