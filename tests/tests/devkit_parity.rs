//! Closed-loop parity with the official nuplan-devkit (issue 10), against the fixtures that
//! `scripts/devkit/closed_loop.py` wrote from the devkit itself (see
//! `tests/fixtures/devkit/closed_loop/README.md`; the devkit is not on a registry, so CI
//! cannot run it and these files carry its answers).
//!
//! The scenarios are regenerated here with `carp synth` (byte-identical for the same seed)
//! and looked up by token; then:
//! - carp's scenario window gives the devkit's iterations (same lidar_pc timestamps);
//! - carp's metric code scoring the devkit's own rollouts gives every metric within 1e-3;
//! - carp's metric code scoring carp's rollouts gives what the devkit gives on them.

use carp_ingest::log::LogData;
use carp_ingest::map::{MapModel, read_map, resolve_map};
use carp_sim::MetricScores;
use carp_sim::map_query::MapQuery;
use carp_sim::metrics::{MetricInput, evaluate};
use carp_sim::sim::{expert_state, frame_agents, window_frames};
use carp_sim::{ScenarioSpec, SimConfig, VehicleParams, VehicleState};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The `carp synth` runs the fixtures were made from: (location, seed, logs, minutes).
pub const SYNTH_RUNS: [(&str, u64, usize, f64); 3] = [
    ("us-nv-las-vegas-strip", 11, 2, 2.0),
    ("us-ma-boston", 12, 2, 2.0),
    ("us-pa-pittsburgh-hazelwood", 13, 2, 2.0),
];

/// Metric-value tolerance of the parity checks.
const TOL: f64 = 1e-3;

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/devkit/closed_loop")
}

fn read_json(path: &Path) -> serde_json::Value {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .read_to_end(&mut bytes)
        .unwrap();
    let text = if path.extension().is_some_and(|e| e == "gz") {
        let mut s = String::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_string(&mut s)
            .unwrap();
        s
    } else {
        String::from_utf8(bytes).unwrap()
    };
    serde_json::from_str(&text).unwrap()
}

/// Logs and maps of the regenerated datasets.
struct Data {
    _dir: tempfile::TempDir,
    logs: BTreeMap<String, (LogData, String)>,
    maps: BTreeMap<String, MapModel>,
}

fn data() -> &'static Data {
    static D: OnceLock<Data> = OnceLock::new();
    D.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let mut logs = BTreeMap::new();
        let mut maps = BTreeMap::new();
        for (loc, seed, n, minutes) in SYNTH_RUNS {
            let out = dir.path().join(loc);
            let rep = carp_synth::synth(&carp_synth::SynthOptions {
                out: out.clone(),
                seed,
                logs: n,
                minutes_per_log: minutes,
                location: loc.to_string(),
                agent_density: 1.0,
            })
            .unwrap();
            for db in &rep.db_paths {
                let log = carp_ingest::log::read_any(db).unwrap();
                logs.insert(log.meta.log_name.clone(), (log, loc.to_string()));
            }
            let src = resolve_map(&out.join("maps"), loc).unwrap();
            maps.insert(
                loc.to_string(),
                read_map(&src.gpkg, &src.location, &src.version).unwrap(),
            );
        }
        Data {
            _dir: dir,
            logs,
            maps,
        }
    })
}

/// A devkit ego row `[t_us, x, y, heading, vx, vy, ax, ay, steer, yaw_rate, yaw_accel,
/// steer_rate]` as a carp state at scenario time `(t_us − t0)/1e6`.
fn row_state(r: &serde_json::Value, t0: i64) -> VehicleState {
    let f = |i: usize| r[i].as_f64().unwrap();
    VehicleState {
        t: (r[0].as_i64().unwrap() - t0) as f64 * 1e-6,
        x: f(1),
        y: f(2),
        heading: f(3),
        v: f(4),
        accel: f(6),
        steer: f(8),
        yaw_rate: f(9),
        yaw_accel: f(10),
    }
}

/// One scenario of a fixture, resolved against the regenerated data.
struct Case<'a> {
    log: &'a LogData,
    map: &'a MapModel,
    frames: Vec<usize>,
    t0: i64,
}

