//! The devkit's per-scenario window and the filters that look at it: ego displacement, ego
//! start / stop speed edges, fraction of lidar_pc tokens in a token set.
//!
//! A devkit scenario (`NuPlanScenario`) spans the lidar_pcs its type's [`ExtractionInfo`] cuts
//! around the anchor (by default `[anchor, anchor + 20 s]`, both ends inclusive, every row),
//! over the whole log regardless of scene boundaries. With `expand_scenarios: true` it is the
//! anchor lidar_pc alone. The ego filters walk
//! `get_ego_future_trajectory(0, duration_s)`: the ego states at the row offsets given by
//! `sample_indices_with_time_horizon`, counted from the first row of the window (offset 0 is
//! *not* among them). Everything here reproduces that arithmetic in the same float operations.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

use serde_json::Value;

use crate::error::{IngestError, Result};
use crate::log::EgoState;

/// Devkit `DEFAULT_SCENARIO_DURATION`, s.
pub const DEFAULT_SCENARIO_DURATION_S: f64 = 20.0;
/// Devkit `NuPlanScenario._database_row_interval`: the lidar_pc row interval, s.
pub const DATABASE_ROW_INTERVAL_S: f64 = 0.05;
/// Devkit default `speed_noise_tolerance` when the filter leaves it null, m/s.
pub const DEFAULT_SPEED_NOISE_TOLERANCE: f64 = 0.1;

/// Devkit `ScenarioExtractionInfo`: how a scenario's lidar_pc window is cut around its anchor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtractionInfo {
    /// Window length, s (> 0).
    pub duration_s: f64,
    /// Window start relative to the anchor, s.
    pub offset_s: f64,
    /// Keep every `1 / ratio`-th row of the window, in (0, 1].
    pub subsample_ratio: f64,
}

impl Default for ExtractionInfo {
    fn default() -> Self {
        ExtractionInfo {
            duration_s: DEFAULT_SCENARIO_DURATION_S,
            offset_s: 0.0,
            subsample_ratio: 1.0,
        }
    }
}

/// Devkit `ScenarioMapping`: extraction info per scenario type, with a default for the others.
/// [`Default`] is what `NuPlanScenarioBuilder` uses when constructed without one
/// (`ScenarioMapping({}, None)`: 20 s from the anchor, every row); the devkit's Hydra runs use
/// `config/common/scenario_builder/scenario_mapping/nuplan_scenario_mapping.yaml`, which
/// [`ScenarioMapping::from_yaml_str`] reads.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioMapping {
    /// Per type.
    pub map: BTreeMap<String, ExtractionInfo>,
    /// Ratio for types not in `map` and entries without a third value.
    pub subsample_ratio_override: f64,
}

impl Default for ScenarioMapping {
    fn default() -> Self {
        ScenarioMapping {
            map: BTreeMap::new(),
            subsample_ratio_override: 1.0,
        }
    }
}

impl ScenarioMapping {
    /// Devkit `get_extraction_info`.
    pub fn get(&self, scenario_type: &str) -> ExtractionInfo {
        self.map
            .get(scenario_type)
            .copied()
            .unwrap_or(ExtractionInfo {
                subsample_ratio: self.subsample_ratio_override,
                ..ExtractionInfo::default()
            })
    }

