//! `carp eval closed-loop` (log-replay simulation, CLS-NR) and `carp eval open-loop`
//! (ADE/FDE, losses, candidate collision/drivable rates, mode consistency of a checkpoint).

use anyhow::{Context, Result, bail};
use carp_ingest::index::{IndexRow, read_index};
use carp_ingest::log::LogData;
use carp_ingest::map::{MapModel, read_map, resolve_map};
use carp_sim::map_query::MapQuery;
use carp_sim::metrics::open_loop::OlsConfig;
use carp_sim::open_loop::{OpenLoopResult, open_loop};
use carp_sim::planners::{IdmConfig, IdmPlanner, constant_velocity, log_replay};
use carp_sim::report::{summary, write_csv, write_ols_csv};
use carp_sim::{PlannerRate, ScenarioResult, ScenarioSpec, SimConfig, SimJob, simulate_many};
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
    /// carp's metrics on the devkit harness's rollouts, per metric, and carp's rollouts exported.
    DevkitParity(crate::cmd_devkit::DevkitParityArgs),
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
    /// Scenarios at most (spread over logs and types, 15 s apart within a log; with
    /// `--filter`, the first ones of the filter's list in (log, time) order).
    #[arg(long, default_value_t = 24)]
    pub max_scenarios: usize,
    /// Devkit-format scenario filter: the scenarios are those the devkit's scenario builder
    /// selects with it from every lidar_pc of the index's logs (not the index's own rows).
    #[arg(long)]
    pub filter: Option<PathBuf>,
    /// Devkit splitter YAML resolving the filter's `${splitter.log_splits.<split>}`.
    #[arg(long)]
    pub splitter: Option<PathBuf>,
    /// Devkit scenario-mapping YAML for the filter's window-based steps.
    #[arg(long)]
    pub scenario_mapping: Option<PathBuf>,
    /// Query the planner at 1 Hz instead of 10 Hz.
    #[arg(long)]
    pub one_hz: bool,
    /// Output folder: `<planner>.csv` and `<planner>.arrow` (one row per scenario) and `summary.md`.
    #[arg(long)]
    pub out: PathBuf,
    /// Write every rollout as an MCAP file (`<planner>-<token>.mcap`) into this folder.
    #[arg(long)]
    pub mcap_dir: Option<PathBuf>,
    /// Also run a trained planner (`model`) from this `carp train` run folder.
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Cache the run was trained on (its map packs feed the online features); default: the
    /// folder of `--index`.
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Also score every planner open loop on the same scenarios with the devkit's OLS metric
    /// set (ego replays the log; ADE / FDE / AHE / FHE / miss rate at 3, 5, 8 s): `ols.md` and
    /// one `ols-<planner>.csv` per planner (per-scenario scores).
    #[arg(long)]
    pub ols: bool,
    /// Only the open-loop score (`--ols` without the closed-loop simulation): `ols.md` and its CSVs,
    /// for learned planners whose closed loop was already run (it costs as much again).
    #[arg(long, conflicts_with = "reactive")]
    pub ols_only: bool,
    /// Override the run's `ablation.plan_max_accel` (m/s²; 0: the model's plan as it is): the
    /// learned planner's plan re-timed so its speed rises at most this fast.
    #[arg(long)]
    pub plan_max_accel: Option<f64>,
    /// Also run every planner with reactive agents, the devkit's IDM agents (CLS-R, same
    /// metrics and weights): `summary_reactive.md` and `<planner>-reactive.csv/.arrow`.
    #[arg(long)]
    pub reactive: bool,
}

impl ClosedLoopArgs {
    fn cache_for(&self, _run: &Path) -> PathBuf {
        self.cache.clone().unwrap_or_else(|| {
            self.index
                .parent()
                .map(Path::to_path_buf)
                .unwrap_or_else(|| PathBuf::from("."))
        })
    }
}

