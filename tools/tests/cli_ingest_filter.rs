//! `carp ingest` with a devkit-format filter: Hydra keys ignored, `--splitter` resolving
//! `${splitter.log_splits.val}`, the per-stage counts (candidates, spacing, each filter step),
//! and clear failures (missing splitter, unknown key) with a non-zero exit.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

fn carp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_carp"))
        .args(args)
        .output()
        .expect("spawn carp")
}

fn ok(args: &[&str]) -> String {
    let out = carp(args);
    assert!(
        out.status.success(),
        "carp {args:?} failed:\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn ingest_takes_devkit_filter_with_splitter_and_reports_each_stage() {
    let dir = tempfile::tempdir().unwrap();
    let synth = dir.path().join("synth");
    ok(&[
        "synth",
        "--out",
        s(&synth),
        "--logs",
        "1",
        "--minutes",
        "2",
        "--seed",
        "5",
    ]);
    let data = synth.join("data");
    let maps = synth.join("maps");
    let log = std::fs::read_dir(&data)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "db"))
        .unwrap();
    let log_name = log.file_stem().unwrap().to_str().unwrap().to_string();

    // Reference: no filter, spacing 10 → the per-type counts the filter step will cap.
    let plain = dir.path().join("plain");
    let v: serde_json::Value = serde_json::from_str(&ok(&[
        "ingest",
        "--data",
        s(&data),
        "--maps",
        s(&maps),
        "--out",
        s(&plain),
        "--spacing",
        "10",
        "--json",
    ]))
    .unwrap();
    let rows = carp_ingest::index::read_index(&plain.join("index.arrow")).unwrap();
    let mut per_type: BTreeMap<String, usize> = BTreeMap::new();
    for r in &rows {
        *per_type.entry(r.scenario_type.clone()).or_default() += 1;
    }
    // 2 min at 20 Hz in 20 s scenes = 6 scenes; scenes 2 and 3 are candidates (800 rows), of
    // which every 10th row of the log (80) is on the spacing grid.
    assert_eq!(v["stages"]["candidates"], 800);
    assert_eq!(v["stages"]["after_spacing"], 80);
    assert_eq!(rows.len(), 80);

    let splitter = dir.path().join("splitter.yaml");
    std::fs::write(
        &splitter,
        format!(
            "_target_: nuplan.planning.training.data_loader.log_splitter.LogSplitter\n\
             _convert_: 'all'\nlog_splits:\n  train: [some-other-log]\n  val:\n    - {log_name}\n  \
             test: []\n"
        ),
    )
    .unwrap();
    let filter = dir.path().join("val.yaml");
    std::fs::write(
        &filter,
        "_target_: nuplan.planning.scenario_builder.scenario_filter.ScenarioFilter\n\
         _convert_: 'all'\nscenario_types: null\nlog_names: ${splitter.log_splits.val}\n\
         num_scenarios_per_type: 2\nexpand_scenarios: false\nremove_invalid_goals: false\n\
         shuffle: false\n",
    )
    .unwrap();
    let out = dir.path().join("val");
    let args = [
        "ingest",
        "--data",
        s(&data),
        "--maps",
        s(&maps),
        "--out",
        s(&out),
        "--spacing",
        "10",
        "--filter",
        s(&filter),
        "--splitter",
        s(&splitter),
    ];
    let text = ok(&args);
    let capped: usize = per_type.values().map(|&n| n.min(2)).sum();
    assert!(text.contains("800 candidates"), "{text}");
    assert!(text.contains("80 kept by sample_spacing 10"), "{text}");
    assert!(
        text.contains(&format!("{capped} kept by num_scenarios_per_type")),
        "{text}"
    );
    let mut json_args = args.to_vec();
    json_args.push("--json");
    let v: serde_json::Value = serde_json::from_str(&ok(&json_args)).unwrap();
    assert_eq!(v["samples"], capped);
    assert_eq!(v["stages"]["steps"][0]["step"], "num_scenarios_per_type");
    assert_eq!(v["stages"]["steps"][0]["kept"], capped);

    // Without --splitter the interpolation fails, naming the key and the way out.
    let bad = carp(&args[..args.len() - 2]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("log_names") && err.contains("--splitter") && err.contains("val.yaml"),
        "{err}"
    );
    // A filter whose log_names matches none of the logs: no silent empty index.
    std::fs::write(&filter, "log_names: [not-a-log-here]\n").unwrap();
    let bad = carp(&args[..args.len() - 2]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("log_names"), "{err}");
    // A key the devkit does not have.
    std::fs::write(&filter, "num_scenarios_per_type: 2\nscenario_kinds: [a]\n").unwrap();
    let bad = carp(&args);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("scenario_kinds") && err.contains("val.yaml"),
        "{err}"
    );
}

