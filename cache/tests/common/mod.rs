//! Shared helpers of the carp-cache integration tests.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use carp_cache::testkit::{TestSource, test_pack, write_fixture};
use carp_cache::{BuildOptions, Partition};
use carp_features::FeatureConfig;
use carp_ingest::mappack::MapPack;

/// A small config so tests stay fast.
pub fn small_config() -> FeatureConfig {
    FeatureConfig {
        history_frames: 5,
        future_steps: 4,
        future_eval_steps: 8,
        num_agents: 6,
        num_static: 3,
        num_map_lanes: 8,
        num_map_polygons: 3,
        points_per_element: 4,
        num_routes: 3,
        route_points: 10,
        route_max_elements: 4,
        num_lon_modes: 4,
        knn_agents: 3,
        knn_map: 5,
        knn_route_points: 2,
        ..FeatureConfig::default()
    }
}

/// The synthetic dataset: 7 logs over two locations, uneven sizes.
pub const LOGS: &[(&str, &str, usize)] = &[
    ("2021.05.12.19.36.12_veh-35_00005_00204", "us-ma-boston", 9),
    ("2021.06.01.10.00.00_veh-12_00100_00300", "us-ma-boston", 4),
    (
        "2021.06.03.12.02.06_veh-35_01000_01200",
        "us-nv-las-vegas-strip",
        12,
    ),
    (
        "2021.07.09.17.19.28_veh-38_00002_00100",
        "us-nv-las-vegas-strip",
        1,
    ),
    ("2021.08.17.14.48.18_veh-45_00500_00600", "us-ma-boston", 6),
    (
        "2021.09.01.08.00.00_veh-50_00010_00110",
        "us-nv-las-vegas-strip",
        7,
    ),
    ("2021.10.05.07.10.46_veh-52_00100_00200", "us-ma-boston", 3),
];

/// Fixture directory with fake DBs, an index file and placeholder map pack files.
pub fn fixture(dir: &Path) -> (TestSource, PathBuf) {
    write_fixture(dir, LOGS).expect("fixture")
}

/// Build options for the fixture.
pub fn options(index: &Path, cache: &Path, shard_size: usize, threads: usize) -> BuildOptions {
    let mut o = BuildOptions::new(index, cache, small_config());
    o.maps_dir = Some(index.parent().unwrap().join("maps"));
    o.shard_size = shard_size;
    o.threads = threads;
    o.partition = Partition::WHOLE;
    o
}

/// Test packs for both locations.
pub fn packs(np: usize) -> BTreeMap<String, MapPack> {
    ["us-ma-boston", "us-nv-las-vegas-strip"]
        .into_iter()
        .map(|l| (l.to_string(), test_pack(l, np)))
        .collect()
}

/// Test pack reader for verify: the location is the file stem.
pub fn read_test_pack(np: usize) -> impl Fn(&Path) -> carp_cache::Result<MapPack> {
    move |p: &Path| Ok(test_pack(&p.file_stem().unwrap().to_string_lossy(), np))
}

/// blake3 of every file under `dir` (relative path → hash), `.progress` excluded.
pub fn tree_hashes(dir: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    fn walk(root: &Path, d: &Path, out: &mut BTreeMap<String, String>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
            if rel.starts_with(".progress") {
                continue;
            }
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.insert(
                    rel,
                    blake3::hash(&std::fs::read(&p).unwrap())
                        .to_hex()
                        .to_string(),
                );
            }
        }
    }
    walk(dir, dir, &mut out);
    out
}
