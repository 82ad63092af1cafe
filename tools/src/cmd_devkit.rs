//! `carp eval devkit-parity`: carp's closed-loop metrics on the devkit's own rollouts (the
//! fixtures of `scripts/devkit/closed_loop.py`), per metric against the devkit's values, and
//! carp's rollouts of the same scenarios exported for the harness to score (issue 10).

use anyhow::{Context, Result, bail};
use carp_ingest::log::LogData;
use carp_ingest::map::{MapModel, read_map, resolve_map};
use carp_sim::MetricScores;
use carp_sim::map_query::MapQuery;
use carp_sim::metrics::{MetricInput, evaluate};
use carp_sim::sim::{expert_state, frame_agents, window_frames};
use carp_sim::{ScenarioSpec, SimConfig, VehicleParams, VehicleState, simulate};
use clap::Args;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

/// The agents of a reactive run's history (`closed_loop.py` `agent_rows`: `[track_token, type,
/// x, y, heading, length, width, vx, vy]` per object) as metric boxes; objects whose token
/// is not a track of `log` are an error.
pub fn devkit_agent_rows(
    log: &LogData,
    rows: &serde_json::Value,
) -> Result<Vec<Vec<carp_sim::metrics::AgentBox>>> {
    let by_token: BTreeMap<String, u32> = log
        .tracks
        .iter()
        .enumerate()
        .map(|(i, t)| (t.token.hex(), i as u32))
        .collect();
    let mut out = Vec::new();
    for it in rows.as_array().context("agents: not a list")? {
        let mut v = Vec::new();
        for a in it.as_array().context("agents: iteration not a list")? {
            let f = |i: usize| a[i].as_f64().with_context(|| format!("agent field {i}"));
            let token = a[0].as_str().context("agent token")?;
            let track = *by_token
                .get(token)
                .with_context(|| format!("agent {token} is no track of {}", log.meta.log_name))?;
            let category = carp_ingest::log::Category::from_name(a[1].as_str().unwrap_or(""))
                .with_context(|| format!("agent {token}: unknown type {}", a[1]))?;
            v.push(carp_sim::metrics::AgentBox {
                track,
                category,
                bx: carp_sim::geometry::OrientedBox {
                    x: f(2)?,
                    y: f(3)?,
                    heading: f(4)?,
                    length: f(5)?,
                    width: f(6)?,
                },
                speed: f(7)?.hypot(f(8)?),
            });
        }
        out.push(v);
    }
    Ok(out)
}

/// carp's own simulation of a scenario with a baseline planner (`expert`, `idm`, `cv`).
fn carp_simulate(
    log: &LogData,
    q: &MapQuery<'_>,
    spec: &ScenarioSpec,
    name: &str,
    cfg: &SimConfig,
) -> Result<carp_sim::ScenarioResult> {
    Ok(match name {
        "expert" => simulate(log, q, spec, &mut carp_sim::planners::log_replay, cfg)?,
        "cv" => simulate(
            log,
            q,
            spec,
            &mut carp_sim::planners::constant_velocity,
            cfg,
        )?,
        _ => {
            let mut p =
                carp_sim::planners::IdmPlanner::new(carp_sim::planners::IdmConfig::default());
            simulate(
                log,
                q,
                spec,
                &mut |i: &carp_sim::PlannerInput<'_>| p.plan(i),
                cfg,
            )?
        }
    })
}

/// Arguments of `carp eval devkit-parity`.
#[derive(Args)]
pub struct DevkitParityArgs {
    /// Harness output (`closed_loop.py simulate` or `score`), plain JSON.
    #[arg(long)]
    pub fixture: PathBuf,
    /// `carp synth --out` folders the fixture's scenarios come from (repeat).
    #[arg(long, required = true)]
    pub synth: Vec<PathBuf>,
    /// Metric tolerance.
    #[arg(long, default_value_t = 1e-3)]
    pub tol: f64,
    /// Also write carp's own rollouts (expert, idm, cv) of the fixture's scenarios here, in
    /// the harness's `score --rollouts` format.
    #[arg(long)]
    pub export: Option<PathBuf>,
}

