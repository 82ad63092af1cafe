//! `carp export mcap`: a log scenario or a cache sample as an MCAP file for Foxglove (Foxglove
//! JSON schemas; topics /map, /tf, /ego/pose, /agents, /objects, /traffic_lights, plus /routes and
//! /ground_truth for cache samples). Closed-loop rollouts are exported by
//! `carp eval closed-loop --mcap-dir DIR` through [`write_rollout`].

use anyhow::{Context, Result, bail};
use carp_cache::{Loader, LoaderOptions};
use carp_ingest::log::{LogData, Pose2, read_any};
use carp_ingest::map::{MapModel, read_map, resolve_map};
use carp_ingest::mcap::McapLogWriter;
use carp_sim::ScenarioResult;
use clap::{Args, Subcommand};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Arguments of `carp export`.
#[derive(Args)]
pub struct ExportArgs {
    #[command(subcommand)]
    cmd: ExportCmd,
}

#[derive(Subcommand)]
enum ExportCmd {
    /// Write an MCAP file (zstd chunks, index, summary) viewable in Foxglove.
    Mcap(McapArgs),
}

/// Arguments of `carp export mcap`.
#[derive(Args)]
pub struct McapArgs {
    /// A log (`.db` or `.mcap`) to export (whole, or around `--token`).
    #[arg(long, conflicts_with = "cache")]
    pub log: Option<PathBuf>,
    /// A cache: export the sample `--token` with its routes and ground truth.
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// lidar_pc token (hex) of the scenario / sample; default: the whole log.
    #[arg(long)]
    pub token: Option<String>,
    /// Seconds before the token.
    #[arg(long, default_value_t = 3.0)]
    pub before: f64,
    /// Seconds after the token.
    #[arg(long, default_value_t = 12.0)]
    pub after: f64,
    /// Maps root (GeoPackages) for the /map topic; omitted = no map.
    #[arg(long)]
    pub maps: Option<PathBuf>,
    /// Output file.
    #[arg(short = 'o', long)]
    pub out: PathBuf,
}

/// Runs `carp export ...`.
pub fn run(a: ExportArgs) -> Result<()> {
    match a.cmd {
        ExportCmd::Mcap(m) => export_mcap(m),
    }
}

fn load_map(maps: Option<&Path>, location: &str) -> Result<Option<MapModel>> {
    match maps {
        None => Ok(None),
        Some(root) => {
            let src = resolve_map(root, location)?;
            Ok(Some(read_map(&src.gpkg, &src.location, &src.version)?))
        }
    }
}

/// Frame range `[token − before, token + after]`, or the whole log.
fn frame_range(
    log: &LogData,
    token: Option<&str>,
    before: f64,
    after: f64,
) -> Result<std::ops::Range<usize>> {
    let Some(t) = token else {
        return Ok(0..log.frames.len());
    };
    let i = log
        .frames
        .iter()
        .position(|f| f.token.hex() == t)
        .with_context(|| format!("log {}: no lidar_pc with token {t}", log.meta.log_name))?;
    let t0 = log.frames[i].timestamp_us - (before * 1e6) as i64;
    let t1 = log.frames[i].timestamp_us + (after * 1e6) as i64;
    let lo = log.frames.partition_point(|f| f.timestamp_us < t0);
    let hi = log.frames.partition_point(|f| f.timestamp_us <= t1);
    Ok(lo..hi)
}

