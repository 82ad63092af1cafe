//! Scenario filters read from YAML, applied after candidate selection in the devkit's order
//! (nuplan-format §3.4): `num_scenarios_per_type` → `limit_total_scenarios` →
//! `timestamp_threshold_s`. Selection-time filters (`scenario_types`, `scenario_tokens`,
//! `log_names`, `map_names`, `remove_invalid_goals`) are applied per log while building.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use super::IndexRow;
use crate::error::{IngestError, Result};

/// The pseudo-type of candidates without any (allowed) tag.
pub const UNKNOWN_TYPE: &str = "unknown";

/// `limit_total_scenarios`: an integer count or a float fraction in (0, 1), as in the devkit.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum TotalLimit {
    /// Keep at most this many scenarios.
    Count(u64),
    /// Keep `ceil(fraction × total)` scenarios.
    Fraction(f64),
}

/// A devkit-style scenario filter. Every field is optional; unknown YAML keys are errors.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioFilter {
    /// Keep only candidates carrying one of these tags; the type is then the alphabetically
    /// last *allowed* tag. Untagged candidates are dropped when this is set (devkit SQL `WHERE
    /// st.type IN (...)`).
    pub scenario_types: Option<Vec<String>>,
    /// Keep only these scenario tokens (lowercase hex of the lidar_pc token).
    pub scenario_tokens: Option<Vec<String>>,
    /// Keep only logs with these names (DB file stems): train/val/test splits.
    pub log_names: Option<Vec<String>>,
    /// Keep only logs whose map location is in this list.
    pub map_names: Option<Vec<String>>,
    /// Per type, equal-step subsampling down to this many.
    pub num_scenarios_per_type: Option<u64>,
    /// Total limit (count or fraction); `unknown` scenarios are removed first.
    pub limit_total_scenarios: Option<TotalLimit>,
    /// Per type, keep a scenario only if it starts ≥ this many seconds after the last kept one.
    pub timestamp_threshold_s: Option<f64>,
    /// Drop candidates whose scene has no goal pose (NULL or dangling).
    pub remove_invalid_goals: bool,
}

impl ScenarioFilter {
    /// Reads and validates a filter YAML file; errors name the file and the offending key.
    pub fn from_yaml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| IngestError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_yaml_str(&text, path)
    }

    /// Parses and validates filter YAML; `path` is only used in error messages.
    pub fn from_yaml_str(text: &str, path: &Path) -> Result<Self> {
        let config = |message: String| IngestError::Config {
            path: path.to_path_buf(),
            message,
        };
        let filter: ScenarioFilter = if text.trim().is_empty() {
            ScenarioFilter::default()
        } else {
            serde_saphyr::from_str(text)
                .map_err(|e| config(format!("invalid scenario filter: {e}")))?
        };
        filter.validate().map_err(config)?;
        Ok(filter)
    }

    /// Checks value ranges; the message names the key.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.num_scenarios_per_type == Some(0) {
            return Err("num_scenarios_per_type: must be > 0".into());
        }
        match self.limit_total_scenarios {
            Some(TotalLimit::Count(0)) => {
                return Err("limit_total_scenarios: an integer count must be > 0".into());
            }
            Some(TotalLimit::Fraction(f)) if !(f > 0.0 && f < 1.0) => {
                return Err(format!(
                    "limit_total_scenarios: a fraction must lie in (0, 1), got {f}"
                ));
            }
            _ => {}
        }
        if let Some(t) = self.timestamp_threshold_s
            && !(t.is_finite() && t >= 0.0)
        {
            return Err(format!(
                "timestamp_threshold_s: must be a finite number ≥ 0, got {t}"
            ));
        }
        Ok(())
    }

    /// Whether a log with this name passes `log_names`.
    pub fn accepts_log(&self, log_name: &str) -> bool {
        self.log_names
            .as_ref()
            .is_none_or(|l| l.iter().any(|n| n == log_name))
    }

    /// Whether a log on this map passes `map_names`.
    pub fn accepts_map(&self, map_name: &str) -> bool {
        self.map_names
            .as_ref()
            .is_none_or(|l| l.iter().any(|n| n == map_name))
    }

    /// Applies the post-selection filters in the devkit's order to rows sorted by
    /// (log name, timestamp); the result is sorted the same way.
    pub fn apply(&self, mut rows: Vec<IndexRow>) -> Vec<IndexRow> {
        sort_rows(&mut rows);
        let mut by_type = group_by_type(rows);
        if let Some(n) = self.num_scenarios_per_type {
            for list in by_type.values_mut() {
                *list = equal_step(std::mem::take(list), n as usize);
            }
        }
        if let Some(limit) = self.limit_total_scenarios {
            by_type = limit_total(by_type, limit);
        }
        if let Some(t) = self.timestamp_threshold_s {
            for list in by_type.values_mut() {
                *list = by_timestamp(std::mem::take(list), t);
            }
        }
        let mut out: Vec<IndexRow> = by_type.into_values().flatten().collect();
        sort_rows(&mut out);
        out
    }
}