fn metric_map(s: &MetricScores) -> BTreeMap<&'static str, f64> {
    BTreeMap::from([
        ("no_ego_at_fault_collisions", s.no_ego_at_fault_collisions),
        ("drivable_area_compliance", s.drivable_area_compliance),
        ("ego_is_making_progress", s.ego_is_making_progress),
        (
            "driving_direction_compliance",
            s.driving_direction_compliance,
        ),
        (
            "ego_progress_along_expert_route",
            s.ego_progress_along_expert_route,
        ),
        (
            "time_to_collision_within_bound",
            s.time_to_collision_within_bound,
        ),
        ("speed_limit_compliance", s.speed_limit_compliance),
        ("ego_is_comfortable", s.ego_is_comfortable),
    ])
}

/// A devkit ego row `[t_us, x, y, heading, vx, vy, ax, ay, steer, yaw_rate, yaw_accel, steer_rate]`.
fn row_state(r: &serde_json::Value, t0: i64) -> Result<VehicleState> {
    let f = |i: usize| r[i].as_f64().context("ego row: not a number");
    Ok(VehicleState {
        t: (r[0].as_i64().context("ego row time")? - t0) as f64 * 1e-6,
        x: f(1)?,
        y: f(2)?,
        heading: f(3)?,
        v: f(4)?,
        accel: f(6)?,
        steer: f(8)?,
        yaw_rate: f(9)?,
        yaw_accel: f(10)?,
    })
}

/// Logs (by name, with their location) and maps of `carp synth --out` folders.
pub type SynthData = (
    BTreeMap<String, (LogData, String)>,
    BTreeMap<String, MapModel>,
);

/// Reads every log and the map of each `carp synth --out` folder in `dirs`.
pub fn load_synth(dirs: &[PathBuf]) -> Result<SynthData> {
    let mut logs: BTreeMap<String, (LogData, String)> = BTreeMap::new();
    let mut maps: BTreeMap<String, MapModel> = BTreeMap::new();
    for dir in dirs {
        let mut dbs: Vec<PathBuf> = std::fs::read_dir(dir.join("data"))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "db"))
            .collect();
        dbs.sort();
        let mut loc = None;
        for db in dbs {
            let log = carp_ingest::log::read_any(&db)?;
            loc = Some(log.meta.map_name.clone());
            logs.insert(log.meta.log_name.clone(), (log, String::new()));
        }
        let Some(loc) = loc else { continue };
        for (_, v) in logs.iter_mut().filter(|(_, v)| v.1.is_empty()) {
            v.1 = loc.clone();
        }
        let src = resolve_map(&dir.join("maps"), &loc)?;
        maps.insert(
            loc.clone(),
            read_map(&src.gpkg, &src.location, &src.version)?,
        );
    }
    Ok((logs, maps))
}

