//! `carp ingest`: scenario index + compiled map packs.

use anyhow::{Context, Result, bail};
use carp_features::FeatureConfig;
use carp_ingest::index::{
    LogSplitter, ScenarioFilter, ScenarioMapping, StageCounts, build_index, find_log_files,
    write_index,
};
use carp_ingest::log::log_name_of;
use carp_ingest::map::{read_map, resolve_map};
use carp_ingest::mappack::{MapPack, write_pack};
use clap::Args;
use rayon::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `carp ingest`.
#[derive(Args)]
pub struct IngestArgs {
    /// Folder of log DBs (`*.db`, or nuPlan's `splits/<split>/*.db`).
    #[arg(long)]
    pub data: PathBuf,
    /// Maps root holding `nuplan-maps-v1.0.json`.
    #[arg(long)]
    pub maps: PathBuf,
    /// Cache folder: gets `index.arrow` and `maps/<location>.arrow`.
    #[arg(long)]
    pub out: PathBuf,
    /// Scenario filter YAML in the devkit's format (every key of its ScenarioFilter; Hydra's
    /// `_target_` / `_convert_` are ignored).
    #[arg(long)]
    pub filter: Option<PathBuf>,
    /// Devkit splitter YAML (`log_splits: {train, val, test}`) resolving the filter's
    /// `${splitter.log_splits.<split>}` interpolations.
    #[arg(long)]
    pub splitter: Option<PathBuf>,
    /// Devkit scenario-mapping YAML (per-type window duration / offset / subsample ratio) for
    /// the window-based filters (ego displacement / speed, token set); default: the devkit
    /// builder's own default (20 s from the anchor, every lidar_pc).
    #[arg(long)]
    pub scenario_mapping: Option<PathBuf>,
    /// Feature config YAML (its `sample_spacing`, `points_per_element` and `raster_cell_m` apply here).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override the config's sample spacing (every n-th lidar_pc).
    #[arg(long)]
    pub spacing: Option<u32>,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Unreadable logs accepted before the command exits non-zero (default 0). The index of
    /// the readable logs is written either way; the skipped ones are listed with their reasons.
    #[arg(long, default_value_t = 0)]
    pub allow_failures: usize,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Sets the global rayon pool size (0 = default).
pub fn set_threads(n: usize) -> Result<()> {
    if n > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("configuring worker threads")?;
    }
    Ok(())
}

/// Reads a feature config YAML (unknown keys are errors), or the defaults.
pub fn load_feature_config(path: Option<&Path>) -> Result<FeatureConfig> {
    let cfg = match path {
        None => FeatureConfig::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading feature config {}", p.display()))?;
            serde_saphyr::from_str::<FeatureConfig>(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?
        }
    };
    if let Err(e) = cfg.validate() {
        bail!(
            "{}: {e}",
            path.map(|p| p.display().to_string()).unwrap_or_default()
        );
    }
    Ok(cfg)
}

/// Reads a devkit-format scenario filter (none = keep everything), resolving
/// `${splitter.log_splits.<split>}` from the splitter file when one is given.
pub fn load_filter(filter: Option<&Path>, splitter: Option<&Path>) -> Result<ScenarioFilter> {
    let splitter = splitter
        .map(|p| LogSplitter::from_yaml_file(p).with_context(|| "reading --splitter"))
        .transpose()?;
    match filter {
        Some(p) => Ok(ScenarioFilter::from_yaml_file_with(p, splitter.as_ref())
            .with_context(|| "reading --filter")?),
        None => {
            if splitter.is_some() {
                bail!(
                    "--splitter is only used with --filter (it resolves the filter's interpolations)"
                );
            }
            Ok(ScenarioFilter::default())
        }
    }
}