/// Runs `carp eval`.
pub fn run(a: EvalArgs) -> Result<()> {
    match a.cmd {
        EvalCmd::ClosedLoop(c) => closed_loop(c),
        EvalCmd::DevkitParity(d) => crate::cmd_devkit::run(d),
        EvalCmd::OpenLoop(o) => crate::cmd_eval_open::run(o),
    }
}

/// Picks scenarios: per log, rows at least 15 s apart, preferring tagged types, round-robin over
/// logs so every log contributes; at most `max`. Each log's rows are taken in a spread order
/// (its first, middle, quarters, ...), so a small `max` samples whole logs, not their first
/// minute.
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
            let tagged = kept.iter().filter(|r| r.scenario_type != "unknown").count();
            let untagged = kept.len() - tagged;
            spread_order(tagged)
                .into_iter()
                .chain(spread_order(untagged).into_iter().map(|i| tagged + i))
                .map(|i| kept[i].clone())
                .collect::<Vec<_>>()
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

/// `0..n` in bit-reversed order (0, n/2, n/4, 3n/4, ...): every prefix spreads over the range.
fn spread_order(n: usize) -> Vec<usize> {
    if n <= 1 {
        return (0..n).collect();
    }
    let bits = n.next_power_of_two().trailing_zeros();
    (0..n.next_power_of_two())
        .map(|i| i.reverse_bits() >> (usize::BITS - bits))
        .filter(|&j| j < n)
        .collect()
}

/// Logs, maps and scenario specs of a closed-loop evaluation, each log and map read once.
pub struct Scenarios {
    logs: BTreeMap<String, LogData>,
    maps: BTreeMap<String, MapModel>,
    specs: Vec<(ScenarioSpec, String, String)>,
}

impl Scenarios {
    /// Picks up to `max` scenarios from the index and reads their logs and maps.
    pub fn load(index: &Path, maps_root: &Path, max: usize) -> Result<Self> {
        let rows = read_index(index)?;
        let picked = pick_scenarios(&rows, max);
        if picked.is_empty() {
            bail!("{}: the index has no scenarios", index.display());
        }
        Self::from_rows(&picked, maps_root)
    }

