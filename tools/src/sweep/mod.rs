//! `carp sweep SWEEP.yaml`: the paper's ablation tables from one YAML file. A base training
//! config plus variants (named overrides and/or a grid); each variant is trained
//! ([`crate::cmd_train::train_run`]) and evaluated ([`crate::cmd_eval::evaluate_run`]), and the
//! results go to `OUT/results.md`, `OUT/results.csv` and `OUT/results.png`.
//!
//! Sweep file schema (unknown keys are errors at every level):
//!
//! ```yaml
//! description: "Table abla-rl: ..."   # required: which paper table (and rows) it reproduces
//! base: configs/train/small.yaml      # base TrainConfig; relative to the sweep file, else the cwd
//! cache: out/demo/cache               # a built cache (its index.arrow seeds rebuilt caches and
//!                                     # gives the closed-loop scenarios)
//! maps: out/demo/synth/maps           # GeoPackage root (closed-loop eval, recompiled map packs)
//! out: out/sweeps/abla-rl             # optional; default out/sweeps/<file stem> (cwd-relative)
//! train:                              # optional run control, every key optional
//!   max_steps: 100                    #   sets training.max_steps of every variant
//!   transition_steps: 100             #   stage-1 steps (0 = max_steps), as `carp train`
//!   val_every: 4                      #   every n-th log is validation (train and eval)
//!   device: cpu                       #   cpu | wgpu | auto
//! eval: { max_scenarios: 24, max_batches: 50, one_hz: false }   # optional (these defaults)
//! variants:                           # named overrides: dotted TrainConfig keys
//!   - name: il                        #   A-Z a-z 0-9 . _ - + (it is the folder OUT/<name>)
//!     set: { training.stage: il }
//!   - name: rl-de
//!     set: { training.stage: rl, ablation.reward_collision: false }
//! grid:                               # optional: cartesian product over keys
//!   ablation.mode_dropout: [true, false]
//! ```
//!
//! Expansion: every named variant (or the base alone when there are none) times every grid
//! point; grid points in odometer order (first key slowest), named `<leaf>-<value>` joined by
//! `+` (`<variant>+mode_dropout-true`). Overrides apply in the order `train.max_steps`, `set`,
//! grid; each key must exist in the TrainConfig and name a value, and the result must pass
//! `TrainConfig::validate` (errors name the variant and the key).
//!
//! Caches: a variant that keeps the cache's feature config trains on it; one that changes
//! `features.*` gets `OUT/caches/<hash12>/`, built once from the cache's `index.arrow`.
//!
//! Resumability: `OUT/<variant>/result.json` holds the hash of the resolved config plus the
//! run and eval settings; a variant whose result matches is not rerun. Otherwise it trains,
//! resuming from its checkpoints when `OUT/<variant>/variant.json` says they belong to the same
//! training config, else the old folder is moved to `OUT/<variant>.stale-<hash12>`.
//! A failed variant is reported in the table and the sweep goes on (exit code 1 at the end).

pub mod cache;
pub mod chart;
pub mod expand;
pub mod results;
pub mod spec;
pub mod state;

use anyhow::{Context, Result, bail};
use carp_cache::Manifest;
use carp_train::TrainConfig;
use clap::Args;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::cmd_eval::{EvalOptions, VariantMetrics, evaluate_run};
use crate::cmd_train::{RunOptions, train_run};
use cache::CacheChoice;
use expand::{ResolvedVariant, expand, variant_hash};
use results::{Outcome, Row};
use spec::SweepSpec;
use state::{Action, Marker, ResultFile, StoredMetrics, decide, read_json, write_json};

/// Arguments of `carp sweep`.
#[derive(Args)]
pub struct SweepArgs {
    /// Sweep file (see configs/ablations/ for one per paper table).
    pub file: PathBuf,
    /// Output folder (overrides the file's `out`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Check the file and list the resolved variants with their hashes; train nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Rerun every variant from scratch (old folders are moved aside, not deleted).
    #[arg(long)]
    pub force: bool,
    /// Run only these variants (comma-separated names); the table still lists the finished ones.
    #[arg(long)]
    pub only: Option<String>,
}

/// `rel` against the sweep file's folder when it exists there, else as given (cwd-relative).
fn resolve_path(sweep_dir: &Path, rel: &str) -> PathBuf {
    let p = Path::new(rel);
    if p.is_absolute() {
        return p.to_path_buf();
    }
    let beside = sweep_dir.join(p);
    if beside.exists() {
        beside
    } else {
        p.to_path_buf()
    }
}

