//! The cache is readable beyond carp: `scripts/read_cache.py` (pyarrow only, written from
//! `docs/shard-schema.md`) rebuilds the delivered tensors of real samples, and every element
//! must equal what carp's [`Loader`] delivers for the same token (floats within 1e-4, masks,
//! indices and modes exactly). The map pack's columns and its zstd/hex raster metadata must
//! decode in Python to carp's values.
//!
//! The cache is built the way `carp ingest` + `carp cache build` do it: synth (1 log × 2 min)
//! → `find_log_dbs` / `build_index` / `write_index` → `resolve_map` / `read_map` /
//! `MapPack::build` / `write_pack` into `CACHE/maps` → `build_cache`.
//!
//! Needs `python3` with `pyarrow` (installed by `scripts/test.sh`); without them the test fails.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use carp_cache::{Batch, BuildOptions, Dims, Loader, LoaderOptions, build_cache};
use carp_features::FeatureConfig;
use carp_ingest::index::{ScenarioFilter, build_index, find_log_dbs, write_index};
use carp_ingest::map::{read_map, resolve_map};
use carp_ingest::mappack::{MapPack, read_pack, write_pack};
use carp_synth::{SynthOptions, synth};
use serde_json::Value;

const LOCATION: &str = "us-nv-las-vegas-strip";
/// Absolute tolerance on delivered floats (Python computes in f64, carp rounds to f32).
const TOL: f64 = 1e-4;

/// synth → index + map packs (as `carp ingest`) → `build_cache`; returns the cache dir.
fn build_real_cache(root: &Path, cfg: &FeatureConfig) -> PathBuf {
    let syn = root.join("synth");
    synth(&SynthOptions {
        out: syn.clone(),
        seed: 9,
        logs: 1,
        minutes_per_log: 2.0,
        location: LOCATION.into(),
        agent_density: 1.0,
    })
    .expect("synth");
    let cache = root.join("cache");
    let dbs = find_log_dbs(&syn.join("data")).expect("find dbs");
    let report = build_index(&dbs, &ScenarioFilter::default(), cfg.sample_spacing);
    assert!(!report.rows.is_empty(), "empty index: {:?}", report.skipped);
    std::fs::create_dir_all(cache.join("maps")).unwrap();
    let index = cache.join("index.arrow");
    write_index(&report.rows, &index).expect("write index");
    let locations: BTreeSet<String> = report.rows.iter().map(|r| r.location.clone()).collect();
    for loc in &locations {
        let src = resolve_map(&syn.join("maps"), loc).expect("resolve map");
        let hash = blake3::hash(&std::fs::read(&src.gpkg).unwrap())
            .to_hex()
            .to_string();
        let model = read_map(&src.gpkg, &src.location, &src.version).expect("read map");
        let pack = MapPack::build(&model, cfg.points_per_element, cfg.raster_cell_m, hash);
        write_pack(&pack, &cache.join("maps").join(format!("{loc}.arrow"))).expect("pack");
    }
    let mut opts = BuildOptions::new(&index, &cache, cfg.clone());
    opts.shard_size = 64;
    let built = build_cache(&opts).expect("build cache");
    assert!(built.samples > 0, "no samples built");
    assert!(
        built.shards >= 2,
        "want several shards, got {}",
        built.shards
    );
    cache
}

/// Runs the Python reader; panics (fails the test) when python3 or pyarrow is missing.
fn run_reader(cache: &Path, tokens: &[String]) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/read_cache.py");
    let mut cmd = Command::new("python3");
    cmd.arg(&script).arg(cache);
    for t in tokens {
        cmd.arg("--token").arg(t);
    }
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 {}: {e}", script.display()));
    assert!(
        out.status.success(),
        "read_cache.py failed ({}); is pyarrow installed (scripts/test.sh)?\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("read_cache.py prints JSON")
}

/// Flattens nested JSON arrays of exactly `shape`, row-major.
fn flatten<'a>(v: &'a Value, shape: &[usize], what: &str, out: &mut Vec<&'a Value>) {
    match shape.split_first() {
        None => out.push(v),
        Some((&n, rest)) => {
            let a = v
                .as_array()
                .unwrap_or_else(|| panic!("{what}: expected an array, got {v}"));
            assert_eq!(a.len(), n, "{what}: length");
            for x in a {
                flatten(x, rest, what, out);
            }
        }
    }
}

