//! Loader: shapes, coverage per epoch, seeded order, drop_last, hand-computed expansion.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use carp_cache::batch::{D_A, D_M, EGO_CATEGORY};
use carp_cache::loader::{EGO_LENGTH_M, EGO_WIDTH_M};
use carp_cache::source::{SampleSource, SourceFailure};
use carp_cache::testkit::{TestSource, test_pack};
use carp_cache::{Batch, Dims, Loader, LoaderOptions, build_with};
use carp_features::{FeatureConfig, Sample};
use carp_ingest::index::IndexRow;
use carp_ingest::mappack::{ElementKind, MapElement};
use common::*;

fn open(cache: &Path, opts: LoaderOptions) -> Loader {
    Loader::open_with_packs(cache, opts, packs(small_config().points_per_element)).unwrap()
}

fn epoch_tokens(l: &Loader, epoch: u64) -> Vec<String> {
    l.iter_epoch(epoch)
        .flat_map(|b| b.unwrap().tokens)
        .collect()
}

fn built() -> (tempfile::TempDir, TestSource, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let (src, index) = fixture(dir.path());
    let cache = dir.path().join("cache");
    build_with(&options(&index, &cache, 4, 2), &src).unwrap();
    (dir, src, cache)
}

fn check_shapes(b: &Batch, d: &Dims) {
    let n = b.size;
    assert_eq!(b.tokens.len(), n);
    assert_eq!(b.anchor.len(), n * 3);
    assert_eq!(b.ego_history.len(), n * d.h1 * D_A);
    assert_eq!(b.ego_history_mask.len(), n * d.h1);
    assert_eq!(b.ego_future.len(), n * d.t * 3);
    assert_eq!(b.ego_future_mask.len(), n * d.t);
    assert_eq!(b.ego_future_eval.len(), n * d.t10 * 3);
    assert_eq!(b.ego_future_eval_mask.len(), n * d.t10);
    assert_eq!(b.agents.len(), n * d.n * d.h1 * D_A);
    assert_eq!(b.agents_mask.len(), n * d.n * d.h1);
    assert_eq!(b.agents_future.len(), n * d.n * d.t * 3);
    assert_eq!(b.agents_future_mask.len(), n * d.n * d.t);
    assert_eq!(b.static_objects.len(), n * d.s * D_A);
    assert_eq!(b.static_mask.len(), n * d.s);
    assert_eq!(b.map_lanes.len(), n * d.m * 3 * d.np * D_M);
    assert_eq!(b.map_lanes_mask.len(), n * d.m);
    assert_eq!(b.map_polygons.len(), n * d.p * d.np * D_M);
    assert_eq!(b.map_polygons_mask.len(), n * d.p);
    assert_eq!(b.routes.len(), n * d.l * d.r * D_M);
    assert_eq!(b.routes_point_mask.len(), n * d.l * d.r);
    assert_eq!(b.routes_mask.len(), n * d.l);
    assert_eq!(
        (b.mode_lat.len(), b.mode_lon.len(), b.mode.len()),
        (n, n, n)
    );
    assert_eq!(b.knn_agents.len(), n * d.t * d.ka);
    assert_eq!(b.knn_agents_mask.len(), n * d.t * d.ka);
    assert_eq!(b.knn_map.len(), n * d.t * d.km);
    assert_eq!(b.knn_map_mask.len(), n * d.t * d.km);
}