fn existing(sweep_dir: &Path, rel: &str, what: &str, origin: &str) -> Result<PathBuf> {
    let p = resolve_path(sweep_dir, rel);
    if !p.exists() {
        bail!(
            "sweep {origin}: `{what}` {rel} not found (looked beside the sweep file in {} and in the current folder)",
            sweep_dir.display()
        );
    }
    Ok(p)
}

/// Runs `carp sweep`.
pub fn run(a: SweepArgs) -> Result<()> {
    let origin = a.file.display().to_string();
    let text = std::fs::read_to_string(&a.file).with_context(|| format!("reading {origin}"))?;
    let spec = SweepSpec::from_yaml(&text, &origin)?;
    let sweep_dir = a.file.parent().unwrap_or(Path::new(".")).to_path_buf();
    let base_path = existing(&sweep_dir, &spec.base, "base", &origin)?;
    let base = TrainConfig::from_file(&base_path)?;
    let variants = expand(&spec, &base, &origin)?;
    let out = match (&a.out, &spec.out) {
        (Some(o), _) => o.clone(),
        (None, Some(o)) => PathBuf::from(o),
        (None, None) => PathBuf::from("out/sweeps").join(
            a.file
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_else(|| "sweep".into()),
        ),
    };
    let only: Option<BTreeSet<String>> = a.only.as_ref().map(|s| {
        s.split(',')
            .map(|x| x.trim().to_string())
            .filter(|x| !x.is_empty())
            .collect()
    });
    if let Some(o) = &only
        && let Some(bad) = o.iter().find(|n| !variants.iter().any(|v| &v.name == *n))
    {
        bail!("--only: no variant `{bad}` in {origin}");
    }
    if a.dry_run {
        println!(
            "sweep {origin}: {} ({} variants)",
            spec.description,
            variants.len()
        );
        for (i, v) in variants.iter().enumerate() {
            let sets: Vec<String> = v
                .overrides
                .iter()
                .map(|(k, x)| format!("{k}={x}"))
                .collect();
            println!(
                "  {:>2}. {:<32} {} {}",
                i + 1,
                v.name,
                &variant_hash(&v.config, &spec.train, &spec.eval)[..12],
                sets.join(" ")
            );
        }
        return Ok(());
    }
    let cache_dir = existing(&sweep_dir, &spec.cache, "cache", &origin)?;
    let maps = existing(&sweep_dir, &spec.maps, "maps", &origin)?;
    let cached = Manifest::read(&cache_dir)
        .with_context(|| {
            format!(
                "reading the manifest of the sweep's cache {}",
                cache_dir.display()
            )
        })?
        .identity
        .feature_config;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    std::fs::write(out.join("sweep.yaml"), &text)?;

    let mut built: BTreeSet<PathBuf> = BTreeSet::new();
    let mut rows: Vec<Row> = vec![];
    let mut failed = 0usize;
    for (i, v) in variants.iter().enumerate() {
        let selected = only.as_ref().is_none_or(|o| o.contains(&v.name));
        println!("sweep: [{}/{}] {}", i + 1, variants.len(), v.name);
        let outcome = run_variant(
            v, &spec, &out, &cache_dir, &maps, &cached, &mut built, a.force, selected,
        );
        let outcome = match outcome {
            Ok(Some(m)) => Outcome::Done(m),
            Ok(None) => Outcome::Failed("not run (--only)".into()),
            Err(e) => {
                failed += 1;
                eprintln!("sweep: variant `{}` failed: {e:#}", v.name);
                Outcome::Failed(format!("{e:#}"))
            }
        };
        rows.push(Row {
            name: v.name.clone(),
            outcome,
        });
        // Keep the table current after every variant (a long sweep can be watched).
        write_results(&out, &spec.description, &rows)?;
    }
    println!("  results: {}", out.join("results.md").display());
    if failed > 0 {
        bail!(
            "{failed} of {} variants failed (see results.md)",
            variants.len()
        );
    }
    Ok(())
}

fn write_results(out: &Path, description: &str, rows: &[Row]) -> Result<()> {
    std::fs::write(out.join("results.md"), results::markdown(description, rows))?;
    std::fs::write(out.join("results.csv"), results::csv(rows))?;
    chart::write_png(rows, &out.join("results.png"))
}

