//! Deterministic synthetic samples, map packs and a [`SampleSource`] for tests of the cache
//! (and of downstream crates) without upstream feature computation.
//!
//! Samples have realistic masks: a random number of valid agents (each visible over a suffix
//! of the history), zero padding, map ids drawn from a test pack (lanes then polygons), routes
//! with a valid prefix and modes consistent with them, KNN indices among valid slots.

use std::collections::BTreeSet;
use std::path::Path;

use carp_features::sample::NO_ELEMENT;
use carp_features::{FeatureConfig, Sample, SampleId};
use carp_ingest::index::IndexRow;
use carp_ingest::mappack::{ElementKind, MapElement, MapPack};

use crate::error::Result;
use crate::schema::Layout;
use crate::source::{SampleSource, SourceFailure};

pub use crate::rng::Rng;

/// Lane-like elements in [`test_pack`].
pub const TEST_PACK_LANES: usize = 120;
/// Polygon elements in [`test_pack`].
pub const TEST_PACK_POLYGONS: usize = 30;

/// A deterministic map pack: [`TEST_PACK_LANES`] straight lanes/connectors then
/// [`TEST_PACK_POLYGONS`] square polygons, `np` points each, within ±200 m of the origin.
pub fn test_pack(location: &str, np: usize) -> MapPack {
    let mut rng = Rng::new(seed_of(location));
    let mut elements = Vec::new();
    for i in 0..TEST_PACK_LANES + TEST_PACK_POLYGONS {
        let lane = i < TEST_PACK_LANES;
        let (x0, y0) = (rng.range(-200.0, 200.0), rng.range(-200.0, 200.0));
        let h = rng.range(-3.1, 3.1);
        let (c, s) = (h.cos(), h.sin());
        let line = |off: f32| -> Vec<[f32; 2]> {
            (0..np)
                .map(|k| {
                    let t = k as f32 * 2.0;
                    [x0 + c * t - s * off, y0 + s * t + c * off]
                })
                .collect()
        };
        let (kind, center, left, right) = if lane {
            let kind = if i % 3 == 0 {
                ElementKind::LaneConnector
            } else {
                ElementKind::Lane
            };
            (kind, line(0.0), line(1.75), line(-1.75))
        } else {
            let ring: Vec<[f32; 2]> = (0..np)
                .map(|k| {
                    let a = k as f32 / np as f32 * std::f32::consts::TAU;
                    [x0 + 5.0 * a.cos(), y0 + 5.0 * a.sin()]
                })
                .collect();
            (ElementKind::Crosswalk, ring, Vec::new(), Vec::new())
        };
        elements.push(MapElement {
            id: i as u32,
            fid: 1000 + i as i64,
            kind,
            roadblock_fid: if lane { 10 + i as i64 / 4 } else { -1 },
            center,
            left,
            right,
            speed_limit_mps: if lane && i % 2 == 0 { Some(13.4) } else { None },
            has_traffic_light: kind == ElementKind::LaneConnector,
            successors: Vec::new(),
            predecessors: Vec::new(),
            left_neighbor: None,
            right_neighbor: None,
        });
    }
    MapPack {
        location: location.to_string(),
        version: "test".into(),
        epsg: 32619,
        origin: [330_000.0, 4_690_000.0],
        points_per_element: np,
        elements,
        ..Default::default()
    }
}

/// A stable 64-bit seed from a string (first 8 bytes of its blake3).
pub fn seed_of(s: &str) -> u64 {
    let h = blake3::hash(s.as_bytes());
    u64::from_le_bytes(h.as_bytes()[..8].try_into().unwrap_or([0; 8]))
}

