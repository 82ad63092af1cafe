//! Loader throughput: builds a synthetic cache at the default feature config and times full
//! epochs. Usage: `cargo run --release -p carp-cache --example loader_throughput -- [SAMPLES] [BATCH]`.

use std::collections::BTreeMap;
use std::time::Instant;

use carp_cache::testkit::{test_pack, write_fixture};
use carp_cache::{BuildOptions, Loader, LoaderOptions, build_with};
use carp_features::FeatureConfig;

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let samples = args.first().copied().unwrap_or(20_000);
    let batch = args.get(1).copied().unwrap_or(64);
    let dir = tempfile::tempdir().expect("tempdir");
    let logs: Vec<(String, usize)> = (0..samples.div_ceil(500))
        .map(|i| (format!("log_{i:04}"), 500.min(samples - i * 500)))
        .collect();
    let spec: Vec<(&str, &str, usize)> =
        logs.iter().map(|(n, k)| (n.as_str(), "loc", *k)).collect();
    let (src, index) = write_fixture(dir.path(), &spec).expect("fixture");
    let cache = dir.path().join("cache");
    let cfg = FeatureConfig::default();
    let mut opts = BuildOptions::new(&index, &cache, cfg.clone());
    opts.maps_dir = Some(dir.path().join("maps"));
    let t = Instant::now();
    let rep = build_with(&opts, &src).expect("build");
    println!(
        "built {} samples in {:.2} s, {:.0} bytes/sample",
        rep.samples,
        t.elapsed().as_secs_f64(),
        rep.shard_bytes as f64 / rep.samples as f64
    );
    let packs: BTreeMap<_, _> =
        [("loc".to_string(), test_pack("loc", cfg.points_per_element))].into();
    let lopts = LoaderOptions {
        batch_size: batch,
        prefetch: 8,
        ..Default::default()
    };
    let loader = Loader::open_with_packs(&cache, lopts, packs).expect("open");
    for epoch in 0..3 {
        let t = Instant::now();
        let n: usize = loader
            .iter_epoch(epoch)
            .map(|b| b.expect("batch").size)
            .sum();
        let s = t.elapsed().as_secs_f64();
        println!(
            "epoch {epoch}: {n} samples in {s:.2} s = {:.0} samples/s",
            n as f64 / s
        );
    }
}
