//! `carp`: nuPlan logs → feature shards → trained CarPlanner planners, one subcommand per stage.

mod bench;
mod cmd_cache;
mod cmd_devkit;
mod cmd_eval;
mod cmd_eval_open;
mod cmd_export;
mod cmd_ingest;
mod cmd_synth;
mod cmd_train;
mod device_check;
mod malloc_tune;
mod model_planner;
mod progress;
mod render;
mod sweep;

use anyhow::Result;
use clap::{Parser, Subcommand};

/// carp: build training caches from nuPlan logs and train CarPlanner-style planners on them.
#[derive(Parser)]
#[command(name = "carp", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate nuPlan-format logs (SQLite) and maps (GeoPackage) procedurally.
    Synth(cmd_synth::SynthArgs),
    /// Index scenarios of nuPlan logs and compile the map packs of their locations.
    Ingest(cmd_ingest::IngestArgs),
    /// Build, merge or partition feature caches.
    Cache(cmd_cache::CacheArgs),
    /// Check a cache's integrity; non-zero exit on any damage.
    Verify(cmd_cache::VerifyArgs),
    /// Summarise a cache: counts by type and location, bytes per sample, failures.
    Inspect(cmd_cache::InspectArgs),
    /// Draw one sample of a cache as a PNG picture.
    Render(cmd_cache::RenderArgs),
    /// Train a CarPlanner model (transition model, then IL or RL) from a cache.
    Train(cmd_train::TrainArgs),
    /// Evaluate planners open-loop on a cache or closed-loop on logs.
    Eval(cmd_eval::EvalArgs),
    /// Export a log scenario or a cache sample as MCAP for Foxglove.
    Export(cmd_export::ExportArgs),
    /// Measure throughput and memory of the stages against their SPEC targets.
    Bench(cmd_cache::BenchArgs),
    /// Train and evaluate every variant of a sweep file; write results.md/.csv/.png.
    Sweep(sweep::SweepArgs),
}

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    malloc_tune::tune();
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Synth(a) => cmd_synth::run(a),
        Command::Ingest(a) => cmd_ingest::run(a),
        Command::Cache(a) => cmd_cache::run(a),
        Command::Verify(a) => cmd_cache::verify(a),
        Command::Inspect(a) => cmd_cache::inspect(a),
        Command::Render(a) => cmd_cache::render(a),
        Command::Train(a) => cmd_train::run(a),
        Command::Eval(a) => cmd_eval::run(a),
        Command::Export(a) => cmd_export::run(a),
        Command::Bench(a) => cmd_cache::bench(a),
        Command::Sweep(a) => sweep::run(a),
    }
}