/// A deterministic sample for an index row (seeded by its token).
pub fn sample_for(row: &IndexRow, cfg: &FeatureConfig) -> Sample {
    let l = Layout::new(cfg);
    let d = l.dims;
    let mut rng = Rng::new(seed_of(&row.token));
    let mut s = Sample {
        id: SampleId {
            token: row.token.clone(),
            log_name: row.log_name.clone(),
            location: row.location.clone(),
            scenario_type: row.scenario_type.clone(),
            timestamp_us: row.timestamp_us,
            anchor: [
                rng.range(-150.0, 150.0) as f64,
                rng.range(-150.0, 150.0) as f64,
                rng.range(-3.1, 3.1) as f64,
            ],
        },
        ..Default::default()
    };
    let pose = |rng: &mut Rng| -> [f32; 5] {
        [
            rng.range(-80.0, 80.0),
            rng.range(-80.0, 80.0),
            rng.range(-4.0, 4.0), // wraps into (−π, π] when stored
            rng.range(-15.0, 15.0),
            rng.range(-15.0, 15.0),
        ]
    };
    // Ego: full history, future valid except maybe a tail.
    for _ in 0..d.h1 {
        s.ego_history.extend(pose(&mut rng));
        s.ego_history_valid.push(true);
    }
    let fut_valid = d.t - rng.below(2).min(d.t);
    for i in 0..d.t {
        let v = i < fut_valid;
        s.ego_future_valid.push(v);
        s.ego_future.extend(if v {
            [
                rng.range(0.0, 100.0),
                rng.range(-5.0, 5.0),
                rng.range(-1.0, 1.0),
            ]
        } else {
            [0.0; 3]
        });
    }
    for i in 0..d.t10 {
        let v = i * d.t < fut_valid * d.t10;
        s.ego_future_eval_valid.push(v);
        s.ego_future_eval.extend(if v {
            [
                rng.range(0.0, 100.0),
                rng.range(-5.0, 5.0),
                rng.range(-1.0, 1.0),
            ]
        } else {
            [0.0; 3]
        });
    }
    // Agents: a valid prefix of slots, each visible over a suffix of the history.
    let n_agents = rng.below(d.n + 1);
    for a in 0..d.n {
        let valid = a < n_agents;
        let first = if valid { rng.below(d.h1) } else { d.h1 };
        for f in 0..d.h1 {
            let v = f >= first;
            s.agents_history_valid.push(v);
            s.agents_history
                .extend(if v { pose(&mut rng) } else { [0.0; 5] });
        }
        s.agents_size.extend(if valid {
            [rng.range(0.5, 12.0), rng.range(0.5, 3.0)]
        } else {
            [0.0; 2]
        });
        s.agents_category
            .push(if valid { rng.below(3) as u8 } else { 0 });
        for _ in 0..d.t {
            let v = valid && rng.below(5) != 0;
            s.agents_future_valid.push(v);
            s.agents_future.extend(if v {
                [
                    rng.range(-90.0, 90.0),
                    rng.range(-90.0, 90.0),
                    rng.range(-3.0, 3.0),
                ]
            } else {
                [0.0; 3]
            });
        }
    }
    let n_static = rng.below(d.s + 1);
    for i in 0..d.s {
        let v = i < n_static;
        s.static_valid.push(v);
        s.static_category
            .push(if v { 3 + rng.below(4) as u8 } else { 0 });
        s.static_objects.extend(if v {
            [
                rng.range(-80.0, 80.0),
                rng.range(-80.0, 80.0),
                rng.range(-3.0, 3.0),
                rng.range(0.3, 3.0),
                rng.range(0.3, 3.0),
            ]
        } else {
            [0.0; 5]
        });
    }
    // Map selection from the test pack: distinct lanes, then polygons.
    let n_lanes = rng.below(d.m + 1).min(TEST_PACK_LANES);
    let lanes = distinct(&mut rng, n_lanes, 0, TEST_PACK_LANES);
    for i in 0..d.m {
        if i < lanes.len() {
            s.map_lane_ids.push(lanes[i]);
            s.map_lane_traffic_light.push(rng.below(4) as u8);
            s.map_lane_on_route.push(rng.below(2) == 0);
        } else {
            s.map_lane_ids.push(NO_ELEMENT);
            s.map_lane_traffic_light.push(0);
            s.map_lane_on_route.push(false);
        }
    }
    let n_polys = rng.below(d.p + 1).min(TEST_PACK_POLYGONS);
    let polys = distinct(&mut rng, n_polys, TEST_PACK_LANES, TEST_PACK_POLYGONS);
    for i in 0..d.p {
        s.map_polygon_ids
            .push(polys.get(i).copied().unwrap_or(NO_ELEMENT));
    }
    // Routes: a valid prefix, each with a valid point prefix.
    let n_routes = rng.below(d.l + 1);
    for r in 0..d.l {
        let valid = r < n_routes;
        s.routes_valid.push(valid);
        let n_pts = if valid { 1 + rng.below(d.r) } else { 0 };
        for p in 0..d.r {
            let v = p < n_pts;
            s.routes_point_valid.push(v);
            s.routes.extend(if v {
                [p as f32 * 1.5, rng.range(-3.0, 3.0), rng.range(-0.5, 0.5)]
            } else {
                [0.0; 3]
            });
        }
        let n_el = if valid {
            1 + rng.below(l.route_elements)
        } else {
            0
        };
        for e in 0..l.route_elements {
            s.route_element_ids.push(if e < n_el {
                rng.below(TEST_PACK_LANES) as u32
            } else {
                NO_ELEMENT
            });
        }
    }
    s.mode_lon = rng.below(d.lon) as i32;
    if n_routes == 0 {
        s.mode_lat = -1;
        s.mode = -1;
    } else {
        s.mode_lat = rng.below(n_routes) as i32;
        s.mode = s.mode_lat * d.lon as i32 + s.mode_lon;
    }
    let n_map = lanes.len() + polys.len();
    for _ in 0..d.t {
        for k in 0..d.ka {
            s.knn_agents.push(if k < n_agents {
                rng.below(n_agents) as u16
            } else {
                u16::MAX
            });
        }
        for k in 0..d.km {
            s.knn_map.push(if k < n_map {
                let j = rng.below(n_map);
                if j < lanes.len() {
                    j as u16
                } else {
                    (d.m + j - lanes.len()) as u16
                }
            } else {
                u16::MAX
            });
        }
    }
    s
}