#[test]
fn batches_have_spec_shapes_and_cover_every_sample_once() {
    let (_d, src, cache) = built();
    let opts = LoaderOptions {
        batch_size: 5,
        seed: 3,
        shuffle: true,
        prefetch: 2,
        drop_last: false,
        epoch: 0,
    };
    let l = open(&cache, opts);
    let d = Dims::from_config(&small_config());
    assert_eq!(l.dims(), d);
    let total: usize = LOGS.iter().map(|x| x.2).sum();
    let batches: Vec<Batch> = l.iter().map(|b| b.unwrap()).collect();
    assert_eq!(batches.len(), total.div_ceil(5));
    assert_eq!(l.batches_per_epoch(), batches.len());
    for b in &batches {
        check_shapes(b, &d);
    }
    assert_eq!(batches.last().unwrap().size, total % 5);
    let mut seen: Vec<String> = batches.iter().flat_map(|b| b.tokens.clone()).collect();
    seen.sort();
    let mut want: Vec<String> = src.rows.iter().map(|r| r.token.clone()).collect();
    want.sort();
    assert_eq!(seen, want);
    // drop_last drops the partial batch.
    let l2 = open(
        &cache,
        LoaderOptions {
            drop_last: true,
            ..opts
        },
    );
    assert_eq!(epoch_tokens(&l2, 0).len(), total / 5 * 5);
}

#[test]
fn order_depends_on_seed_and_epoch_only() {
    let (_d, _src, cache) = built();
    let opts = LoaderOptions {
        batch_size: 4,
        seed: 11,
        ..LoaderOptions::default()
    };
    let a = epoch_tokens(&open(&cache, opts), 0);
    let b = epoch_tokens(
        &open(
            &cache,
            LoaderOptions {
                prefetch: 1,
                ..opts
            },
        ),
        0,
    );
    assert_eq!(a, b);
    let c = epoch_tokens(&open(&cache, LoaderOptions { seed: 12, ..opts }), 0);
    assert_ne!(a, c);
    let e1 = epoch_tokens(&open(&cache, opts), 1);
    assert_ne!(a, e1);
    // No shuffle = manifest order (log ordinal, then timestamp).
    let plain = epoch_tokens(
        &open(
            &cache,
            LoaderOptions {
                shuffle: false,
                ..opts
            },
        ),
        0,
    );
    let m = carp_cache::Manifest::read(&cache).unwrap();
    assert_eq!(plain[0], m.shards[0].first_token);
    assert_eq!(plain.last().unwrap(), &m.shards.last().unwrap().last_token);
}

/// A source producing one hand-made sample: anchor (10, 20, π/2), lane 0 selected.
struct HandSource(TestSource);

impl SampleSource for HandSource {
    fn read_index(&self, p: &Path) -> carp_cache::Result<Vec<IndexRow>> {
        self.0.read_index(p)
    }
    fn compute_log(
        &self,
        db: &Path,
        rows: &[IndexRow],
        cfg: &FeatureConfig,
        maps: &Path,
    ) -> Result<Vec<Result<Sample, SourceFailure>>, SourceFailure> {
        let mut out = self.0.compute_log(db, rows, cfg, maps)?;
        for s in out.iter_mut().flatten() {
            s.id.anchor = [10.0, 20.0, std::f64::consts::FRAC_PI_2];
            s.ego_history_valid[0] = true;
            s.ego_history[..5].copy_from_slice(&[1.0, 2.0, 0.5, 3.0, -1.0]);
            s.map_lane_ids[0] = 0;
            s.map_lane_traffic_light[0] = 2;
            s.map_lane_on_route[0] = true;
        }
        Ok(out)
    }
}