/// Runs `carp eval devkit-parity`.
pub fn run(a: DevkitParityArgs) -> Result<()> {
    let text =
        std::fs::read_to_string(&a.fixture).with_context(|| format!("{}", a.fixture.display()))?;
    let fx: serde_json::Value = serde_json::from_str(&text)?;
    let (logs, maps) = load_synth(&a.synth)?;
    let cfg = SimConfig::default();
    let (mut checked, mut bad) = (0usize, 0usize);
    let mut per_metric: BTreeMap<String, (usize, f64)> = BTreeMap::new();
    let mut export = Vec::new();
    let mut carp_secs = Vec::new();
    let mut ols_secs = (0.0f64, 0.0f64, 0usize);
    // Per run key: (runs, devkit score sum, carp's own simulation's score sum).
    let mut sims: BTreeMap<String, (usize, f64, f64)> = BTreeMap::new();
    println!(
        "scenario | run | devkit score | carp metrics on the devkit's rollout | carp's own simulation"
    );
    for sc in fx["scenarios"]
        .as_array()
        .context("fixture: no scenarios")?
    {
        let token = sc["token"].as_str().context("token")?;
        let name = sc["log_name"].as_str().context("log_name")?;
        let Some((log, loc)) = logs.get(name) else {
            bail!("log {name} is not in the --synth folders");
        };
        let frame = log
            .frames
            .iter()
            .position(|f| f.token.hex() == token)
            .with_context(|| format!("token {token} not in {name}"))?;
        let spec = ScenarioSpec::at_frame(log, frame, sc["scenario_type"].as_str().unwrap_or(""));
        let frames = window_frames(log, frame, &cfg)?;
        let t0 = log.frames[frames[0]].timestamp_us;
        let q = MapQuery::new(&maps[loc]);
        let expert: Vec<VehicleState> = frames
            .iter()
            .map(|&f| expert_state(log, f, (log.frames[f].timestamp_us - t0) as f64 * 1e-6))
            .collect();
        for (key, run) in sc["runs"].as_object().context("runs")? {
            if let Some(planner) = key.strip_prefix("ols/") {
                ols_row(log, &q, &spec, &cfg, sc, key, planner, run, &mut ols_secs)?;
                continue;
            }
            let Some(rows) = run["ego"].as_array() else {
                continue;
            };
            if run.get("metrics").is_none() {
                continue;
            }
            let ego: Vec<VehicleState> = rows
                .iter()
                .map(|r| row_state(r, t0))
                .collect::<Result<_>>()?;
            // The devkit's history holds N−1 iterations; score as many of the given states.
            let ego = &ego[..ego.len().min(frames.len() - 1)];
            // Reactive runs: the devkit's IDM agents as its history holds them.
            let reactive = key.strip_prefix("r/");
            let agents: Vec<_> = match reactive {
                Some(_) => devkit_agent_rows(log, &run["agents"])?,
                None => frames[..ego.len()]
                    .iter()
                    .map(|&f| frame_agents(log, f))
                    .collect(),
            };
            let agents = &agents[..agents.len().min(ego.len())];
            let rep = evaluate(&MetricInput {
                map: &q,
                params: VehicleParams::PACIFICA,
                ego,
                expert: &expert,
                agents,
            });
            // carp's own simulation of the same run (mode and planner).
            let own = match reactive.or(key.strip_prefix("nr/")) {
                Some(p) => {
                    let c = SimConfig {
                        reactive: reactive
                            .map(|_| carp_sim::idm_agents::IdmAgentsConfig::default()),
                        ..cfg
                    };
                    let r = carp_simulate(log, &q, &spec, p, &c)?;
                    let e = sims.entry(key.clone()).or_default();
                    e.0 += 1;
                    e.1 += run["score"].as_f64().unwrap_or(f64::NAN);
                    e.2 += r.cls;
                    r.cls
                }
                None => f64::NAN,
            };
            let mut diffs = Vec::new();
            for (m, v) in metric_map(&rep.scores) {
                let dv = run["metrics"][m].as_f64().unwrap_or(f64::NAN);
                checked += 1;
                let e = per_metric.entry(m.to_string()).or_default();
                if (v - dv).abs() > a.tol || dv.is_nan() {
                    bad += 1;
                    e.0 += 1;
                    e.1 = e.1.max((v - dv).abs());
                    diffs.push(format!("{m} carp {v:.3} devkit {dv:.3}"));
                }
            }
            println!(
                "{} {} | {key} | {:.4} | carp {:.4} | carp sim {own:.4} | {}",
                sc["scenario_type"].as_str().unwrap_or(""),
                &token[..8],
                run["score"].as_f64().unwrap_or(f64::NAN),
                rep.scores.cls(),
                if diffs.is_empty() {
                    "all 8 metrics match".to_string()
                } else {
                    diffs.join("; ")
                }
            );
        }
        if a.export.is_some() {
            let mut runs = serde_json::Map::new();
            for name in ["expert", "idm", "cv"] {
                let t = Instant::now();
                let r = carp_simulate(log, &q, &spec, name, &cfg)?;
                carp_secs.push(t.elapsed().as_secs_f64());
                let rows: Vec<serde_json::Value> = r
                    .ego
                    .iter()
                    .zip(&frames)
                    .map(|(s, &f)| {
                        serde_json::json!([
                            log.frames[f].timestamp_us,
                            s.x,
                            s.y,
                            s.heading,
                            s.v,
                            0.0,
                            s.accel,
                            0.0,
                            s.steer,
                            s.yaw_rate,
                            s.yaw_accel,
                            0.0
                        ])
                    })
                    .collect();
                runs.insert(
                    format!("nr/{name}"),
                    serde_json::json!({"ego": rows, "carp_score": r.cls}),
                );
            }
            export.push(serde_json::json!({
                "token": token, "log_name": name, "scenario_type": sc["scenario_type"], "runs": runs
            }));
        }
    }
    println!(
        "{bad} of {checked} metric values differ by more than {}",
        a.tol
    );
    for (m, (n, d)) in &per_metric {
        println!("  {m}: {n} differ (max |diff| {d:.4})");
    }
    println!(
        "| run | scenarios | devkit mean score | carp simulation mean score |\n|---|---|---|---|"
    );
    for (k, (n, dk, cs)) in &sims {
        println!(
            "| {k} | {n} | {:.4} | {:.4} |",
            dk / *n as f64,
            cs / *n as f64
        );
    }
    if ols_secs.2 > 0 {
        println!(
            "open loop: {} runs; devkit {:.3} s, carp {:.4} s per run (sim + metrics): {:.0}x",
            ols_secs.2,
            ols_secs.0 / ols_secs.2 as f64,
            ols_secs.1 / ols_secs.2 as f64,
            ols_secs.0 / ols_secs.1.max(1e-9)
        );
    }
    if let Some(p) = a.export {
        let tmp = p.with_extension("tmp");
        std::fs::write(
            &tmp,
            serde_json::to_string(&serde_json::json!({"scenarios": export}))?,
        )?;
        std::fs::rename(&tmp, &p)?;
        let mean = carp_secs.iter().sum::<f64>() / carp_secs.len().max(1) as f64;
        println!(
            "carp: {} runs, {mean:.3} s per scenario run (sim + metrics)",
            carp_secs.len()
        );
    }
    Ok(())
}