fn flat<'a>(sample: &'a Value, name: &str, shape: &[usize]) -> Vec<&'a Value> {
    let v = sample
        .get(name)
        .unwrap_or_else(|| panic!("python output lacks `{name}`"));
    let mut out = Vec::new();
    flatten(v, shape, name, &mut out);
    out
}

/// Slice of sample `b` of a flat batch field with per-sample `shape`.
fn slice<'a, T>(field: &'a [T], b: usize, shape: &[usize]) -> &'a [T] {
    let n: usize = shape.iter().product();
    &field[b * n..(b + 1) * n]
}

struct Cmp<'a> {
    py: &'a Value,
    batch: &'a Batch,
    b: usize,
    token: &'a str,
    compared: usize,
}

impl Cmp<'_> {
    fn floats(&mut self, name: &str, rust: &[f32], shape: &[usize]) {
        let r = slice(rust, self.b, shape);
        let p = flat(self.py, name, shape);
        for (i, (a, v)) in r.iter().zip(&p).enumerate() {
            let v = v
                .as_f64()
                .unwrap_or_else(|| panic!("{name}[{i}]: not a number: {v}"));
            assert!(
                (*a as f64 - v).abs() <= TOL,
                "{}: {name}[{i}] carp {a} python {v}",
                self.token
            );
        }
        self.compared += r.len();
    }

    fn anchor(&mut self) {
        let r = slice(&self.batch.anchor, self.b, &[3]);
        let p = flat(self.py, "anchor", &[3]);
        for (i, (a, v)) in r.iter().zip(&p).enumerate() {
            // float64 end to end, so equal up to serde_json's default float parsing, which is
            // documented as best-effort (within one ulp; exact only with `float_roundtrip`).
            let v = v.as_f64().unwrap_or(f64::NAN);
            assert!(
                (*a - v).abs() <= 2.0 * f64::EPSILON * a.abs().max(1.0),
                "{}: anchor[{i}] carp {a:e} python {v:e}",
                self.token
            );
        }
        self.compared += 3;
    }

    fn bools(&mut self, name: &str, rust: &[bool], shape: &[usize]) {
        let r = slice(rust, self.b, shape);
        let p = flat(self.py, name, shape);
        for (i, (a, v)) in r.iter().zip(&p).enumerate() {
            assert_eq!(Some(*a), v.as_bool(), "{}: {name}[{i}]", self.token);
        }
        self.compared += r.len();
    }

    fn ints(&mut self, name: &str, rust: &[i64], shape: &[usize]) {
        let r = slice(rust, self.b, shape);
        let p = flat(self.py, name, shape);
        for (i, (a, v)) in r.iter().zip(&p).enumerate() {
            assert_eq!(Some(*a), v.as_i64(), "{}: {name}[{i}]", self.token);
        }
        self.compared += r.len();
    }
}

