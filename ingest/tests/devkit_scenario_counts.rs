//! carp's scenario index against the nuplan-devkit's scenario builder: the dataset of the
//! fixture is regenerated from its seed (carp-synth is deterministic), each fixture filter is
//! applied with spacing 1 (the devkit's candidates), and the scenarios — token, log, type —
//! must equal the ones the devkit's `NuPlanScenarioBuilder.get_scenarios` returned for the same
//! filter file (tests/fixtures/devkit/scenario_filter/, regenerated as its README says).

use std::path::{Path, PathBuf};

use carp_ingest::index::{ScenarioFilter, ScenarioMapping, build_index};
use carp_synth::{SynthOptions, synth};

/// The fixture dataset: `carp synth --out DIR --logs 2 --minutes 2 --seed 7`.
fn fixture_options(out: &Path) -> SynthOptions {
    SynthOptions {
        out: out.to_path_buf(),
        seed: 7,
        logs: 2,
        minutes_per_log: 2.0,
        location: "us-nv-las-vegas-strip".into(),
        agent_density: 1.0,
    }
}

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/devkit/scenario_filter")
}

/// (token, log name, scenario type) of one scenario.
type Scenario = (String, String, String);

/// One devkit result file: filter file name, mapping file name, count, scenarios.
struct Expected {
    filter: String,
    mapping: Option<String>,
    count: u64,
    scenarios: Vec<Scenario>,
}

fn expected(path: &Path) -> Expected {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let rows = v["scenarios"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let s = |i: usize| r[i].as_str().unwrap().to_string();
            (s(0), s(1), s(2))
        })
        .collect();
    Expected {
        filter: v["filter"].as_str().unwrap().to_string(),
        mapping: v["scenario_mapping"].as_str().map(str::to_string),
        count: v["count"].as_u64().unwrap(),
        scenarios: rows,
    }
}

#[test]
fn index_matches_the_devkit_scenario_builder() {
    let dir = tempfile::tempdir().unwrap();
    let report = synth(&fixture_options(dir.path())).unwrap();
    let dbs = report.db_paths;
    let fx = fixture_dir();
    let mut files: Vec<PathBuf> = std::fs::read_dir(fx.join("expected"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 10,
        "fixture files missing under {}",
        fx.display()
    );
    let mut mismatches = Vec::new();
    for file in &files {
        let Expected {
            filter: filter_name,
            mapping,
            count,
            scenarios: want,
        } = expected(file);
        let mut filter = ScenarioFilter::from_yaml_file(&fx.join("filters").join(&filter_name))
            .unwrap_or_else(|e| panic!("{e}"));
        if let Some(m) = &mapping {
            filter.scenario_mapping = Some(ScenarioMapping::from_yaml_file(&fx.join(m)).unwrap());
        }
        let r = build_index(&dbs, &filter, 1);
        assert!(r.skipped.is_empty(), "{:?}", r.skipped);
        let mut got: Vec<Scenario> = r
            .rows
            .iter()
            .map(|x| (x.token.clone(), x.log_name.clone(), x.scenario_type.clone()))
            .collect();
        got.sort();
        assert_eq!(want.len() as u64, count, "{}", file.display());
        println!(
            "{}: devkit {count}, carp {} (steps {:?})",
            file.display(),
            got.len(),
            r.counts.steps
        );
        if got != want {
            mismatches.push(format!(
                "{}: devkit {} scenarios, carp {}; first difference: {:?}",
                file.display(),
                want.len(),
                got.len(),
                got.iter()
                    .zip(&want)
                    .find(|(a, b)| a != b)
                    .map(|(a, b)| (a.clone(), b.clone()))
            ));
        }
    }
    assert!(mismatches.is_empty(), "{}", mismatches.join("\n"));
}
