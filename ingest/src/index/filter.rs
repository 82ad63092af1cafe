//! Scenario filters in the devkit's format (`nuplan/planning/scenario_builder/scenario_filter.py`
//! and its Hydra YAMLs), applied in the devkit's order (nuplan-format §3.4).
//!
//! Selection-time keys (`scenario_types`, `scenario_tokens`, `log_names`, `map_names`,
//! `remove_invalid_goals`) act per log while candidates are enumerated. Then, over all logs, in
//! `NuPlanScenarioBuilder._create_filter_wrappers` order: `num_scenarios_per_type` →
//! `limit_total_scenarios` → `timestamp_threshold_s` → `ego_displacement_minimum_m` →
//! `ego_start_speed_threshold` → `ego_stop_speed_threshold` → `token_set_path` +
//! `fraction_in_token_set_threshold` (see [`super::window`] for the window-based ones).
//!
//! YAML loading ignores Hydra's `_target_` / `_convert_`, rejects keys the devkit's dataclass
//! does not have, and resolves `${splitter.log_splits.<split>}` from a devkit splitter file.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Deserializer};
use serde_json::Value;

use super::IndexRow;
use super::window::{ScenarioMapping, WindowStats};
use crate::error::{IngestError, Result};

/// The pseudo-type of candidates without any (allowed) tag.
pub const UNKNOWN_TYPE: &str = "unknown";

/// Seed of carp's `shuffle: true` sampling (SplitMix64). The devkit draws from Python's global
/// `random` (unseeded); carp fixes the seed so that the same filter gives the same index.
pub const SHUFFLE_SEED: u64 = 0;

/// Every key of the devkit's `ScenarioFilter` dataclass (commit e9241677), in its order.
pub const DEVKIT_KEYS: [&str; 17] = [
    "scenario_types",
    "scenario_tokens",
    "log_names",
    "map_names",
    "num_scenarios_per_type",
    "limit_total_scenarios",
    "timestamp_threshold_s",
    "ego_displacement_minimum_m",
    "expand_scenarios",
    "remove_invalid_goals",
    "shuffle",
    "ego_start_speed_threshold",
    "ego_stop_speed_threshold",
    "speed_noise_tolerance",
    "token_set_path",
    "fraction_in_token_set_threshold",
    "ego_route_radius",
];

/// `limit_total_scenarios`: an integer count or a float fraction in (0, 1), as in the devkit.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum TotalLimit {
    /// Keep at most this many scenarios.
    Count(u64),
    /// Keep `ceil(fraction × total)` scenarios.
    Fraction(f64),
}

