//! Scenario-filter files in the devkit's format: every key, Hydra keys, interpolations from a
//! splitter, token sets, rejection of keys the devkit does not have, and (with `CARP_DEVKIT`
//! pointing at a nuplan-devkit checkout) every filter YAML the devkit ships.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use carp_ingest::index::{LogSplitter, ScenarioFilter, ScenarioMapping, TotalLimit};

/// A devkit-style filter with every dataclass key set (written for this test).
const EVERY_KEY: &str = "\
_target_: nuplan.planning.scenario_builder.scenario_filter.ScenarioFilter
_convert_: 'all'

scenario_types:                     # types to include
  - stationary
  - changing_lane
scenario_tokens:
  - 'a1b2c3d4e5f60718'
  - '00112233AABBCCDD'
log_names:
  - 2021.05.12.19.36.12_veh-35_00005_00204
map_names: [us-nv-las-vegas-strip]

num_scenarios_per_type: 7
limit_total_scenarios: 0.25
timestamp_threshold_s: 15           # an integer in the devkit's split files too
ego_displacement_minimum_m: 2.5
ego_start_speed_threshold: 1.0
ego_stop_speed_threshold: 0.3
speed_noise_tolerance: 0.05
token_set_path: tokens.json
fraction_in_token_set_threshold: 0.5
ego_route_radius: null

expand_scenarios: false
remove_invalid_goals: true
shuffle: true
";

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn err_text(r: carp_ingest::Result<ScenarioFilter>) -> String {
    match r {
        Ok(f) => panic!("expected an error, got {f:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn every_devkit_key_loads_with_its_value() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "tokens.json", r#"["aa", "bb", "cc"]"#);
    let p = write(dir.path(), "every.yaml", EVERY_KEY);
    let f = ScenarioFilter::from_yaml_file(&p).unwrap();
    assert_eq!(
        f.scenario_types.as_deref(),
        Some(&["stationary".to_string(), "changing_lane".to_string()][..])
    );
    assert_eq!(
        f.scenario_tokens.as_deref(),
        Some(
            &[
                "a1b2c3d4e5f60718".to_string(),
                "00112233AABBCCDD".to_string()
            ][..]
        )
    );
    assert_eq!(
        f.log_names.as_deref(),
        Some(&["2021.05.12.19.36.12_veh-35_00005_00204".to_string()][..])
    );
    assert_eq!(
        f.map_names.as_deref(),
        Some(&["us-nv-las-vegas-strip".to_string()][..])
    );
    assert_eq!(f.num_scenarios_per_type, Some(7));
    assert_eq!(f.limit_total_scenarios, Some(TotalLimit::Fraction(0.25)));
    assert_eq!(f.timestamp_threshold_s, Some(15.0));
    assert_eq!(f.ego_displacement_minimum_m, Some(2.5));
    assert_eq!(f.ego_start_speed_threshold, Some(1.0));
    assert_eq!(f.ego_stop_speed_threshold, Some(0.3));
    assert_eq!(f.speed_noise_tolerance, Some(0.05));
    assert_eq!(f.token_set_path.as_deref(), Some(Path::new("tokens.json")));
    assert_eq!(f.fraction_in_token_set_threshold, Some(0.5));
    assert_eq!(f.ego_route_radius, None);
    assert!(!f.expand_scenarios && f.remove_invalid_goals && f.shuffle);
    // The token set is read relative to the filter file.
    let expected: HashSet<String> = ["aa", "bb", "cc"].iter().map(|s| s.to_string()).collect();
    assert_eq!(f.token_set, Some(expected));
    assert!(f.needs_ego() && f.token_set_enabled() && f.needs_window());
}

#[test]
fn integer_limit_is_a_count_and_nulls_are_off() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "f.yaml",
        "limit_total_scenarios: 40\nexpand_scenarios: null\nshuffle: null\nscenario_types: null\n",
    );
    let f = ScenarioFilter::from_yaml_file(&p).unwrap();
    assert_eq!(f.limit_total_scenarios, Some(TotalLimit::Count(40)));
    assert!(!f.expand_scenarios && !f.shuffle && f.scenario_types.is_none());
}

#[test]
fn unknown_key_is_rejected_naming_key_and_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "bad.yaml",
        "_target_: x\nscenario_types: null\nnum_scenarios_per_typ: 3\n",
    );
    let e = err_text(ScenarioFilter::from_yaml_file(&p));
    assert!(e.contains("num_scenarios_per_typ"), "{e}");
    assert!(e.contains("bad.yaml"), "{e}");
    assert!(e.contains("unknown key"), "{e}");
}

#[test]
fn type_error_names_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "t.yaml", "timestamp_threshold_s: soon\n");
    let e = err_text(ScenarioFilter::from_yaml_file(&p));
    assert!(e.contains("timestamp_threshold_s"), "{e}");
}