/// Compares every delivered tensor of batch row `b` with the Python sample.
fn compare_sample(py: &Value, batch: &Batch, b: usize, d: &Dims) -> usize {
    use carp_cache::batch::{D_A, D_M};
    let token = batch.tokens[b].as_str();
    assert_eq!(py["token"].as_str(), Some(token));
    assert_eq!(py["location"].as_str(), Some(batch.locations[b].as_str()));
    let mut c = Cmp {
        py,
        batch,
        b,
        token,
        compared: 0,
    };
    c.anchor();
    c.floats("ego_history", &batch.ego_history, &[d.h1, D_A]);
    c.bools("ego_history_mask", &batch.ego_history_mask, &[d.h1]);
    c.floats("ego_future", &batch.ego_future, &[d.t, 3]);
    c.bools("ego_future_mask", &batch.ego_future_mask, &[d.t]);
    c.floats("ego_future_eval", &batch.ego_future_eval, &[d.t10, 3]);
    let fm = &batch.ego_future_eval_mask;
    c.bools("ego_future_eval_mask", fm, &[d.t10]);
    c.floats("agents", &batch.agents, &[d.n, d.h1, D_A]);
    c.bools("agents_mask", &batch.agents_mask, &[d.n, d.h1]);
    c.floats("agents_future", &batch.agents_future, &[d.n, d.t, 3]);
    let am = &batch.agents_future_mask;
    c.bools("agents_future_mask", am, &[d.n, d.t]);
    c.floats("static_objects", &batch.static_objects, &[d.s, D_A]);
    c.bools("static_mask", &batch.static_mask, &[d.s]);
    c.floats("map_lanes", &batch.map_lanes, &[d.m, 3 * d.np, D_M]);
    c.bools("map_lanes_mask", &batch.map_lanes_mask, &[d.m]);
    c.floats("map_polygons", &batch.map_polygons, &[d.p, d.np, D_M]);
    c.bools("map_polygons_mask", &batch.map_polygons_mask, &[d.p]);
    c.floats("routes", &batch.routes, &[d.l, d.r, D_M]);
    c.bools("routes_point_mask", &batch.routes_point_mask, &[d.l, d.r]);
    c.bools("routes_mask", &batch.routes_mask, &[d.l]);
    c.ints("mode_lat", &batch.mode_lat, &[]);
    c.ints("mode_lon", &batch.mode_lon, &[]);
    c.ints("mode", &batch.mode, &[]);
    c.ints("knn_agents", &batch.knn_agents, &[d.t, d.ka]);
    c.bools("knn_agents_mask", &batch.knn_agents_mask, &[d.t, d.ka]);
    c.ints("knn_map", &batch.knn_map, &[d.t, d.km]);
    c.bools("knn_map_mask", &batch.knn_map_mask, &[d.t, d.km]);
    c.compared
}

/// Counts of valid slots of batch row `b`: (agent frames, lanes, polygons, route points).
fn coverage(batch: &Batch, b: usize, d: &Dims) -> [usize; 4] {
    let count = |v: &[bool], shape: &[usize]| slice(v, b, shape).iter().filter(|x| **x).count();
    [
        count(&batch.agents_mask, &[d.n, d.h1]),
        count(&batch.map_lanes_mask, &[d.m]),
        count(&batch.map_polygons_mask, &[d.p]),
        count(&batch.routes_point_mask, &[d.l, d.r]),
    ]
}

/// The map pack columns and raster metadata as decoded by Python equal carp's pack.
fn compare_pack(py: &Value, pack: &MapPack) {
    let n = pack.elements.len();
    assert_eq!(py["elements"].as_u64(), Some(n as u64));
    assert_eq!(py["location"].as_str(), Some(pack.location.as_str()));
    assert_eq!(py["epsg"].as_u64(), Some(pack.epsg as u64));
    assert_eq!(py["origin"][0].as_f64(), Some(pack.origin[0]));
    assert_eq!(py["origin"][1].as_f64(), Some(pack.origin[1]));
    let col = |name: &str| -> &Vec<Value> {
        let a = py[name]
            .as_array()
            .unwrap_or_else(|| panic!("pack `{name}`"));
        assert_eq!(a.len(), n, "pack `{name}` length");
        a
    };
    let ids = |v: &Value| -> Vec<u32> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap() as u32)
            .collect()
    };
    let opt = |v: &Value| v.as_u64().map(|x| x as u32);
    for (i, e) in pack.elements.iter().enumerate() {
        assert_eq!(col("kind")[i].as_u64(), Some(e.kind as u64), "kind {i}");
        assert_eq!(col("fid")[i].as_i64(), Some(e.fid), "fid {i}");
        assert_eq!(col("roadblock_fid")[i].as_i64(), Some(e.roadblock_fid));
        // f32 → Python float is exact, so the f64 values are equal.
        let sp = col("speed_limit_mps")[i].as_f64();
        assert_eq!(sp, e.speed_limit_mps.map(|v| v as f64), "speed {i}");
        let tl = col("has_traffic_light")[i].as_bool();
        assert_eq!(tl, Some(e.has_traffic_light), "traffic light {i}");
        assert_eq!(ids(&col("successors")[i]), e.successors, "successors {i}");
        assert_eq!(ids(&col("predecessors")[i]), e.predecessors, "pred {i}");
        assert_eq!(opt(&col("left_neighbor")[i]), e.left_neighbor, "left {i}");
        assert_eq!(
            opt(&col("right_neighbor")[i]),
            e.right_neighbor,
            "right {i}"
        );
    }
    let r = &py["raster"];
    let cells: u64 = pack.raster.bits.iter().map(|b| b.count_ones() as u64).sum();
    assert!(cells > 0, "carp's raster is empty");
    assert_eq!(r["drivable_cells"].as_u64(), Some(cells), "drivable cells");
    let index_sum: u64 = (0..pack.raster.bits.len() * 8)
        .filter(|&i| pack.raster.bits[i / 8] >> (i % 8) & 1 == 1)
        .map(|i| i as u64)
        .sum();
    assert_eq!(
        r["drivable_index_sum"].as_u64(),
        Some(index_sum),
        "cell positions"
    );
    assert_eq!(r["width"].as_u64(), Some(pack.raster.width as u64));
    assert_eq!(r["height"].as_u64(), Some(pack.raster.height as u64));
    assert_eq!(r["bits_len"].as_u64(), Some(pack.raster.bits.len() as u64));
    assert_eq!(r["cell_m"].as_f64(), Some(pack.raster.cell_m));
    assert_eq!(r["origin"][0].as_f64(), Some(pack.raster.origin[0]));
    assert_eq!(r["origin"][1].as_f64(), Some(pack.raster.origin[1]));
}