fn case<'a>(d: &'a Data, sc: &serde_json::Value) -> Case<'a> {
    let token = sc["token"].as_str().unwrap();
    let (log, loc) = &d.logs[sc["log_name"].as_str().unwrap()];
    let frame = log
        .frames
        .iter()
        .position(|f| f.token.hex() == token)
        .unwrap_or_else(|| panic!("token {token} not in {}", log.meta.log_name));
    let spec = ScenarioSpec::at_frame(log, frame, sc["scenario_type"].as_str().unwrap());
    let frames = window_frames(log, spec.frame, &SimConfig::default()).unwrap();
    let t0 = log.frames[frames[0]].timestamp_us;
    Case {
        log,
        map: &d.maps[loc],
        frames,
        t0,
    }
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

/// Scores the ego rows of a devkit run with carp's metrics against `agents` (default: the log's
/// boxes, non-reactive); returns (metric scores, scenario score).
fn carp_scores(
    c: &Case<'_>,
    rows: &[serde_json::Value],
    agents: Option<Vec<Vec<carp_sim::metrics::AgentBox>>>,
) -> (BTreeMap<&'static str, f64>, f64) {
    // The devkit's history holds N−1 iterations; score as many of the given states.
    let ego: Vec<VehicleState> = rows
        .iter()
        .take(c.frames.len() - 1)
        .map(|r| row_state(r, c.t0))
        .collect();
    let expert: Vec<VehicleState> = c
        .frames
        .iter()
        .map(|&f| {
            expert_state(
                c.log,
                f,
                (c.log.frames[f].timestamp_us - c.t0) as f64 * 1e-6,
            )
        })
        .collect();
    let agents = agents.unwrap_or_else(|| {
        c.frames[..ego.len()]
            .iter()
            .map(|&f| frame_agents(c.log, f))
            .collect()
    });
    let q = MapQuery::new(c.map);
    let rep = evaluate(&MetricInput {
        map: &q,
        params: VehicleParams::PACIFICA,
        ego: &ego,
        expert: &expert,
        agents: &agents[..agents.len().min(ego.len())],
    });
    (metric_map(&rep.scores), rep.scores.cls())
}

/// Compares carp's scoring of every run in `fixture` with the devkit's; returns the mismatch lines.
fn compare_metrics(fixture: &serde_json::Value) -> (usize, Vec<String>) {
    let d = data();
    let mut checked = 0;
    let mut bad = Vec::new();
    for sc in fixture["scenarios"].as_array().unwrap() {
        let c = case(d, sc);
        for (key, run) in sc["runs"].as_object().unwrap() {
            // Runs the devkit itself failed on carry `error` and no metrics.
            if !key.starts_with("nr/") || run.get("metrics").is_none() {
                continue;
            }
            let rows = run["ego"].as_array().unwrap();
            let (mine, score) = carp_scores(&c, rows, None);
            for (name, v) in &mine {
                let dv = run["metrics"][*name].as_f64().unwrap();
                checked += 1;
                if (v - dv).abs() > TOL {
                    bad.push(format!(
                        "{} {} {key} {name}: carp {v:.4} devkit {dv:.4}",
                        sc["scenario_type"].as_str().unwrap(),
                        &sc["token"].as_str().unwrap()[..8],
                    ));
                }
            }
            let ds = run["score"].as_f64().unwrap();
            if (score - ds).abs() > TOL {
                bad.push(format!(
                    "{} {key} score: carp {score:.4} devkit {ds:.4}",
                    &sc["token"].as_str().unwrap()[..8]
                ));
            }
        }
    }
    (checked, bad)
}