#[test]
fn non_hex_token_and_route_radius_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "t.yaml", "scenario_tokens: ['zz11']\n");
    let e = err_text(ScenarioFilter::from_yaml_file(&p));
    assert!(e.contains("scenario_tokens") && e.contains("zz11"), "{e}");
    let p = write(dir.path(), "r.yaml", "ego_route_radius: 30.0\n");
    let e = err_text(ScenarioFilter::from_yaml_file(&p));
    assert!(e.contains("ego_route_radius"), "{e}");
}

#[test]
fn expand_with_ego_filters_is_refused_like_the_devkit_fails() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "e.yaml",
        "expand_scenarios: true\nego_displacement_minimum_m: 1.0\n",
    );
    let e = err_text(ScenarioFilter::from_yaml_file(&p));
    assert!(e.contains("expand_scenarios"), "{e}");
    // The token-set step works on expanded (single-row) scenarios.
    write(dir.path(), "s.json", r#"["ab"]"#);
    let p = write(
        dir.path(),
        "ok.yaml",
        "expand_scenarios: true\ntoken_set_path: s.json\nfraction_in_token_set_threshold: 0.0\n",
    );
    assert!(ScenarioFilter::from_yaml_file(&p).is_ok());
}

#[test]
fn token_set_file_errors_name_the_key_and_file() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "empty.json", "[]");
    write(dir.path(), "nums.json", "[1, 2]");
    for (json, what) in [
        ("empty.json", "empty"),
        ("nums.json", "item 0"),
        ("missing.json", ""),
    ] {
        let p = write(
            dir.path(),
            "f.yaml",
            &format!("token_set_path: {json}\nfraction_in_token_set_threshold: 0.5\n"),
        );
        let e = err_text(ScenarioFilter::from_yaml_file(&p));
        assert!(e.contains("token_set_path") && e.contains(json), "{e}");
        assert!(e.contains(what), "{e}");
    }
    // Out-of-range threshold.
    write(dir.path(), "ok.json", r#"["ab"]"#);
    let p = write(
        dir.path(),
        "g.yaml",
        "token_set_path: ok.json\nfraction_in_token_set_threshold: 1.5\n",
    );
    let e = err_text(ScenarioFilter::from_yaml_file(&p));
    assert!(e.contains("fraction_in_token_set_threshold"), "{e}");
}

const SPLITTER: &str = "\
_target_: nuplan.planning.training.data_loader.log_splitter.LogSplitter
_convert_: 'all'

log_splits:
  train:
    - log-a
    - log-b
  val:
    - log-c
  test:
    - log-d
    - log-e
";

#[test]
fn splitter_interpolation_resolves_log_names() {
    let dir = tempfile::tempdir().unwrap();
    let sp = write(dir.path(), "splitter.yaml", SPLITTER);
    let splitter = LogSplitter::from_yaml_file(&sp).unwrap();
    assert_eq!(splitter.log_splits.len(), 3);
    let p = write(
        dir.path(),
        "f.yaml",
        "log_names: ${splitter.log_splits.test}   # all test logs\nnum_scenarios_per_type: 2\n",
    );
    let f = ScenarioFilter::from_yaml_file_with(&p, Some(&splitter)).unwrap();
    assert_eq!(
        f.log_names.as_deref(),
        Some(&["log-d".to_string(), "log-e".to_string()][..])
    );
    assert!(f.accepts_log("log-e") && !f.accepts_log("log-a"));
}

#[test]
fn interpolation_without_splitter_or_unknown_fails_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let sp = write(dir.path(), "splitter.yaml", SPLITTER);
    let splitter = LogSplitter::from_yaml_file(&sp).unwrap();
    let p = write(
        dir.path(),
        "f.yaml",
        "log_names: ${splitter.log_splits.val}\n",
    );
    let e = err_text(ScenarioFilter::from_yaml_file(&p));
    assert!(e.contains("log_names") && e.contains("--splitter"), "{e}");
    // A split the splitter lacks.
    let p = write(
        dir.path(),
        "g.yaml",
        "log_names: ${splitter.log_splits.mini}\n",
    );
    let e = err_text(ScenarioFilter::from_yaml_file_with(&p, Some(&splitter)));
    assert!(e.contains("log_names") && e.contains("mini"), "{e}");
    // Any other interpolation.
    let p = write(dir.path(), "h.yaml", "map_names: ${oc.env:MAPS}\n");
    let e = err_text(ScenarioFilter::from_yaml_file_with(&p, Some(&splitter)));
    assert!(e.contains("map_names") && e.contains("oc.env"), "{e}");
    let p = write(dir.path(), "i.yaml", "scenario_types: ['${x.y}']\n");
    let e = err_text(ScenarioFilter::from_yaml_file_with(&p, Some(&splitter)));
    assert!(e.contains("scenario_types"), "{e}");
}

