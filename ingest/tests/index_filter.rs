//! Post-selection filters on hand-made rows, each with a hand-computed expected result, and the
//! YAML loader.

use std::path::Path;

use carp_ingest::IngestError;
use carp_ingest::index::{Candidate, IndexRow, ScenarioFilter, TotalLimit};

/// A row of `ty` at `t_ms` milliseconds in log `log`, token `tok`.
fn row(log: &str, tok: &str, ty: &str, t_ms: i64) -> IndexRow {
    IndexRow {
        token: tok.into(),
        log_name: log.into(),
        scenario_type: ty.into(),
        timestamp_us: t_ms * 1000,
        ..Default::default()
    }
}

fn tokens(rows: &[IndexRow]) -> Vec<&str> {
    rows.iter().map(|r| r.token.as_str()).collect()
}

/// Runs the post-selection steps on plain rows.
fn run(f: &ScenarioFilter, rows: Vec<IndexRow>) -> Vec<IndexRow> {
    f.apply(rows.into_iter().map(Candidate::from).collect())
        .rows
}

#[test]
fn num_scenarios_per_type_equal_step() {
    // 7 rows of A: step = 7 // 3 = 2 → indices 0, 2, 4, 6 → first 3 → a0, a2, a4. B (1 row) stays.
    let mut rows: Vec<_> = (0..7)
        .map(|i| row("l", &format!("a{i}"), "A", i * 100))
        .collect();
    rows.push(row("l", "b0", "B", 50));
    let f = ScenarioFilter {
        num_scenarios_per_type: Some(3),
        ..Default::default()
    };
    assert_eq!(tokens(&run(&f, rows)), ["a0", "b0", "a2", "a4"]);
}

fn mixed() -> Vec<IndexRow> {
    // 6 unknown (u0..u5), A: tokens t9, t1; B: tokens t5, t3. Times increase with position.
    let mut rows: Vec<_> = (0..6)
        .map(|i| row("l", &format!("u{i}"), "unknown", i))
        .collect();
    rows.push(row("l", "t9", "A", 10));
    rows.push(row("l", "t1", "A", 11));
    rows.push(row("l", "t5", "B", 12));
    rows.push(row("l", "t3", "B", 13));
    rows
}

#[test]
fn limit_total_count_removes_unknown_first() {
    // total 10, keep 7: removing 3 unknowns suffices → unknowns equal-step(6 → 3): u0, u2, u4.
    let f = ScenarioFilter {
        limit_total_scenarios: Some(TotalLimit::Count(7)),
        ..Default::default()
    };
    assert_eq!(
        tokens(&run(&f, mixed())),
        ["u0", "u2", "u4", "t9", "t1", "t5", "t3"]
    );
    // keep 3: all unknowns go, then the 4 known sorted by token (t1 t3 t5 t9), step 1 → first 3.
    let f = ScenarioFilter {
        limit_total_scenarios: Some(TotalLimit::Count(3)),
        ..Default::default()
    };
    assert_eq!(tokens(&run(&f, mixed())), ["t1", "t5", "t3"]);
    // A count at or above the total keeps everything.
    let f = ScenarioFilter {
        limit_total_scenarios: Some(TotalLimit::Count(10)),
        ..Default::default()
    };
    assert_eq!(run(&f, mixed()).len(), 10);
}

#[test]
fn limit_total_fraction_rounds_up() {
    // ceil(0.25 × 10) = 3 → same as a count of 3.
    let f = ScenarioFilter {
        limit_total_scenarios: Some(TotalLimit::Fraction(0.25)),
        ..Default::default()
    };
    assert_eq!(tokens(&run(&f, mixed())), ["t1", "t5", "t3"]);
}

#[test]
fn timestamp_threshold_per_type() {
    // A at 0, 0.5, 1.0, 1.2, 2.5 s with 1 s threshold → 0, 1.0, 2.5. B at 0.1 is its own type.
    let rows = vec![
        row("l", "a0", "A", 0),
        row("l", "a1", "A", 500),
        row("l", "a2", "A", 1000),
        row("l", "a3", "A", 1200),
        row("l", "a4", "A", 2500),
        row("l", "b0", "B", 100),
    ];
    let f = ScenarioFilter {
        timestamp_threshold_s: Some(1.0),
        ..Default::default()
    };
    assert_eq!(tokens(&run(&f, rows)), ["a0", "b0", "a2", "a4"]);
}

#[test]
fn filters_run_in_devkit_order() {
    // A at 0, 0.1, 0.2, 5.0 s. per-type 2 first: step 2 → 0, 0.2; then 1 s threshold → 0 only.
    // (Threshold first would keep 0 and 5.0, and per-type 2 would keep both.)
    let rows = vec![
        row("l", "a0", "A", 0),
        row("l", "a1", "A", 100),
        row("l", "a2", "A", 200),
        row("l", "a3", "A", 5000),
    ];
    let f = ScenarioFilter {
        num_scenarios_per_type: Some(2),
        timestamp_threshold_s: Some(1.0),
        ..Default::default()
    };
    assert_eq!(tokens(&run(&f, rows)), ["a0"]);
}

#[test]
fn output_is_sorted_by_log_then_time() {
    let rows = vec![
        row("b", "x", "A", 0),
        row("a", "y", "A", 5),
        row("a", "z", "B", 1),
    ];
    assert_eq!(
        tokens(&run(&ScenarioFilter::default(), rows)),
        ["z", "y", "x"]
    );
}

