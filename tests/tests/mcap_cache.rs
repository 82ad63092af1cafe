//! MCAP round trip at the feature level: a generated nuPlan-format log exported to an MCAP
//! recording, ingested back and cached gives the same features as the cache built from the DB,
//! compared sample by sample on the delivered tensors.

use carp_cache::{Batch, BuildOptions, Loader, LoaderOptions, build_cache};
use carp_features::FeatureConfig;
use carp_ingest::index::{ScenarioFilter, build_index, write_index};
use carp_ingest::map::{discover_maps, read_map};
use carp_ingest::mappack::{MapPack, write_pack};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn build(log_file: &Path, gpkg_dir: &Path, out: &Path) -> BTreeMap<String, (Batch, usize)> {
    let cfg = FeatureConfig::default();
    let idx = build_index(&[log_file.to_path_buf()], &ScenarioFilter::default(), 10);
    assert!(idx.skipped.is_empty(), "{:?}", idx.skipped);
    assert!(!idx.rows.is_empty());
    std::fs::create_dir_all(out.join("maps")).unwrap();
    write_index(&idx.rows, &out.join("index.arrow")).unwrap();
    let src = &discover_maps(gpkg_dir).unwrap()[0];
    let model = read_map(&src.gpkg, &src.location, &src.version).unwrap();
    let pack = MapPack::build(
        &model,
        cfg.points_per_element,
        cfg.raster_cell_m,
        "x".into(),
    );
    write_pack(
        &pack,
        &out.join("maps").join(format!("{}.arrow", src.location)),
    )
    .unwrap();
    let r = build_cache(&BuildOptions::new(out.join("index.arrow"), out, cfg)).unwrap();
    let m = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&m).unwrap();
    assert_eq!(r.failures, 0, "{}: {}", log_file.display(), v["failures"]);
    let loader = Loader::open(
        out,
        LoaderOptions {
            batch_size: 1,
            shuffle: false,
            ..LoaderOptions::default()
        },
    )
    .unwrap();
    loader
        .iter()
        .map(|b| {
            let b = b.unwrap();
            (b.tokens[0].clone(), (b, 0))
        })
        .collect()
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn mcap_recording_caches_to_the_same_features_as_the_db() {
    let tmp = tempfile::tempdir().unwrap();
    let rep = carp_synth::synth(&carp_synth::SynthOptions {
        out: tmp.path().join("synth"),
        seed: 5,
        logs: 1,
        minutes_per_log: 2.0,
        location: "us-nv-las-vegas-strip".into(),
        agent_density: 1.0,
    })
    .unwrap();
    let db = rep.db_paths[0].clone();
    let log = carp_ingest::log::read_log(&db).unwrap();
    let mcap: PathBuf = tmp.path().join(format!("{}.mcap", log.meta.log_name));
    carp_ingest::mcap::export_log_mcap(&log, None, 0..log.frames.len(), &mcap).unwrap();
    let maps = tmp.path().join("synth").join("maps");

    let from_db = build(&db, &maps, &tmp.path().join("cache-db"));
    let from_mcap = build(&mcap, &maps, &tmp.path().join("cache-mcap"));
    assert_eq!(
        from_db.keys().collect::<Vec<_>>(),
        from_mcap.keys().collect::<Vec<_>>(),
        "same samples"
    );
    // One quantisation step (1 cm, 1e-4 rad, 1 cm/s) is the most a last-bit float difference
    // from the JSON round trip can move a stored value.
    let tol = 0.0101;
    for ((tok, (a, _)), (b, _)) in from_db.iter().zip(from_mcap.values()) {
        assert_eq!(a.ego_history_mask, b.ego_history_mask, "{tok}");
        assert_eq!(a.agents_mask, b.agents_mask, "{tok}");
        assert_eq!(a.map_lanes_mask, b.map_lanes_mask, "{tok}");
        assert_eq!(a.routes_mask, b.routes_mask, "{tok}");
        assert_eq!(
            (a.mode_lat.clone(), a.mode_lon.clone()),
            (b.mode_lat.clone(), b.mode_lon.clone()),
            "{tok}"
        );
        assert_eq!(a.knn_agents, b.knn_agents, "{tok}");
        assert_eq!(a.knn_map, b.knn_map, "{tok}");
        for (name, x, y) in [
            ("ego_history", &a.ego_history, &b.ego_history),
            ("ego_future", &a.ego_future, &b.ego_future),
            ("agents", &a.agents, &b.agents),
            ("agents_future", &a.agents_future, &b.agents_future),
            ("map_lanes", &a.map_lanes, &b.map_lanes),
            ("routes", &a.routes, &b.routes),
        ] {
            let d = max_diff(x, y);
            assert!(d <= tol, "{tok}: {name} differs by {d}");
        }
    }
}
