//! Per-scenario CSV reports of closed-loop and open-loop (OLS) results.

use std::io::Write;

use crate::error::EvalError;
use crate::metrics::aggregate::{ClsSummary, summarize};
use crate::open_loop::OpenLoopResult;
use crate::sim::ScenarioResult;

/// CSV header, in column order.
pub const CSV_HEADER: &str = "log_name,token,scenario_type,iterations,no_ego_at_fault_collisions,drivable_area_compliance,ego_is_making_progress,driving_direction_compliance,ego_progress_along_expert_route,time_to_collision_within_bound,speed_limit_compliance,ego_is_comfortable,cls";

/// Header of the per-scenario open-loop CSV: the 8 s errors (the longest horizon), the five OLS
/// metric scores and the scenario's OLS score.
pub const OLS_CSV_HEADER: &str = "log_name,token,scenario_type,sampled,ade_8,fde_8,ahe_8,fhe_8,miss_8,average_l2_score,final_l2_score,average_heading_score,final_heading_score,miss_rate_score,ols";

fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Writes one row per result (in the given order) after the header; floats use Rust's
/// shortest round-trip form, so equal results give byte-identical files.
pub fn write_csv<W: Write>(results: &[ScenarioResult], mut w: W) -> Result<(), EvalError> {
    let io = |source| EvalError::Io {
        what: "closed-loop CSV".to_string(),
        source,
    };
    writeln!(w, "{CSV_HEADER}").map_err(io)?;
    for r in results {
        let s = &r.report.scores;
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            field(&r.log_name),
            field(&r.token),
            field(&r.scenario_type),
            r.ego.len(),
            s.no_ego_at_fault_collisions,
            s.drivable_area_compliance,
            s.ego_is_making_progress,
            s.driving_direction_compliance,
            s.ego_progress_along_expert_route,
            s.time_to_collision_within_bound,
            s.speed_limit_compliance,
            s.ego_is_comfortable,
            r.cls
        )
        .map_err(io)?;
    }
    w.flush().map_err(io)
}

/// Writes one row per open-loop result (in the given order) after [`OLS_CSV_HEADER`], so two
/// planners' OLS can be compared scenario by scenario (`scripts/paired-cls.py --column ols`).
pub fn write_ols_csv<W: Write>(results: &[OpenLoopResult], mut w: W) -> Result<(), EvalError> {
    let io = |source| EvalError::Io {
        what: "open-loop CSV".to_string(),
        source,
    };
    let last = |v: &[f64]| v.last().copied().unwrap_or(f64::NAN);
    writeln!(w, "{OLS_CSV_HEADER}").map_err(io)?;
    for r in results {
        let s = &r.scores;
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            field(&r.log_name),
            field(&r.token),
            field(&r.scenario_type),
            r.sampled.len(),
            last(&s.ade),
            last(&s.fde),
            last(&s.ahe),
            last(&s.fhe),
            last(&s.miss_rate),
            s.average_l2_score,
            s.final_l2_score,
            s.average_heading_score,
            s.final_heading_score,
            s.miss_rate_score,
            s.score
        )
        .map_err(io)?;
    }
    w.flush().map_err(io)
}

/// CLS summary of results (scenario-type means and the final mean).
pub fn summary(results: &[ScenarioResult]) -> ClsSummary {
    summarize(results.iter().map(|r| (r.scenario_type.as_str(), r.cls)))
}