/// Trains and evaluates one variant unless its result is current; `None` when not selected and
/// not finished.
#[allow(clippy::too_many_arguments)]
fn run_variant(
    v: &ResolvedVariant,
    spec: &SweepSpec,
    out: &Path,
    cache_dir: &Path,
    maps: &Path,
    cached: &carp_features::FeatureConfig,
    built: &mut BTreeSet<PathBuf>,
    force: bool,
    selected: bool,
) -> Result<Option<VariantMetrics>> {
    let dir = out.join(&v.name);
    let hash = variant_hash(&v.config, &spec.train, &spec.eval);
    let train_hash = v.config.hash_hex();
    let result: Option<ResultFile> = read_json(&dir.join("result.json"));
    let marker: Option<Marker> = read_json(&dir.join("variant.json"));
    let has_files = std::fs::read_dir(&dir).is_ok_and(|mut d| d.next().is_some());
    let action = decide(
        result.as_ref(),
        marker.as_ref(),
        has_files,
        &hash,
        &train_hash,
        force && selected,
    );
    if action == Action::Skip {
        println!("  finished earlier (result.json matches), not rerun");
        return Ok(result.map(|r| VariantMetrics::from(&r.metrics)));
    }
    if !selected {
        return Ok(None);
    }
    if action == Action::MoveAsideAndRun {
        let tag = marker
            .as_ref()
            .map(|m| m.train_hash.chars().take(12).collect::<String>())
            .unwrap_or_else(|| "unknown".into());
        let to = state::stale_path(&dir, &tag);
        std::fs::rename(&dir, &to)
            .with_context(|| format!("moving {} to {}", dir.display(), to.display()))?;
        println!("  earlier run of another config moved to {}", to.display());
    }
    let cache =
        match cache::choose(cached, &v.config.features, out).map_err(|m| anyhow::anyhow!("{m}"))? {
            CacheChoice::Base => cache_dir.to_path_buf(),
            CacheChoice::Rebuilt {
                dir: c,
                repack_maps,
            } => {
                if built.insert(c.clone()) {
                    cache::build(cache_dir, maps, &c, repack_maps, &v.config.features)?;
                }
                c
            }
        };
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    write_json(
        &dir.join("variant.json"),
        &Marker {
            name: v.name.clone(),
            hash: hash.clone(),
            train_hash: train_hash.clone(),
        },
    )?;
    let ropts = RunOptions {
        device: spec.train.device.clone(),
        val_every: spec.train.val_every,
        transition_steps: spec.train.transition_steps,
        resume: true,
    };
    let report = train_run(&v.config, &cache, &dir, &ropts)?;
    let eopts = EvalOptions {
        index: cache_dir.join("index.arrow"),
        maps: maps.to_path_buf(),
        max_scenarios: spec.eval.max_scenarios,
        max_batches: spec.eval.max_batches,
        val_every: spec.train.val_every,
        one_hz: spec.eval.one_hz,
    };
    let metrics = evaluate_run(&dir, &cache, &eopts)?;
    write_json(
        &dir.join("result.json"),
        &ResultFile {
            name: v.name.clone(),
            hash,
            train_hash,
            overrides: v.overrides.clone(),
            steps: report.steps,
            metrics: StoredMetrics::from(&metrics),
        },
    )?;
    Ok(Some(metrics))
}

#[cfg(test)]
mod tests {
    use super::*;
    use carp_train::config::{Autoregression, ModeType, Stage};