fn export_mcap(a: McapArgs) -> Result<()> {
    if let Some(path) = &a.log {
        let log = read_any(path)?;
        let range = frame_range(&log, a.token.as_deref(), a.before, a.after)?;
        let map = load_map(a.maps.as_deref(), &log.meta.map_name)?;
        let mut w = McapLogWriter::create(&a.out)?;
        w.write_log(&log, map.as_ref(), range)?;
        let s = w.finish()?;
        println!(
            "export: {} messages, {} bytes -> {}",
            s.messages,
            s.bytes,
            a.out.display()
        );
        return Ok(());
    }
    let Some(cache) = &a.cache else {
        bail!("give --log or --cache");
    };
    let token = a.token.as_deref().context("--cache needs --token")?;
    let loader = Loader::open(
        cache,
        LoaderOptions {
            batch_size: 256,
            shuffle: false,
            ..LoaderOptions::default()
        },
    )?;
    let index_path = Path::new(&loader.manifest().identity.index.path);
    let index = carp_ingest::index::read_index(index_path).with_context(|| {
        format!(
            "reading the scenario index {} named by {}/manifest.json (identity.index.path)",
            index_path.display(),
            cache.display()
        )
    })?;
    let row = index.iter().find(|r| r.token == token).with_context(|| {
        format!(
            "{}: no sample {token} in the cache's index",
            cache.display()
        )
    })?;
    let mut found = None;
    for b in loader.iter() {
        let b = b?;
        if let Some(i) = b.tokens.iter().position(|t| t == token) {
            found = Some((b, i));
            break;
        }
    }
    let (batch, i) = found.with_context(|| format!("{}: no sample {token}", cache.display()))?;
    let log = read_any(Path::new(&row.db_path)).with_context(|| {
        format!(
            "reading log {} (db_path of sample {token} in the index {})",
            row.db_path,
            index_path.display()
        )
    })?;
    let range = frame_range(&log, Some(token), a.before, a.after)?;
    let map = load_map(a.maps.as_deref(), &log.meta.map_name)?;
    let anchor = log
        .frames
        .iter()
        .find(|f| f.token.hex() == token)
        .map(|f| f.ego)
        .context("anchor frame")?;
    let (c, s) = (anchor.heading.cos(), anchor.heading.sin());
    let to_world = |x: f32, y: f32, h: f32| Pose2 {
        x: anchor.x + c * x as f64 - s * y as f64,
        y: anchor.y + s * x as f64 + c * y as f64,
        heading: anchor.heading + h as f64,
    };
    let d = loader.dims();
    let stamp = row.timestamp_us;
    let mut routes = vec![];
    for l in 0..d.l {
        if !batch.routes_mask[i * d.l + l] {
            continue;
        }
        for k in 0..d.r {
            if batch.routes_point_mask[(i * d.l + l) * d.r + k] {
                let o = ((i * d.l + l) * d.r + k) * carp_cache::batch::D_M;
                let h = batch.routes[o + 3].atan2(batch.routes[o + 2]);
                routes.push(to_world(batch.routes[o], batch.routes[o + 1], h));
            }
        }
    }
    let gt: Vec<Pose2> = (0..d.t10)
        .filter(|&k| batch.ego_future_eval_mask[i * d.t10 + k])
        .map(|k| {
            let o = (i * d.t10 + k) * 3;
            to_world(
                batch.ego_future_eval[o],
                batch.ego_future_eval[o + 1],
                batch.ego_future_eval[o + 2],
            )
        })
        .collect();
    let mut w = McapLogWriter::create(&a.out)?;
    w.write_log(&log, map.as_ref(), range)?;
    w.write_trajectory_topic("/routes", &[stamp], &[routes])?;
    w.write_trajectory_topic("/ground_truth", &[stamp], &[gt])?;
    let mut m = BTreeMap::new();
    m.insert("mode_lat".to_string(), batch.mode_lat[i] as f64);
    m.insert("mode_lon".to_string(), batch.mode_lon[i] as f64);
    w.write_metrics(stamp, token, &m)?;
    let s = w.finish()?;
    println!(
        "export: sample {token}: {} messages, {} bytes -> {}",
        s.messages,
        s.bytes,
        a.out.display()
    );
    Ok(())
}

/// Writes one closed-loop rollout: the log window, the simulated ego path as `/plan` (the path
/// driven so far at every iteration), the expert as `/ground_truth`, and the metric scores.
pub fn write_rollout(
    dir: &Path,
    planner: &str,
    r: &ScenarioResult,
    log: &LogData,
    map: Option<&MapModel>,
    frames: &[usize],
) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let out = dir.join(format!("{planner}-{}.mcap", r.token));
    let (Some(&first), Some(&last)) = (frames.first(), frames.last()) else {
        bail!("rollout {} has no frames", r.token);
    };
    let mut w = McapLogWriter::create(&out)?;
    w.write_log(log, map, first..last + 1)?;
    let n = r.ego.len().min(frames.len());
    let stamps: Vec<i64> = frames[..n]
        .iter()
        .map(|&f| log.frames[f].timestamp_us)
        .collect();
    let pose = |s: &carp_sim::VehicleState| Pose2 {
        x: s.x,
        y: s.y,
        heading: s.heading,
    };
    let driven: Vec<Vec<Pose2>> = (0..n)
        .map(|k| r.ego[..=k].iter().map(pose).collect())
        .collect();
    let expert: Vec<Vec<Pose2>> = (0..n)
        .map(|k| {
            r.expert[..=k.min(r.expert.len() - 1)]
                .iter()
                .map(pose)
                .collect()
        })
        .collect();
    w.write_trajectory_topic("/plan", &stamps, &driven)?;
    w.write_trajectory_topic("/ground_truth", &stamps, &expert)?;
    let sc = &r.report.scores;
    let m: BTreeMap<String, f64> = [
        ("cls_nr", r.cls),
        ("no_ego_at_fault_collisions", sc.no_ego_at_fault_collisions),
        ("drivable_area_compliance", sc.drivable_area_compliance),
        ("ego_is_making_progress", sc.ego_is_making_progress),
        (
            "driving_direction_compliance",
            sc.driving_direction_compliance,
        ),
        (
            "ego_progress_along_expert_route",
            sc.ego_progress_along_expert_route,
        ),
        (
            "time_to_collision_within_bound",
            sc.time_to_collision_within_bound,
        ),
        ("speed_limit_compliance", sc.speed_limit_compliance),
        ("ego_is_comfortable", sc.ego_is_comfortable),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    w.write_metrics(*stamps.last().unwrap_or(&0), &r.token, &m)?;
    w.finish()?;
    Ok(())
}
