//! `carp synth`: generate nuPlan-format logs and maps.

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `carp synth`.
#[derive(Args)]
pub struct SynthArgs {
    /// Output folder; gets `data/<log>.db` and `maps/nuplan-maps-v1.0.json` + `maps/<location>/<version>/map.gpkg`.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed; the same seed gives byte-identical files.
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
    /// Number of logs.
    #[arg(long, default_value_t = 4)]
    pub logs: usize,
    /// Minutes per log.
    #[arg(long, default_value_t = 2.0)]
    pub minutes: f64,
    /// Map location: us-nv-las-vegas-strip, us-ma-boston, us-pa-pittsburgh-hazelwood or sg-one-north.
    #[arg(long, default_value = "us-nv-las-vegas-strip")]
    pub location: String,
    /// Agent density multiplier (1.0 = nuPlan-like: ≥ 50 agents around the ego at the intersection).
    #[arg(long, default_value_t = 1.0)]
    pub density: f64,
    /// Worker threads (0 = all cores); output does not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `carp synth`.
pub fn run(a: SynthArgs) -> Result<()> {
    crate::cmd_ingest::set_threads(a.threads)?;
    let t0 = Instant::now();
    let opts = carp_synth::SynthOptions {
        out: a.out.clone(),
        seed: a.seed,
        logs: a.logs,
        minutes_per_log: a.minutes,
        location: a.location.clone(),
        agent_density: a.density,
    };
    let report = carp_synth::synth(&opts).context("carp synth")?;
    let frames: usize = report.truth.iter().map(|t| t.lidar_timestamps.len()).sum();
    let secs = t0.elapsed().as_secs_f64();
    if a.json {
        let v = serde_json::json!({
            "out": a.out, "logs": report.db_paths, "map": report.gpkg_path,
            "lidar_pc_rows": frames, "seconds": secs,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "synth: {} logs ({} lidar_pc rows) and map {} in {:.1} s",
            report.db_paths.len(),
            frames,
            report.gpkg_path.display(),
            secs
        );
        println!("  data: {}", a.out.join("data").display());
        println!("  maps: {}", a.out.join("maps").display());
    }
    Ok(())
}
