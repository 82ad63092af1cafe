//! `carp eval closed-loop` (log-replay simulation, CLS-NR) and `carp eval open-loop`
//! (ADE/FDE, losses, candidate collision/drivable rates, mode consistency of a checkpoint).

use anyhow::{Context, Result, bail};
use carp_ingest::index::{IndexRow, read_index};
use carp_ingest::log::LogData;
use carp_ingest::map::{MapModel, read_map, resolve_map};
use carp_train::eval::map_query::MapQuery;
use carp_train::eval::planners::{IdmConfig, constant_velocity, idm, log_replay};
use carp_train::eval::report::{summary, write_csv};
use carp_train::eval::{
    PlannerRate, ScenarioResult, ScenarioSpec, SimConfig, SimJob, simulate_many,
};
use clap::{Args, Subcommand};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Arguments of `carp eval`.
#[derive(Args)]
pub struct EvalArgs {
    #[command(subcommand)]
    cmd: EvalCmd,
}

#[derive(Subcommand)]
enum EvalCmd {
    /// Non-reactive closed-loop simulation (15 s at 10 Hz, LQR + bicycle) with the CLS-NR metrics.
    ClosedLoop(ClosedLoopArgs),
    /// Open-loop metrics of a trained checkpoint on the validation split of a cache.
    OpenLoop(crate::cmd_eval_open::OpenLoopArgs),
}

