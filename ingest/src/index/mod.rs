//! The scenario index: one row per sample, enumerated the way the devkit does (§3.1), with
//! YAML filters, written as an Arrow table (`CACHE/index.arrow`).

pub mod arrow_io;
pub mod builder;
pub mod discover;
pub mod filter;
pub mod window;

pub use arrow_io::{absolute_path, index_schema, read_index, resolve_stored_path, write_index};
pub use builder::{IndexReport, SkippedLog, StageCounts, build_index, candidates};
pub use discover::{find_log_dbs, find_log_files};
pub use filter::{
    Candidate, FilterOutcome, FilterStep, LogSplitter, SHUFFLE_SEED, ScenarioFilter, TotalLimit,
    UNKNOWN_TYPE,
};
pub use window::{ExtractionInfo, ScenarioMapping, WindowStats};

/// One sample of the index.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct IndexRow {
    /// Scenario token = anchor lidar_pc token, lowercase hex.
    pub token: String,
    /// Log name (DB file stem).
    pub log_name: String,
    /// Path of the log DB as given to ingest.
    pub db_path: String,
    /// Map location (`log.map_version` without `.gpkg`).
    pub location: String,
    /// Scenario type: alphabetically last tag, `unknown` if none.
    pub scenario_type: String,
    /// lidar_pc timestamp, µs.
    pub timestamp_us: i64,
    /// Scene name.
    pub scene_name: String,
    /// Route roadblock ids of the scene.
    pub roadblock_ids: Vec<i64>,
}
