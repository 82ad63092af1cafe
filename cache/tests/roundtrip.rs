//! Encode/decode round trip, quantisation by hand, and bytes per sample.

use std::path::Path;

use carp_cache::encode::{decode_batch, encode_samples, quantize_sample};
use carp_cache::schema::Layout;
use carp_cache::shard::{ipc_bytes, read_ipc};
use carp_cache::testkit::{sample_for, test_rows};
use carp_features::FeatureConfig;

#[test]
fn round_trip_equals_quantised_sample() {
    let cfg = FeatureConfig::default();
    let l = Layout::new(&cfg);
    let rows = test_rows(Path::new("/nonexistent"), &[("log_a", "loc", 20)]);
    let samples: Vec<_> = rows.iter().map(|r| sample_for(r, &cfg)).collect();
    let batch = encode_samples(&samples, &l).unwrap();
    let bytes = ipc_bytes(&[batch], Path::new("mem")).unwrap();
    let back = read_ipc(&bytes, Path::new("mem")).unwrap();
    let decoded = decode_batch(&back[0], &l, Path::new("mem")).unwrap();
    assert_eq!(decoded.len(), samples.len());
    for (s, d) in samples.iter().zip(&decoded) {
        let q = quantize_sample(s, &l).unwrap();
        assert_eq!(&q, d);
        // Quantisation error bounds (independent of the codec): positions ≤ 5 mm.
        for (a, b) in s.ego_history.iter().zip(&d.ego_history).step_by(5) {
            assert!((a - b).abs() <= 0.005 + 1e-6, "{a} vs {b}");
        }
    }
    // Idempotent: re-encoding the decoded samples gives the same bytes.
    let again = ipc_bytes(&[encode_samples(&decoded, &l).unwrap()], Path::new("mem")).unwrap();
    assert_eq!(again, bytes);
}

#[test]
fn quantisation_by_hand() {
    let cfg = FeatureConfig::default();
    let l = Layout::new(&cfg);
    let rows = test_rows(Path::new("/x"), &[("log_a", "loc", 1)]);
    let mut s = sample_for(&rows[0], &cfg);
    s.ego_history[0] = 1.234; // x → 123 cm
    s.ego_history[1] = -0.025; // f32 −0.0250000004 → round(−2.50000004) = −3 cm
    s.ego_history[2] = 3.5; // heading wraps to 3.5 − 2π = −2.78318… → −27832 → −2.7832
    s.ego_history[3] = 12.345; // vx → 1235 cm/s (12.345 f32 is 12.3450003)
    let q = quantize_sample(&s, &l).unwrap();
    assert_eq!(q.ego_history[0], 1.23);
    assert_eq!(q.ego_history[1], -0.03);
    assert_eq!(q.ego_history[2], -2.7832);
    assert_eq!(q.ego_history[3], 12.35);
    // Out of range position is refused with the column named.
    s.agents_history[0] = 400.0;
    s.agents_history_valid[0] = true;
    let e = quantize_sample(&s, &l).unwrap_err().to_string();
    assert!(e.contains("agents_history") && e.contains("400"), "{e}");
    s.agents_history[0] = f32::NAN;
    let e = encode_samples(&[s], &l).unwrap_err().to_string();
    assert!(e.contains("agents_history") && e.contains("NaN"), "{e}");
}

#[test]
fn bytes_per_sample_within_target_with_all_agents() {
    let cfg = FeatureConfig::default();
    let l = Layout::new(&cfg);
    let rows = test_rows(Path::new("/x"), &[("log_b", "loc", 256)]);
    // Force every agent slot valid over the whole history (worst case for size).
    let samples: Vec<_> = rows
        .iter()
        .map(|r| {
            let mut s = sample_for(r, &cfg);
            let full = sample_for(&rows[0], &cfg);
            s.agents_history_valid = vec![true; cfg.num_agents * cfg.history_frames];
            s.agents_history = (0..s.agents_history.len())
                .map(|i| full.ego_history[i % full.ego_history.len()] + (i / 105) as f32 * 0.5)
                .collect();
            s
        })
        .collect();
    let bytes = ipc_bytes(&[encode_samples(&samples, &l).unwrap()], Path::new("mem")).unwrap();
    let per = bytes.len() as f64 / samples.len() as f64;
    assert!(per <= 20_000.0, "{per} bytes per sample");
}

// The literals are stored (quantised) headings, not approximations of π.
#[allow(clippy::approx_constant)]
#[test]
fn headings_at_the_wrap_boundary_reencode_identically() {
    let cfg = FeatureConfig::default();
    let l = Layout::new(&cfg);
    let rows = test_rows(Path::new("/x"), &[("log_c", "loc", 1)]);
    let mut s = sample_for(&rows[0], &cfg);
    let pi = std::f32::consts::PI;
    // (input, stored value / 1e4): π → round(31415.93) = 31416; 7.0 wraps to 7 − 2π.
    let cases = [
        (pi, 3.1416),
        (-pi, -3.1416),
        (3.14159, 3.1416),
        (-3.1416, -3.1416),
        (7.0, 0.7168),
    ];
    for (k, (h, _)) in cases.iter().enumerate() {
        s.ego_history[k * 5 + 2] = *h;
    }
    let q = quantize_sample(&s, &l).unwrap();
    let qq = quantize_sample(&q, &l).unwrap();
    assert_eq!(q, qq);
    for (k, (_, want)) in cases.iter().enumerate() {
        assert_eq!(q.ego_history[k * 5 + 2], *want as f32, "case {k}");
    }
}