#[test]
fn scenario_window_is_the_devkits() {
    let fx = read_json(&fixture_dir().join("devkit_runs.json.gz"));
    let d = data();
    let scenarios = fx["scenarios"].as_array().unwrap();
    // 14 scenarios from 3 locations were generated in the time the devkit had (see README).
    assert!(scenarios.len() >= 12, "{} scenarios", scenarios.len());
    let locations: std::collections::BTreeSet<&str> = scenarios
        .iter()
        .filter_map(|s| s["location"].as_str())
        .collect();
    assert_eq!(locations.len(), 3, "{locations:?}");
    for sc in scenarios {
        let c = case(d, sc);
        let devkit: Vec<i64> = sc["expert"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r[0].as_i64().unwrap())
            .collect();
        let carp: Vec<i64> = c
            .frames
            .iter()
            .map(|&f| c.log.frames[f].timestamp_us)
            .collect();
        assert_eq!(carp, devkit, "{}", sc["token"]);
        // The expert's rear-axle pose at each iteration is the log's.
        for (r, &f) in sc["expert"].as_array().unwrap().iter().zip(&c.frames) {
            let e = c.log.frames[f].ego;
            let dx = (r[1].as_f64().unwrap() - e.x).hypot(r[2].as_f64().unwrap() - e.y);
            assert!(dx < 1e-5, "{}: expert pose off by {dx}", sc["token"]);
        }
    }
}