    /// Reads a devkit scenario-mapping YAML (`subsample_ratio_override`, `scenario_map:
    /// {type: [duration, offset(, ratio)]}`; `_target_` / `_convert_` ignored).
    pub fn from_yaml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| IngestError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_yaml_str(&text, path)
    }

    /// Parses a devkit scenario-mapping YAML; `path` names the file in errors.
    pub fn from_yaml_str(text: &str, path: &Path) -> Result<Self> {
        let config = |message: String| IngestError::Config {
            path: path.to_path_buf(),
            message,
        };
        let v: Value = serde_saphyr::from_str(text)
            .map_err(|e| config(format!("invalid scenario mapping YAML: {e}")))?;
        let Value::Object(top) = v else {
            return Err(config("a scenario mapping must be a mapping".into()));
        };
        let mut out = ScenarioMapping::default();
        let mut entries = serde_json::Map::new();
        for (k, v) in top {
            match k.as_str() {
                "_target_" | "_convert_" => {}
                "subsample_ratio_override" => {
                    if !v.is_null() {
                        out.subsample_ratio_override = v.as_f64().ok_or_else(|| {
                            config(format!(
                                "subsample_ratio_override: expected a number, got {v}"
                            ))
                        })?;
                    }
                }
                "scenario_map" => match v {
                    Value::Object(m) => entries = m,
                    Value::Null => {}
                    other => {
                        return Err(config(format!(
                            "scenario_map: expected a mapping, got {other}"
                        )));
                    }
                },
                other => {
                    return Err(config(format!(
                        "unknown key `{other}` (a devkit ScenarioMapping has scenario_map, \
                         subsample_ratio_override)"
                    )));
                }
            }
        }
        check_ratio(out.subsample_ratio_override)
            .map_err(|m| config(format!("subsample_ratio_override: {m}")))?;
        for (name, v) in entries {
            let nums: Option<Vec<f64>> = v
                .as_array()
                .and_then(|a| a.iter().map(Value::as_f64).collect());
            let info = match nums.as_deref() {
                Some(&[d, o]) => ExtractionInfo {
                    duration_s: d,
                    offset_s: o,
                    subsample_ratio: out.subsample_ratio_override,
                },
                Some(&[d, o, r]) => ExtractionInfo {
                    duration_s: d,
                    offset_s: o,
                    subsample_ratio: r,
                },
                _ => {
                    return Err(config(format!(
                        "scenario_map.{name}: expected [duration, offset] or [duration, offset, \
                         ratio], got {v}"
                    )));
                }
            };
            if !(info.duration_s > 0.0 && info.duration_s.is_finite() && info.offset_s.is_finite())
            {
                return Err(config(format!(
                    "scenario_map.{name}: duration must be > 0 and offset finite, got {v}"
                )));
            }
            check_ratio(info.subsample_ratio)
                .map_err(|m| config(format!("scenario_map.{name}: {m}")))?;
            out.map.insert(name, info);
        }
        Ok(out)
    }
}

/// The devkit's checks on a subsample ratio: in (0, 1] and `1 / ratio` an integer (±1e-3).
fn check_ratio(r: f64) -> std::result::Result<(), String> {
    if !(r > 0.0 && r <= 1.0) {
        return Err(format!("subsample ratio must lie in (0, 1], got {r}"));
    }
    let skip = 1.0 / r;
    if (skip.trunc() - skip).abs() > 1e-3 {
        return Err(format!(
            "subsample ratio {r} does not skip an integer number of rows ({skip})"
        ));
    }
    Ok(())
}

/// Pacifica rear axle → box centre distance as the devkit computes it
/// (`half_length - rear_length` with `length = front_length + rear_length`).
pub fn rear_axle_to_center() -> f64 {
    (4.049 + 1.127) / 2.0 - 1.127
}

/// The rows of a scenario anchored at row `anchor` of a log whose lidar_pc timestamps (sorted)
/// are `timestamps`: `[anchor]` alone when `info` is `None` (`expand_scenarios`), else devkit
/// `extract_sensor_tokens_as_scenario`: the rows with timestamps in `[start, end]`, `start =
/// int(t_anchor + offset·1e6)`, `end = int(start + duration·1e6)`, every `int(1 / ratio)`-th.
pub fn window_rows(timestamps: &[i64], anchor: usize, info: Option<&ExtractionInfo>) -> Vec<usize> {
    let Some(&t_anchor) = timestamps.get(anchor) else {
        return Vec::new();
    };
    let Some(info) = info else {
        return vec![anchor];
    };
    let start = (t_anchor as f64 + info.offset_s * 1e6).trunc() as i64;
    let end = (start as f64 + info.duration_s * 1e6).trunc() as i64;
    let step = ((1.0 / info.subsample_ratio).trunc() as usize).max(1);
    let lo = timestamps.partition_point(|&t| t < start);
    let hi = timestamps.partition_point(|&t| t <= end);
    (lo..hi.max(lo)).step_by(step).collect()
}

/// Devkit `get_ego_future_trajectory(iteration=0, time_horizon=duration_s)` row offsets for a
/// window whose first and last timestamps are `first_us` / `last_us`, sampled at `ratio`:
/// `duration_s` is `TimeDuration.from_s(last·1e-6 − first·1e-6)`, then
/// `sample_indices_with_time_horizon(int(duration / (0.05 / ratio)), duration, 0.05)`. Errors
/// where the devkit raises (a window shorter than 0.05 s, e.g. any `expand_scenarios` window).
pub fn future_offsets(
    first_us: i64,
    last_us: i64,
    ratio: f64,
) -> std::result::Result<Vec<usize>, String> {
    let diff_s = last_us as f64 * 1e-6 - first_us as f64 * 1e-6;
    let duration_us = (diff_s * 1_000_000.0).trunc();
    let horizon = duration_us / 1e6;
    let database_interval = DATABASE_ROW_INTERVAL_S / ratio;
    let num_samples = (horizon / database_interval).trunc();
    if horizon <= 0.0 || horizon < DATABASE_ROW_INTERVAL_S {
        return Err(format!(
            "scenario window of {horizon} s is shorter than the {DATABASE_ROW_INTERVAL_S} s row \
             interval (the devkit raises ValueError in sample_indices_with_time_horizon)"
        ));
    }
    let num_intervals = (horizon / DATABASE_ROW_INTERVAL_S).trunc() + 1.0;
    if num_samples < 1.0 {
        return Err(format!(
            "no samples in a {horizon} s horizon (the devkit divides by zero)"
        ));
    }
    let (num_samples, num_intervals) = (num_samples as usize, num_intervals as usize);
    let step = num_intervals / num_samples;
    if step == 0 {
        return Err(format!(
            "cannot get {num_samples} samples in a {horizon} s horizon"
        ));
    }
    let offsets: Vec<usize> = (step..=num_intervals)
        .step_by(step)
        .take(num_samples)
        .collect();
    if offsets.len() != num_samples {
        return Err(format!(
            "expected {num_samples} samples, got {}",
            offsets.len()
        ));
    }
    Ok(offsets)
}

