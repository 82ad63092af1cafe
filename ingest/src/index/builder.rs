//! Candidate selection per log (nuplan-format §3.1) and the parallel batch over many logs.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::IndexRow;
use super::filter::{Candidate, FilterStep, ScenarioFilter, UNKNOWN_TYPE};
use super::window::{
    DEFAULT_SPEED_NOISE_TOLERANCE, ExtractionInfo, WindowStats, ego_displacement, future_offsets,
    speed, speed_edges, tokens_in_set_pass, window_rows,
};
use crate::log::{EgoState, FrameStamp, LogSummary, log_name_of, read_any, read_any_summary};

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
    /// What each stage kept, in order (see [`StageCounts`]).
    pub counts: StageCounts,
}

/// How many scenarios each stage of the index kept: the devkit's candidates, carp's sample
/// spacing, then each enabled filter step in the devkit's order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageCounts {
    /// Candidates as the devkit's scenario builder finds them: lidar_pcs of valid scenes (not
    /// the first two or last two of a log) passing the selection-time keys (`log_names`,
    /// `map_names`, `scenario_types`, `scenario_tokens`, `remove_invalid_goals`).
    pub candidates: u64,
    /// Of those, the ones on carp's sample spacing grid (every n-th lidar_pc of the log).
    pub after_spacing: u64,
    /// Candidates dropped because their scenario window is one the devkit cannot evaluate
    /// (shorter than 0.05 s, where the devkit raises), only when a window-based step is on.
    pub window_errors: u64,
    /// The count after each enabled post-selection step, in order.
    pub steps: Vec<FilterStep>,
}

/// Per-log output of the candidate pass.
struct LogCandidates {
    cands: Vec<Candidate>,
    lidar_pc_rows: u64,
    found: u64,
    window_errors: u64,
}

/// Builds the scenario index over `dbs`, in parallel over logs (one connection per log).
///
/// Per log: scenes ordered by name, first two and last two dropped; candidates = lidar_pcs of
/// the kept scenes passing the selection-time keys; of those, the rows whose row number in the
/// log (0-based, lidar_pc ordered by timestamp, counted from the log's first row) is a multiple
/// of `spacing` (0 is treated as 1) are kept. Then, over all logs, [`ScenarioFilter::apply`].
/// When the filter has window-based steps (ego displacement / speed, token set) the logs are
/// read with their ego poses. A log that fails to read is skipped and reported; it never stops
/// the batch. Logs excluded by `log_names` are not opened.
pub fn build_index(dbs: &[PathBuf], filter: &ScenarioFilter, spacing: u32) -> IndexReport {
    let per_log: Vec<Result<LogCandidates, SkippedLog>> = dbs
        .par_iter()
        .filter(|p| filter.accepts_log(&log_name_of(p)))
        .map(|p| index_one_log(p, filter, spacing))
        .collect();
    let mut report = IndexReport::default();
    let mut cands = Vec::new();
    for r in per_log {
        match r {
            Ok(mut l) => {
                report.lidar_pc_rows += l.lidar_pc_rows;
                report.counts.candidates += l.found;
                report.counts.window_errors += l.window_errors;
                cands.append(&mut l.cands);
            }
            Err(s) => report.skipped.push(s),
        }
    }
    report.counts.after_spacing = cands.len() as u64 + report.counts.window_errors;
    let outcome = filter.apply(cands);
    report.rows = outcome.rows;
    report.counts.steps = outcome.steps;
    report
}

fn index_one_log(
    db: &Path,
    filter: &ScenarioFilter,
    spacing: u32,
) -> Result<LogCandidates, SkippedLog> {
    let skip = |e: crate::IngestError| {
        tracing::warn!("skipping log: {e}");
        SkippedLog {
            path: db.to_path_buf(),
            reason_code: e.reason_code().to_string(),
            message: e.to_string(),
        }
    };
    let (summary, egos) = if filter.needs_ego() {
        let log = read_any(db).map_err(skip)?;
        let egos: Vec<EgoState> = log.frames.iter().map(|f| f.ego).collect();
        let summary = LogSummary {
            frames: log
                .frames
                .iter()
                .map(|f| FrameStamp {
                    token: f.token.clone(),
                    timestamp_us: f.timestamp_us,
                    scene: f.scene,
                })
                .collect(),
            meta: log.meta,
            scenes: log.scenes,
            tags: log.tags,
        };
        (summary, Some(egos))
    } else {
        (read_any_summary(db).map_err(skip)?, None)
    };
    let (cands, found, window_errors) = log_candidates(
        &summary,
        egos.as_deref(),
        &db.to_string_lossy(),
        filter,
        spacing,
    );
    Ok(LogCandidates {
        cands,
        lidar_pc_rows: summary.frames.len() as u64,
        found,
        window_errors,
    })
}

/// The scenario type of a frame: the alphabetically last tag among those the filter allows;
/// `unknown` when there is none and no type list is set; `None` (not a candidate) when a type
/// list is set and no tag matches.
fn scenario_type<'a>(
    tags: impl Iterator<Item = &'a str>,
    types: Option<&HashSet<&str>>,
) -> Option<String> {
    let best = match types {
        Some(types) => tags.filter(|t| types.contains(t)).max(),
        None => tags.max(),
    };
    match (best, types) {
        (Some(t), _) => Some(t.to_string()),
        (None, None) => Some(UNKNOWN_TYPE.to_string()),
        (None, Some(_)) => None,
    }
}