    fn shipped(file: &str) -> (SweepSpec, Vec<ResolvedVariant>) {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let path = root.join("configs/ablations").join(file);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("# "), "{file}: starts with a comment line");
        let spec = SweepSpec::from_yaml(&text, file).unwrap();
        let base = TrainConfig::from_file(&root.join(&spec.base)).unwrap();
        let v = expand(&spec, &base, file).unwrap();
        (spec, v)
    }

    fn names(v: &[ResolvedVariant]) -> Vec<&str> {
        v.iter().map(|r| r.name.as_str()).collect()
    }

    #[test]
    fn every_shipped_sweep_parses_and_expands() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/ablations");
        let mut files: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .filter(|n| n.ends_with(".yaml"))
            .collect();
        files.sort();
        assert_eq!(
            files,
            [
                "abla-il-rl.yaml",
                "abla-rl.yaml",
                "consistency.yaml",
                "smoke.yaml",
                "supple-abla-diff-loss.yaml",
                "supple-abla-mode.yaml",
                "supple-abla-rl-reward.yaml",
                "supple-abla-rl-tm.yaml",
                "time-horizon.yaml"
            ]
        );
        let counts: Vec<usize> = files.iter().map(|f| shipped(f).1.len()).collect();
        assert_eq!(counts, [10, 5, 3, 4, 3, 6, 4, 1, 4]);
    }

    #[test]
    fn abla_rl_rows_switch_one_choice_each() {
        let (_, v) = shipped("abla-rl.yaml");
        // (reward DE, reward quality, coord transform, KNN) per paper row.
        let got: Vec<(bool, bool, bool, bool)> = v
            .iter()
            .map(|r| {
                let a = &r.config.ablation;
                assert_eq!(a.reward_collision, a.reward_drivable);
                (
                    a.reward_displacement,
                    a.reward_collision,
                    a.coord_transform,
                    a.knn,
                )
            })
            .collect();
        assert_eq!(
            got,
            [
                (false, true, true, true),
                (true, false, true, true),
                (true, true, false, true),
                (true, true, true, false),
                (true, true, true, true)
            ]
        );
        assert!(v.iter().all(|r| r.config.training.stage == Stage::Rl));
        assert!(v.iter().all(|r| r.config.training.max_steps == 150));
    }

    #[test]
    fn abla_il_rl_rows_follow_the_table() {
        let (_, v) = shipped("abla-il-rl.yaml");
        let rows: Vec<(Stage, bool, bool, bool, bool)> = v
            .iter()
            .map(|r| {
                let a = &r.config.ablation;
                (
                    r.config.training.stage,
                    a.mode_dropout,
                    a.selector_side_task,
                    a.ego_history_dropout,
                    a.backbone_sharing,
                )
            })
            .collect();
        let (f, t) = (false, true);
        let pattern = [
            (f, f, f, f),
            (t, f, f, f),
            (t, t, f, f),
            (t, t, t, f),
            (t, t, t, t),
        ];
        let mut expect = vec![];
        for stage in [Stage::Il, Stage::Rl] {
            for p in pattern {
                expect.push((stage, p.0, p.1, p.2, p.3));
            }
        }
        assert_eq!(rows, expect);
    }

    #[test]
    fn mode_horizon_and_smoke_files() {
        let (_, v) = shipped("supple-abla-mode.yaml");
        let got: Vec<(Autoregression, ModeType, bool)> = v
            .iter()
            .map(|r| {
                let a = &r.config.ablation;
                (a.autoregression, a.mode_type, a.mode_dropout)
            })
            .collect();
        use Autoregression::{Consistent as C, Vanilla as V};
        use ModeType::{Lon, LonLat};
        let one = [(V, LonLat, true), (C, Lon, false), (C, LonLat, true)];
        assert_eq!(got, [one, one].concat());
        let (_, v) = shipped("time-horizon.yaml");
        assert_eq!(
            names(&v),
            [
                "rl+horizon-1",
                "rl+horizon-3",
                "rl+horizon-5",
                "rl+horizon-8"
            ]
        );
        let h: Vec<usize> = v.iter().map(|r| r.config.ablation.horizon).collect();
        assert_eq!(h, [1, 3, 5, 8]);
        let (s, v) = shipped("smoke.yaml");
        assert_eq!(s.train.max_steps, Some(30));
        assert!(v.iter().all(|r| r.config.training.max_steps == 30));
        assert_eq!(
            names(&v),
            ["no-reward-de", "no-coord-trans", "no-knn", "full"]
        );
    }

    #[test]
    fn paths_resolve_beside_the_sweep_file_first() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("b.yaml"), "").unwrap();
        assert_eq!(resolve_path(d.path(), "b.yaml"), d.path().join("b.yaml"));
        assert_eq!(
            resolve_path(d.path(), "configs/train/small.yaml"),
            PathBuf::from("configs/train/small.yaml")
        );
        assert_eq!(resolve_path(d.path(), "/abs/x"), PathBuf::from("/abs/x"));
        let e = existing(d.path(), "nope.yaml", "base", "s.yaml").unwrap_err();
        assert!(e.to_string().contains("`base` nope.yaml not found"), "{e}");
    }
}
