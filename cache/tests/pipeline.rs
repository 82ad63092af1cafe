//! End to end through the real upstream: synth → map pack + index (ingest) → build_cache
//! (features) → verify (incl. deep recomputation) → Loader::open.

use std::path::Path;

use carp_cache::verify::{VerifyOptions, verify};
use carp_cache::{BuildOptions, Loader, LoaderOptions, build_cache, inspect};
use carp_features::FeatureConfig;
use carp_ingest::index::{ScenarioFilter, build_index, write_index};
use carp_ingest::mappack::{MapPack, write_pack};
use carp_synth::{SynthOptions, synth};

const LOCATION: &str = "us-nv-las-vegas-strip";

#[test]
fn synthetic_logs_build_verify_and_load() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = FeatureConfig::default();
    let rep = synth(&SynthOptions {
        out: dir.path().join("synth"),
        seed: 5,
        logs: 1,
        minutes_per_log: 2.0,
        location: LOCATION.into(),
        agent_density: 1.0,
    })
    .unwrap();
    let model = carp_ingest::map::reader::read_map(&rep.gpkg_path, LOCATION, "9.15.1915").unwrap();
    let gpkg_hash = blake3::hash(&std::fs::read(&rep.gpkg_path).unwrap())
        .to_hex()
        .to_string();
    let pack = MapPack::build(&model, cfg.points_per_element, cfg.raster_cell_m, gpkg_hash);
    let cache = dir.path().join("cache");
    std::fs::create_dir_all(cache.join("maps")).unwrap();
    write_pack(&pack, &cache.join("maps").join(format!("{LOCATION}.arrow"))).unwrap();
    let idx = build_index(
        &rep.db_paths,
        &ScenarioFilter::default(),
        cfg.sample_spacing,
    );
    assert!(
        !idx.rows.is_empty(),
        "{:?} {}",
        idx.skipped,
        idx.lidar_pc_rows
    );
    let index = dir.path().join("index.arrow");
    write_index(&idx.rows, &index).unwrap();

    let mut opts = BuildOptions::new(&index, &cache, cfg.clone());
    opts.shard_size = 16;
    let built = build_cache(&opts).unwrap();
    let m = carp_cache::Manifest::read(&cache).unwrap();
    assert_eq!(
        built.samples + built.failures,
        idx.rows.len() as u64,
        "{:#?}",
        m.failures
    );
    assert!(built.samples > 0, "{:#?}", m.failures);

    let v = verify(
        &cache,
        VerifyOptions {
            deep: Some(6),
            seed: 1,
            ..Default::default()
        },
    );
    assert!(v.ok(), "{:#?}", v.problems);
    assert!(v.deep_checked > 0);

    let ins = inspect(&cache).unwrap();
    assert!(ins.bytes_per_sample <= 20_000.0, "{}", ins.bytes_per_sample);
    eprintln!("bytes per sample: {:.0}", ins.bytes_per_sample);

    let l = Loader::open(
        &cache,
        LoaderOptions {
            batch_size: 8,
            ..Default::default()
        },
    )
    .unwrap();
    let n: usize = l.iter().map(|b| b.unwrap().size).sum();
    assert_eq!(n as u64, built.samples);
    let _ = Path::new("");
}