/// Candidate rows of one log (selection filters and spacing applied, post-selection filters
/// not).
pub fn candidates(
    summary: &LogSummary,
    db_path: &str,
    filter: &ScenarioFilter,
    spacing: u32,
) -> Vec<IndexRow> {
    log_candidates(summary, None, db_path, filter, spacing)
        .0
        .into_iter()
        .map(|c| c.row)
        .collect()
}

/// Candidates of one log with their window stats (when `egos` is given or the token-set step
/// is on); also returns the count before spacing and the candidates dropped for an
/// unusable window.
fn log_candidates(
    summary: &LogSummary,
    egos: Option<&[EgoState]>,
    db_path: &str,
    filter: &ScenarioFilter,
    spacing: u32,
) -> (Vec<Candidate>, u64, u64) {
    if !filter.accepts_log(&summary.meta.log_name) || !filter.accepts_map(&summary.meta.map_name) {
        return (Vec::new(), 0, 0);
    }
    let types: Option<HashSet<&str>> = filter
        .scenario_types
        .as_ref()
        .map(|t| t.iter().map(String::as_str).collect());
    let tokens: Option<HashSet<String>> = filter
        .scenario_tokens
        .as_ref()
        .map(|t| t.iter().map(|s| s.to_ascii_lowercase()).collect());
    let timestamps: Vec<i64> = summary.frames.iter().map(|f| f.timestamp_us).collect();
    let n_scenes = summary.scenes.len();
    let kept = |scene: u32| {
        let s = scene as usize;
        n_scenes >= 5 && s >= 2 && s < n_scenes - 2
    };
    let spacing = spacing.max(1) as usize;
    let mut out = Vec::new();
    let (mut found, mut window_errors) = (0u64, 0u64);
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
        if !kept(f.scene) {
            continue;
        }
        let scene = &summary.scenes[f.scene as usize];
        if filter.remove_invalid_goals && scene.goal.is_none() {
            continue;
        }
        let token = f.token.hex();
        if let Some(tokens) = &tokens
            && !tokens.contains(&token)
        {
            continue;
        }
        let tags = summary.tags[tag_pos..run_end]
            .iter()
            .map(|t| t.kind.as_str());
        let Some(scenario_type) = scenario_type(tags, types.as_ref()) else {
            continue;
        };
        found += 1;
        if i % spacing != 0 {
            continue;
        }
        let window = if filter.needs_window() {
            match window_stats(summary, &timestamps, egos, i, &scenario_type, filter) {
                Ok(w) => w,
                Err(e) => {
                    tracing::warn!(
                        "{db_path}: lidar_pc {token}: dropped by the window-based filters: {e}"
                    );
                    window_errors += 1;
                    continue;
                }
            }
        } else {
            WindowStats::default()
        };
        out.push(Candidate {
            row: IndexRow {
                token,
                log_name: summary.meta.log_name.clone(),
                db_path: db_path.to_string(),
                location: summary.meta.map_name.clone(),
                scenario_type,
                timestamp_us: f.timestamp_us,
                scene_name: scene.name.clone(),
                roadblock_ids: scene.roadblock_ids.clone(),
            },
            window,
        });
    }
    (out, found, window_errors)
}

/// The window quantities of the candidate at row `anchor` (devkit semantics, see
/// [`super::window`]).
fn window_stats(
    summary: &LogSummary,
    timestamps: &[i64],
    egos: Option<&[EgoState]>,
    anchor: usize,
    scenario_type: &str,
    filter: &ScenarioFilter,
) -> Result<WindowStats, String> {
    let info = (!filter.expand_scenarios).then(|| {
        filter
            .scenario_mapping
            .as_ref()
            .map_or_else(ExtractionInfo::default, |m| m.get(scenario_type))
    });
    let rows = window_rows(timestamps, anchor, info.as_ref());
    let (Some(&first), Some(&last)) = (rows.first(), rows.last()) else {
        return Err("empty scenario window".into());
    };
    let mut w = WindowStats::default();
    if let (true, Some(set), Some(thr)) = (
        filter.token_set_enabled(),
        filter.token_set.as_ref(),
        filter.fraction_in_token_set_threshold,
    ) {
        let hexes: Vec<String> = rows
            .iter()
            .map(|&r| summary.frames[r].token.hex())
            .collect();
        w.in_token_set = tokens_in_set_pass(hexes.iter().map(String::as_str), set, thr);
    }
    if let Some(egos) = egos
        && filter.needs_ego()
    {
        let ratio = info.map_or(1.0, |i| i.subsample_ratio);
        let offsets = future_offsets(timestamps[first], timestamps[last], ratio)?;
        w.ego_displacement_m = ego_displacement(egos, first, &offsets);
        let tol = filter
            .speed_noise_tolerance
            .unwrap_or(DEFAULT_SPEED_NOISE_TOLERANCE);
        let initial = speed(&egos[first]);
        let speeds = || {
            offsets
                .iter()
                .filter_map(|&o| egos.get(first + o))
                .map(speed)
        };
        if let Some(t) = filter.ego_start_speed_threshold {
            w.ego_starts = speed_edges(initial, speeds(), t, tol).0;
        }
        if let Some(t) = filter.ego_stop_speed_threshold {
            w.ego_stops = speed_edges(initial, speeds(), t, tol).1;
        }
    }
    Ok(w)
}
