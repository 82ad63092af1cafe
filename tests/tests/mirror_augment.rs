//! The transition stage's mirror augmentation (`training.mirror_prob`, `carp_train::augment`) on
//! a real cache built from a generated log: before and after mirroring, each lane's left boundary
//! lies to the left of its centre line's direction and the right one to the right, each map
//! point's heading channels point along its polyline, and each moving agent's heading channels
//! point along its motion between history frames. These are geometric facts of the scene, so
//! they hold in a mirrored world only if the right channels changed sign and the boundaries
//! traded places.

use std::path::Path;

use carp_cache::batch::{D_A, D_M};
use carp_cache::{Batch, BuildOptions, Dims, Loader, LoaderOptions, build_cache};
use carp_features::FeatureConfig;
use carp_ingest::index::{ScenarioFilter, build_index, write_index};
use carp_ingest::map::{discover_maps, read_map};
use carp_ingest::mappack::{MapPack, write_pack};
use carp_train::augment::mirror_sample;

fn batches(out: &Path, cfg: &FeatureConfig) -> Vec<Batch> {
    let rep = carp_synth::synth(&carp_synth::SynthOptions {
        out: out.join("synth"),
        seed: 5,
        logs: 1,
        minutes_per_log: 2.0,
        location: "us-nv-las-vegas-strip".into(),
        agent_density: 1.0,
    })
    .unwrap();
    let idx = build_index(&rep.db_paths, &ScenarioFilter::default(), 10);
    assert!(!idx.rows.is_empty());
    let c = out.join("cache");
    std::fs::create_dir_all(c.join("maps")).unwrap();
    write_index(&idx.rows, &c.join("index.arrow")).unwrap();
    let src = &discover_maps(&out.join("synth").join("maps")).unwrap()[0];
    let model = read_map(&src.gpkg, &src.location, &src.version).unwrap();
    let pack = MapPack::build(
        &model,
        cfg.points_per_element,
        cfg.raster_cell_m,
        "x".into(),
    );
    write_pack(
        &pack,
        &c.join("maps").join(format!("{}.arrow", src.location)),
    )
    .unwrap();
    let r = build_cache(&BuildOptions::new(c.join("index.arrow"), &c, cfg.clone())).unwrap();
    assert_eq!(r.failures, 0);
    let loader = Loader::open(
        &c,
        LoaderOptions {
            batch_size: 8,
            shuffle: false,
            drop_last: false,
            ..LoaderOptions::default()
        },
    )
    .unwrap();
    loader.iter().map(|b| b.unwrap()).collect()
}

/// Counts of the geometric checks that held and that were made.
#[derive(Default, Debug)]
struct Tally {
    sides_ok: usize,
    sides: usize,
    map_heading_ok: usize,
    map_heading: usize,
    agent_heading_ok: usize,
    agent_heading: usize,
}

fn cross(a: (f32, f32), b: (f32, f32)) -> f32 {
    a.0 * b.1 - a.1 * b.0
}

fn check(b: &Batch, d: &Dims, t: &mut Tally) {
    let np = d.np;
    // Lanes [B, M, 3 Np, D_m]: centre, left, right.
    for lane in b.map_lanes.chunks_exact(3 * np * D_M) {
        for k in 0..np {
            let c = &lane[k * D_M..(k + 1) * D_M];
            let l = &lane[(np + k) * D_M..(np + k + 1) * D_M];
            let r = &lane[(2 * np + k) * D_M..(2 * np + k + 1) * D_M];
            if c[8] < 0.5 || l[8] < 0.5 || r[8] < 0.5 {
                continue;
            }
            let dir = (c[2], c[3]);
            let to_l = cross(dir, (l[0] - c[0], l[1] - c[1]));
            let to_r = cross(dir, (r[0] - c[0], r[1] - c[1]));
            if to_l.abs() > 0.3 && to_r.abs() > 0.3 {
                t.sides += 1;
                t.sides_ok += usize::from(to_l > 0.0 && to_r < 0.0);
            }
            if k + 1 < np {
                let n = &lane[(k + 1) * D_M..(k + 2) * D_M];
                let step = (n[0] - c[0], n[1] - c[1]);
                let len = (step.0 * step.0 + step.1 * step.1).sqrt();
                if n[8] > 0.5 && len > 0.5 {
                    t.map_heading += 1;
                    let cos = (step.0 * dir.0 + step.1 * dir.1) / len;
                    t.map_heading_ok += usize::from(cos > 0.9);
                }
            }
        }
    }
    // Agents [B, N, H1, D_a]: the heading against the motion from one frame to the next.
    for agent in b.agents.chunks_exact(d.h1 * D_A) {
        for f in 0..d.h1 - 1 {
            let a = &agent[f * D_A..(f + 1) * D_A];
            let n = &agent[(f + 1) * D_A..(f + 2) * D_A];
            let step = (n[0] - a[0], n[1] - a[1]);
            let len = (step.0 * step.0 + step.1 * step.1).sqrt();
            let speed = (n[4] * n[4] + n[5] * n[5]).sqrt();
            if len > 0.3 && speed > 2.0 && (n[6] > 0.0) {
                t.agent_heading += 1;
                let cos = (step.0 * n[2] + step.1 * n[3]) / len;
                let vcos = (step.0 * n[4] + step.1 * n[5]) / (len * speed);
                t.agent_heading_ok += usize::from(cos > 0.9 && vcos > 0.9);
            }
        }
    }
}

fn share(ok: usize, n: usize) -> f64 {
    ok as f64 / n.max(1) as f64
}

#[test]
fn mirrored_samples_keep_the_scene_geometry() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = FeatureConfig::default();
    let d = Dims::from_config(&cfg);
    let bs = batches(dir.path(), &cfg);
    let (mut before, mut after) = (Tally::default(), Tally::default());
    for b in &bs {
        check(b, &d, &mut before);
        let mut m = b.clone();
        for i in 0..m.size {
            mirror_sample(&mut m, &d, i);
        }
        check(&m, &d, &mut after);
        // Mirroring keeps every distance: the ego-frame x of everything is unchanged.
        for (x, y) in b.agents.chunks_exact(D_A).zip(m.agents.chunks_exact(D_A)) {
            assert_eq!(x[0], y[0]);
            assert_eq!(x[1], -y[1]);
        }
    }
    assert!(
        before.sides > 500 && before.map_heading > 500 && before.agent_heading > 50,
        "too few checks: {before:?}"
    );
    eprintln!("before {before:?}\nafter {after:?}");
    // The same scene geometry in the mirrored world, check for check.
    assert_eq!(before.sides, after.sides);
    assert_eq!(before.map_heading, after.map_heading);
    assert_eq!(before.agent_heading, after.agent_heading);
    for (what, ok, n) in [
        ("left/right boundary sides", after.sides_ok, after.sides),
        ("map heading", after.map_heading_ok, after.map_heading),
        ("agent heading", after.agent_heading_ok, after.agent_heading),
    ] {
        assert!(share(ok, n) > 0.98, "mirrored {what}: {ok} of {n}");
    }
    assert!(share(before.sides_ok, before.sides) > 0.98, "{before:?}");
    assert!(
        share(before.map_heading_ok, before.map_heading) > 0.98,
        "{before:?}"
    );
    assert!(
        share(before.agent_heading_ok, before.agent_heading) > 0.98,
        "{before:?}"
    );
}