fn distinct(rng: &mut Rng, n: usize, base: usize, span: usize) -> Vec<u32> {
    let mut set = BTreeSet::new();
    let mut out = Vec::new();
    while out.len() < n.min(span) {
        let v = (base + rng.below(span)) as u32;
        if set.insert(v) {
            out.push(v);
        }
    }
    out
}

/// Index rows for a synthetic dataset: `logs` = (log name, location, samples); DB paths under `dir`.
pub fn test_rows(dir: &Path, logs: &[(&str, &str, usize)]) -> Vec<IndexRow> {
    let types = [
        "following_lane_with_lead",
        "starting_left_turn",
        "stationary",
        "unknown",
    ];
    let mut rows = Vec::new();
    for (name, loc, n) in logs {
        for i in 0..*n {
            let token = blake3::hash(format!("{name}/{i}").as_bytes()).to_hex()[..16].to_string();
            rows.push(IndexRow {
                token,
                log_name: name.to_string(),
                db_path: dir
                    .join(format!("{name}.db"))
                    .to_string_lossy()
                    .into_owned(),
                location: loc.to_string(),
                scenario_type: types[(seed_of(name) as usize + i) % types.len()].to_string(),
                timestamp_us: 1_600_000_000_000_000 + i as i64 * 500_000,
                scene_name: format!("scene-{i}"),
                roadblock_ids: vec![1, 2],
            });
        }
    }
    rows
}

/// A [`SampleSource`] over in-memory index rows, computing [`sample_for`] each row.
/// Rows whose token is in `fail_tokens` fail with reason `test_failure`; the DB file must exist
/// (the build hashes it) but its content is not read.
#[derive(Debug, Clone, Default)]
pub struct TestSource {
    /// The index.
    pub rows: Vec<IndexRow>,
    /// Tokens whose sample fails.
    pub fail_tokens: BTreeSet<String>,
}

impl SampleSource for TestSource {
    fn read_index(&self, _path: &Path) -> Result<Vec<IndexRow>> {
        Ok(self.rows.clone())
    }

    fn compute_log(
        &self,
        db: &Path,
        rows: &[IndexRow],
        cfg: &FeatureConfig,
        _maps_dir: &Path,
    ) -> std::result::Result<Vec<std::result::Result<Sample, SourceFailure>>, SourceFailure> {
        if !db.exists() {
            return Err(SourceFailure {
                reason: "io".into(),
                message: format!("{}: no such file", db.display()),
            });
        }
        Ok(rows
            .iter()
            .map(|r| {
                if self.fail_tokens.contains(&r.token) {
                    Err(SourceFailure {
                        reason: "test_failure".into(),
                        message: format!("{}: token {}: injected failure", db.display(), r.token),
                    })
                } else {
                    Ok(sample_for(r, cfg))
                }
            })
            .collect())
    }
}

/// Writes a fixture: one fake DB file per log (bytes from its name), an index file, and a
/// placeholder map pack file per location under `dir/maps`. Returns the source and index path.
pub fn write_fixture(
    dir: &Path,
    logs: &[(&str, &str, usize)],
) -> std::io::Result<(TestSource, std::path::PathBuf)> {
    std::fs::create_dir_all(dir.join("maps"))?;
    let rows = test_rows(dir, logs);
    for (name, loc, _) in logs {
        std::fs::write(
            dir.join(format!("{name}.db")),
            format!("fake sqlite {name}"),
        )?;
        std::fs::write(
            dir.join("maps").join(format!("{loc}.arrow")),
            format!("fake pack {loc}"),
        )?;
    }
    let index = dir.join("index.arrow");
    let listing: String = rows
        .iter()
        .map(|r| format!("{} {}\n", r.log_name, r.token))
        .collect();
    std::fs::write(&index, listing)?;
    Ok((
        TestSource {
            rows,
            fail_tokens: BTreeSet::new(),
        },
        index,
    ))
}