#[test]
fn closed_loop_takes_a_devkit_filter_and_says_when_it_found_fewer() {
    let dir = tempfile::tempdir().unwrap();
    let synth = dir.path().join("synth");
    ok(&[
        "synth",
        "--out",
        s(&synth),
        "--logs",
        "1",
        "--minutes",
        "2",
        "--seed",
        "5",
    ]);
    let cache = dir.path().join("cache");
    // The index keeps every 10th lidar_pc; the filter below picks two lidar_pcs between them,
    // so its scenarios can only come from the logs' own lidar_pcs (spacing 1), not the index.
    ok(&[
        "ingest",
        "--data",
        s(&synth.join("data")),
        "--maps",
        s(&synth.join("maps")),
        "--out",
        s(&cache),
    ]);
    let all = dir.path().join("all");
    ok(&[
        "ingest",
        "--data",
        s(&synth.join("data")),
        "--maps",
        s(&synth.join("maps")),
        "--out",
        s(&all),
        "--spacing",
        "1",
    ]);
    let every = carp_ingest::index::read_index(&all.join("index.arrow")).unwrap();
    let indexed: Vec<String> = carp_ingest::index::read_index(&cache.join("index.arrow"))
        .unwrap()
        .into_iter()
        .map(|r| r.token)
        .collect();
    let picked: Vec<&str> = every
        .iter()
        .map(|r| r.token.as_str())
        .filter(|t| !indexed.iter().any(|i| i == t))
        .step_by(40)
        .take(2)
        .collect();
    assert_eq!(picked.len(), 2);
    let filter = dir.path().join("two.yaml");
    std::fs::write(
        &filter,
        format!(
            "_target_: nuplan.planning.scenario_builder.scenario_filter.ScenarioFilter\n\
             _convert_: all\nscenario_tokens: [{}, {}]\n",
            picked[0], picked[1]
        ),
    )
    .unwrap();
    let out_dir = dir.path().join("eval");
    let out = ok(&[
        "eval",
        "closed-loop",
        "--index",
        s(&cache.join("index.arrow")),
        "--maps",
        s(&synth.join("maps")),
        "--out",
        s(&out_dir),
        "--planners",
        "cv,expert",
        "--filter",
        s(&filter),
        "--max-scenarios",
        "5",
        "--ols",
        "--reactive",
    ]);
    assert!(out.contains("2 scenarios"), "{out}");
    assert!(out.contains("fewer than the 5 asked"), "{out}");
    let csv = std::fs::read_to_string(out_dir.join("cv.csv")).unwrap();
    let mut rows: Vec<&str> = csv.lines().skip(1).collect();
    rows.sort();
    assert_eq!(rows.len(), 2, "{csv}");
    for t in &picked {
        assert!(csv.contains(t), "{t} not simulated:\n{csv}");
    }
    // `--reactive`: the same 2 scenarios again with the IDM agents (CLS-R), in their own files.
    let r = std::fs::read_to_string(out_dir.join("summary_reactive.md")).unwrap();
    assert!(r.contains("| CLS-R |"), "{r}");
    for p in ["cv", "expert"] {
        assert!(r.contains(&format!("| {p} | 2 |")), "{r}");
        let csv = std::fs::read_to_string(out_dir.join(format!("{p}-reactive.csv"))).unwrap();
        assert_eq!(csv.lines().count(), 3, "{csv}");
    }
    // `--ols`: both planners scored open loop on the same 2 scenarios; the log-replay expert
    // compared with its own log scores (almost) 1 in every column.
    let ols = std::fs::read_to_string(out_dir.join("ols.md")).unwrap();
    let row = |p: &str| -> Vec<String> {
        let line = ols
            .lines()
            .find(|l| l.starts_with(&format!("| {p} |")))
            .unwrap_or_else(|| panic!("no {p} row in ols.md:\n{ols}"));
        line.split('|').map(|c| c.trim().to_string()).collect()
    };
    let (cv, expert) = (row("cv"), row("expert"));
    assert_eq!(cv[2], "2", "{ols}");
    assert_eq!(expert[2], "2", "{ols}");
    let expert_ols: f64 = expert[3].parse().unwrap();
    assert!(expert_ols > 0.99, "{ols}");
    let cv_ols: f64 = cv[3].parse().unwrap();
    assert!((0.0..=1.0).contains(&cv_ols), "{ols}");
    // Each planner's per-scenario OLS CSV: one row per scored scenario, its `ols` column
    // averaging to the table's OLS, the miss score in {0, 1}, and the scores in [0, 1].
    for (p, table) in [("cv", &cv), ("expert", &expert)] {
        let text = std::fs::read_to_string(out_dir.join(format!("ols-{p}.csv"))).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(
            header,
            carp_sim::report::OLS_CSV_HEADER
                .split(',')
                .collect::<Vec<_>>()
        );
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').skip(3).map(|c| c.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 2, "{p}: {text}");
        let mean = rows.iter().map(|r| r[col("ols") - 3]).sum::<f64>() / rows.len() as f64;
        let shown: f64 = table[3].parse().unwrap();
        assert!(
            (mean - shown).abs() < 5e-5,
            "{p}: CSV mean {mean} vs ols.md {shown}"
        );
        for r in &rows {
            let miss = r[col("miss_rate_score") - 3];
            assert!(miss == 0.0 || miss == 1.0, "{p}: {text}");
            for c in [
                "average_l2_score",
                "final_l2_score",
                "average_heading_score",
                "final_heading_score",
                "ols",
            ] {
                assert!((0.0..=1.0).contains(&r[col(c) - 3]), "{p} {c}: {text}");
            }
        }
    }
    // `--ols-only`: the same open-loop table without simulating closed loop (no summary.md,
    // no per-planner CSV).
    let only_dir = dir.path().join("eval-ols-only");
    ok(&[
        "eval",
        "closed-loop",
        "--index",
        s(&cache.join("index.arrow")),
        "--maps",
        s(&synth.join("maps")),
        "--out",
        s(&only_dir),
        "--planners",
        "cv,expert",
        "--filter",
        s(&filter),
        "--max-scenarios",
        "5",
        "--ols-only",
    ]);
    let only = std::fs::read_to_string(only_dir.join("ols.md")).unwrap();
    assert_eq!(
        only, ols,
        "--ols-only scored open loop differently from --ols"
    );
    assert!(!only_dir.join("summary.md").exists());
    assert!(!only_dir.join("cv.csv").exists());
    assert_eq!(
        std::fs::read_to_string(only_dir.join("ols-cv.csv")).unwrap(),
        std::fs::read_to_string(out_dir.join("ols-cv.csv")).unwrap()
    );
}