#[test]
fn carp_metrics_on_devkit_rollouts_match_the_devkit() {
    let fx = read_json(&fixture_dir().join("devkit_runs.json.gz"));
    let (checked, bad) = compare_metrics(&fx);
    assert!(checked >= 8 * 12, "only {checked} metric values checked");
    assert!(
        bad.is_empty(),
        "{} of {checked} metric values differ by more than {TOL}:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn carp_metrics_on_carp_rollouts_match_the_devkit() {
    let fx = read_json(&fixture_dir().join("devkit_scores_carp.json.gz"));
    let (checked, bad) = compare_metrics(&fx);
    assert!(checked >= 8 * 12, "only {checked} metric values checked");
    assert!(
        bad.is_empty(),
        "{} of {checked} metric values differ by more than {TOL}:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

/// A fresh planner for one scenario (the IDM planner keeps its path between iterations).
type Planner = fn() -> Box<dyn FnMut(&carp_sim::PlannerInput<'_>) -> carp_sim::Trajectory>;

const PLANNERS: [(&str, Planner); 3] = [
    ("expert", || Box::new(carp_sim::planners::log_replay)),
    ("idm", || {
        let mut p = carp_sim::planners::IdmPlanner::new(carp_sim::planners::IdmConfig::default());
        Box::new(move |i| p.plan(i))
    }),
    ("cv", || Box::new(carp_sim::planners::constant_velocity)),
];

/// carp's simulation of one fixture scenario with one planner, log-replayed agents.
fn carp_run(c: &Case<'_>, sc: &serde_json::Value, p: Planner) -> carp_sim::ScenarioResult {
    carp_run_with(c, sc, p, &SimConfig::default())
}

/// carp's simulation of one fixture scenario with one planner and `cfg`.
fn carp_run_with(
    c: &Case<'_>,
    sc: &serde_json::Value,
    p: Planner,
    cfg: &SimConfig,
) -> carp_sim::ScenarioResult {
    let token = sc["token"].as_str().unwrap();
    let frame = c
        .log
        .frames
        .iter()
        .position(|f| f.token.hex() == token)
        .unwrap();
    let spec = ScenarioSpec::at_frame(c.log, frame, sc["scenario_type"].as_str().unwrap());
    let q = MapQuery::new(c.map);
    let mut planner = p();
    carp_sim::simulate(c.log, &q, &spec, &mut *planner, cfg).unwrap()
}

/// "<scenario type> <token prefix>" of a fixture scenario.
fn label(sc: &serde_json::Value) -> String {
    format!(
        "{} {}",
        sc["scenario_type"].as_str().unwrap(),
        &sc["token"].as_str().unwrap()[..8]
    )
}

/// Largest rear-axle position gap between a fixture run's ego rows and carp's states.
fn ego_gap(run: &serde_json::Value, ego: &[VehicleState]) -> f64 {
    run["ego"]
        .as_array()
        .unwrap()
        .iter()
        .zip(ego)
        .map(|(row, s)| (row[1].as_f64().unwrap() - s.x).hypot(row[2].as_f64().unwrap() - s.y))
        .fold(0.0, f64::max)
}

/// Writes carp's rollouts of the fixture scenarios in the harness's input format to
/// `$CARP_DEVKIT_EXPORT` (run with `--ignored`; see the fixture README).
#[test]
#[ignore = "generator for tests/fixtures/devkit/closed_loop (needs CARP_DEVKIT_EXPORT)"]
fn export_carp_rollouts() {
    let Ok(out) = std::env::var("CARP_DEVKIT_EXPORT") else {
        panic!("set CARP_DEVKIT_EXPORT to the output JSON path");
    };
    let fx = read_json(&fixture_dir().join("devkit_runs.json.gz"));
    let d = data();
    let mut scenarios = Vec::new();
    for sc in fx["scenarios"].as_array().unwrap() {
        let c = case(d, sc);
        let mut runs = serde_json::Map::new();
        for (name, p) in PLANNERS {
            let r = carp_run(&c, sc, p);
            let rows: Vec<serde_json::Value> = r
                .ego
                .iter()
                .zip(&c.frames)
                .map(|(s, &f)| {
                    serde_json::json!([
                        c.log.frames[f].timestamp_us,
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
                serde_json::json!({ "ego": rows, "carp_score": r.cls }),
            );
        }
        scenarios.push(serde_json::json!({
            "token": sc["token"], "log_name": sc["log_name"],
            "scenario_type": sc["scenario_type"], "runs": runs,
        }));
    }
    let v = serde_json::json!({ "scenarios": scenarios });
    std::fs::write(&out, serde_json::to_string(&v).unwrap()).unwrap();
}

/// Largest rear-axle position gap (m) between carp's and the devkit's simulated ego over the
/// iterations the devkit records, and the two scenario scores.
fn sim_gaps(planner: &str) -> Vec<(String, f64, f64, f64)> {
    let fx = read_json(&fixture_dir().join("devkit_runs.json.gz"));
    let d = data();
    let p = PLANNERS.iter().find(|(n, _)| *n == planner).unwrap().1;
    let mut out = Vec::new();
    for sc in fx["scenarios"].as_array().unwrap() {
        let c = case(d, sc);
        let run = &sc["runs"][format!("nr/{planner}")];
        if run.get("ego").is_none() {
            continue;
        }
        let r = carp_run(&c, sc, p);
        out.push((
            label(sc),
            ego_gap(run, &r.ego),
            run["score"].as_f64().unwrap(),
            r.cls,
        ));
    }
    out
}

fn check_sim(planner: &str) {
    let gaps = sim_gaps(planner);
    for (n, g, ds, cs) in &gaps {
        eprintln!("{planner} {n}: max gap {g:.1e} m, devkit {ds:.4} carp {cs:.4}");
    }
    let bad: Vec<String> = gaps
        .iter()
        .filter(|(_, g, ds, cs)| *g > 0.05 || (ds - cs).abs() > 0.01)
        .map(|(n, g, ds, cs)| format!("{n}: max gap {g:.3} m, devkit {ds:.4} carp {cs:.4}"))
        .collect();
    assert!(
        bad.is_empty(),
        "{planner}: {} of {} scenarios off:\n{}",
        bad.len(),
        gaps.len(),
        bad.join("\n")
    );
}

#[test]
fn simulated_expert_matches_the_devkit() {
    check_sim("expert");
}

#[test]
fn simulated_idm_matches_the_devkit() {
    check_sim("idm");
}

#[test]
fn simulated_constant_velocity_matches_the_devkit() {
    check_sim("cv");
}

// ------------------------------------------------------------------------------ open loop (OLS)

/// The devkit's open-loop runs (`scripts/devkit/open_loop.py`, see the fixture README).
fn ols_fixture() -> serde_json::Value {
    read_json(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/devkit/open_loop/devkit_ols.json.gz"),
    )
}

/// A devkit plan `[[t_us, x, y, heading, vx], ...]` as a carp trajectory on the scenario clock.
fn plan_trajectory(rows: &serde_json::Value, t0: i64) -> carp_sim::Trajectory {
    use carp_sim::{Trajectory, TrajectoryPoint};
    Trajectory::new(
        rows.as_array()
            .unwrap()
            .iter()
            .map(|r| TrajectoryPoint {
                t: (r[0].as_i64().unwrap() - t0) as f64 * 1e-6,
                x: r[1].as_f64().unwrap(),
                y: r[2].as_f64().unwrap(),
                heading: r[3].as_f64().unwrap(),
                v: r[4].as_f64().unwrap(),
            })
            .collect(),
    )
}

/// carp's open-loop metrics scoring the devkit's own plans give the devkit's five metric scores,
/// per-horizon statistics and scenario score (OLS), and carp's expert list (sampled iterations,
/// box centres, timestamps, read from the regenerated log) is the one the devkit compared with.
#[test]
fn carp_open_loop_metrics_on_devkit_plans_match_the_devkit() {
    use carp_sim::metrics::open_loop::{OlsConfig, open_loop_expert, open_loop_scores};
    let fx = ols_fixture();
    let d = data();
    let cfg = OlsConfig::default();
    let p = VehicleParams::PACIFICA;
    let (mut checked, mut runs, mut nonzero) = (0usize, 0usize, 0usize);
    let mut bad = Vec::new();
    let mut planners = std::collections::BTreeSet::new();
    for sc in fx["scenarios"].as_array().unwrap() {
        let c = case(d, sc);
        let n = sc["iterations"].as_u64().unwrap() as usize;
        assert_eq!(c.frames.len(), n, "{}", sc["token"]);
        let (sampled, expert) = open_loop_expert(c.log, &c.frames, n - 1, 0.1, &cfg).unwrap();
        let tok = &sc["token"].as_str().unwrap()[..8];
        for (key, run) in sc["runs"].as_object().unwrap() {
            if run.get("metrics").is_none() {
                continue; // the devkit failed on this run (its IDMPlanner on one-roadblock routes)
            }
            runs += 1;
            planners.insert(key.clone());
            let want: Vec<usize> = run["sampled"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap() as usize)
                .collect();
            assert_eq!(sampled, want, "{tok} {key}: sampled iterations");
            let ec = run["expert_centre"].as_array().unwrap();
            assert_eq!(ec.len(), expert.len(), "{tok} {key}: expert states");
            for (e, r) in expert.iter().zip(ec) {
                let t_us = (e.t * 1e6).round() as i64 + c.t0;
                assert_eq!(t_us, r[0].as_i64().unwrap(), "{tok}: expert timestamp");
                let cx = e.x + p.rear_axle_to_center * e.heading.cos();
                let cy = e.y + p.rear_axle_to_center * e.heading.sin();
                let gap = (cx - r[1].as_f64().unwrap()).hypot(cy - r[2].as_f64().unwrap());
                assert!(gap < 1e-5, "{tok}: expert centre off by {gap} m");
            }
            let plans: Vec<_> = run["plans"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| plan_trajectory(r, c.t0))
                .collect();
            let mine = open_loop_scores(&expert, &plans, &p, &cfg).unwrap();
            let mut cmp = |what: String, v: f64, dv: f64| {
                checked += 1;
                if (v - dv).abs() > TOL {
                    bad.push(format!("{tok} {key} {what}: carp {v:.5} devkit {dv:.5}"));
                }
            };
            for (name, v) in mine.named() {
                cmp(name.to_string(), v, run["metrics"][name].as_f64().unwrap());
            }
            let st = &run["stats"];
            for (k, h) in cfg.horizons_s.iter().enumerate() {
                let s = |m: &str, n: String| st[m][&n].as_f64().unwrap();
                let l2 = "planner_expert_average_l2_error_within_bound";
                cmp(
                    format!("ADE@{h}"),
                    mine.ade[k],
                    s(l2, format!("planner_expert_ADE_horizon_{h}")),
                );
                let f = "planner_expert_final_l2_error_within_bound";
                cmp(
                    format!("FDE@{h}"),
                    mine.fde[k],
                    s(f, format!("planner_expert_FDE_horizon_{h}")),
                );
                let a = "planner_expert_average_heading_error_within_bound";
                cmp(
                    format!("AHE@{h}"),
                    mine.ahe[k],
                    s(a, format!("planner_expert_AHE_horizon_{h}")),
                );
                let fh = "planner_expert_final_heading_error_within_bound";
                cmp(
                    format!("FHE@{h}"),
                    mine.fhe[k],
                    s(fh, format!("planner_expert_FHE_horizon_{h}")),
                );
                let m = "planner_miss_rate_within_bound";
                cmp(
                    format!("miss@{h}"),
                    mine.miss_rate[k],
                    s(m, format!("planner_miss_rate_horizon_{h}")),
                );
            }
            let ds = run["score"].as_f64().unwrap();
            if ds > 0.0 && ds < 1.0 {
                nonzero += 1;
            }
            cmp("score".into(), mine.score, ds);
        }
    }
    // Every planner of the harness contributed, and some scores are strictly between 0 and 1
    // (so the weighted mean, not only the miss-rate multiplier, is compared).
    assert!(runs >= 48, "only {runs} devkit open-loop runs");
    assert!(planners.len() >= 3, "{planners:?}");
    assert!(
        nonzero >= 3,
        "only {nonzero} scores strictly between 0 and 1"
    );
    assert!(
        bad.is_empty(),
        "{} of {checked} open-loop values differ by more than {TOL}:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

/// carp's open-loop simulation (log-replayed ego, planner queried at the sampled iterations)
/// with its constant-velocity, log-future expert and IDM planners gives the devkit's OLS metric
/// scores and scenario score for its constant-velocity planner, `LogFuturePlanner` and
/// `IDMPlanner`, and carp's constant-velocity trajectories are the devkit harness's (same poses
/// at the devkit's sample times).
#[test]
fn carp_open_loop_simulation_matches_the_devkit_for_cv_expert_and_idm() {
    use carp_sim::metrics::open_loop::OlsConfig;
    use carp_sim::open_loop::open_loop;
    let fx = ols_fixture();
    let d = data();
    let cfg = SimConfig::default();
    let ols = OlsConfig::default();
    let (mut checked, mut max_gap) = (0usize, 0.0f64);
    let mut bad = Vec::new();
    for sc in fx["scenarios"].as_array().unwrap() {
        let c = case(d, sc);
        let (log, loc) = &d.logs[sc["log_name"].as_str().unwrap()];
        let q = MapQuery::new(&d.maps[loc]);
        let frame = c
            .log
            .frames
            .iter()
            .position(|f| f.token.hex() == sc["token"].as_str().unwrap())
            .unwrap();
        let spec = ScenarioSpec::at_frame(log, frame, sc["scenario_type"].as_str().unwrap());
        let tok = &sc["token"].as_str().unwrap()[..8];
        for (key, name) in [
            ("ols/cv", "cv"),
            ("ols/expert", "expert"),
            ("ols/idm", "idm"),
        ] {
            let run = &sc["runs"][key];
            if run.get("metrics").is_none() {
                continue; // the devkit's IDMPlanner failed on this scene (one-roadblock route)
            }
            let make = PLANNERS.iter().find(|(n, _)| *n == name).unwrap().1;
            let mut p = make();
            let r = open_loop(log, &q, &spec, &mut *p, &cfg, &ols).unwrap();
            if key == "ols/cv" {
                for (mine, theirs) in r.plans.iter().zip(run["plans"].as_array().unwrap()) {
                    for row in theirs.as_array().unwrap() {
                        let t = (row[0].as_i64().unwrap() - c.t0) as f64 * 1e-6;
                        let s = mine.state_at(t).unwrap();
                        let gap =
                            (s.x - row[1].as_f64().unwrap()).hypot(s.y - row[2].as_f64().unwrap());
                        max_gap = max_gap.max(gap);
                    }
                }
            }
            for (name, v) in r.scores.named() {
                checked += 1;
                let dv = run["metrics"][name].as_f64().unwrap();
                if (v - dv).abs() > TOL {
                    bad.push(format!("{tok} {key} {name}: carp {v:.5} devkit {dv:.5}"));
                }
            }
            let ds = run["score"].as_f64().unwrap();
            if (r.scores.score - ds).abs() > TOL {
                bad.push(format!(
                    "{tok} {key} score: carp {:.5} devkit {ds:.5}",
                    r.scores.score
                ));
            }
        }
    }
    assert!(
        checked >= 5 * 2 * 24 + 5 * 8,
        "only {checked} values checked"
    );
    assert!(
        max_gap < 1e-4,
        "carp's CV trajectory is {max_gap} m from the devkit harness's"
    );
    assert!(
        bad.is_empty(),
        "{} of {checked} open-loop values differ by more than {TOL}:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

// ------------------------------------------------------------------------ reactive agents (CLS-R)

/// Agents of a devkit reactive run's history samples (`agent_rows`: within 60 m of the ego):
/// `[token, type, x, y, heading, length, width, vx, vy]` as carp metric boxes.
fn devkit_agents(c: &Case<'_>, rows: &serde_json::Value) -> Vec<Vec<carp_sim::metrics::AgentBox>> {
    let by_token: BTreeMap<String, u32> = c
        .log
        .tracks
        .iter()
        .enumerate()
        .map(|(i, t)| (t.token.hex(), i as u32))
        .collect();
    rows.as_array()
        .unwrap()
        .iter()
        .map(|it| {
            it.as_array()
                .unwrap()
                .iter()
                .map(|a| {
                    let f = |i: usize| a[i].as_f64().unwrap();
                    let token = a[0].as_str().unwrap();
                    carp_sim::metrics::AgentBox {
                        track: by_token[token],
                        category: carp_ingest::log::Category::from_name(a[1].as_str().unwrap())
                            .unwrap(),
                        bx: carp_sim::geometry::OrientedBox {
                            x: f(2),
                            y: f(3),
                            heading: f(4),
                            length: f(5),
                            width: f(6),
                        },
                        speed: f(7).hypot(f(8)),
                    }
                })
                .collect()
        })
        .collect()
}

/// carp's simulation of one fixture scenario with reactive (IDM) agents.
fn carp_reactive_run(c: &Case<'_>, sc: &serde_json::Value, p: Planner) -> carp_sim::ScenarioResult {
    let cfg = SimConfig {
        reactive: Some(carp_sim::idm_agents::IdmAgentsConfig::default()),
        ..SimConfig::default()
    };
    carp_run_with(c, sc, p, &cfg)
}

/// Reactive runs of the fixture: (case label, planner, run json).
fn reactive_runs(fx: &serde_json::Value) -> Vec<(&serde_json::Value, String, &serde_json::Value)> {
    let mut out = Vec::new();
    for sc in fx["scenarios"].as_array().unwrap() {
        for (key, run) in sc["runs"].as_object().unwrap() {
            if let Some(p) = key.strip_prefix("r/")
                && run.get("agents").is_some()
            {
                out.push((sc, p.to_string(), run));
            }
        }
    }
    out
}

#[test]
fn carp_metrics_on_devkit_reactive_rollouts_match_the_devkit() {
    let fx = read_json(&fixture_dir().join("devkit_runs.json.gz"));
    let d = data();
    let (mut checked, mut bad) = (0, Vec::new());
    for (sc, planner, run) in reactive_runs(&fx) {
        let c = case(d, sc);
        let agents = devkit_agents(&c, &run["agents"]);
        let (mine, score) = carp_scores(&c, run["ego"].as_array().unwrap(), Some(agents));
        let label = format!("{} r/{planner}", &sc["token"].as_str().unwrap()[..8]);
        for (name, v) in mine {
            checked += 1;
            let dv = run["metrics"][name].as_f64().unwrap();
            if (v - dv).abs() > TOL {
                bad.push(format!("{label} {name}: carp {v:.4} devkit {dv:.4}"));
            }
        }
        let (s, ds) = (score, run["score"].as_f64().unwrap());
        if (s - ds).abs() > TOL {
            bad.push(format!("{label} score: carp {s:.4} devkit {ds:.4}"));
        }
    }
    assert!(checked >= 8 * 24, "only {checked} metric values checked");
    assert!(
        bad.is_empty(),
        "{} of {checked} CLS-R metric values differ by more than {TOL}:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

/// carp's reactive simulation against the devkit's: the largest ego gap, the largest gap of
/// an agent the devkit reports (within 60 m of the ego), agents missing on either side, and
/// the two CLS-R scores.
fn reactive_gaps(planner: &str) -> Vec<(String, f64, f64, usize, f64, f64)> {
    let fx = read_json(&fixture_dir().join("devkit_runs.json.gz"));
    let d = data();
    let p = PLANNERS.iter().find(|(n, _)| *n == planner).unwrap().1;
    let mut out = Vec::new();
    for (sc, pl, run) in reactive_runs(&fx) {
        if pl != planner {
            continue;
        }
        let c = case(d, sc);
        let r = carp_reactive_run(&c, sc, p);
        let ego_gap = ego_gap(run, &r.ego);
        let dk = devkit_agents(&c, &run["agents"]);
        let (mut agent_gap, mut missing) = (0.0f64, 0usize);
        for (i, dk_i) in dk.iter().enumerate() {
            for a in dk_i {
                match r.agents[i].iter().find(|b| b.track == a.track) {
                    Some(b) => {
                        let g = (a.bx.x - b.bx.x).hypot(a.bx.y - b.bx.y);
                        if std::env::var_os("CARP_DEBUG_AGENTS").is_some()
                            && g > 0.01
                            && agent_gap <= 0.01
                        {
                            eprintln!(
                                "  first off: it {i} track {} {} devkit ({:.3},{:.3},{:.3}) v {:.3} carp ({:.3},{:.3},{:.3}) v {:.3}",
                                a.track,
                                &c.log.tracks[a.track as usize].token.hex()[..8],
                                a.bx.x,
                                a.bx.y,
                                a.bx.heading,
                                a.speed,
                                b.bx.x,
                                b.bx.y,
                                b.bx.heading,
                                b.speed
                            );
                        }
                        agent_gap = agent_gap.max(g);
                    }
                    None => missing += 1,
                }
            }
        }
        out.push((
            label(sc),
            ego_gap,
            agent_gap,
            missing,
            run["score"].as_f64().unwrap(),
            r.cls,
        ));
    }
    out
}

/// Ego within 5 cm and CLS-R within 0.01 on every run; every agent the devkit reports present
/// in carp, and within 5 cm on all runs but one in 10 (at least one run may be off). The rest
/// are leader ties: when two occupancy entries both touch an agent's footprint (distance 0), the devkit takes whichever
/// its STR tree visits first (shapely: "this order may be nondeterministic"), carp the first
/// inserted; the two then brake for different leaders (seen: the ego vs the car ahead).
fn check_reactive(planner: &str) {
    let gaps = reactive_gaps(planner);
    for (n, g, ag, m, ds, cs) in &gaps {
        eprintln!(
            "r/{planner} {n}: ego gap {g:.1e} m, agent gap {ag:.1e} m, missing {m}, devkit {ds:.4} carp {cs:.4}"
        );
    }
    // The devkit's IDM planner refuses routes of one roadblock (an ego that stays in one
    // roadblock: 15 of the fixture's 24 scenarios), so its runs are the fewest: 9.
    assert!(gaps.len() >= 9, "only {} reactive runs", gaps.len());
    let bad: Vec<String> = gaps
        .iter()
        .filter(|(_, g, _, m, ds, cs)| *g > 0.05 || *m > 0 || (ds - cs).abs() > 0.01)
        .map(|(n, g, ag, m, ds, cs)| {
            format!("{n}: ego {g:.3} m, agents {ag:.3} m, missing {m}, devkit {ds:.4} carp {cs:.4}")
        })
        .collect();
    assert!(
        bad.is_empty(),
        "r/{planner}: {} of {} scenarios off:\n{}",
        bad.len(),
        gaps.len(),
        bad.join("\n")
    );
    let agents_off = gaps.iter().filter(|g| g.2 > 0.05).count();
    assert!(
        agents_off <= (gaps.len() / 10).max(1),
        "r/{planner}: agents more than 5 cm off in {agents_off} of {} runs",
        gaps.len()
    );
}

#[test]
fn reactive_simulation_with_the_expert_matches_the_devkit() {
    check_reactive("expert");
}

#[test]
fn reactive_simulation_with_idm_matches_the_devkit() {
    check_reactive("idm");
}

#[test]
fn reactive_simulation_with_constant_velocity_matches_the_devkit() {
    check_reactive("cv");
}
