//! Resumability: what a variant folder holds (`variant.json` written when a run starts,
//! `result.json` when it finished) and what the sweep does with it.

use crate::cmd_eval::VariantMetrics;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `OUT/<variant>/variant.json`: written before training starts, so a later sweep knows which
/// config the checkpoints in the folder belong to.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Marker {
    /// Variant name.
    pub name: String,
    /// [`super::expand::variant_hash`] of the variant.
    pub hash: String,
    /// [`carp_train::TrainConfig::hash_hex`] (what checkpoints are keyed by).
    pub train_hash: String,
}

/// `OUT/<variant>/result.json`: a finished variant.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ResultFile {
    /// Variant name.
    pub name: String,
    /// [`super::expand::variant_hash`] the result was computed for.
    pub hash: String,
    /// [`carp_train::TrainConfig::hash_hex`] of the trained config.
    pub train_hash: String,
    /// Overrides of the base config, in order (`key`, JSON value).
    pub overrides: Vec<(String, serde_json::Value)>,
    /// Stage-2 optimiser steps done.
    pub steps: u64,
    /// The evaluation.
    pub metrics: StoredMetrics,
}

/// [`VariantMetrics`] as stored in `result.json`: JSON has no NaN (serde_json writes `null` and
/// cannot read it back into an `f64`), so non-finite values are stored as `null` explicitly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredMetrics {
    /// CLS-NR.
    pub cls_nr: Option<f64>,
    /// S-CR.
    pub s_cr: Option<f64>,
    /// S-Area.
    pub s_area: Option<f64>,
    /// S-PR.
    pub s_pr: Option<f64>,
    /// S-Comfort.
    pub s_comfort: Option<f64>,
    /// Selector loss.
    pub selector_loss: Option<f64>,
    /// Generator loss.
    pub generator_loss: Option<f64>,
    /// ADE, m.
    pub ade: Option<f64>,
    /// Closed-loop scenarios.
    pub scenarios: usize,
    /// Open-loop samples.
    pub samples: usize,
}

impl From<&VariantMetrics> for StoredMetrics {
    fn from(m: &VariantMetrics) -> Self {
        let f = |v: f64| v.is_finite().then_some(v);
        Self {
            cls_nr: f(m.cls_nr),
            s_cr: f(m.s_cr),
            s_area: f(m.s_area),
            s_pr: f(m.s_pr),
            s_comfort: f(m.s_comfort),
            selector_loss: f(m.selector_loss),
            generator_loss: f(m.generator_loss),
            ade: f(m.ade),
            scenarios: m.scenarios,
            samples: m.samples,
        }
    }
}

impl From<&StoredMetrics> for VariantMetrics {
    fn from(m: &StoredMetrics) -> Self {
        let f = |v: Option<f64>| v.unwrap_or(f64::NAN);
        Self {
            cls_nr: f(m.cls_nr),
            s_cr: f(m.s_cr),
            s_area: f(m.s_area),
            s_pr: f(m.s_pr),
            s_comfort: f(m.s_comfort),
            selector_loss: f(m.selector_loss),
            generator_loss: f(m.generator_loss),
            ade: f(m.ade),
            scenarios: m.scenarios,
            samples: m.samples,
        }
    }
}

/// What to do with one variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Finished with the current hash: reuse `result.json`.
    Skip,
    /// Train (resuming from checkpoints of the same training config) and evaluate.
    Run,
    /// The folder holds a run of another training config (or of an unknown one): move it aside
    /// to `<variant>.stale-<hash12>` and start afresh.
    MoveAsideAndRun,
}

/// Decides from what the folder holds; `force` reruns finished variants from scratch.
pub fn decide(
    result: Option<&ResultFile>,
    marker: Option<&Marker>,
    folder_has_files: bool,
    hash: &str,
    train_hash: &str,
    force: bool,
) -> Action {
    if force {
        return if folder_has_files {
            Action::MoveAsideAndRun
        } else {
            Action::Run
        };
    }
    if result.is_some_and(|r| r.hash == hash) {
        return Action::Skip;
    }
    match marker {
        // Same training config (perhaps more steps or another evaluation): checkpoints resume.
        Some(m) if m.train_hash == train_hash => Action::Run,
        Some(_) => Action::MoveAsideAndRun,
        None if folder_has_files => Action::MoveAsideAndRun,
        None => Action::Run,
    }
}