    /// Reads the logs and maps of these scenario rows (each once).
    pub fn from_rows(picked: &[IndexRow], maps_root: &Path) -> Result<Self> {
        if picked.is_empty() {
            bail!("no scenarios to simulate");
        }
        let mut logs: BTreeMap<String, LogData> = BTreeMap::new();
        let mut maps: BTreeMap<String, MapModel> = BTreeMap::new();
        for r in picked {
            if !logs.contains_key(&r.log_name) {
                let log = carp_ingest::log::read_any(Path::new(&r.db_path))
                    .with_context(|| format!("reading log {} (db_path in the index)", r.db_path))?;
                logs.insert(r.log_name.clone(), log);
            }
            if !maps.contains_key(&r.location) {
                let src = resolve_map(maps_root, &r.location)?;
                maps.insert(
                    r.location.clone(),
                    read_map(&src.gpkg, &src.location, &src.version)?,
                );
            }
        }
        let specs = picked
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
                    r.log_name.clone(),
                    r.location.clone(),
                ))
            })
            .collect();
        Ok(Self { logs, maps, specs })
    }

    /// Runs every scenario open loop with planner `name` (as [`Scenarios::simulate`]) and scores
    /// it with the devkit's OLS metrics. Returns the results and the number that failed.
    pub fn open_loop(
        &self,
        name: &str,
        cfg: &SimConfig,
        model: Option<&crate::model_planner::ModelContext>,
    ) -> Result<(Vec<OpenLoopResult>, usize)> {
        let ols = OlsConfig::default();
        let idm_cfg = IdmConfig::default();
        let ctx = match name {
            "model" => Some(model.context("planner `model` needs a trained run (--run)")?),
            "expert" | "cv" | "idm" => None,
            other => bail!("unknown planner `{other}` (expected expert, cv, idm, model)"),
        };
        let mut ok = vec![];
        let mut failed = 0;
        for (spec, log, loc) in &self.specs {
            let q = MapQuery::new(&self.maps[loc]);
            // A fresh IDM per scenario: it plans its lane path once, at its first call.
            let mut idm = IdmPlanner::new(idm_cfg);
            let mut p = |i: &carp_sim::PlannerInput<'_>| match (name, ctx) {
                ("expert", _) => log_replay(i),
                ("cv", _) => constant_velocity(i),
                ("idm", _) => idm.plan(i),
                (_, Some(c)) => crate::model_planner::plan_query(c, i),
                _ => constant_velocity(i),
            };
            match open_loop(&self.logs[log], &q, spec, &mut p, cfg, &ols) {
                Ok(r) => ok.push(r),
                Err(e) => {
                    failed += 1;
                    eprintln!("  {name} (open loop): scenario skipped: {e}");
                }
            }
        }
        Ok((ok, failed))
    }

    /// Simulates every scenario with planner `name` (expert, cv, idm, or model with `model`).
    /// Returns the results in scenario order and the number of scenarios that failed.
    pub fn simulate(
        &self,
        name: &str,
        cfg: &SimConfig,
        model: Option<&crate::model_planner::ModelContext>,
    ) -> Result<(Vec<ScenarioResult>, usize)> {
        let queries: BTreeMap<&str, MapQuery> = self
            .maps
            .iter()
            .map(|(k, m)| (k.as_str(), MapQuery::new(m)))
            .collect();
        let jobs: Vec<SimJob> = self
            .specs
            .iter()
            .map(|(s, log, loc)| SimJob {
                log: &self.logs[log],
                map: &queries[loc.as_str()],
                spec: s,
            })
            .collect();
        let results = match name {
            "expert" => simulate_many(&jobs, cfg, || log_replay),
            "cv" => simulate_many(&jobs, cfg, || constant_velocity),
            "idm" => {
                let idm_cfg = IdmConfig::default();
                simulate_many(&jobs, cfg, move || {
                    let mut p = IdmPlanner::new(idm_cfg);
                    move |i: &carp_sim::PlannerInput<'_>| p.plan(i)
                })
            }
            "model" => {
                let ctx = model.context("planner `model` needs a trained run (--run)")?;
                jobs.iter()
                    .map(|j| {
                        let mut p = |i: &carp_sim::PlannerInput<'_>| {
                            crate::model_planner::plan_query(ctx, i)
                        };
                        carp_sim::simulate(j.log, j.map, j.spec, &mut p, cfg)
                    })
                    .collect()
            }
            other => bail!("unknown planner `{other}` (expected expert, cv, idm, model)"),
        };
        let mut ok = vec![];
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
        Ok((ok, failed))
    }
}

impl Scenarios {
    /// Writes each result of planner `name` as an MCAP rollout into `dir`.
    pub fn export_rollouts(
        &self,
        dir: &Path,
        name: &str,
        results: &[ScenarioResult],
        cfg: &SimConfig,
    ) -> Result<()> {
        for r in results {
            let Some((spec, log_name, loc)) = self
                .specs
                .iter()
                .find(|(s, l, _)| s.token == r.token && *l == r.log_name)
            else {
                continue;
            };
            let log = &self.logs[log_name];
            let frames = carp_sim::sim::window_frames(log, spec.frame, cfg)?;
            crate::cmd_export::write_rollout(dir, name, r, log, self.maps.get(loc), &frames)?;
        }
        Ok(())
    }
}

/// Mean of each paper column over scenario results: (CLS-NR, S-CR, S-Area, S-PR, S-Comfort).
pub fn columns(ok: &[ScenarioResult]) -> (f64, f64, f64, f64, f64) {
    let mean = |f: &dyn Fn(&ScenarioResult) -> f64| -> f64 {
        ok.iter().map(f).sum::<f64>() / ok.len().max(1) as f64
    };
    (
        summary(ok).final_score,
        mean(&|r| r.report.scores.no_ego_at_fault_collisions),
        mean(&|r| r.report.scores.drivable_area_compliance),
        mean(&|r| r.report.scores.ego_is_making_progress),
        mean(&|r| r.report.scores.ego_is_comfortable),
    )
}