/// One open-loop (`ols/<planner>`) run of an `open_loop.py` fixture: the devkit's OLS, carp's OLS
/// of the devkit's own plans, and carp's OLS of its own planner of the same name; adds the
/// devkit's and carp's seconds to `secs` (devkit, carp, runs).
#[allow(clippy::too_many_arguments)]
fn ols_row(
    log: &LogData,
    q: &MapQuery<'_>,
    spec: &ScenarioSpec,
    cfg: &SimConfig,
    sc: &serde_json::Value,
    key: &str,
    planner: &str,
    run: &serde_json::Value,
    secs: &mut (f64, f64, usize),
) -> Result<()> {
    use carp_sim::metrics::open_loop::{OlsConfig, open_loop_expert, open_loop_scores};
    use carp_sim::{Trajectory, TrajectoryPoint};
    let token = &sc["token"].as_str().unwrap_or("")[..8];
    let label = format!("{} {token}", sc["scenario_type"].as_str().unwrap_or(""));
    let Some(dk) = run["score"].as_f64() else {
        println!("{label} | {key} | devkit failed | |");
        return Ok(());
    };
    let ols = OlsConfig::default();
    let frames = window_frames(log, spec.frame, cfg)?;
    let t0 = log.frames[frames[0]].timestamp_us;
    let (_, expert) = open_loop_expert(log, &frames, frames.len() - 1, cfg.dt, &ols)?;
    let plans: Vec<Trajectory> = run["plans"]
        .as_array()
        .context("ols run: plans")?
        .iter()
        .map(|p| {
            Trajectory::new(
                p.as_array()
                    .map(|rows| {
                        rows.iter()
                            .map(|r| TrajectoryPoint {
                                t: (r[0].as_i64().unwrap_or(0) - t0) as f64 * 1e-6,
                                x: r[1].as_f64().unwrap_or(f64::NAN),
                                y: r[2].as_f64().unwrap_or(f64::NAN),
                                heading: r[3].as_f64().unwrap_or(f64::NAN),
                                v: r[4].as_f64().unwrap_or(f64::NAN),
                            })
                            .collect()
                    })
                    .unwrap_or_default(),
            )
        })
        .collect();
    let on_devkit_plans = open_loop_scores(&expert, &plans, &cfg.params, &ols)?;
    let t = Instant::now();
    let mut idm = carp_sim::planners::IdmPlanner::new(carp_sim::planners::IdmConfig::default());
    let mut p = |i: &carp_sim::PlannerInput<'_>| match planner {
        "expert" => carp_sim::planners::log_replay(i),
        "idm" => idm.plan(i),
        _ => carp_sim::planners::constant_velocity(i),
    };
    let own = carp_sim::open_loop::open_loop(log, q, spec, &mut p, cfg, &ols)?;
    secs.1 += t.elapsed().as_secs_f64();
    secs.0 +=
        run["sim_seconds"].as_f64().unwrap_or(0.0) + run["metric_seconds"].as_f64().unwrap_or(0.0);
    secs.2 += 1;
    println!(
        "{label} | {key} | OLS devkit {dk:.4} | carp on the devkit's plans {:.4} | carp's own {planner} {:.4}",
        on_devkit_plans.score, own.scores.score
    );
    Ok(())
}