/// A devkit `ScenarioFilter`. Every field is optional (`null` = off); unknown keys are errors.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioFilter {
    /// Keep only candidates carrying one of these tags; the type is then the alphabetically
    /// last *allowed* tag. Untagged candidates are dropped when this is set (devkit SQL `WHERE
    /// st.type IN (...)`).
    pub scenario_types: Option<Vec<String>>,
    /// Keep only these scenario tokens (hex of the anchor lidar_pc token, any case).
    pub scenario_tokens: Option<Vec<String>>,
    /// Keep only logs with these names (DB file stems): train/val/test splits.
    pub log_names: Option<Vec<String>>,
    /// Keep only logs whose map location is in this list.
    pub map_names: Option<Vec<String>>,
    /// Per type, equal-step subsampling down to this many (seeded random sample with `shuffle`).
    pub num_scenarios_per_type: Option<u64>,
    /// Total limit (count or fraction); `unknown` scenarios are removed first.
    pub limit_total_scenarios: Option<TotalLimit>,
    /// Per type, keep a scenario only if it starts ≥ this many seconds after the last kept one.
    pub timestamp_threshold_s: Option<f64>,
    /// Keep a scenario only if the ego box centre travels at least this far (m, summed frame
    /// to frame) over the scenario window.
    pub ego_displacement_minimum_m: Option<f64>,
    /// Scenarios are the anchor lidar_pc alone instead of the 20 s window (affects only the
    /// window-based filters; carp's index rows are single samples either way).
    #[serde(deserialize_with = "null_as_false")]
    pub expand_scenarios: bool,
    /// Drop candidates whose scene has no goal pose (NULL or dangling).
    #[serde(deserialize_with = "null_as_false")]
    pub remove_invalid_goals: bool,
    /// Random instead of equal-step subsampling in `num_scenarios_per_type` and
    /// `limit_total_scenarios`, seeded with [`SHUFFLE_SEED`].
    #[serde(deserialize_with = "null_as_false")]
    pub shuffle: bool,
    /// Keep a scenario only if the ego speed rises above this (m/s, exclusive) in its window.
    pub ego_start_speed_threshold: Option<f64>,
    /// Keep a scenario only if the ego speed falls to or below this (m/s) in its window.
    pub ego_stop_speed_threshold: Option<f64>,
    /// Speed changes at or below this are noise for the start/stop edges (null = 0.1 m/s).
    pub speed_noise_tolerance: Option<f64>,
    /// JSON list of lidar_pc tokens (hex); relative paths are relative to the filter file.
    pub token_set_path: Option<PathBuf>,
    /// With `token_set_path`: keep scenarios with more than this fraction of their window's
    /// tokens in the set (1 = the window's token set equals the set, as the devkit codes it).
    pub fraction_in_token_set_threshold: Option<f64>,
    /// Devkit `filter_ego_has_route`; accepted as a key, refused when set (not implemented).
    pub ego_route_radius: Option<f64>,
    /// The tokens read from `token_set_path` (filled by the YAML loader or by hand).
    #[serde(skip)]
    pub token_set: Option<HashSet<String>>,
    /// Not a filter key: the scenario windows of the window-based steps (devkit
    /// `ScenarioMapping`; `None` = the builder's default, 20 s from the anchor, every row).
    #[serde(skip)]
    pub scenario_mapping: Option<ScenarioMapping>,
}

fn null_as_false<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<bool, D::Error> {
    Ok(Option::<bool>::deserialize(d)?.unwrap_or(false))
}

/// A devkit log splitter file (`config/common/splitter/nuplan.yaml`): log names per split.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LogSplitter {
    /// The file it was read from (for messages).
    pub path: PathBuf,
    /// Split name (`train`, `val`, `test`, ...) → log names.
    pub log_splits: BTreeMap<String, Vec<String>>,
}

impl LogSplitter {
    /// Reads a splitter YAML; `_target_` / `_convert_` are ignored, other keys than
    /// `log_splits` are errors.
    pub fn from_yaml_file(path: &Path) -> Result<Self> {
        let text = read_text(path)?;
        Self::from_yaml_str(&text, path)
    }