#[test]
fn expanded_channels_match_hand_computation() {
    let dir = tempfile::tempdir().unwrap();
    let (src, index) =
        carp_cache::testkit::write_fixture(dir.path(), &[("only_log", "us-ma-boston", 1)]).unwrap();
    let cache = dir.path().join("cache");
    build_with(&options(&index, &cache, 4, 1), &HandSource(src)).unwrap();
    let cfg = small_config();
    let mut pack = test_pack("us-ma-boston", cfg.points_per_element);
    // Lane 0: centre along +x at y = 25, boundaries at y = 26.5 / 23.5, 13.4 m/s.
    pack.elements[0] = MapElement {
        id: 0,
        fid: 1,
        kind: ElementKind::Lane,
        roadblock_fid: 1,
        center: vec![[10.0, 25.0], [12.0, 25.0], [14.0, 25.0], [16.0, 25.0]],
        left: vec![[10.0, 26.5], [12.0, 26.5], [14.0, 26.5], [16.0, 26.5]],
        right: vec![[10.0, 23.5], [12.0, 23.5], [14.0, 23.5], [16.0, 23.5]],
        speed_limit_mps: Some(13.4),
        has_traffic_light: false,
        successors: vec![],
        predecessors: vec![],
        left_neighbor: None,
        right_neighbor: None,
    };
    let packs: BTreeMap<_, _> = [("us-ma-boston".to_string(), pack)].into_iter().collect();
    let l = Loader::open_with_packs(
        &cache,
        LoaderOptions {
            batch_size: 1,
            ..Default::default()
        },
        packs,
    )
    .unwrap();
    let b = l.iter().next().unwrap().unwrap();
    let close = |a: f32, e: f32| assert!((a - e).abs() < 1e-5, "{a} vs {e}");
    // Ego frame 0: x, y, cos 0.5, sin 0.5, vx, vy, length, width, t = (0 − 4)·0.1, category.
    let want = [
        1.0,
        2.0,
        0.877_582_6,
        0.479_425_55,
        3.0,
        -1.0,
        EGO_LENGTH_M,
        EGO_WIDTH_M,
        -0.4,
        EGO_CATEGORY,
    ];
    for (a, e) in b.ego_history[..D_A].iter().zip(want) {
        close(*a, e);
    }
    // Present frame has t = 0.
    close(b.ego_history[4 * D_A + 8], 0.0);
    // Lane point 0: location (10, 25) − anchor (10, 20) = (0, 5), rotated by −π/2 → (5, 0).
    // Heading east (+x) in the location frame → −π/2 in the anchor frame: cos 0, sin −1.
    let p0 = &b.map_lanes[..D_M];
    for (a, e) in p0
        .iter()
        .zip([5.0, 0.0, 0.0, -1.0, 13.4, 0.0, 2.0, 1.0, 1.0])
    {
        close(*a, e);
    }
    // Point 3 of the centre: (16, 25) → (5, −6).
    close(b.map_lanes[3 * D_M], 5.0);
    close(b.map_lanes[3 * D_M + 1], -6.0);
    // Left boundary point 0 (row Np of the element): (10, 26.5) → (6.5, 0).
    let np = cfg.points_per_element;
    close(b.map_lanes[np * D_M], 6.5);
    close(b.map_lanes[np * D_M + 1], 0.0);
    assert!(b.map_lanes_mask[0]);
}

#[test]
fn shuffled_batches_mix_logs() {
    let (_d, src, cache) = built();
    let log_of: BTreeMap<String, String> = src
        .rows
        .iter()
        .map(|r| (r.token.clone(), r.log_name.clone()))
        .collect();
    let opts = LoaderOptions {
        batch_size: 8,
        seed: 5,
        ..LoaderOptions::default()
    };
    let mixed = open(&cache, opts)
        .iter()
        .map(|b| b.unwrap())
        .filter(|b| {
            let logs: std::collections::BTreeSet<&String> =
                b.tokens.iter().map(|t| &log_of[t]).collect();
            logs.len() > 1
        })
        .count();
    assert!(mixed >= 3, "{mixed}");
    // Without shuffling the order is the manifest order: (log name, timestamp, token).
    let plain = open(
        &cache,
        LoaderOptions {
            shuffle: false,
            batch_size: 1,
            ..opts
        },
    );
    let tokens: Vec<String> = plain.iter().flat_map(|b| b.unwrap().tokens).collect();
    let mut sorted = src.rows.clone();
    sorted.sort_by(|a, b| {
        (&a.log_name, a.timestamp_us, &a.token).cmp(&(&b.log_name, b.timestamp_us, &b.token))
    });
    let want: Vec<String> = sorted.into_iter().map(|r| r.token).collect();
    assert_eq!(tokens, want);
}

