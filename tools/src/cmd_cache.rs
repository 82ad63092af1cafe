//! `carp cache build|merge`, `carp verify`, `carp inspect`, `carp render`, `carp bench`.

use anyhow::{Context, Result, bail};
use carp_cache::manifest::{FailureGroup, failures_by_reason};
use carp_cache::{
    BuildOptions, Dims, Loader, LoaderOptions, Manifest, Partition, VerifyOptions, build_cache,
    inspect as inspect_cache, merge_caches, verify as verify_cache,
};
use clap::{Args, Subcommand};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use crate::cmd_ingest::load_feature_config;

/// Arguments of `carp cache`.
#[derive(Args)]
pub struct CacheArgs {
    #[command(subcommand)]
    cmd: CacheCmd,
}

#[derive(Subcommand)]
enum CacheCmd {
    /// Compute features for every indexed sample and write shards + manifest (resumable).
    Build(BuildArgs),
    /// Join partition caches into one, byte-identical to a single-machine build.
    Merge(MergeArgs),
}

/// Arguments of `carp cache build`.
#[derive(Args)]
pub struct BuildArgs {
    /// Scenario index written by `carp ingest` (CACHE/index.arrow).
    #[arg(long)]
    pub index: PathBuf,
    /// Folder of map packs; default: `maps/` beside the index.
    #[arg(long)]
    pub maps: Option<PathBuf>,
    /// Feature config YAML (SPEC §4 keys; defaults when omitted).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Cache folder (manifest.json, shards/, maps/).
    #[arg(long)]
    pub out: PathBuf,
    /// Build one part `i/N` of the logs (for Slurm arrays / Kubernetes Indexed Jobs).
    #[arg(long, value_parser = parse_partition)]
    pub partition: Option<Partition>,
    /// Worker threads (0 = all cores); the bytes written do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Samples per shard file.
    #[arg(long, default_value_t = carp_cache::build::DEFAULT_SHARD_SIZE)]
    pub shard_size: usize,
    /// Replace an existing cache built with another config or code version.
    #[arg(long)]
    pub rebuild: bool,
    /// Failed samples or logs accepted before the build exits non-zero (default 0: any
    /// failure, or an empty cache, fails the command after everything good was written).
    #[arg(long, default_value_t = 0)]
    pub allow_failures: u64,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `carp cache merge`.
#[derive(Args)]
pub struct MergeArgs {
    /// Output cache folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Partition caches, in any order.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
}

fn parse_partition(s: &str) -> std::result::Result<Partition, String> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| format!("partition `{s}`: expected i/N, e.g. 0/4"))?;
    let index: usize = i
        .trim()
        .parse()
        .map_err(|_| format!("partition `{s}`: bad index"))?;
    let count: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("partition `{s}`: bad count"))?;
    if count == 0 || index >= count {
        return Err(format!("partition `{s}`: need 0 <= i < N"));
    }
    Ok(Partition { index, count })
}

/// Runs `carp cache ...`.
pub fn run(a: CacheArgs) -> Result<()> {
    match a.cmd {
        CacheCmd::Build(b) => build(b),
        CacheCmd::Merge(m) => {
            let r = merge_caches(&m.parts, &m.out)?;
            println!(
                "merge: {} parts, {} samples, {} shards -> {}",
                r.parts,
                r.samples,
                r.shards,
                m.out.display()
            );
            Ok(())
        }
    }
}