fn sim_config(one_hz: bool) -> SimConfig {
    SimConfig {
        rate: if one_hz {
            PlannerRate::OneHz
        } else {
            PlannerRate::TenHz
        },
        ..SimConfig::default()
    }
}

/// The scenario list the devkit's scenario builder makes with `filter` from the logs named
/// by the index (every lidar_pc a candidate, spacing 1), in (log, time) order; logs that cannot
/// be read are reported and skipped.
fn filtered_scenarios(a: &ClosedLoopArgs, filter_path: &Path) -> Result<Vec<IndexRow>> {
    let mut filter = crate::cmd_ingest::load_filter(Some(filter_path), a.splitter.as_deref())?;
    if let Some(p) = &a.scenario_mapping {
        filter.scenario_mapping = Some(
            carp_ingest::index::ScenarioMapping::from_yaml_file(p)
                .with_context(|| "reading --scenario-mapping")?,
        );
    }
    let rows = read_index(&a.index)
        .with_context(|| format!("reading the scenario index {}", a.index.display()))?;
    let dbs: Vec<PathBuf> = rows
        .iter()
        .map(|r| PathBuf::from(&r.db_path))
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let report = carp_ingest::index::build_index(&dbs, &filter, 1);
    for s in &report.skipped {
        eprintln!("warning: skipped log [{}] {}", s.reason_code, s.message);
    }
    println!(
        "filter {}: {} scenarios from {} logs ({} candidates)",
        filter_path.display(),
        report.rows.len(),
        dbs.len() - report.skipped.len(),
        report.counts.candidates
    );
    if report.rows.len() < a.max_scenarios {
        println!(
            "  found {} scenarios, fewer than the {} asked (--max-scenarios)",
            report.rows.len(),
            a.max_scenarios
        );
    }
    Ok(report.rows.into_iter().take(a.max_scenarios).collect())
}