#[test]
fn shuffled_batches_carry_the_stored_rows() {
    let (_d, src, cache) = built();
    let cfg = small_config();
    let layout = carp_cache::schema::Layout::new(&cfg);
    // Expected: every sample recomputed by the source and quantised, keyed by token.
    let want: BTreeMap<String, Sample> = src
        .rows
        .iter()
        .map(|r| {
            let s = carp_cache::testkit::sample_for(r, &cfg);
            (
                r.token.clone(),
                carp_cache::encode::quantize_sample(&s, &layout).unwrap(),
            )
        })
        .collect();
    let d = Dims::from_config(&cfg);
    let l = open(
        &cache,
        LoaderOptions {
            batch_size: 3,
            seed: 9,
            ..LoaderOptions::default()
        },
    );
    let mut n = 0;
    for b in l.iter() {
        let b = b.unwrap();
        for (i, t) in b.tokens.iter().enumerate() {
            let s = &want[t];
            let fut = d.t * 3;
            assert_eq!(
                &b.ego_future[i * fut..(i + 1) * fut],
                s.ego_future.as_slice()
            );
            let am = d.n * d.h1;
            assert_eq!(
                &b.agents_mask[i * am..(i + 1) * am],
                s.agents_history_valid.as_slice()
            );
            assert_eq!(b.mode[i], s.mode as i64);
            assert_eq!(&b.anchor[i * 3..i * 3 + 3], s.id.anchor.as_slice());
            // Agent x channel = stored x for every slot and frame.
            for k in 0..am {
                assert_eq!(b.agents[(i * am + k) * D_A], s.agents_history[k * 5]);
            }
            n += 1;
        }
    }
    assert_eq!(n, src.rows.len());
}

#[test]
fn parts_split_the_epoch_draw_sequence() {
    let (_d, _src, cache) = built();
    let opts = LoaderOptions {
        batch_size: 3,
        seed: 5,
        ..LoaderOptions::default()
    };
    let l = open(&cache, opts);
    let whole: Vec<Batch> = l.iter_epoch(2).map(|b| b.unwrap()).collect();
    let whole_tokens: Vec<String> = whole.iter().flat_map(|b| b.tokens.clone()).collect();
    let n = whole_tokens.len();
    let count = 3;
    for drop_last in [false, true] {
        let l = l.with_options(LoaderOptions { drop_last, ..opts }).unwrap();
        let mut lens = Vec::new();
        for index in 0..count {
            let part = carp_cache::Partition { index, count };
            let batches: Vec<Batch> = l.iter_epoch_part(2, part).map(|b| b.unwrap()).collect();
            assert_eq!(batches.len() as u64, l.part_batches(part));
            let got: Vec<String> = batches.iter().flat_map(|b| b.tokens.clone()).collect();
            assert_eq!(got.len() as u64, l.part_len(part));
            lens.push(got.len());
            // Part `index` holds draw positions index, index + count, ... of the whole epoch.
            let keep = if drop_last { n / count * count } else { n };
            let want: Vec<String> = (index..keep)
                .step_by(count)
                .map(|p| whole_tokens[p].clone())
                .collect();
            if drop_last {
                let full = want.len() / 3 * 3;
                assert_eq!(got, want[..full]);
            } else {
                assert_eq!(got, want);
            }
            // Sample tensors equal the whole epoch's for the same token.
            let (b, p) = (&batches[0], index);
            assert_eq!(
                b.anchor[..3],
                whole[p / 3].anchor[(p % 3) * 3..(p % 3) * 3 + 3]
            );
        }
        if drop_last {
            assert!(lens.iter().all(|&x| x == lens[0]), "{lens:?}");
        } else {
            assert_eq!(lens.iter().sum::<usize>(), n);
        }
    }
    assert!(
        l.with_options(LoaderOptions {
            batch_size: 0,
            ..opts
        })
        .is_err()
    );
}