/// Arguments of `carp eval closed-loop`.
#[derive(Args)]
pub struct ClosedLoopArgs {
    /// Scenario index (CACHE/index.arrow); its rows name the logs and tagged lidar_pcs.
    #[arg(long)]
    pub index: PathBuf,
    /// Maps root holding `nuplan-maps-v1.0.json` (the simulation needs full map geometry).
    #[arg(long)]
    pub maps: PathBuf,
    /// Planners to run, comma-separated: expert, cv (constant velocity), idm.
    #[arg(long, default_value = "expert,cv,idm")]
    pub planners: String,
    /// Scenarios at most (spread over logs and types, 15 s apart within a log).
    #[arg(long, default_value_t = 24)]
    pub max_scenarios: usize,
    /// Query the planner at 1 Hz instead of 10 Hz.
    #[arg(long)]
    pub one_hz: bool,
    /// Output folder: `<planner>.csv` per scenario and `summary.md`.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `carp eval`.
pub fn run(a: EvalArgs) -> Result<()> {
    match a.cmd {
        EvalCmd::ClosedLoop(c) => closed_loop(c),
        EvalCmd::OpenLoop(o) => crate::cmd_eval_open::run(o),
    }
}

/// Picks scenarios: per log, rows at least 15 s apart, preferring tagged types, round-robin over
/// logs so every log contributes; at most `max`.
pub fn pick_scenarios(rows: &[IndexRow], max: usize) -> Vec<IndexRow> {
    let mut by_log: BTreeMap<&str, Vec<&IndexRow>> = BTreeMap::new();
    for r in rows {
        by_log.entry(&r.log_name).or_default().push(r);
    }
    let mut per_log: Vec<Vec<IndexRow>> = by_log
        .into_values()
        .map(|mut v| {
            v.sort_by_key(|r| (r.scenario_type == "unknown", r.timestamp_us));
            let mut kept: Vec<IndexRow> = vec![];
            for r in v {
                if kept
                    .iter()
                    .all(|k| (k.timestamp_us - r.timestamp_us).abs() >= 15_000_000)
                {
                    kept.push(r.clone());
                }
            }
            kept
        })
        .collect();
    let mut out = vec![];
    let mut k = 0;
    while out.len() < max && per_log.iter().any(|v| k < v.len()) {
        for v in per_log.iter_mut() {
            if k < v.len() && out.len() < max {
                out.push(v[k].clone());
            }
        }
        k += 1;
    }
    out
}

fn closed_loop(a: ClosedLoopArgs) -> Result<()> {
    let rows = read_index(&a.index)?;
    let picked = pick_scenarios(&rows, a.max_scenarios);
    if picked.is_empty() {
        bail!("{}: the index has no scenarios", a.index.display());
    }
    // Logs and maps, each read once.
    let mut logs: BTreeMap<String, LogData> = BTreeMap::new();
    let mut maps: BTreeMap<String, MapModel> = BTreeMap::new();
    for r in &picked {
        if !logs.contains_key(&r.log_name) {
            let log = carp_ingest::log::read_log(Path::new(&r.db_path))?;
            logs.insert(r.log_name.clone(), log);
        }
        if !maps.contains_key(&r.location) {
            let src = resolve_map(&a.maps, &r.location)?;
            maps.insert(
                r.location.clone(),
                read_map(&src.gpkg, &src.location, &src.version)?,
            );
        }
    }
    let queries: BTreeMap<&str, MapQuery> = maps
        .iter()
        .map(|(k, m)| (k.as_str(), MapQuery::new(m)))
        .collect();
    let specs: Vec<(ScenarioSpec, &str, &str)> = picked
        .iter()
        .filter_map(|r| {
            let log = &logs[&r.log_name];
            let frame = log.frames.iter().position(|f| f.token.hex() == r.token)?;
            Some((
                ScenarioSpec {
                    token: r.token.clone(),
                    scenario_type: r.scenario_type.clone(),
                    frame,
                },
                r.log_name.as_str(),
                r.location.as_str(),
            ))
        })
        .collect();
    let jobs: Vec<SimJob> = specs
        .iter()
        .map(|(s, log, loc)| SimJob {
            log: &logs[*log],
            map: &queries[*loc],
            spec: s,
        })
        .collect();
    let cfg = SimConfig {
        rate: if a.one_hz {
            PlannerRate::OneHz
        } else {
            PlannerRate::TenHz
        },
        ..SimConfig::default()
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut table = String::from(
        "| planner | scenarios | CLS-NR | S-CR | S-Area | S-PR | S-Dir | EP | TTC | Speed | S-Comfort |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for name in a
        .planners
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
    {
        let results = match name {
            "expert" => simulate_many(&jobs, &cfg, || log_replay),
            "cv" => simulate_many(&jobs, &cfg, || constant_velocity),
            "idm" => {
                let idm_cfg = IdmConfig::default();
                simulate_many(&jobs, &cfg, move || {
                    let c = idm_cfg;
                    move |i: &carp_train::eval::PlannerInput<'_>| idm(i, &c)
                })
            }
            other => bail!("unknown planner `{other}` (expected expert, cv, idm)"),
        };
        let mut ok: Vec<ScenarioResult> = vec![];
        let mut failed = 0;
        for r in results {
            match r {
                Ok(r) => ok.push(r),
                Err(e) => {
                    failed += 1;
                    eprintln!("  {name}: scenario skipped: {e}");
                }
            }
        }
        let csv = a.out.join(format!("{name}.csv"));
        let f =
            std::fs::File::create(&csv).with_context(|| format!("creating {}", csv.display()))?;
        write_csv(&ok, std::io::BufWriter::new(f))?;
        let s = summary(&ok);
        let mean = |f: &dyn Fn(&ScenarioResult) -> f64| -> f64 {
            ok.iter().map(f).sum::<f64>() / ok.len().max(1) as f64
        };
        table.push_str(&format!(
            "| {name} | {} | {:.4} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
            ok.len(),
            s.final_score,
            mean(&|r| r.report.scores.no_ego_at_fault_collisions),
            mean(&|r| r.report.scores.drivable_area_compliance),
            mean(&|r| r.report.scores.ego_is_making_progress),
            mean(&|r| r.report.scores.driving_direction_compliance),
            mean(&|r| r.report.scores.ego_progress_along_expert_route),
            mean(&|r| r.report.scores.time_to_collision_within_bound),
            mean(&|r| r.report.scores.speed_limit_compliance),
            mean(&|r| r.report.scores.ego_is_comfortable),
        ));
        if failed > 0 {
            eprintln!("  {name}: {failed} scenario(s) skipped");
        }
    }
    std::fs::write(a.out.join("summary.md"), &table)?;
    print!("{table}");
    println!("  per-scenario CSV and summary.md in {}", a.out.display());
    Ok(())
}