fn closed_loop(a: ClosedLoopArgs) -> Result<()> {
    let sc = match &a.filter {
        Some(f) => Scenarios::from_rows(&filtered_scenarios(&a, f)?, &a.maps)
            .with_context(|| format!("scenarios of --filter {}", f.display()))?,
        None => Scenarios::load(&a.index, &a.maps, a.max_scenarios)?,
    };
    let cfg = sim_config(a.one_hz);
    let model = match &a.run {
        Some(run) => {
            let mut ctx = crate::model_planner::ModelContext::load(run, &a.cache_for(run))?;
            if let Some(x) = a.plan_max_accel {
                ctx.cfg.ablation.plan_max_accel = x;
            }
            Some(ctx)
        }
        None => None,
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut names: Vec<&str> = a
        .planners
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    if model.is_some() && !names.contains(&"model") {
        names.push("model");
    }
    if !a.ols_only {
        let table = score_table(&sc, &names, &cfg, model.as_ref(), &a, "", "CLS-NR")?;
        std::fs::write(a.out.join("summary.md"), &table)?;
        print!("{table}");
    }
    if a.reactive {
        let cfg_r = SimConfig {
            reactive: Some(carp_sim::idm_agents::IdmAgentsConfig::default()),
            ..cfg
        };
        let t = score_table(
            &sc,
            &names,
            &cfg_r,
            model.as_ref(),
            &a,
            "-reactive",
            "CLS-R",
        )?;
        std::fs::write(a.out.join("summary_reactive.md"), &t)?;
        println!("reactive agents (the devkit's IDM agents, CLS-R):");
        print!("{t}");
    }
    if a.ols || a.ols_only {
        let mut t = String::from(
            "| planner | scenarios | OLS | ADE@8 [m] | FDE@8 [m] | AHE@8 [rad] | FHE@8 [rad] | miss@8 | S-ADE | S-FDE | S-AHE | S-FHE | S-miss |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for name in &names {
            let (ok, failed) = sc.open_loop(name, &cfg, model.as_ref())?;
            t.push_str(&ols_row(name, &ok));
            let csv = a.out.join(format!("ols-{name}.csv"));
            let f = std::fs::File::create(&csv)
                .with_context(|| format!("creating {}", csv.display()))?;
            write_ols_csv(&ok, std::io::BufWriter::new(f))?;
            if failed > 0 {
                eprintln!("  {name}: {failed} scenario(s) skipped open loop");
            }
        }
        std::fs::write(a.out.join("ols.md"), &t)?;
        println!("open loop (devkit OLS metric set):");
        print!("{t}");
    }
    if a.ols_only {
        println!("  ols.md and ols-<planner>.csv in {}", a.out.display());
    } else {
        println!("  per-scenario CSV and summary.md in {}", a.out.display());
    }
    Ok(())
}

/// Simulates every planner with `cfg` and writes `<planner><suffix>.csv/.arrow`; returns the
/// markdown table of the paper's columns (`score` names the scenario score column).
fn score_table(
    sc: &Scenarios,
    names: &[&str],
    cfg: &SimConfig,
    model: Option<&crate::model_planner::ModelContext>,
    a: &ClosedLoopArgs,
    suffix: &str,
    score: &str,
) -> Result<String> {
    let mut table = format!(
        "| planner | scenarios | {score} | S-CR | S-Area | S-PR | S-Dir | EP | TTC | Speed | S-Comfort |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for &name in names {
        let (ok, failed) = sc.simulate(name, cfg, model)?;
        if let Some(dir) = &a.mcap_dir
            && suffix.is_empty()
        {
            sc.export_rollouts(dir, name, &ok, cfg)?;
        }
        let csv = a.out.join(format!("{name}{suffix}.csv"));
        let f =
            std::fs::File::create(&csv).with_context(|| format!("creating {}", csv.display()))?;
        write_csv(&ok, std::io::BufWriter::new(f))?;
        write_arrow(&ok, &a.out.join(format!("{name}{suffix}.arrow")))?;
        let mean = |f: &dyn Fn(&ScenarioResult) -> f64| -> f64 {
            ok.iter().map(f).sum::<f64>() / ok.len().max(1) as f64
        };
        let (cls, cr, area, pr, comfort) = columns(&ok);
        table.push_str(&format!(
            "| {name} | {} | {cls:.4} | {cr:.3} | {area:.3} | {pr:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {comfort:.3} |\n",
            ok.len(),
            mean(&|r| r.report.scores.driving_direction_compliance),
            mean(&|r| r.report.scores.ego_progress_along_expert_route),
            mean(&|r| r.report.scores.time_to_collision_within_bound),
            mean(&|r| r.report.scores.speed_limit_compliance),
        ));
        if failed > 0 {
            eprintln!("  {name}: {failed} scenario(s) skipped");
        }
        if let Some(line) = comfort_breakdown(&ok) {
            println!("  {name}{suffix}: {line}");
        }
    }
    Ok(table)
}

/// "comfort fails in k of n scenarios (signal: count, ...)": which of the devkit's comfort
/// bounds the runs cross (a scenario can cross several); `None` when every run is comfortable.
fn comfort_breakdown(ok: &[ScenarioResult]) -> Option<String> {
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    let mut failed = 0;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for r in ok {
        let f = carp_sim::metrics::comfort::failing_signals(&r.report.comfort);
        failed += usize::from(!f.is_empty());
        for name in f {
            *counts.entry(name).or_default() += 1;
            if name == "lon_accel" {
                for &a in &r.report.comfort.lon_accel {
                    (lo, hi) = (lo.min(a), hi.max(a));
                }
            }
        }
    }
    (failed > 0).then(|| {
        let detail: Vec<String> = counts
            .iter()
            .map(|(k, v)| match *k {
                "lon_accel" => format!("{k} {v}, between {lo:.2} and {hi:.2} m/s^2"),
                _ => format!("{k} {v}"),
            })
            .collect();
        format!(
            "comfort fails in {failed} of {} scenarios ({})",
            ok.len(),
            detail.join(", ")
        )
    })
}

/// One row of the OLS table: the mean over scenarios of the OLS score, the 8 s errors and the
/// five metric scores.
fn ols_row(name: &str, ok: &[OpenLoopResult]) -> String {
    let mean = |f: &dyn Fn(&OpenLoopResult) -> f64| -> f64 {
        ok.iter().map(f).sum::<f64>() / ok.len().max(1) as f64
    };
    let last = |v: &[f64]| v.last().copied().unwrap_or(f64::NAN);
    format!(
        "| {name} | {} | {:.4} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
        ok.len(),
        mean(&|r| r.scores.score),
        mean(&|r| last(&r.scores.ade)),
        mean(&|r| last(&r.scores.fde)),
        mean(&|r| last(&r.scores.ahe)),
        mean(&|r| last(&r.scores.fhe)),
        mean(&|r| last(&r.scores.miss_rate)),
        mean(&|r| r.scores.average_l2_score),
        mean(&|r| r.scores.final_l2_score),
        mean(&|r| r.scores.average_heading_score),
        mean(&|r| r.scores.final_heading_score),
        mean(&|r| r.scores.miss_rate_score),
    )
}

/// Evaluates a trained run: validation selector/generator losses and open-loop ADE on the cache,
/// closed-loop CLS-NR of the model planner on the index's scenarios.
pub fn evaluate_run(run: &Path, cache: &Path, o: &EvalOptions) -> Result<VariantMetrics> {
    let ctx = crate::model_planner::ModelContext::load(run, cache)?;
    let ol = crate::cmd_eval_open::losses(&ctx, cache, o.val_every, o.max_batches)?;
    let sc = Scenarios::load(&o.index, &o.maps, o.max_scenarios)?;
    let (ok, _) = sc.simulate("model", &sim_config(o.one_hz), Some(&ctx))?;
    let (cls_nr, s_cr, s_area, s_pr, s_comfort) = columns(&ok);
    Ok(VariantMetrics {
        cls_nr,
        s_cr,
        s_area,
        s_pr,
        s_comfort,
        selector_loss: ol.selector_loss,
        generator_loss: ol.generator_loss,
        ade: ol.ade,
        scenarios: ok.len(),
        samples: ol.samples,
    })
}

/// Metrics of one trained run, the columns of the paper's ablation tables.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct VariantMetrics {
    /// Closed-loop score (non-reactive) of the trained planner.
    pub cls_nr: f64,
    /// Mean no-at-fault-collision score.
    pub s_cr: f64,
    /// Mean drivable-area compliance.
    pub s_area: f64,
    /// Mean making-progress score.
    pub s_pr: f64,
    /// Mean comfort score.
    pub s_comfort: f64,
    /// Validation selector loss (cross-entropy + side task).
    pub selector_loss: f64,
    /// Validation generator loss (L1 of the mode-conditioned rollout to the expert).
    pub generator_loss: f64,
    /// Open-loop ADE of the selected trajectory, m.
    pub ade: f64,
    /// Closed-loop scenarios simulated.
    pub scenarios: usize,
    /// Validation samples evaluated open loop.
    pub samples: usize,
}

