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
    if what == "closed-loop" {
        return bench_closed_loop(&a);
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

/// The `carp synth` runs the closed-loop devkit fixture was made from: (location, seed, logs,
/// minutes); see `tests/fixtures/devkit/closed_loop/README.md`.
const DEVKIT_FIXTURE_SYNTH: [(&str, u64, usize, f64); 3] = [
    ("us-nv-las-vegas-strip", 11, 2, 2.0),
    ("us-ma-boston", 12, 2, 2.0),
    ("us-pa-pittsburgh-hazelwood", 13, 2, 2.0),
];

/// Reads a JSON file, gunzipping it when it ends in `.gz`.
fn read_json_maybe_gz(path: &Path) -> Result<serde_json::Value> {
    use std::io::Read;
    let bytes = std::fs::read(path).with_context(|| format!("{}", path.display()))?;
    let text = if path.extension().is_some_and(|e| e == "gz") {
        let mut s = String::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_string(&mut s)
            .with_context(|| format!("{}: gunzip", path.display()))?;
        s
    } else {
        String::from_utf8(bytes).with_context(|| format!("{}: not UTF-8", path.display()))?
    };
    serde_json::from_str(&text).with_context(|| format!("{}: JSON", path.display()))
}

/// Closed loop: carp's wall time per scenario (simulation + CLS metrics, one thread) for
/// the expert, IDM and constant-velocity planners, with log-replayed (CLS-NR) and IDM (CLS-R)
/// agents, on the devkit fixture's scenarios, beside the
/// devkit's own per-scenario times recorded in the fixture (`sim_seconds + metric_seconds` of
/// `scripts/devkit/closed_loop.py simulate`) for the runs the devkit completed.
fn bench_closed_loop(a: &BenchArgs) -> Result<()> {
    use carp_sim::planners::{IdmConfig, IdmPlanner, constant_velocity, log_replay};
    use carp_sim::{ScenarioSpec, SimConfig, simulate};
    let fx = read_json_maybe_gz(&a.fixture)?;
    let root = a.out.join("closed-loop");
    let mut dirs = Vec::new();
    for (loc, seed, logs, minutes) in DEVKIT_FIXTURE_SYNTH {
        let out = root.join(loc);
        let stamp = out.join(".bench-params");
        let params = format!("{seed} {logs} {minutes}");
        if std::fs::read_to_string(&stamp).ok().as_deref() != Some(params.as_str()) {
            carp_synth::synth(&carp_synth::SynthOptions {
                out: out.clone(),
                seed,
                logs,
                minutes_per_log: minutes,
                location: loc.into(),
                agent_density: 1.0,
            })?;
            std::fs::write(&stamp, &params)?;
        }
        dirs.push(out);
    }
    let (logs, maps) = crate::cmd_devkit::load_synth(&dirs)?;
    let queries: std::collections::BTreeMap<&str, carp_sim::map_query::MapQuery<'_>> = maps
        .iter()
        .map(|(k, m)| (k.as_str(), carp_sim::map_query::MapQuery::new(m)))
        .collect();
    let scenarios = fx["scenarios"]
        .as_array()
        .context("fixture: no scenarios")?;
    let runs: [(&str, &str, &'static str); 6] = [
        ("nr", "expert", "closed loop per scenario (expert)"),
        ("nr", "idm", "closed loop per scenario (idm)"),
        ("nr", "cv", "closed loop per scenario (cv)"),
        (
            "r",
            "expert",
            "closed loop per scenario (expert, IDM agents)",
        ),
        ("r", "idm", "closed loop per scenario (idm, IDM agents)"),
        ("r", "cv", "closed loop per scenario (cv, IDM agents)"),
    ];
    for (mode, planner, name) in runs {
        let cfg = SimConfig {
            reactive: (mode == "r").then(carp_sim::idm_agents::IdmAgentsConfig::default),
            ..SimConfig::default()
        };
        let (mut carp, mut devkit, mut n) = (0.0, 0.0, 0usize);
        for sc in scenarios {
            let run = &sc["runs"][format!("{mode}/{planner}")];
            let (Some(ds), Some(dm)) =
                (run["sim_seconds"].as_f64(), run["metric_seconds"].as_f64())
            else {
                continue; // the devkit failed this run
            };
            let name = sc["log_name"].as_str().context("log_name")?;
            let token = sc["token"].as_str().context("token")?;
            let (log, loc) = logs
                .get(name)
                .with_context(|| format!("fixture log {name} not in the generated data"))?;
            let frame = log
                .frames
                .iter()
                .position(|f| f.token.hex() == token)
                .with_context(|| format!("token {token} not in {name}"))?;
            let spec =
                ScenarioSpec::at_frame(log, frame, sc["scenario_type"].as_str().unwrap_or(""));
            let q = &queries[loc.as_str()];
            let t = Instant::now();
            match planner {
                "expert" => simulate(log, q, &spec, &mut log_replay, &cfg)?,
                "cv" => simulate(log, q, &spec, &mut constant_velocity, &cfg)?,
                _ => {
                    let mut p = IdmPlanner::new(IdmConfig::default());
                    simulate(log, q, &spec, &mut |i| p.plan(i), &cfg)?
                }
            };
            carp += t.elapsed().as_secs_f64();
            devkit += ds + dm;
            n += 1;
        }
        if n == 0 {
            continue;
        }
        let (c, d) = (carp / n as f64, devkit / n as f64);
        print_line(
            &Line {
                name,
                value: c,
                unit: "s",
                target: "devkit / 20".into(),
                baseline: Some((d, "devkit (fixture)")),
            },
            a.json,
        );
        if !a.json {
            println!(
                "  {n} scenarios: devkit {d:.1} s, carp {c:.3} s, devkit/carp {:.0}x",
                d / c
            );
        }
    }
    Ok(())
}