/// Runs `carp ingest`.
pub fn run(a: IngestArgs) -> Result<()> {
    set_threads(a.threads)?;
    let cfg = load_feature_config(a.config.as_deref())?;
    let spacing = a.spacing.unwrap_or(cfg.sample_spacing);
    let mut filter = load_filter(a.filter.as_deref(), a.splitter.as_deref())?;
    if let Some(p) = &a.scenario_mapping {
        filter.scenario_mapping =
            Some(ScenarioMapping::from_yaml_file(p).with_context(|| "reading --scenario-mapping")?);
    }
    let t0 = Instant::now();
    let dbs = find_log_files(&a.data)?;
    if dbs.is_empty() {
        bail!("{}: no logs (*.db or *.mcap) found", a.data.display());
    }
    let report = build_index(&dbs, &filter, spacing);
    let index_secs = t0.elapsed().as_secs_f64();
    std::fs::create_dir_all(a.out.join("maps"))
        .with_context(|| format!("creating {}", a.out.display()))?;
    write_index(&report.rows, &a.out.join("index.arrow"))?;

    // Map packs for every location the index uses.
    let t1 = Instant::now();
    let locations: BTreeSet<String> = report.rows.iter().map(|r| r.location.clone()).collect();
    let packs: Vec<Result<(String, usize)>> = locations
        .par_iter()
        .map(|loc| -> Result<(String, usize)> {
            let src = resolve_map(&a.maps, loc)?;
            let bytes = std::fs::read(&src.gpkg)
                .with_context(|| format!("reading {}", src.gpkg.display()))?;
            let hash = blake3_hex(&bytes);
            drop(bytes);
            let model = read_map(&src.gpkg, &src.location, &src.version)?;
            let pack = MapPack::build(&model, cfg.points_per_element, cfg.raster_cell_m, hash);
            let n = pack.elements.len();
            write_pack(&pack, &a.out.join("maps").join(format!("{loc}.arrow")))?;
            Ok((loc.clone(), n))
        })
        .collect();
    let map_secs = t1.elapsed().as_secs_f64();
    let mut pack_summary = vec![];
    let mut map_errors = vec![];
    for p in packs {
        match p {
            Ok(v) => pack_summary.push(v),
            Err(e) => map_errors.push(format!("{e:#}")),
        }
    }
    let excluded = dbs
        .iter()
        .filter(|p| !filter.accepts_log(&log_name_of(p)))
        .count();
    let logs_ok = dbs.len() - report.skipped.len() - excluded;
    let rows_per_s = report.lidar_pc_rows as f64 / index_secs.max(1e-9);
    if a.json {
        let v = serde_json::json!({
            "logs": dbs.len(), "logs_indexed": logs_ok, "samples": report.rows.len(),
            "lidar_pc_rows": report.lidar_pc_rows, "index_seconds": index_secs,
            "lidar_pc_rows_per_s": rows_per_s, "logs_per_s": logs_ok as f64 / index_secs.max(1e-9),
            "map_packs": pack_summary, "map_seconds": map_secs,
            "skipped": report.skipped.iter().map(|s| serde_json::json!({
                "path": s.path, "reason": s.reason_code, "message": s.message})).collect::<Vec<_>>(),
            "map_errors": map_errors,
            "logs_excluded_by_log_names": excluded,
            "stages": stages_json(&report.counts, spacing),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "ingest: {} samples from {}/{} logs ({} lidar_pc rows, {:.0} rows/s) in {:.2} s",
            report.rows.len(),
            logs_ok,
            dbs.len(),
            report.lidar_pc_rows,
            rows_per_s,
            index_secs
        );
        if excluded > 0 {
            println!(
                "  {excluded} of {} logs not read: not in the filter's log_names",
                dbs.len()
            );
        }
        print_stages(&report.counts, spacing);
        for (loc, n) in &pack_summary {
            println!("  map pack {loc}: {n} elements");
        }
        println!("  index: {}", a.out.join("index.arrow").display());
        if !report.skipped.is_empty() {
            println!("  skipped {} logs:", report.skipped.len());
            for s in &report.skipped {
                println!("    [{}] {}", s.reason_code, s.message);
            }
        }
        for e in &map_errors {
            println!("  map error: {e}");
        }
    }
    if excluded == dbs.len() {
        bail!(
            "none of the {} logs under {} is in the filter's log_names",
            dbs.len(),
            a.data.display()
        );
    }
    if logs_ok == 0 {
        bail!("no log could be indexed");
    }
    if !map_errors.is_empty() {
        bail!("{} map pack(s) failed", map_errors.len());
    }
    if report.skipped.len() > a.allow_failures {
        bail!(
            "{} of {} logs could not be read, {} allowed (--allow-failures N); the index {} holds \
             the other logs' {} samples, the reasons are listed above",
            report.skipped.len(),
            dbs.len(),
            a.allow_failures,
            a.out.join("index.arrow").display(),
            report.rows.len()
        );
    }
    Ok(())
}

/// The per-stage counts as JSON: candidates, spacing, then each filter step.
fn stages_json(c: &StageCounts, spacing: u32) -> serde_json::Value {
    serde_json::json!({
        "candidates": c.candidates,
        "sample_spacing": spacing.max(1),
        "after_spacing": c.after_spacing,
        "window_errors": c.window_errors,
        "steps": c.steps.iter().map(|s| serde_json::json!({"step": s.name, "kept": s.kept}))
            .collect::<Vec<_>>(),
    })
}

/// Prints what each stage kept: devkit candidates, spacing, each filter step.
fn print_stages(c: &StageCounts, spacing: u32) {
    println!(
        "  {} candidates (devkit scenario builder selection)",
        c.candidates
    );
    println!(
        "  {} kept by sample_spacing {} (1 in {} lidar_pcs)",
        c.after_spacing,
        spacing.max(1),
        spacing.max(1)
    );
    if c.window_errors > 0 {
        println!(
            "  {} dropped: scenario window too short for the ego / token-set filters",
            c.window_errors
        );
    }
    for s in &c.steps {
        println!("  {} kept by {}", s.kept, s.name);
    }
}

fn blake3_hex(bytes: &[u8]) -> String {
    blake3::hash(bytes).to_hex().to_string()
}