/// What [`evaluate_run`] evaluates.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Scenario index (for the closed-loop scenarios).
    pub index: PathBuf,
    /// Maps root with the GeoPackages.
    pub maps: PathBuf,
    /// Closed-loop scenarios at most.
    pub max_scenarios: usize,
    /// Open-loop validation batches at most.
    pub max_batches: usize,
    /// Validation split (every n-th log).
    pub val_every: usize,
    /// Query the planner at 1 Hz in closed loop.
    pub one_hz: bool,
}

/// Writes per-scenario closed-loop results as an Arrow IPC file (one row per scenario: log,
/// token, type, the scenario score — `cls_nr`, or `cls_r` for reactive runs — and the eight
/// metric scores), atomically.
pub fn write_arrow(results: &[ScenarioResult], path: &Path) -> Result<()> {
    use arrow_array::{ArrayRef, Float64Array, RecordBatch, StringArray};
    use std::sync::Arc;
    let s = |f: &dyn Fn(&ScenarioResult) -> String| -> ArrayRef {
        Arc::new(StringArray::from(results.iter().map(f).collect::<Vec<_>>()))
    };
    let x = |f: &dyn Fn(&ScenarioResult) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from(
            results.iter().map(f).collect::<Vec<_>>(),
        ))
    };
    let score = if results.iter().any(|r| r.idm_build.is_some()) {
        "cls_r"
    } else {
        "cls_nr"
    };
    let batch = RecordBatch::try_from_iter([
        ("log_name", s(&|r| r.log_name.clone())),
        ("token", s(&|r| r.token.clone())),
        ("scenario_type", s(&|r| r.scenario_type.clone())),
        (score, x(&|r| r.cls)),
        (
            "no_ego_at_fault_collisions",
            x(&|r| r.report.scores.no_ego_at_fault_collisions),
        ),
        (
            "drivable_area_compliance",
            x(&|r| r.report.scores.drivable_area_compliance),
        ),
        (
            "ego_is_making_progress",
            x(&|r| r.report.scores.ego_is_making_progress),
        ),
        (
            "driving_direction_compliance",
            x(&|r| r.report.scores.driving_direction_compliance),
        ),
        (
            "ego_progress_along_expert_route",
            x(&|r| r.report.scores.ego_progress_along_expert_route),
        ),
        (
            "time_to_collision_within_bound",
            x(&|r| r.report.scores.time_to_collision_within_bound),
        ),
        (
            "speed_limit_compliance",
            x(&|r| r.report.scores.speed_limit_compliance),
        ),
        (
            "ego_is_comfortable",
            x(&|r| r.report.scores.ego_is_comfortable),
        ),
    ])?;
    let mut buf = Vec::new();
    {
        let mut w = arrow_ipc::writer::FileWriter::try_new(&mut buf, &batch.schema())?;
        w.write(&batch)?;
        w.finish()?;
    }
    carp_cache::shard::write_atomic(path, &buf)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(log: &str, t_s: i64, ty: &str) -> IndexRow {
        IndexRow {
            token: format!("{log}{t_s}"),
            log_name: log.into(),
            db_path: String::new(),
            location: String::new(),
            scenario_type: ty.into(),
            timestamp_us: t_s * 1_000_000,
            scene_name: String::new(),
            roadblock_ids: vec![],
        }
    }

    #[test]
    fn spread_order_is_a_permutation_whose_prefixes_spread() {
        assert_eq!(spread_order(7), [0, 4, 2, 6, 1, 5, 3]);
        assert_eq!(spread_order(1), [0]);
        assert!(spread_order(0).is_empty());
        let mut all = spread_order(13);
        all.sort_unstable();
        assert_eq!(all, (0..13).collect::<Vec<_>>());
    }

    #[test]
    fn picks_spread_over_each_log_round_robin() {
        // log a: a row every second for 2 min (15 s apart: 0, 15, .., 105 s); log b: 3 rows
        let mut rows: Vec<IndexRow> = (0..120).map(|t| row("a", t, "stationary")).collect();
        rows.extend([0, 20, 40].map(|t| row("b", t, "stationary")));
        let t = |v: Vec<IndexRow>| -> Vec<(String, i64)> {
            v.into_iter()
                .map(|r| (r.log_name, r.timestamp_us / 1_000_000))
                .collect()
        };
        let three = t(pick_scenarios(&rows, 3));
        assert_eq!(three, [("a".into(), 0), ("b".into(), 0), ("a".into(), 60)]);
        // all of them when max is large: 8 of log a, 3 of log b
        assert_eq!(pick_scenarios(&rows, 100).len(), 11);
        // untagged rows come after every tagged one of their log
        let mixed = vec![row("c", 0, "unknown"), row("c", 30, "stationary")];
        assert_eq!(t(pick_scenarios(&mixed, 1)), [("c".into(), 30)]);
    }
}