/// The index order: log name, then timestamp, then token.
pub fn sort_rows(rows: &mut [IndexRow]) {
    rows.sort_by(|a, b| {
        (&a.log_name, a.timestamp_us, &a.token).cmp(&(&b.log_name, b.timestamp_us, &b.token))
    });
}

fn group_by_type(rows: Vec<IndexRow>) -> BTreeMap<String, Vec<IndexRow>> {
    let mut map: BTreeMap<String, Vec<IndexRow>> = BTreeMap::new();
    for r in rows {
        map.entry(r.scenario_type.clone()).or_default().push(r);
    }
    map
}

/// Devkit equisampling: `list[::max(len // n, 1)][:n]`.
pub fn equal_step<T>(list: Vec<T>, n: usize) -> Vec<T> {
    if n == 0 {
        return Vec::new();
    }
    let step = (list.len() / n).max(1);
    list.into_iter().step_by(step).take(n).collect()
}

/// Devkit `filter_total_num_scenarios` / `_filter_scenarios` without randomisation.
fn limit_total(
    mut by_type: BTreeMap<String, Vec<IndexRow>>,
    limit: TotalLimit,
) -> BTreeMap<String, Vec<IndexRow>> {
    let total: usize = by_type.values().map(Vec::len).sum();
    let required = match limit {
        TotalLimit::Count(c) => {
            let c = usize::try_from(c).unwrap_or(usize::MAX);
            if c >= total {
                return by_type;
            }
            c
        }
        TotalLimit::Fraction(f) => (f * total as f64).ceil() as usize,
    };
    if total == 0 || required == 0 {
        return BTreeMap::new();
    }
    if let Some(unknown) = by_type.get_mut(UNKNOWN_TYPE) {
        let n_default = unknown.len();
        if total - required < n_default {
            let keep = n_default - (total - required);
            *unknown = equal_step(std::mem::take(unknown), keep);
            return by_type;
        }
        by_type.remove(UNKNOWN_TYPE);
    }
    // scenario_dict_to_list sorts by token before equisampling.
    let mut list: Vec<IndexRow> = by_type.into_values().flatten().collect();
    list.sort_by(|a, b| a.token.cmp(&b.token));
    group_by_type(equal_step(list, required))
}

/// Devkit `_filter_scenarios_by_timestamp`: stable sort by time, keep a scenario when it is at
/// least `threshold_s` after the last kept one (compared in float seconds like the devkit).
fn by_timestamp(mut list: Vec<IndexRow>, threshold_s: f64) -> Vec<IndexRow> {
    list.sort_by_key(|r| r.timestamp_us);
    let mut out = Vec::new();
    let mut min_next = f64::NEG_INFINITY;
    for r in list {
        let t = r.timestamp_us as f64 * 1e-6;
        if t >= min_next {
            min_next = t + threshold_s;
            out.push(r);
        }
    }
    out
}
