//! `carp bench`: throughput and memory of each stage on generated data at nuPlan density, each
//! printed beside its SPEC §8 target and as a ratio to a baseline measured in the same run
//! (the raw I/O floor of the same work: plain SQLite row scans, plain shard reads).

use anyhow::{Context, Result};
use carp_cache::{BuildOptions, Loader, LoaderOptions, build_cache};
use carp_features::FeatureConfig;
use carp_ingest::index::{ScenarioFilter, build_index, find_log_dbs, write_index};
use carp_ingest::map::{read_map, resolve_map};
use carp_ingest::mappack::{MapPack, write_pack};
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::cmd_cache::BenchArgs;

/// Peak resident memory of this process (VmHWM), bytes.
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map(|kb| kb * 1024)
        .unwrap_or(0)
}

/// Resets the peak-RSS counter so the next stage is measured on its own (Linux `clear_refs` 5).
pub fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

struct Line {
    name: &'static str,
    value: f64,
    unit: &'static str,
    target: String,
    baseline: Option<(f64, &'static str)>,
}

fn print_line(l: &Line, json: bool) {
    if json {
        println!(
            "{}",
            serde_json::json!({"metric": l.name, "value": l.value, "unit": l.unit, "target": l.target,
                "baseline": l.baseline.map(|b| b.0), "baseline_what": l.baseline.map(|b| b.1),
                "ratio_to_baseline": l.baseline.map(|b| l.value / b.0)})
        );
    } else {
        let base = l
            .baseline
            .map(|(b, what)| format!("  ratio {:.2} vs {what} ({b:.1})", l.value / b))
            .unwrap_or_default();
        let prec = if l.unit == "s" { 3 } else { 1 };
        println!(
            "{:<38} {:>12.prec$} {:<12} target {:<16}{base}",
            l.name, l.value, l.unit, l.target
        );
    }
}

/// Runs the benchmarks.
pub fn run(a: BenchArgs) -> Result<()> {
    let what = a.what.as_str();
    if what == "device" {
        return crate::device_check::run(&a);
    }
    let all = what == "all";
    let data = a.out.join("synth");
    let cache = a.out.join("cache");
    if all || matches!(what, "ingest" | "cache" | "loader") {
        prepare_data(&a, &data)?;
    }
    let cfg = FeatureConfig::default();
    if all || what == "ingest" {
        bench_ingest(&data, &cache, &cfg, a.json)?;
    }
    if all || what == "cache" {
        if !cache.join("index.arrow").exists() {
            bench_ingest(&data, &cache, &cfg, true)?;
        }
        bench_cache(&cache, &cfg, a.json)?;
    }
    if all || what == "loader" {
        if !cache.join("manifest.json").exists() {
            bench_cache(&cache, &cfg, true)?;
        }
        bench_loader(&cache, a.json)?;
    }
    if all || what == "train" {
        let have = cache.join("manifest.json").exists();
        crate::cmd_train::bench_train(a.json, have.then_some(cache.as_path()))?;
    }
    Ok(())
}

fn prepare_data(a: &BenchArgs, data: &Path) -> Result<()> {
    let stamp = data.join(".bench-params");
    let params = format!("{} {} 1.0 7", a.logs, a.minutes);
    if std::fs::read_to_string(&stamp).ok().as_deref() == Some(params.as_str()) {
        return Ok(());
    }
    let t0 = Instant::now();
    carp_synth::synth(&carp_synth::SynthOptions {
        out: data.to_path_buf(),
        seed: 7,
        logs: a.logs,
        minutes_per_log: a.minutes,
        location: "us-nv-las-vegas-strip".into(),
        agent_density: 1.0,
    })?;
    std::fs::write(&stamp, params)?;
    eprintln!(
        "bench: generated {} logs x {} min in {:.1} s",
        a.logs,
        a.minutes,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Baseline: a plain rusqlite scan touching every lidar_pc and lidar_box row.
fn raw_scan(dbs: &[PathBuf]) -> Result<(u64, u64)> {
    let mut lidar = 0u64;
    let mut boxes = 0u64;
    for db in dbs {
        let conn = carp_ingest::log::open_log_db(db)?;
        let mut st =
            conn.prepare("SELECT token, timestamp, ego_pose_token, scene_token FROM lidar_pc")?;
        let mut rows = st.query([])?;
        while let Some(r) = rows.next()? {
            let _: i64 = r.get(1)?;
            lidar += 1;
        }
        let mut st = conn.prepare(
            "SELECT lidar_pc_token, track_token, x, y, yaw, vx, vy, width, length, height FROM lidar_box",
        )?;
        let mut rows = st.query([])?;
        while let Some(r) = rows.next()? {
            let _: f64 = r.get(2)?;
            boxes += 1;
        }
    }
    Ok((lidar, boxes))
}

fn bench_ingest(data: &Path, cache: &Path, cfg: &FeatureConfig, json: bool) -> Result<()> {
    let dbs = find_log_dbs(&data.join("data"))?;
    reset_peak_rss();
    let t0 = Instant::now();
    let (lidar_rows, _) = raw_scan(&dbs)?;
    let raw_s = t0.elapsed().as_secs_f64();

    // Index (summary reads) + full log reads (what the cache build does per log).
    reset_peak_rss();
    let t1 = Instant::now();
    let report = build_index(&dbs, &ScenarioFilter::default(), cfg.sample_spacing);
    let index_s = t1.elapsed().as_secs_f64();
    std::fs::create_dir_all(cache.join("maps"))?;
    write_index(&report.rows, &cache.join("index.arrow"))?;
    let t2 = Instant::now();
    for db in &dbs {
        carp_ingest::log::read_log(db)?;
    }
    let full_s = t2.elapsed().as_secs_f64();
    let t3 = Instant::now();
    let src = resolve_map(&data.join("maps"), "us-nv-las-vegas-strip")?;
    let model = read_map(&src.gpkg, &src.location, &src.version)?;
    let bytes = std::fs::read(&src.gpkg)?;
    let pack = MapPack::build(
        &model,
        cfg.points_per_element,
        cfg.raster_cell_m,
        blake3::hash(&bytes).to_hex().to_string(),
    );
    write_pack(
        &pack,
        &cache.join("maps").join(format!("{}.arrow", src.location)),
    )?;
    let map_s = t3.elapsed().as_secs_f64();
    let peak = peak_rss_bytes();

    let n = lidar_rows as f64;
    for l in [
        Line {
            name: "ingest index (lidar_pc rows/s)",
            value: n / index_s,
            unit: "rows/s",
            target: "-".into(),
            baseline: Some((n / raw_s, "raw SQL scan of lidar_pc+lidar_box")),
        },
        Line {
            name: "ingest index (logs/s)",
            value: dbs.len() as f64 / index_s,
            unit: "logs/s",
            target: "-".into(),
            baseline: None,
        },
        Line {
            name: "full log read incl. boxes (rows/s)",
            value: n / full_s,
            unit: "rows/s",
            target: "-".into(),
            baseline: Some((n / raw_s, "raw SQL scan of lidar_pc+lidar_box")),
        },
        Line {
            name: "map gpkg -> map pack (s)",
            value: map_s,
            unit: "s",
            target: "-".into(),
            baseline: None,
        },
        Line {
            name: "ingest peak memory",
            value: peak as f64 / 1e6,
            unit: "MB",
            target: "bounded".into(),
            baseline: None,
        },
    ] {
        print_line(&l, json);
    }
    Ok(())
}

fn bench_cache(cache: &Path, cfg: &FeatureConfig, json: bool) -> Result<()> {
    // Baseline: reading the logs alone (the I/O part of the build).
    let rows = carp_ingest::index::read_index(&cache.join("index.arrow"))?;
    let mut dbs: Vec<PathBuf> = rows.iter().map(|r| PathBuf::from(&r.db_path)).collect();
    dbs.sort();
    dbs.dedup();
    let t0 = Instant::now();
    for db in &dbs {
        carp_ingest::log::read_log(db)?;
    }
    let read_s = t0.elapsed().as_secs_f64();

    let out = cache.to_path_buf();
    let _ = std::fs::remove_file(out.join("manifest.json"));
    let _ = std::fs::remove_dir_all(out.join("shards"));
    let _ = std::fs::remove_dir_all(out.join(".progress"));
    let mut opts = BuildOptions::new(cache.join("index.arrow"), &out, cfg.clone());
    opts.threads = 1;
    opts.rebuild = true;
    reset_peak_rss();
    let t1 = Instant::now();
    let r = build_cache(&opts).context("cache build")?;
    let build_s = t1.elapsed().as_secs_f64();
    let peak = peak_rss_bytes();
    let samples = r.samples as f64;
    for l in [
        Line {
            name: "cache build, 1 thread (samples/s/core)",
            value: samples / build_s,
            unit: "samples/s",
            target: ">= 100".into(),
            baseline: Some((samples / read_s, "log reads alone")),
        },
        Line {
            name: "bytes per sample on disk",
            value: r.shard_bytes as f64 / samples.max(1.0),
            unit: "bytes",
            target: "<= 20000".into(),
            baseline: None,
        },
        Line {
            name: "caching worker peak memory",
            value: peak as f64 / 1e6,
            unit: "MB",
            target: "< 2000".into(),
            baseline: None,
        },
    ] {
        print_line(&l, json);
    }
    Ok(())
}

fn bench_loader(cache: &Path, json: bool) -> Result<()> {
    let t0 = Instant::now();
    let loader = Loader::open(cache, LoaderOptions::default())?;
    let open_s = t0.elapsed().as_secs_f64();
    // Baseline: reading every shard's bytes and hashing them (the I/O floor).
    let t1 = Instant::now();
    let mut total = 0u64;
    for s in &loader.manifest().shards {
        let b = std::fs::read(cache.join(&s.file))?;
        total += b.len() as u64;
        std::hint::black_box(blake3::hash(&b));
    }
    let raw_s = t1.elapsed().as_secs_f64();
    let n = loader.len() as f64;
    // Two epochs: the first warms the page cache.
    let mut seen = 0u64;
    for b in loader.iter_epoch(0) {
        seen += b?.size as u64;
    }
    let t2 = Instant::now();
    let mut seen2 = 0u64;
    for b in loader.iter_epoch(1) {
        seen2 += b?.size as u64;
    }
    let load_s = t2.elapsed().as_secs_f64();
    anyhow::ensure!(
        seen == loader.len() && seen2 == loader.len(),
        "loader delivered {seen}/{seen2} of {} samples",
        loader.len()
    );
    for l in [
        Line {
            name: "loader (samples/s, batch 64, shuffled)",
            value: n / load_s,
            unit: "samples/s",
            target: ">= 20000".into(),
            baseline: Some((n / raw_s, "read+hash shard bytes")),
        },
        Line {
            name: "open cache (manifest + map packs)",
            value: open_s,
            unit: "s",
            target: "< 5 (1M samples)".into(),
            baseline: None,
        },
        Line {
            name: "shard bytes read",
            value: total as f64 / 1e6,
            unit: "MB",
            target: "-".into(),
            baseline: None,
        },
    ] {
        print_line(&l, json);
    }
    Ok(())
}