fn build(b: BuildArgs) -> Result<()> {
    let cfg = load_feature_config(b.config.as_deref())?;
    let mut opts = BuildOptions::new(&b.index, &b.out, cfg);
    opts.maps_dir = Some(b.maps.clone().unwrap_or_else(|| {
        b.index
            .parent()
            .map(|p| p.join("maps"))
            .unwrap_or_else(|| PathBuf::from("maps"))
    }));
    opts.threads = b.threads;
    opts.shard_size = b.shard_size;
    opts.rebuild = b.rebuild;
    if let Some(p) = b.partition {
        opts.partition = p;
    }
    let pb = crate::progress::bar(0, "cache build");
    let pb2 = pb.clone();
    opts.progress = Some(Arc::new(move |p: carp_cache::Progress| {
        pb2.set_length(p.logs_total as u64);
        pb2.set_position(p.logs_done as u64);
        pb2.set_message(format!("{} samples", p.samples));
    }));
    let t0 = Instant::now();
    let r = build_cache(&opts).with_context(|| {
        format!(
            "building cache {} from index {}",
            b.out.display(),
            b.index.display()
        )
    })?;
    pb.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    let manifest = Manifest::read(&b.out)?;
    let by_reason = failures_by_reason(&manifest.failures);
    if b.json {
        let v = serde_json::json!({
            "logs": r.logs, "logs_built": r.logs_built, "logs_resumed": r.logs_resumed,
            "samples": r.samples, "failures": r.failures, "shards": r.shards,
            "shard_bytes": r.shard_bytes, "seconds": secs, "failures_by_reason": by_reason,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "cache build: {} samples in {} shards ({:.1} KB/sample) from {} logs ({} built, {} resumed), {} failures, {:.1} s",
            r.samples,
            r.shards,
            r.shard_bytes as f64 / r.samples.max(1) as f64 / 1000.0,
            r.logs,
            r.logs_built,
            r.logs_resumed,
            r.failures,
            secs
        );
        println!("  cache: {}", b.out.display());
        print_failures(&by_reason);
    }
    if r.logs == 0 && opts.partition.count > 1 {
        // A job array may have more parts than logs: an empty part is not an error.
        println!(
            "  partition {}/{} owns no logs",
            opts.partition.index, opts.partition.count
        );
        return Ok(());
    }
    check_failures(r.samples, r.failures, b.allow_failures, &b.out)
}

/// One line per failure reason code: count, whole logs, and the first message.
fn print_failures(by_reason: &BTreeMap<String, FailureGroup>) {
    if by_reason.is_empty() {
        return;
    }
    println!("  failures by reason:");
    for (code, g) in by_reason {
        println!(
            "    {code}: {} ({} whole logs), e.g. {}",
            g.count, g.logs, g.example
        );
    }
}

/// The exit status of a build or verify: an error when the cache is empty or holds more
/// failures than allowed (what was written stays written).
fn check_failures(samples: u64, failures: u64, allowed: u64, cache: &Path) -> Result<()> {
    if samples == 0 {
        bail!(
            "{}: the cache holds 0 samples ({failures} failures; reasons above, all in {}/manifest.json)",
            cache.display(),
            cache.display()
        );
    }
    if failures > allowed {
        bail!(
            "{}: {failures} sample(s)/log(s) failed, {allowed} allowed (--allow-failures N); \
             the {samples} good samples are cached, reasons above and in {}/manifest.json",
            cache.display(),
            cache.display()
        );
    }
    Ok(())
}

/// Arguments of `carp verify`.
#[derive(Args)]
pub struct VerifyArgs {
    /// Cache folder.
    pub cache: PathBuf,
    /// Also recompute N random samples from the source logs and compare bit for bit.
    #[arg(long)]
    pub deep: Option<usize>,
    /// Seed choosing the deep samples.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Failures recorded in the manifest that are accepted (default 0: a cache with any
    /// failure, or with no samples, does not verify).
    #[arg(long, default_value_t = 0)]
    pub allow_failures: u64,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `carp verify`: exit code 1 and one line per problem on any damage.
pub fn verify(a: VerifyArgs) -> Result<()> {
    let r = verify_cache(
        &a.cache,
        VerifyOptions {
            deep: a.deep,
            seed: a.seed,
            allow_failures: a.allow_failures,
        },
    );
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        println!(
            "verify {}: {} shards, {} rows, {} deep-checked: {}",
            a.cache.display(),
            r.shards_checked,
            r.rows_checked,
            r.deep_checked,
            if r.ok() { "OK" } else { "DAMAGED" }
        );
        for p in &r.problems {
            println!("  {p}");
        }
    }
    if !r.ok() {
        bail!(
            "{} problem(s) found in {}",
            r.problems.len(),
            a.cache.display()
        );
    }
    Ok(())
}

/// Arguments of `carp inspect`.
#[derive(Args)]
pub struct InspectArgs {
    /// Cache folder.
    pub cache: PathBuf,
    /// Print as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `carp inspect`.
pub fn inspect(a: InspectArgs) -> Result<()> {
    let r = inspect_cache(&a.cache)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!(
        "cache {}: {} samples, {} shards, {} logs, {:.0} bytes/sample, config {}",
        a.cache.display(),
        r.samples,
        r.shards,
        r.logs,
        r.bytes_per_sample,
        &r.feature_config_hash[..r.feature_config_hash.len().min(12)]
    );
    println!("  by location:");
    for (k, v) in &r.by_location {
        println!("    {k:<40} {v}");
    }
    println!("  by scenario type:");
    for (k, v) in &r.by_scenario_type {
        println!("    {k:<40} {v}");
    }
    if !r.failures_by_reason.is_empty() {
        println!("  failures by reason:");
        for (k, v) in &r.failures_by_reason {
            println!("    {k:<40} {v}");
        }
    }
    Ok(())
}

/// Arguments of `carp render`.
#[derive(Args)]
pub struct RenderArgs {
    /// Cache folder.
    pub cache: PathBuf,
    /// Scenario token (hex) of the sample; default: the first sample of the cache.
    #[arg(long)]
    pub sample: Option<String>,
    /// Output PNG.
    #[arg(short = 'o', long, default_value = "sample.png")]
    pub out: PathBuf,
    /// Half-width of the picture in metres.
    #[arg(long, default_value_t = 60.0)]
    pub extent: f32,
}

/// Runs `carp render`.
pub fn render(a: RenderArgs) -> Result<()> {
    let loader = Loader::open(
        &a.cache,
        LoaderOptions {
            batch_size: 256,
            shuffle: false,
            ..LoaderOptions::default()
        },
    )?;
    let dims: Dims = loader.dims();
    for batch in loader.iter() {
        let batch = batch?;
        let hit = match &a.sample {
            None => Some(0),
            Some(t) => batch.tokens.iter().position(|x| x == t),
        };
        if let Some(i) = hit {
            crate::render::render_sample(
                &batch,
                i,
                &dims,
                &crate::render::RenderOptions {
                    half_extent_m: a.extent,
                    ..Default::default()
                },
                &a.out,
            )?;
            println!(
                "render: sample {} ({}, mode lat {} lon {}) -> {}",
                batch.tokens[i],
                batch.locations[i],
                batch.mode_lat[i],
                batch.mode_lon[i],
                a.out.display()
            );
            return Ok(());
        }
    }
    bail!(
        "{}: no sample with token {}",
        a.cache.display(),
        a.sample.as_deref().unwrap_or("?")
    )
}

/// Arguments of `carp bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// Work folder for generated data and caches.
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
    /// Logs to generate.
    #[arg(long, default_value_t = 4)]
    pub logs: usize,
    /// Minutes per log.
    #[arg(long, default_value_t = 2.0)]
    pub minutes: f64,
    /// Which benchmark: ingest, cache, loader, train, all, device (the GPU check's
    /// backend probe: needs --cache; not part of all) or closed-loop (carp's per-scenario
    /// simulation time on the devkit fixture's scenarios against the devkit's; not part of all).
    #[arg(long, default_value = "all")]
    pub what: String,
    /// `--what closed-loop`: the devkit fixture (JSON, optionally gzipped) naming the
    /// scenarios and holding the devkit's per-scenario times.
    #[arg(
        long,
        default_value = "tests/fixtures/devkit/closed_loop/devkit_runs.json.gz"
    )]
    pub fixture: PathBuf,
    /// Print results as JSON lines.
    #[arg(long)]
    pub json: bool,
    /// `--what device`: backend to check (cpu or wgpu).
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// `--what device`: training config (model size; the features come from the cache).
    #[arg(long, default_value = "configs/train/default.yaml")]
    pub config: PathBuf,
    /// `--what device`: cache to take the batches from.
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// `--what device`: comma-separated batch sizes to time IL and RL at.
    #[arg(long, default_value = "64")]
    pub batches: String,
    /// `--what device`: timed steps per stage and batch size (after one warm-up).
    #[arg(long, default_value_t = 3)]
    pub steps: usize,
    /// `--what device`: steps of the loss comparison against flex (0 = skip it).
    #[arg(long, default_value_t = 3)]
    pub loss_steps: usize,
    /// `--what device`: batch size of the loss comparison (default: the first of --batches).
    #[arg(long)]
    pub loss_batch: Option<usize>,
}

/// Runs `carp bench`.
pub fn bench(a: BenchArgs) -> Result<()> {
    crate::bench::run(a).context("carp bench")
}