/// The ego states of the future trajectory: rows `first + offset` that exist in the log.
fn trajectory<'a>(
    egos: &'a [EgoState],
    first: usize,
    offsets: &'a [usize],
) -> impl Iterator<Item = &'a EgoState> + 'a {
    offsets.iter().filter_map(move |&o| egos.get(first + o))
}

/// Devkit `_is_non_stationary`'s quantity: the summed frame-to-frame distance of the ego box
/// centre along the future trajectory (the first row of the window itself is not included).
pub fn ego_displacement(egos: &[EgoState], first: usize, offsets: &[usize]) -> f64 {
    let d = rear_axle_to_center();
    let centers: Vec<(f64, f64)> = trajectory(egos, first, offsets)
        .map(|e| (e.x + d * e.heading.cos(), e.y + d * e.heading.sin()))
        .collect();
    centers
        .windows(2)
        .map(|w| {
            let (dx, dy) = (w[1].0 - w[0].0, w[1].1 - w[0].1);
            (dx * dx + dy * dy).sqrt()
        })
        .sum()
}

/// Devkit `_check_for_speed_edge`: `(rising, falling)` edges of the rear-axle speed across
/// `threshold` (rising: above it, exclusive; falling: to or below it, inclusive), ignoring
/// changes of at most `tolerance`. `initial` is the speed at the window's first row, `speeds`
/// those of the future trajectory in order.
pub fn speed_edges(
    initial: f64,
    speeds: impl IntoIterator<Item = f64>,
    threshold: f64,
    tolerance: f64,
) -> (bool, bool) {
    let (mut start, mut stop) = (initial, initial);
    let (mut rising, mut falling) = (false, false);
    for next in speeds {
        if next > start {
            start = next;
            if start > threshold && threshold >= stop && start - stop > tolerance {
                rising = true;
                stop = start;
            }
        }
        if next < stop {
            stop = next;
            if start > threshold && threshold >= stop && start - stop > tolerance {
                falling = true;
                start = stop;
            }
        }
    }
    (rising, falling)
}

/// Rear-axle speed as the devkit reads it (`rear_axle_velocity_2d.magnitude()`).
pub fn speed(e: &EgoState) -> f64 {
    e.vx.hypot(e.vy)
}

/// Devkit `_are_lidarpc_tokens_in_set`: with `threshold == 1` the window's token *set* must
/// equal the token set (the devkit's code compares the sets for equality), otherwise strictly
/// more than `threshold` of the window's distinct tokens must be in the set.
pub fn tokens_in_set_pass<'a>(
    window_tokens: impl IntoIterator<Item = &'a str>,
    set: &HashSet<String>,
    threshold: f64,
) -> bool {
    let tokens: HashSet<&str> = window_tokens.into_iter().collect();
    if threshold == 1.0 {
        return tokens.len() == set.len() && tokens.iter().all(|t| set.contains(*t));
    }
    if tokens.is_empty() {
        return false;
    }
    let inside = tokens.iter().filter(|t| set.contains(**t)).count();
    inside as f64 / tokens.len() as f64 > threshold
}

/// What the window-based filter steps need to know about one candidate, computed once per
/// candidate at index time (only the fields the filter enables are meaningful).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WindowStats {
    /// [`ego_displacement`] over the scenario window, m.
    pub ego_displacement_m: f64,
    /// The ego speed rises above `ego_start_speed_threshold` inside the window.
    pub ego_starts: bool,
    /// The ego speed falls to or below `ego_stop_speed_threshold` inside the window.
    pub ego_stops: bool,
    /// The window passes the `token_set_path` / `fraction_in_token_set_threshold` test.
    pub in_token_set: bool,
}