#[test]
fn splitter_with_unknown_key_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let sp = write(dir.path(), "s.yaml", "log_splits: {val: [a]}\nsplits: 3\n");
    let e = LogSplitter::from_yaml_file(&sp).unwrap_err().to_string();
    assert!(e.contains("splits") && e.contains("s.yaml"), "{e}");
}

#[test]
fn scenario_mapping_yaml_reads_durations_offsets_ratios() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "m.yaml",
        "_target_: x\n_convert_: 'all'\nsubsample_ratio_override: 0.5\nscenario_map:\n  \
         stationary: [15.0, -3.0]\n  changing_lane: [10.0, 0.0, 0.25]\n",
    );
    let m = ScenarioMapping::from_yaml_file(&p).unwrap();
    let s = m.get("stationary");
    assert_eq!(
        (s.duration_s, s.offset_s, s.subsample_ratio),
        (15.0, -3.0, 0.5)
    );
    let c = m.get("changing_lane");
    assert_eq!(
        (c.duration_s, c.offset_s, c.subsample_ratio),
        (10.0, 0.0, 0.25)
    );
    let u = m.get("unknown");
    assert_eq!(
        (u.duration_s, u.offset_s, u.subsample_ratio),
        (20.0, 0.0, 0.5)
    );
    let p = write(
        dir.path(),
        "bad.yaml",
        "scenario_map:\n  x: [1.0, 0.0, 0.3]\n",
    );
    let e = ScenarioMapping::from_yaml_file(&p).unwrap_err().to_string();
    assert!(e.contains("scenario_map.x"), "{e}");
}

/// Every filter YAML of a devkit checkout loads (set `CARP_DEVKIT` to its root).
#[test]
fn devkit_checkout_filters_all_load() {
    let Some(root) = std::env::var_os("CARP_DEVKIT") else {
        println!("skipped: set CARP_DEVKIT to a nuplan-devkit checkout to run this test");
        return;
    };
    let cfg = Path::new(&root).join("nuplan/planning/script/config/common");
    let splitter = LogSplitter::from_yaml_file(&cfg.join("splitter/nuplan.yaml")).unwrap();
    assert!(splitter.log_splits.contains_key("test"));
    let mut files: Vec<PathBuf> = std::fs::read_dir(cfg.join("scenario_filter"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no YAML under {}", cfg.display());
    for p in &files {
        let f = ScenarioFilter::from_yaml_file_with(p, Some(&splitter))
            .unwrap_or_else(|e| panic!("{e}"));
        println!("loaded {}: {:?}", p.display(), f.num_scenarios_per_type);
    }
    println!("{} devkit filter files loaded", files.len());
    let m = ScenarioMapping::from_yaml_file(
        &cfg.join("scenario_builder/scenario_mapping/nuplan_scenario_mapping.yaml"),
    )
    .unwrap();
    assert!(!m.map.is_empty());
}

/// The standard split files under configs/filters load (with a splitter for Val14's
/// `${splitter.log_splits.val}`), with the token counts of their sources.
#[test]
fn standard_split_files_load() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/filters");
    let dir = tempfile::tempdir().unwrap();
    let sp = write(dir.path(), "splitter.yaml", SPLITTER);
    let splitter = LogSplitter::from_yaml_file(&sp).unwrap();
    let load = |name: &str| {
        ScenarioFilter::from_yaml_file_with(&root.join(name), Some(&splitter))
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let n_tokens = |f: &ScenarioFilter| f.scenario_tokens.as_ref().map_or(0, Vec::len);
    let val14 = load("val14.yaml");
    assert_eq!(n_tokens(&val14), 1118);
    assert_eq!(val14.log_names.as_deref(), Some(&["log-c".to_string()][..]));
    assert_eq!(val14.num_scenarios_per_type, Some(100));
    let reduced = load("reduced_val14.yaml");
    assert_eq!(n_tokens(&reduced), 318);
    assert_eq!(reduced.num_scenarios_per_type, Some(25));
    let hard = load("test14_hard.yaml");
    assert_eq!(n_tokens(&hard), 272);
    let random = load("test14_random.yaml");
    assert_eq!(n_tokens(&random), 0);
    assert_eq!(random.num_scenarios_per_type, Some(20));
    for f in [&val14, &reduced, &hard, &random] {
        assert_eq!(f.scenario_types.as_ref().map(Vec::len), Some(14));
        assert_eq!(f.timestamp_threshold_s, Some(15.0));
        assert!(f.remove_invalid_goals);
    }
    load("challenge14.yaml");
}

#[test]
fn non_finite_numbers_are_not_taken_as_null() {
    let dir = tempfile::tempdir().unwrap();
    for text in [
        "timestamp_threshold_s: .nan\n",
        "ego_displacement_minimum_m: .inf\n",
    ] {
        let p = write(dir.path(), "n.yaml", text);
        let r = ScenarioFilter::from_yaml_file(&p);
        assert!(r.is_err(), "{text}: {r:?}");
    }
}