/// Reads a JSON file if it exists and parses; a damaged file counts as absent.
pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Option<T> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Writes JSON atomically (temporary file + rename), so a kill never leaves half a result.
pub fn write_json<T: Serialize>(path: &Path, v: &T) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(v)?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text + "\n")
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .map_err(|e| anyhow::anyhow!("renaming {} to {}: {e}", tmp.display(), path.display()))?;
    Ok(())
}

/// A free `<dir>.stale-<tag>[-n]` path beside `dir`.
pub fn stale_path(dir: &Path, tag: &str) -> std::path::PathBuf {
    let base = format!(
        "{}.stale-{tag}",
        dir.file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default()
    );
    let mut p = dir.with_file_name(&base);
    let mut n = 1;
    while p.exists() {
        p = dir.with_file_name(format!("{base}-{n}"));
        n += 1;
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(hash: &str) -> ResultFile {
        ResultFile {
            name: "v".into(),
            hash: hash.into(),
            train_hash: "t1".into(),
            overrides: vec![],
            steps: 3,
            metrics: StoredMetrics::from(&VariantMetrics::default()),
        }
    }

    fn marker(train_hash: &str) -> Marker {
        Marker {
            name: "v".into(),
            hash: "h-old".into(),
            train_hash: train_hash.into(),
        }
    }

    #[test]
    fn finished_variant_with_matching_hash_is_skipped() {
        let r = result("h1");
        assert_eq!(
            decide(Some(&r), Some(&marker("t1")), true, "h1", "t1", false),
            Action::Skip
        );
        // Without a marker too (the result alone says it is done).
        assert_eq!(
            decide(Some(&r), None, true, "h1", "t1", false),
            Action::Skip
        );
    }

    #[test]
    fn hash_mismatch_reruns_resuming_or_afresh() {
        let r = result("h-old");
        // Only run control or evaluation changed: same training hash, checkpoints resume.
        assert_eq!(
            decide(Some(&r), Some(&marker("t1")), true, "h2", "t1", false),
            Action::Run
        );
        // The training config changed: the old folder is moved aside.
        assert_eq!(
            decide(Some(&r), Some(&marker("t1")), true, "h2", "t2", false),
            Action::MoveAsideAndRun
        );
        // Interrupted before a result, same config: resume.
        assert_eq!(
            decide(None, Some(&marker("t1")), true, "h1", "t1", false),
            Action::Run
        );
        // Files of unknown origin: moved aside; an empty or absent folder: just run.
        assert_eq!(
            decide(None, None, true, "h1", "t1", false),
            Action::MoveAsideAndRun
        );
        assert_eq!(decide(None, None, false, "h1", "t1", false), Action::Run);
    }

    #[test]
    fn force_reruns_from_scratch() {
        let r = result("h1");
        assert_eq!(
            decide(Some(&r), Some(&marker("t1")), true, "h1", "t1", true),
            Action::MoveAsideAndRun
        );
        assert_eq!(decide(None, None, false, "h1", "t1", true), Action::Run);
    }

    #[test]
    fn json_round_trip_and_stale_names() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("result.json");
        assert!(read_json::<ResultFile>(&p).is_none());
        let mut r = result("abc");
        let m = VariantMetrics {
            cls_nr: 0.75,
            generator_loss: f64::NAN,
            samples: 7,
            ..VariantMetrics::default()
        };
        r.metrics = StoredMetrics::from(&m);
        r.overrides = vec![("ablation.knn".into(), serde_json::Value::Bool(false))];
        write_json(&p, &r).unwrap();
        let back: ResultFile = read_json(&p).unwrap();
        assert_eq!(back.hash, "abc");
        let got = VariantMetrics::from(&back.metrics);
        assert_eq!((got.cls_nr, got.samples), (0.75, 7));
        assert!(got.generator_loss.is_nan());
        assert_eq!(got.selector_loss, m.selector_loss);
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.contains("\"generator_loss\": null"), "{text}");
        assert_eq!(back.overrides, r.overrides);
        std::fs::write(&p, "{ not json").unwrap();
        assert!(read_json::<ResultFile>(&p).is_none());
        let v = d.path().join("il");
        assert_eq!(stale_path(&v, "t1"), d.path().join("il.stale-t1"));
        std::fs::create_dir(d.path().join("il.stale-t1")).unwrap();
        assert_eq!(stale_path(&v, "t1"), d.path().join("il.stale-t1-1"));
    }
}