#[test]
fn yaml_with_every_key() {
    let text = "
scenario_types: [changing_lane, stationary]
scenario_tokens: ['0a0b']
num_scenarios_per_type: 20
limit_total_scenarios: 0.1
timestamp_threshold_s: 15
log_names: [log-a, log-b]
map_names: [us-ma-boston]
remove_invalid_goals: true
";
    let f = ScenarioFilter::from_yaml_str(text, Path::new("f.yaml")).unwrap();
    assert_eq!(
        f,
        ScenarioFilter {
            scenario_types: Some(vec!["changing_lane".into(), "stationary".into()]),
            scenario_tokens: Some(vec!["0a0b".into()]),
            log_names: Some(vec!["log-a".into(), "log-b".into()]),
            map_names: Some(vec!["us-ma-boston".into()]),
            num_scenarios_per_type: Some(20),
            limit_total_scenarios: Some(TotalLimit::Fraction(0.1)),
            timestamp_threshold_s: Some(15.0),
            remove_invalid_goals: true,
            ..Default::default()
        }
    );
    let f = ScenarioFilter::from_yaml_str("limit_total_scenarios: 1000\n", Path::new("f.yaml"))
        .unwrap();
    assert_eq!(f.limit_total_scenarios, Some(TotalLimit::Count(1000)));
    assert_eq!(
        ScenarioFilter::from_yaml_str("", Path::new("f.yaml")).unwrap(),
        ScenarioFilter::default()
    );
}

#[test]
fn yaml_unknown_key_names_file_and_key() {
    let e = ScenarioFilter::from_yaml_str("scenario_typo: [a]\n", Path::new("cfg/filter.yaml"))
        .unwrap_err();
    assert!(matches!(e, IngestError::Config { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("cfg/filter.yaml") && msg.contains("scenario_typo"),
        "{msg}"
    );
}

#[test]
fn yaml_bad_values_are_rejected() {
    for (text, key) in [
        ("limit_total_scenarios: 1.5\n", "limit_total_scenarios"),
        ("limit_total_scenarios: 0\n", "limit_total_scenarios"),
        ("num_scenarios_per_type: 0\n", "num_scenarios_per_type"),
        ("timestamp_threshold_s: -1\n", "timestamp_threshold_s"),
        ("num_scenarios_per_type: many\n", "num_scenarios_per_type"),
    ] {
        let e = ScenarioFilter::from_yaml_str(text, Path::new("f.yaml")).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("f.yaml") && msg.contains(key), "{text}: {msg}");
    }
}

#[test]
fn yaml_file_is_read_and_missing_file_is_io() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("f.yaml");
    std::fs::write(&p, "num_scenarios_per_type: 4\n").unwrap();
    assert_eq!(
        ScenarioFilter::from_yaml_file(&p)
            .unwrap()
            .num_scenarios_per_type,
        Some(4)
    );
    let e = ScenarioFilter::from_yaml_file(&dir.path().join("none.yaml")).unwrap_err();
    assert_eq!(e.reason_code(), "io");
}

#[test]
fn shuffle_samples_are_seeded_and_sized() {
    // 20 rows of A; 5 per type with shuffle: 5 distinct rows of A, the same on every run.
    let rows: Vec<_> = (0..20)
        .map(|i| row("l", &format!("a{i:02}"), "A", i * 100))
        .collect();
    let f = ScenarioFilter {
        num_scenarios_per_type: Some(5),
        shuffle: true,
        ..Default::default()
    };
    let a = run(&f, rows.clone());
    let b = run(&f, rows.clone());
    assert_eq!(a, b);
    assert_eq!(a.len(), 5);
    let distinct: std::collections::HashSet<_> = a.iter().map(|r| r.token.clone()).collect();
    assert_eq!(distinct.len(), 5);
    // With n ≥ len the devkit does not sample: equal step keeps everything.
    let f = ScenarioFilter {
        num_scenarios_per_type: Some(50),
        shuffle: true,
        ..Default::default()
    };
    assert_eq!(run(&f, rows.clone()).len(), 20);
    // limit_total with shuffle: exactly the count.
    let f = ScenarioFilter {
        limit_total_scenarios: Some(TotalLimit::Count(7)),
        shuffle: true,
        ..Default::default()
    };
    assert_eq!(run(&f, rows).len(), 7);
}

#[test]
fn apply_reports_the_count_after_each_step() {
    // 7 rows of A, per type 3 → 3 (a0, a2, a4 at 0, 0.2, 0.4 s); 0.3 s threshold → a0, a4.
    let rows: Vec<_> = (0..7)
        .map(|i| row("l", &format!("a{i}"), "A", i * 100))
        .collect();
    let f = ScenarioFilter {
        num_scenarios_per_type: Some(3),
        timestamp_threshold_s: Some(0.3),
        ..Default::default()
    };
    let out = f.apply(rows.into_iter().map(Candidate::from).collect());
    assert_eq!(tokens(&out.rows), ["a0", "a4"]);
    let steps: Vec<(&str, usize)> = out
        .steps
        .iter()
        .map(|s| (s.name.as_str(), s.kept))
        .collect();
    assert_eq!(
        steps,
        [("num_scenarios_per_type", 3), ("timestamp_threshold_s", 2)]
    );
}