    /// Parses splitter YAML; `path` names the file in errors.
    pub fn from_yaml_str(text: &str, path: &Path) -> Result<Self> {
        let config = |message: String| IngestError::Config {
            path: path.to_path_buf(),
            message,
        };
        let v: Value = serde_saphyr::from_str(text)
            .map_err(|e| config(format!("invalid splitter YAML: {e}")))?;
        let Value::Object(map) = v else {
            return Err(config("a splitter file must be a mapping".into()));
        };
        let mut log_splits = None;
        for (k, v) in map {
            match k.as_str() {
                "_target_" | "_convert_" => {}
                "log_splits" => {
                    log_splits = Some(
                        serde_json::from_value::<BTreeMap<String, Option<Vec<String>>>>(v)
                            .map_err(|e| {
                                config(format!(
                                "log_splits: expected split names mapping to lists of log names: {e}"
                            ))
                            })?,
                    )
                }
                other => {
                    return Err(config(format!(
                        "unknown key `{other}` (a devkit splitter has `log_splits`)"
                    )));
                }
            }
        }
        let log_splits = log_splits
            .ok_or_else(|| config("missing key `log_splits`".into()))?
            .into_iter()
            .map(|(k, v)| (k, v.unwrap_or_default()))
            .collect();
        Ok(LogSplitter {
            path: path.to_path_buf(),
            log_splits,
        })
    }
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| IngestError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Replaces a `${splitter.log_splits.<split>}` value of `key` by the split's log names; any
/// other interpolation (or a missing splitter) is an error naming the key.
fn resolve_interpolation(
    key: &str,
    v: &mut Value,
    splitter: Option<&LogSplitter>,
) -> std::result::Result<(), String> {
    match v {
        Value::String(s) if s.contains("${") => {
            let expr = s.trim();
            let split = expr
                .strip_prefix("${splitter.log_splits.")
                .and_then(|r| r.strip_suffix('}'))
                .filter(|r| !r.is_empty() && !r.contains(['$', '{', '}', '.']));
            let Some(split) = split else {
                return Err(format!(
                    "key `{key}`: Hydra interpolation `{expr}` is not supported (carp resolves only \
                     `${{splitter.log_splits.<split>}}`, from --splitter FILE)"
                ));
            };
            let Some(splitter) = splitter else {
                return Err(format!(
                    "key `{key}`: `{expr}` needs a devkit splitter file: pass --splitter FILE \
                     (e.g. nuplan-devkit's nuplan/planning/script/config/common/splitter/nuplan.yaml)"
                ));
            };
            let Some(logs) = splitter.log_splits.get(split) else {
                return Err(format!(
                    "key `{key}`: `{expr}`: splitter {} has no split `{split}` (it has: {})",
                    splitter.path.display(),
                    splitter
                        .log_splits
                        .keys()
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            };
            *v = Value::Array(logs.iter().cloned().map(Value::String).collect());
            Ok(())
        }
        Value::Array(items) => {
            if items
                .iter()
                .any(|i| matches!(i, Value::String(s) if s.contains("${")))
            {
                return Err(format!(
                    "key `{key}`: Hydra interpolations inside a list are not supported"
                ));
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

impl ScenarioFilter {
    /// Reads and validates a filter YAML file without a splitter; errors name the file and key.
    pub fn from_yaml_file(path: &Path) -> Result<Self> {
        Self::from_yaml_file_with(path, None)
    }

    /// Reads and validates a filter YAML file, resolving `${splitter.log_splits.<split>}`
    /// from `splitter`.
    pub fn from_yaml_file_with(path: &Path, splitter: Option<&LogSplitter>) -> Result<Self> {
        let text = read_text(path)?;
        Self::from_yaml_str_with(&text, path, splitter)
    }

    /// Parses and validates filter YAML; `path` is used in error messages and as the base of a
    /// relative `token_set_path`.
    pub fn from_yaml_str(text: &str, path: &Path) -> Result<Self> {
        Self::from_yaml_str_with(text, path, None)
    }

    /// [`Self::from_yaml_str`] with a splitter for interpolations.
    pub fn from_yaml_str_with(
        text: &str,
        path: &Path,
        splitter: Option<&LogSplitter>,
    ) -> Result<Self> {
        let config = |message: String| IngestError::Config {
            path: path.to_path_buf(),
            message,
        };
        let v: Value = if text.trim().is_empty() {
            Value::Object(Default::default())
        } else {
            serde_saphyr::from_str(text)
                .map_err(|e| config(format!("invalid scenario filter YAML: {e}")))?
        };
        let mut map = match v {
            Value::Object(m) => m,
            Value::Null => Default::default(),
            _ => return Err(config("a scenario filter must be a mapping of keys".into())),
        };
        map.remove("_target_");
        map.remove("_convert_");
        for (k, v) in map.iter_mut() {
            if !DEVKIT_KEYS.contains(&k.as_str()) {
                return Err(config(format!(
                    "unknown key `{k}` (not a key of the devkit's ScenarioFilter; expected one of: {})",
                    DEVKIT_KEYS.join(", ")
                )));
            }
            resolve_interpolation(k, v, splitter).map_err(&config)?;
            // Deserialize each key alone so that a type error names it.
            let mut one = serde_json::Map::new();
            one.insert(k.clone(), v.clone());
            serde_json::from_value::<ScenarioFilter>(Value::Object(one))
                .map_err(|e| config(format!("key `{k}`: {e}")))?;
        }
        let mut filter: ScenarioFilter = serde_json::from_value(Value::Object(map))
            .map_err(|e| config(format!("invalid scenario filter: {e}")))?;
        filter.validate().map_err(&config)?;
        if let (Some(p), Some(_)) = (
            &filter.token_set_path,
            filter.fraction_in_token_set_threshold,
        ) {
            let p = if p.is_relative() {
                path.parent().unwrap_or(Path::new("")).join(p)
            } else {
                p.clone()
            };
            filter.token_set = Some(
                read_token_set(&p)
                    .map_err(|m| config(format!("key `token_set_path`: {}: {m}", p.display())))?,
            );
        }
        Ok(filter)
    }

    /// Checks value ranges and unsupported combinations; the message names the key.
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
        let finite = |key: &str, v: Option<f64>, min: f64| match v {
            Some(t) if !(t.is_finite() && t >= min) => Err(if min.is_finite() {
                format!("{key}: must be a finite number ≥ {min}, got {t}")
            } else {
                format!("{key}: must be a finite number, got {t}")
            }),
            _ => Ok(()),
        };
        finite("timestamp_threshold_s", self.timestamp_threshold_s, 0.0)?;
        finite(
            "ego_displacement_minimum_m",
            self.ego_displacement_minimum_m,
            f64::NEG_INFINITY,
        )?;
        finite(
            "ego_start_speed_threshold",
            self.ego_start_speed_threshold,
            f64::NEG_INFINITY,
        )?;
        finite(
            "ego_stop_speed_threshold",
            self.ego_stop_speed_threshold,
            f64::NEG_INFINITY,
        )?;
        finite(
            "speed_noise_tolerance",
            self.speed_noise_tolerance,
            f64::NEG_INFINITY,
        )?;
        if let Some(f) = self.fraction_in_token_set_threshold
            && !(0.0..=1.0).contains(&f)
        {
            return Err(format!(
                "fraction_in_token_set_threshold: must lie in [0, 1], got {f}"
            ));
        }
        if self.ego_route_radius.is_some() {
            return Err(
                "ego_route_radius: not supported by carp (the devkit's filter_ego_has_route needs \
                 map lane queries around the ego at index time); set it to null"
                    .into(),
            );
        }
        if self.expand_scenarios && self.needs_ego() {
            return Err(
                "expand_scenarios: true with ego_displacement_minimum_m / ego_start_speed_threshold \
                 / ego_stop_speed_threshold: the devkit raises ValueError on these zero-length \
                 scenarios (sample_indices_with_time_horizon); set expand_scenarios: false"
                    .into(),
            );
        }
        if let Some(tokens) = &self.scenario_tokens
            && let Some(bad) = tokens
                .iter()
                .find(|t| t.len() % 2 != 0 || !t.bytes().all(|b| b.is_ascii_hexdigit()))
        {
            return Err(format!(
                "scenario_tokens: `{bad}` is not a hex token (the devkit parses them with bytes.fromhex)"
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

    /// Whether an ego-state filter is on (the index then reads the logs' ego poses).
    pub fn needs_ego(&self) -> bool {
        self.ego_displacement_minimum_m.is_some()
            || self.ego_start_speed_threshold.is_some()
            || self.ego_stop_speed_threshold.is_some()
    }

    /// Whether the token-set step is on (the devkit enables it only with both keys set).
    pub fn token_set_enabled(&self) -> bool {
        self.token_set_path.is_some() && self.fraction_in_token_set_threshold.is_some()
    }

    /// Whether any step looks at the scenario window ([`WindowStats`]).
    pub fn needs_window(&self) -> bool {
        self.needs_ego() || self.token_set_enabled()
    }

    /// Applies the post-selection steps in the devkit's order to candidates (any order) and
    /// returns the kept rows sorted by (log name, timestamp, token) with the count after each
    /// enabled step. Window-based steps read [`Candidate::window`], which
    /// [`super::build_index`] fills whenever [`Self::needs_window`].
    pub fn apply(&self, mut cands: Vec<Candidate>) -> FilterOutcome {
        cands.sort_by(|a, b| row_order(&a.row, &b.row));
        let mut rng = SplitMix64(SHUFFLE_SEED);
        let mut steps = Vec::new();
        let mut by_type = group_by_type(cands);
        let count = |m: &BTreeMap<String, Vec<Candidate>>| m.values().map(Vec::len).sum();
        if let Some(n) = self.num_scenarios_per_type {
            let n = usize::try_from(n).unwrap_or(usize::MAX);
            for list in by_type.values_mut() {
                let l = std::mem::take(list);
                *list = if self.shuffle && n < l.len() {
                    sample(l, n, &mut rng)
                } else {
                    equal_step(l, n)
                };
            }
            steps.push(step("num_scenarios_per_type", count(&by_type)));
        }
        if let Some(limit) = self.limit_total_scenarios {
            by_type = limit_total(by_type, limit, self.shuffle.then_some(&mut rng));
            steps.push(step("limit_total_scenarios", count(&by_type)));
        }
        if let Some(t) = self.timestamp_threshold_s {
            for list in by_type.values_mut() {
                *list = by_timestamp(std::mem::take(list), t);
            }
            steps.push(step("timestamp_threshold_s", count(&by_type)));
        }
        let mut keep_if = |name: &'static str, pred: &dyn Fn(&WindowStats) -> bool| {
            for list in by_type.values_mut() {
                list.retain(|c| pred(&c.window));
            }
            steps.push(step(name, count(&by_type)));
        };
        if let Some(m) = self.ego_displacement_minimum_m {
            keep_if("ego_displacement_minimum_m", &|w| w.ego_displacement_m >= m);
        }
        if self.ego_start_speed_threshold.is_some() {
            keep_if("ego_start_speed_threshold", &|w| w.ego_starts);
        }
        if self.ego_stop_speed_threshold.is_some() {
            keep_if("ego_stop_speed_threshold", &|w| w.ego_stops);
        }
        if self.token_set_enabled() {
            keep_if("fraction_in_token_set_threshold", &|w| w.in_token_set);
        }
        let mut rows: Vec<IndexRow> = by_type.into_values().flatten().map(|c| c.row).collect();
        sort_rows(&mut rows);
        FilterOutcome { rows, steps }
    }
}

/// Reads a devkit token set: a non-empty JSON list of strings.
fn read_token_set(path: &Path) -> std::result::Result<HashSet<String>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let v: Value = serde_json::from_str(&text).map_err(|e| format!("invalid JSON: {e}"))?;
    let Value::Array(items) = v else {
        return Err("expected a JSON list of lidar_pc token strings".into());
    };
    if items.is_empty() {
        return Err("the token list is empty (the devkit fails on an empty list)".into());
    }
    items
        .into_iter()
        .enumerate()
        .map(|(i, t)| match t {
            Value::String(s) => Ok(s),
            other => Err(format!("item {i}: expected a token string, got {other}")),
        })
        .collect()
}

/// One candidate scenario: its index row and what the window-based steps need.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Candidate {
    /// The index row.
    pub row: IndexRow,
    /// Window quantities (defaults when the filter has no window-based step).
    pub window: WindowStats,
}

impl From<IndexRow> for Candidate {
    fn from(row: IndexRow) -> Self {
        Candidate {
            row,
            window: WindowStats::default(),
        }
    }
}

/// How many scenarios were left after one filter step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FilterStep {
    /// The YAML key of the step (e.g. `num_scenarios_per_type`).
    pub name: String,
    /// Scenarios kept after it.
    pub kept: usize,
}

fn step(name: &str, kept: usize) -> FilterStep {
    FilterStep {
        name: name.to_string(),
        kept,
    }
}

/// The result of [`ScenarioFilter::apply`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FilterOutcome {
    /// Kept rows sorted by (log name, timestamp, token).
    pub rows: Vec<IndexRow>,
    /// The count after each enabled step, in order.
    pub steps: Vec<FilterStep>,
}

fn row_order(a: &IndexRow, b: &IndexRow) -> std::cmp::Ordering {
    (&a.log_name, a.timestamp_us, &a.token).cmp(&(&b.log_name, b.timestamp_us, &b.token))
}

/// The index order: log name, then timestamp, then token.
pub fn sort_rows(rows: &mut [IndexRow]) {
    rows.sort_by(row_order);
}

fn group_by_type(cands: Vec<Candidate>) -> BTreeMap<String, Vec<Candidate>> {
    let mut map: BTreeMap<String, Vec<Candidate>> = BTreeMap::new();
    for c in cands {
        map.entry(c.row.scenario_type.clone()).or_default().push(c);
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

/// SplitMix64: the seeded generator behind `shuffle: true`.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (n > 0), by rejection so that no value is favoured.
    fn below(&mut self, n: u64) -> u64 {
        let zone = u64::MAX - (u64::MAX % n);
        loop {
            let r = self.next();
            if r < zone {
                return r % n;
            }
        }
    }
}

/// `random.sample(list, n)` with carp's seeded generator: `n` distinct items, in draw order
/// (partial Fisher–Yates).
fn sample<T>(mut list: Vec<T>, n: usize, rng: &mut SplitMix64) -> Vec<T> {
    let n = n.min(list.len());
    for i in 0..n {
        let j = i + rng.below((list.len() - i) as u64) as usize;
        list.swap(i, j);
    }
    list.truncate(n);
    list
}

/// Devkit `_filter_scenarios_from_scenario_list`.
fn keep_n<T>(list: Vec<T>, n: usize, rng: Option<&mut SplitMix64>) -> Vec<T> {
    match rng {
        Some(rng) => sample(list, n, rng),
        None => equal_step(list, n),
    }
}

/// Devkit `filter_total_num_scenarios` / `_filter_scenarios`.
fn limit_total(
    mut by_type: BTreeMap<String, Vec<Candidate>>,
    limit: TotalLimit,
    rng: Option<&mut SplitMix64>,
) -> BTreeMap<String, Vec<Candidate>> {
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
    if total == 0 || required == 0 || by_type.is_empty() {
        return BTreeMap::new();
    }
    if let Some(unknown) = by_type.get_mut(UNKNOWN_TYPE) {
        let n_default = unknown.len();
        if total - required < n_default {
            let keep = n_default - (total - required);
            *unknown = keep_n(std::mem::take(unknown), keep, rng);
            return by_type;
        }
        by_type.remove(UNKNOWN_TYPE);
    }
    // scenario_dict_to_list sorts by token before sampling.
    let mut list: Vec<Candidate> = by_type.into_values().flatten().collect();
    list.sort_by(|a, b| a.row.token.cmp(&b.row.token));
    group_by_type(keep_n(list, required, rng))
}

/// Devkit `_filter_scenarios_by_timestamp`: stable sort by time, keep a scenario when it is at
/// least `threshold_s` after the last kept one (compared in float seconds like the devkit).
fn by_timestamp(mut list: Vec<Candidate>, threshold_s: f64) -> Vec<Candidate> {
    list.sort_by_key(|c| c.row.timestamp_us);
    let mut out = Vec::new();
    let mut min_next = f64::NEG_INFINITY;
    for c in list {
        let t = c.row.timestamp_us as f64 * 1e-6;
        if t >= min_next {
            min_next = t + threshold_s;
            out.push(c);
        }
    }
    out
}