#[test]
fn python_reader_rebuilds_loader_tensors() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = FeatureConfig::default();
    let cache = build_real_cache(dir.path(), &cfg);

    let loader = Loader::open(
        &cache,
        LoaderOptions {
            batch_size: 64,
            shuffle: false,
            ..Default::default()
        },
    )
    .expect("open cache");
    let d = loader.dims();
    let batches: Vec<Batch> = loader.iter().map(|b| b.expect("batch")).collect();
    let mut rows: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let mut best: [(usize, String); 4] = Default::default();
    // The anchor heading farthest from the x axis, so the anchor-frame rotation is exercised.
    let mut turned = (0.0f64, String::new());
    for (bi, batch) in batches.iter().enumerate() {
        for b in 0..batch.size {
            let tok = batch.tokens[b].clone();
            let sin = batch.anchor[b * 3 + 2].sin().abs();
            if sin > turned.0 {
                turned = (sin, tok.clone());
            }
            for (k, c) in coverage(batch, b, &d).into_iter().enumerate() {
                if c > best[k].0 {
                    best[k] = (c, tok.clone());
                }
            }
            rows.insert(tok, (bi, b));
        }
    }
    assert!(
        best.iter().all(|(c, _)| *c > 0),
        "no sample has agents, lanes, polygons and routes: {best:?}"
    );
    assert!(
        turned.0 > 0.3,
        "every anchor heading is near 0 or pi: the rotation is untested (try another synth seed)"
    );
    // The first and last samples, the most turned one and the richest one per tensor family.
    let mut tokens: Vec<String> = vec![batches[0].tokens[0].clone()];
    let last = batches.last().unwrap();
    tokens.push(last.tokens[last.size - 1].clone());
    for t in best.iter().map(|b| &b.1).chain([&turned.1]) {
        if !tokens.contains(t) {
            tokens.push(t.clone());
        }
    }

    let py = run_reader(&cache, &tokens);
    let samples = py["samples"].as_array().expect("samples");
    assert_eq!(samples.len(), tokens.len());
    let mut compared = 0;
    for (t, s) in tokens.iter().zip(samples) {
        let (bi, b) = rows[t];
        compared += compare_sample(s, &batches[bi], b, &d);
    }
    let per_sample = d.h1 * 11
        + d.t * 4
        + d.t10 * 4
        + d.n * d.h1 * 11
        + d.n * d.t * 4
        + d.s * 11
        + d.m * (3 * d.np * 9 + 1)
        + d.p * (d.np * 9 + 1)
        + d.l * d.r * 10
        + d.l
        + 3
        + 2 * d.t * (d.ka + d.km)
        + 3;
    assert_eq!(
        compared,
        per_sample * tokens.len(),
        "every element compared"
    );

    let pack = read_pack(&cache.join("maps").join(format!("{LOCATION}.arrow"))).unwrap();
    compare_pack(&py["map_packs"][LOCATION], &pack);
}
