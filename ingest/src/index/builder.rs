//! Candidate selection per log (nuplan-format §3.1) and the parallel batch over many logs.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::IndexRow;
use super::filter::{ScenarioFilter, UNKNOWN_TYPE, sort_rows};
use crate::log::{LogSummary, log_name_of, read_any_summary};

/// A log the index could not use, with a machine-readable reason.
#[derive(Debug, Clone, PartialEq)]
pub struct SkippedLog {
    /// The DB path as given.
    pub path: PathBuf,
    /// [`crate::IngestError::reason_code`] of the failure.
    pub reason_code: String,
    /// The full error message (names file, table, row, field).
    pub message: String,
}

/// The result of [`build_index`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IndexReport {
    /// Index rows sorted by (log name, timestamp, token), all filters applied.
    pub rows: Vec<IndexRow>,
    /// Logs that failed to read, in input order.
    pub skipped: Vec<SkippedLog>,
    /// lidar_pc rows of all logs that were read (before any selection).
    pub lidar_pc_rows: u64,
}

/// Builds the scenario index over `dbs`, in parallel over logs (one connection per log).
///
/// Per log: scenes ordered by name, first two and last two dropped; candidates = lidar_pcs of
/// the kept scenes whose row number in the log (0-based, lidar_pc ordered by timestamp, counted
/// from the log's first row) is a multiple of `spacing` (0 is treated as 1). Then the selection
/// filters and, over all logs, [`ScenarioFilter::apply`]. A log that fails to read is skipped
/// and reported; it never stops the batch. Logs excluded by `log_names` are not opened.
pub fn build_index(dbs: &[PathBuf], filter: &ScenarioFilter, spacing: u32) -> IndexReport {
    let per_log: Vec<Result<(Vec<IndexRow>, u64), SkippedLog>> = dbs
        .par_iter()
        .filter(|p| filter.accepts_log(&log_name_of(p)))
        .map(|p| index_one_log(p, filter, spacing))
        .collect();
    let mut report = IndexReport::default();
    let mut rows = Vec::new();
    for r in per_log {
        match r {
            Ok((mut log_rows, n)) => {
                report.lidar_pc_rows += n;
                rows.append(&mut log_rows);
            }
            Err(s) => report.skipped.push(s),
        }
    }
    sort_rows(&mut rows);
    report.rows = filter.apply(rows);
    report
}

fn index_one_log(
    db: &Path,
    filter: &ScenarioFilter,
    spacing: u32,
) -> Result<(Vec<IndexRow>, u64), SkippedLog> {
    let summary = read_any_summary(db).map_err(|e| {
        tracing::warn!("skipping log: {e}");
        SkippedLog {
            path: db.to_path_buf(),
            reason_code: e.reason_code().to_string(),
            message: e.to_string(),
        }
    })?;
    let n = summary.frames.len() as u64;
    Ok((
        candidates(&summary, &db.to_string_lossy(), filter, spacing),
        n,
    ))
}

/// The scenario type of a frame: the alphabetically last tag among those the filter allows;
/// `unknown` when there is none and no type list is set; `None` (not a candidate) when a type
/// list is set and no tag matches.
fn scenario_type<'a>(
    tags: impl Iterator<Item = &'a str>,
    filter: &ScenarioFilter,
) -> Option<String> {
    let best = match &filter.scenario_types {
        Some(types) => tags.filter(|t| types.iter().any(|a| a == t)).max(),
        None => tags.max(),
    };
    match (best, &filter.scenario_types) {
        (Some(t), _) => Some(t.to_string()),
        (None, None) => Some(UNKNOWN_TYPE.to_string()),
        (None, Some(_)) => None,
    }
}

/// Candidate rows of one log (selection filters applied, post-selection filters not).
pub fn candidates(
    summary: &LogSummary,
    db_path: &str,
    filter: &ScenarioFilter,
    spacing: u32,
) -> Vec<IndexRow> {
    if !filter.accepts_log(&summary.meta.log_name) || !filter.accepts_map(&summary.meta.map_name) {
        return Vec::new();
    }
    let n_scenes = summary.scenes.len();
    let kept = |scene: u32| {
        let s = scene as usize;
        n_scenes >= 5 && s >= 2 && s < n_scenes - 2
    };
    let spacing = spacing.max(1) as usize;
    let mut rows = Vec::new();
    let mut tag_pos = 0usize;
    for (i, f) in summary.frames.iter().enumerate() {
        // Tags are sorted by frame: advance the cursor to this frame's run.
        while tag_pos < summary.tags.len() && (summary.tags[tag_pos].frame as usize) < i {
            tag_pos += 1;
        }
        let run_end = summary.tags[tag_pos..]
            .iter()
            .position(|t| t.frame as usize != i)
            .map_or(summary.tags.len(), |k| tag_pos + k);
        if i % spacing != 0 || !kept(f.scene) {
            continue;
        }
        let scene = &summary.scenes[f.scene as usize];
        if filter.remove_invalid_goals && scene.goal.is_none() {
            continue;
        }
        let token = f.token.hex();
        if let Some(tokens) = &filter.scenario_tokens
            && !tokens.iter().any(|t| t.eq_ignore_ascii_case(&token))
        {
            continue;
        }
        let tags = summary.tags[tag_pos..run_end]
            .iter()
            .map(|t| t.kind.as_str());
        let Some(scenario_type) = scenario_type(tags, filter) else {
            continue;
        };
        rows.push(IndexRow {
            token,
            log_name: summary.meta.log_name.clone(),
            db_path: db_path.to_string(),
            location: summary.meta.map_name.clone(),
            scenario_type,
            timestamp_us: f.timestamp_us,
            scene_name: scene.name.clone(),
            roadblock_ids: scene.roadblock_ids.clone(),
        });
    }
    rows
}
