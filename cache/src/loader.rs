//! The streaming loader: opens a cache from its manifest, memory-maps shards, shuffles shard
//! order and rows within a shard from (seed, epoch), and prefetches SPEC §4 [`Batch`]es on a
//! background thread through a bounded channel (memory ≈ prefetch × batch + the open shards).
//! Shards are read (decompressed) one ahead on a reader thread; the batcher only draws rows,
//! then decodes and expands each batch's rows in parallel (rayon) straight into the batch's
//! preallocated buffers, so the output does not depend on the thread count.
//!
//! When shuffling, consecutive samples are drawn (seeded) from a window of
//! [`SHUFFLE_WINDOW`] open shards, so one batch mixes several logs.
//!
//! Expansion of stored columns (deterministic, documented here):
//! - agent/ego channels: x, y, cos h, sin h, vx, vy, length, width, t, category with
//!   t = (i − H) · history_step_s for history frame i; the ego gets [`EGO_LENGTH_M`] ×
//!   [`EGO_WIDTH_M`] and category [`EGO_CATEGORY`]; static objects have zero velocity, t = 0;
//!   every channel of an invalid slot is 0.
//! - map points: pack polylines (location frame) moved into the anchor frame,
//!   p' = R(−θ)(p − a); the heading of point k is the direction of segment k → k+1 (the last
//!   point uses the previous segment); speed limit in m/s (0 if none), category = element kind,
//!   traffic light = the sample's status (lanes) or 3 = unknown (polygons), on-route, valid = 1.
//! - route points: x, y, cos h, sin h from the stored route, speed limit and category of the
//!   route's first element (0 if none), traffic light 3, on-route 1, valid 1.
//! - KNN indices: `u16::MAX` padding becomes index 0 with mask false.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use carp_features::Sample;
use carp_features::sample::NO_ELEMENT;
use carp_ingest::mappack::MapPack;
use rayon::prelude::*;

use crate::batch::{Batch, D_A, D_M, Dims, EGO_CATEGORY};
use crate::encode::decode_batch;
use crate::error::{CacheError, Result};
use crate::manifest::{Manifest, Partition};
use crate::rng::Rng;
use crate::schema::Layout;
use crate::shard::{map_file, read_ipc};

/// Ego length used in the ego's agent channels (nuPlan Pacifica, devkit vehicle parameters).
pub const EGO_LENGTH_M: f32 = 5.176;
/// Ego width used in the ego's agent channels (nuPlan Pacifica).
pub const EGO_WIDTH_M: f32 = 2.297;
/// Traffic-light value of polygons and route points (`TrafficLightStatus::Unknown`).
pub const TL_UNKNOWN: f32 = 3.0;

/// Options of [`Loader::open`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoaderOptions {
    /// Samples per batch.
    pub batch_size: usize,
    /// Shuffle seed.
    pub seed: u64,
    /// Shuffle shard order and rows within shards.
    pub shuffle: bool,
    /// Batches buffered ahead by the background thread (≥ 1).
    pub prefetch: usize,
    /// Drop the last incomplete batch of an epoch.
    pub drop_last: bool,
    /// Epoch used by [`Loader::iter`]; the shuffle depends on it.
    pub epoch: u64,
}

impl Default for LoaderOptions {
    fn default() -> Self {
        Self {
            batch_size: 64,
            seed: 0,
            shuffle: true,
            prefetch: 4,
            drop_last: false,
            epoch: 0,
        }
    }
}

/// One map element's geometry in the location frame, with per-point unit headings.
#[derive(Debug, Clone)]
struct ElementGeom {
    lane_like: bool,
    category: f32,
    speed: f32,
    /// centre, left, right (left/right empty for polygons); points as (x, y, cos, sin).
    lines: [Vec<[f32; 4]>; 3],
}

/// The map pack of one location, prepared for gathering.
#[derive(Debug, Clone)]
pub struct PackGeometry {
    elements: Vec<ElementGeom>,
}

/// Points (x, y) with the unit direction of each point's segment.
fn with_headings(pts: &[[f32; 2]]) -> Vec<[f32; 4]> {
    let n = pts.len();
    (0..n)
        .map(|k| {
            let (a, b) = if n < 2 {
                (pts[k], pts[k])
            } else if k + 1 < n {
                (pts[k], pts[k + 1])
            } else {
                (pts[k - 1], pts[k])
            };
            let (dx, dy) = ((b[0] - a[0]) as f64, (b[1] - a[1]) as f64);
            let len = (dx * dx + dy * dy).sqrt();
            let (c, s) = if len > 0.0 {
                (dx / len, dy / len)
            } else {
                (1.0, 0.0)
            };
            [pts[k][0], pts[k][1], c as f32, s as f32]
        })
        .collect()
}

impl PackGeometry {
    /// Prepares a pack (headings computed once per element).
    pub fn new(pack: &MapPack) -> Self {
        Self {
            elements: pack
                .elements
                .iter()
                .map(|e| ElementGeom {
                    lane_like: e.kind.is_lane_like(),
                    category: e.kind as u8 as f32,
                    speed: e.speed_limit_mps.unwrap_or(0.0),
                    lines: [
                        with_headings(&e.center),
                        with_headings(&e.left),
                        with_headings(&e.right),
                    ],
                })
                .collect(),
        }
    }

    /// Number of elements (ids must be below it).
    pub fn len(&self) -> usize {
        self.elements.len()
    }

    /// True when the pack has no elements.
    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }
}

/// The anchor-frame transform of one sample.
#[derive(Debug, Clone, Copy)]
struct Frame {
    ax: f64,
    ay: f64,
    c: f64,
    s: f64,
}

impl Frame {
    fn new(anchor: [f64; 3]) -> Self {
        Self {
            ax: anchor[0],
            ay: anchor[1],
            c: anchor[2].cos(),
            s: anchor[2].sin(),
        }
    }

    /// Location-frame point + unit direction → anchor-frame (x, y, cos, sin).
    fn point(&self, p: &[f32; 4]) -> [f32; 4] {
        let (dx, dy) = (p[0] as f64 - self.ax, p[1] as f64 - self.ay);
        let (hc, hs) = (p[2] as f64, p[3] as f64);
        [
            (self.c * dx + self.s * dy) as f32,
            (-self.s * dx + self.c * dy) as f32,
            (hc * self.c + hs * self.s) as f32,
            (hs * self.c - hc * self.s) as f32,
        ]
    }
}

/// One sample's slices of every per-sample [`Batch`] field, written in place by [`expand`].
struct SampleOut<'a> {
    anchor: &'a mut [f64],
    ego_history: &'a mut [f32],
    ego_history_mask: &'a mut [bool],
    ego_future: &'a mut [f32],
    ego_future_mask: &'a mut [bool],
    ego_future_eval: &'a mut [f32],
    ego_future_eval_mask: &'a mut [bool],
    agents: &'a mut [f32],
    agents_mask: &'a mut [bool],
    agents_future: &'a mut [f32],
    agents_future_mask: &'a mut [bool],
    static_objects: &'a mut [f32],
    static_mask: &'a mut [bool],
    map_lanes: &'a mut [f32],
    map_lanes_mask: &'a mut [bool],
    map_polygons: &'a mut [f32],
    map_polygons_mask: &'a mut [bool],
    routes: &'a mut [f32],
    routes_point_mask: &'a mut [bool],
    routes_mask: &'a mut [bool],
    mode_lat: &'a mut [i64],
    mode_lon: &'a mut [i64],
    mode: &'a mut [i64],
    knn_agents: &'a mut [i64],
    knn_agents_mask: &'a mut [bool],
    knn_map: &'a mut [i64],
    knn_map_mask: &'a mut [bool],
}

/// Splits the first `n` values off `rest` (the next sample's slice of a batch buffer).
fn take<'a, T>(rest: &mut &'a mut [T], n: usize) -> &'a mut [T] {
    let (head, tail) = std::mem::take(rest).split_at_mut(n);
    *rest = tail;
    head
}

/// Allocates every per-sample field of a batch of `size` samples (zero-filled, so invalid
/// slots need no writes) and cuts it into one [`SampleOut`] per sample.
fn alloc_batch(size: usize, d: &Dims) -> Batch {
    Batch {
        size,
        tokens: Vec::with_capacity(size),
        locations: Vec::with_capacity(size),
        anchor: vec![0.0; size * 3],
        ego_history: vec![0.0; size * d.h1 * D_A],
        ego_history_mask: vec![false; size * d.h1],
        ego_future: vec![0.0; size * d.t * 3],
        ego_future_mask: vec![false; size * d.t],
        ego_future_eval: vec![0.0; size * d.t10 * 3],
        ego_future_eval_mask: vec![false; size * d.t10],
        agents: vec![0.0; size * d.n * d.h1 * D_A],
        agents_mask: vec![false; size * d.n * d.h1],
        agents_future: vec![0.0; size * d.n * d.t * 3],
        agents_future_mask: vec![false; size * d.n * d.t],
        static_objects: vec![0.0; size * d.s * D_A],
        static_mask: vec![false; size * d.s],
        map_lanes: vec![0.0; size * d.m * 3 * d.np * D_M],
        map_lanes_mask: vec![false; size * d.m],
        map_polygons: vec![0.0; size * d.p * d.np * D_M],
        map_polygons_mask: vec![false; size * d.p],
        routes: vec![0.0; size * d.l * d.r * D_M],
        routes_point_mask: vec![false; size * d.l * d.r],
        routes_mask: vec![false; size * d.l],
        mode_lat: vec![0; size],
        mode_lon: vec![0; size],
        mode: vec![0; size],
        knn_agents: vec![0; size * d.t * d.ka],
        knn_agents_mask: vec![false; size * d.t * d.ka],
        knn_map: vec![0; size * d.t * d.km],
        knn_map_mask: vec![false; size * d.t * d.km],
    }
}

/// Cuts a batch allocated by [`alloc_batch`] into one [`SampleOut`] per sample.
fn split_batch<'a>(b: &'a mut Batch, d: &Dims) -> Vec<SampleOut<'a>> {
    let mut anchor = b.anchor.as_mut_slice();
    let mut ego_history = b.ego_history.as_mut_slice();
    let mut ego_history_mask = b.ego_history_mask.as_mut_slice();
    let mut ego_future = b.ego_future.as_mut_slice();
    let mut ego_future_mask = b.ego_future_mask.as_mut_slice();
    let mut ego_future_eval = b.ego_future_eval.as_mut_slice();
    let mut ego_future_eval_mask = b.ego_future_eval_mask.as_mut_slice();
    let mut agents = b.agents.as_mut_slice();
    let mut agents_mask = b.agents_mask.as_mut_slice();
    let mut agents_future = b.agents_future.as_mut_slice();
    let mut agents_future_mask = b.agents_future_mask.as_mut_slice();
    let mut static_objects = b.static_objects.as_mut_slice();
    let mut static_mask = b.static_mask.as_mut_slice();
    let mut map_lanes = b.map_lanes.as_mut_slice();
    let mut map_lanes_mask = b.map_lanes_mask.as_mut_slice();
    let mut map_polygons = b.map_polygons.as_mut_slice();
    let mut map_polygons_mask = b.map_polygons_mask.as_mut_slice();
    let mut routes = b.routes.as_mut_slice();
    let mut routes_point_mask = b.routes_point_mask.as_mut_slice();
    let mut routes_mask = b.routes_mask.as_mut_slice();
    let mut mode_lat = b.mode_lat.as_mut_slice();
    let mut mode_lon = b.mode_lon.as_mut_slice();
    let mut mode = b.mode.as_mut_slice();
    let mut knn_agents = b.knn_agents.as_mut_slice();
    let mut knn_agents_mask = b.knn_agents_mask.as_mut_slice();
    let mut knn_map = b.knn_map.as_mut_slice();
    let mut knn_map_mask = b.knn_map_mask.as_mut_slice();
    (0..b.size)
        .map(|_| SampleOut {
            anchor: take(&mut anchor, 3),
            ego_history: take(&mut ego_history, d.h1 * D_A),
            ego_history_mask: take(&mut ego_history_mask, d.h1),
            ego_future: take(&mut ego_future, d.t * 3),
            ego_future_mask: take(&mut ego_future_mask, d.t),
            ego_future_eval: take(&mut ego_future_eval, d.t10 * 3),
            ego_future_eval_mask: take(&mut ego_future_eval_mask, d.t10),
            agents: take(&mut agents, d.n * d.h1 * D_A),
            agents_mask: take(&mut agents_mask, d.n * d.h1),
            agents_future: take(&mut agents_future, d.n * d.t * 3),
            agents_future_mask: take(&mut agents_future_mask, d.n * d.t),
            static_objects: take(&mut static_objects, d.s * D_A),
            static_mask: take(&mut static_mask, d.s),
            map_lanes: take(&mut map_lanes, d.m * 3 * d.np * D_M),
            map_lanes_mask: take(&mut map_lanes_mask, d.m),
            map_polygons: take(&mut map_polygons, d.p * d.np * D_M),
            map_polygons_mask: take(&mut map_polygons_mask, d.p),
            routes: take(&mut routes, d.l * d.r * D_M),
            routes_point_mask: take(&mut routes_point_mask, d.l * d.r),
            routes_mask: take(&mut routes_mask, d.l),
            mode_lat: take(&mut mode_lat, 1),
            mode_lon: take(&mut mode_lon, 1),
            mode: take(&mut mode, 1),
            knn_agents: take(&mut knn_agents, d.t * d.ka),
            knn_agents_mask: take(&mut knn_agents_mask, d.t * d.ka),
            knn_map: take(&mut knn_map, d.t * d.km),
            knn_map_mask: take(&mut knn_map_mask, d.t * d.km),
        })
        .collect()
}

/// Agent channels of a stored pose (x, y, h, vx, vy) into one zeroed `D_A` slot; an invalid
/// slot stays all zero.
#[allow(clippy::too_many_arguments)]
fn agent_channels(out: &mut [f32], valid: bool, p: &[f32], len: f32, wid: f32, t: f32, cat: f32) {
    if !valid {
        return;
    }
    let h = p[2] as f64;
    out.copy_from_slice(&[
        p[0],
        p[1],
        h.cos() as f32,
        h.sin() as f32,
        p[3],
        p[4],
        len,
        wid,
        t,
        cat,
    ]);
}

/// Where a gather error points: shard file and row.
struct RowRef<'a> {
    path: &'a Path,
    row: usize,
}

impl RowRef<'_> {
    fn err(&self, column: &str, message: String) -> CacheError {
        CacheError::Decode {
            path: self.path.to_path_buf(),
            row: self.row,
            column: column.to_string(),
            message,
        }
    }

    /// Copies a stored field into its batch slice (an error, not a panic, on a length
    /// mismatch).
    fn copy<T: Copy>(&self, out: &mut [T], v: &[T], column: &str) -> Result<()> {
        if out.len() != v.len() {
            return Err(self.err(
                column,
                format!("{} values, expected {}", v.len(), out.len()),
            ));
        }
        out.copy_from_slice(v);
        Ok(())
    }
}

/// Expands one sample into its slices of SPEC §4 tensors (see the module doc for the rules);
/// `out` must be zero-filled.
fn expand(
    s: &Sample,
    d: &Dims,
    step_s: f64,
    pack: &PackGeometry,
    at: &RowRef<'_>,
    out: SampleOut<'_>,
) -> Result<()> {
    use crate::schema::col;
    let x = out;
    x.anchor.copy_from_slice(&s.id.anchor);
    at.copy(
        x.ego_history_mask,
        &s.ego_history_valid,
        col::EGO_HISTORY_VALID,
    )?;
    at.copy(x.ego_future, &s.ego_future, col::EGO_FUTURE)?;
    at.copy(
        x.ego_future_mask,
        &s.ego_future_valid,
        col::EGO_FUTURE_VALID,
    )?;
    at.copy(x.ego_future_eval, &s.ego_future_eval, col::EGO_FUTURE_EVAL)?;
    at.copy(
        x.ego_future_eval_mask,
        &s.ego_future_eval_valid,
        col::EGO_FUTURE_EVAL_VALID,
    )?;
    at.copy(
        x.agents_mask,
        &s.agents_history_valid,
        col::AGENTS_HISTORY_VALID,
    )?;
    at.copy(x.agents_future, &s.agents_future, col::AGENTS_FUTURE)?;
    at.copy(
        x.agents_future_mask,
        &s.agents_future_valid,
        col::AGENTS_FUTURE_VALID,
    )?;
    at.copy(x.static_mask, &s.static_valid, col::STATIC_VALID)?;
    at.copy(
        x.routes_point_mask,
        &s.routes_point_valid,
        col::ROUTES_POINT_VALID,
    )?;
    at.copy(x.routes_mask, &s.routes_valid, col::ROUTES_VALID)?;
    x.mode_lat[0] = s.mode_lat as i64;
    x.mode_lon[0] = s.mode_lon as i64;
    x.mode[0] = s.mode as i64;
    let h = d.h1 as f64 - 1.0;
    let t_of = |i: usize| ((i as f64 - h) * step_s) as f32;
    for (i, slot) in x.ego_history.chunks_exact_mut(D_A).enumerate() {
        let p = &s.ego_history[i * 5..i * 5 + 5];
        agent_channels(
            slot,
            s.ego_history_valid[i],
            p,
            EGO_LENGTH_M,
            EGO_WIDTH_M,
            t_of(i),
            EGO_CATEGORY,
        );
    }
    let mut slots = x.agents.chunks_exact_mut(D_A);
    for a in 0..d.n {
        let (len, wid) = (s.agents_size[a * 2], s.agents_size[a * 2 + 1]);
        let cat = s.agents_category[a] as f32;
        for (i, slot) in (0..d.h1).zip(slots.by_ref()) {
            let k = a * d.h1 + i;
            agent_channels(
                slot,
                s.agents_history_valid[k],
                &s.agents_history[k * 5..k * 5 + 5],
                len,
                wid,
                t_of(i),
                cat,
            );
        }
    }
    for (o, slot) in x.static_objects.chunks_exact_mut(D_A).enumerate() {
        let p = &s.static_objects[o * 5..o * 5 + 5];
        if s.static_valid[o] {
            let hh = p[2] as f64;
            slot.copy_from_slice(&[
                p[0],
                p[1],
                hh.cos() as f32,
                hh.sin() as f32,
                0.0,
                0.0,
                p[3],
                p[4],
                0.0,
                s.static_category[o] as f32,
            ]);
        }
    }
    let frame = Frame::new(s.id.anchor);
    let element = |id: u32, column: &str, lane: bool| -> Result<&ElementGeom> {
        let e = pack.elements.get(id as usize).ok_or_else(|| {
            at.err(
                column,
                format!(
                    "map id {id} is not below the pack's {} elements",
                    pack.len()
                ),
            )
        })?;
        if e.lane_like != lane {
            return Err(at.err(
                column,
                format!("map id {id} has the wrong kind for this column"),
            ));
        }
        Ok(e)
    };
    let put_line =
        |out: &mut [f32], line: &[[f32; 4]], tail: [f32; 5], column: &str| -> Result<()> {
            if line.len() != d.np {
                return Err(at.err(
                    column,
                    format!("element has {} points, expected {}", line.len(), d.np),
                ));
            }
            for (p, o) in line.iter().zip(out.chunks_exact_mut(D_M)) {
                let q = frame.point(p);
                o[..4].copy_from_slice(&q);
                o[4..].copy_from_slice(&tail);
            }
            Ok(())
        };
    let line_len = d.np * D_M;
    for (m, lane) in x.map_lanes.chunks_exact_mut(3 * line_len).enumerate() {
        let id = s.map_lane_ids[m];
        if id == NO_ELEMENT {
            continue;
        }
        let e = element(id, col::MAP_LANE_IDS, true)?;
        let tail = [
            e.speed,
            e.category,
            s.map_lane_traffic_light[m] as f32,
            s.map_lane_on_route[m] as u8 as f32,
            1.0,
        ];
        for (line, o) in e.lines.iter().zip(lane.chunks_exact_mut(line_len)) {
            put_line(o, line, tail, col::MAP_LANE_IDS)?;
        }
        x.map_lanes_mask[m] = true;
    }
    for (p, poly) in x.map_polygons.chunks_exact_mut(line_len).enumerate() {
        let id = s.map_polygon_ids[p];
        if id == NO_ELEMENT {
            continue;
        }
        let e = element(id, col::MAP_POLYGON_IDS, false)?;
        let tail = [e.speed, e.category, TL_UNKNOWN, 0.0, 1.0];
        put_line(poly, &e.lines[0], tail, col::MAP_POLYGON_IDS)?;
        x.map_polygons_mask[p] = true;
    }
    let e_per = s.route_element_ids.len() / d.l.max(1);
    for r in 0..d.l {
        let first = s.route_element_ids[r * e_per..(r + 1) * e_per]
            .first()
            .copied()
            .filter(|&id| id != NO_ELEMENT)
            .and_then(|id| pack.elements.get(id as usize));
        let (speed, cat) = first.map(|e| (e.speed, e.category)).unwrap_or((0.0, 0.0));
        for k in 0..d.r {
            let i = r * d.r + k;
            if s.routes_point_valid[i] {
                let hh = s.routes[i * 3 + 2] as f64;
                x.routes[i * D_M..(i + 1) * D_M].copy_from_slice(&[
                    s.routes[i * 3],
                    s.routes[i * 3 + 1],
                    hh.cos() as f32,
                    hh.sin() as f32,
                    speed,
                    cat,
                    TL_UNKNOWN,
                    1.0,
                    1.0,
                ]);
            }
        }
    }
    let knn = |idx: &mut [i64], mask: &mut [bool], v: &[u16], column: &str| -> Result<()> {
        if idx.len() != v.len() {
            return Err(at.err(
                column,
                format!("{} values, expected {}", v.len(), idx.len()),
            ));
        }
        for ((i, m), &k) in idx.iter_mut().zip(mask.iter_mut()).zip(v) {
            *i = if k == u16::MAX { 0 } else { k as i64 };
            *m = k != u16::MAX;
        }
        Ok(())
    };
    knn(
        x.knn_agents,
        x.knn_agents_mask,
        &s.knn_agents,
        col::KNN_AGENTS,
    )?;
    knn(x.knn_map, x.knn_map_mask, &s.knn_map, col::KNN_MAP)?;
    Ok(())
}

/// A sample located in the cache: shard file and row.
struct Located {
    sample: Sample,
    path: Arc<PathBuf>,
    row: usize,
}

/// Assembles a batch from decoded samples: buffers are allocated once at their final size and
/// each sample is expanded straight into its slices, in parallel. On failure the error of the
/// first failing sample (in batch order) is returned.
fn assemble_batch(
    items: &[Located],
    d: &Dims,
    step_s: f64,
    packs: &BTreeMap<String, Arc<PackGeometry>>,
) -> Result<Batch> {
    let mut b = alloc_batch(items.len(), d);
    let outs = split_batch(&mut b, d);
    let done: Vec<Result<()>> = items
        .par_iter()
        .zip(outs)
        .map(|(it, out)| {
            let at = RowRef {
                path: it.path.as_path(),
                row: it.row,
            };
            let pack = packs.get(&it.sample.id.location).ok_or_else(|| {
                at.err(
                    crate::schema::col::LOCATION,
                    format!("no map pack for location `{}`", it.sample.id.location),
                )
            })?;
            expand(&it.sample, d, step_s, pack, &at, out)
        })
        .collect();
    done.into_iter().collect::<Result<()>>()?;
    for it in items {
        b.tokens.push(it.sample.id.token.clone());
        b.locations.push(it.sample.id.location.clone());
    }
    Ok(b)
}

/// Expands freshly computed samples into a [`Batch`] exactly as if they had been stored and
/// loaded: each sample is quantised with the cache's encoding first, then expanded against the
/// map packs. This is the online path of closed-loop planning (features of the simulated state).
pub fn batch_from_samples(
    samples: &[Sample],
    cfg: &carp_features::FeatureConfig,
    packs: &BTreeMap<String, Arc<PackGeometry>>,
) -> Result<Batch> {
    let layout = Layout::new(cfg);
    let origin = Arc::new(PathBuf::from("<online>"));
    let items = samples
        .iter()
        .enumerate()
        .map(|(row, s)| {
            Ok(Located {
                sample: crate::encode::quantize_sample(s, &layout)?,
                path: Arc::clone(&origin),
                row,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    assemble_batch(&items, &Dims::from_config(cfg), cfg.history_step_s, packs)
}

/// Fisher–Yates permutation of 0..n from a seed.
pub fn permutation(n: usize, seed: u64) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).collect();
    let mut rng = Rng::new(seed);
    for i in (1..n).rev() {
        let j = rng.below(i + 1);
        v.swap(i, j);
    }
    v
}

fn mix(a: u64, b: u64) -> u64 {
    Rng::new(a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15)).next_u64()
}

/// An opened cache.
pub struct Loader {
    dir: PathBuf,
    manifest: Arc<Manifest>,
    packs: Arc<BTreeMap<String, Arc<PackGeometry>>>,
    opts: LoaderOptions,
    /// Thread pool of the parallel decode (`None`: rayon's global pool).
    pool: Option<Arc<rayon::ThreadPool>>,
}

impl Loader {
    /// Opens a cache: reads `manifest.json` only (no directory walk), checks versions and
    /// loads each map pack listed there once.
    pub fn open(cache_dir: &Path, opts: LoaderOptions) -> Result<Self> {
        let manifest = Manifest::read(cache_dir)?;
        let mut packs = BTreeMap::new();
        for m in &manifest.maps {
            let pack = crate::source::read_pack(&cache_dir.join(&m.file))?;
            packs.insert(m.location.clone(), pack);
        }
        Self::with_manifest(cache_dir, manifest, packs, opts)
    }

    /// Opens a cache with map packs supplied by the caller (tests, or packs already in memory).
    pub fn open_with_packs(
        cache_dir: &Path,
        opts: LoaderOptions,
        packs: BTreeMap<String, MapPack>,
    ) -> Result<Self> {
        let manifest = Manifest::read(cache_dir)?;
        Self::with_manifest(cache_dir, manifest, packs, opts)
    }

    fn with_manifest(
        cache_dir: &Path,
        manifest: Manifest,
        packs: BTreeMap<String, MapPack>,
        opts: LoaderOptions,
    ) -> Result<Self> {
        let problems = manifest.version_problems();
        if !problems.is_empty() {
            return Err(CacheError::Stale {
                path: cache_dir.to_path_buf(),
                differences: problems,
            });
        }
        if opts.batch_size == 0 {
            return Err(CacheError::Options("batch_size must be > 0".into()));
        }
        let packs = packs
            .into_iter()
            .map(|(k, p)| (k, Arc::new(PackGeometry::new(&p))))
            .collect();
        Ok(Self {
            dir: cache_dir.to_path_buf(),
            manifest: Arc::new(manifest),
            packs: Arc::new(packs),
            opts,
            pool: None,
        })
    }

    /// A loader over the shards for which `keep` is true (e.g. a train/validation split by log
    /// ordinal); map packs are shared, nothing is re-read.
    pub fn subset(&self, keep: impl Fn(&crate::manifest::ShardEntry) -> bool) -> Self {
        let mut m = (*self.manifest).clone();
        m.shards.retain(|s| keep(s));
        m.samples = m.shards.iter().map(|s| s.rows).sum();
        Self {
            dir: self.dir.clone(),
            manifest: Arc::new(m),
            packs: Arc::clone(&self.packs),
            opts: self.opts,
            pool: self.pool.clone(),
        }
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Tensor dims of the cache.
    pub fn dims(&self) -> Dims {
        Dims::from_config(&self.manifest.identity.feature_config)
    }

    /// Samples in the cache.
    pub fn len(&self) -> u64 {
        self.manifest.samples
    }

    /// True for an empty cache.
    pub fn is_empty(&self) -> bool {
        self.manifest.samples == 0
    }

    /// Batches one epoch yields.
    pub fn batches_per_epoch(&self) -> usize {
        let (n, b) = (self.manifest.samples as usize, self.opts.batch_size);
        if self.opts.drop_last {
            n / b
        } else {
            n.div_ceil(b)
        }
    }

    /// The (shard index, row) visiting order of an epoch.
    pub fn order(&self, epoch: u64) -> Vec<(usize, Vec<usize>)> {
        let shards = &self.manifest.shards;
        let base = mix(self.opts.seed, epoch);
        let shard_order: Vec<usize> = if self.opts.shuffle {
            permutation(shards.len(), base)
        } else {
            (0..shards.len()).collect()
        };
        shard_order
            .into_iter()
            .map(|i| {
                let n = shards[i].rows as usize;
                let rows = if self.opts.shuffle {
                    permutation(n, mix(base, i as u64 + 1))
                } else {
                    (0..n).collect()
                };
                (i, rows)
            })
            .collect()
    }

    /// Batches of the epoch in `LoaderOptions::epoch`.
    pub fn iter(&self) -> BatchIter {
        self.iter_epoch(self.opts.epoch)
    }

    /// Batches of one epoch, produced on a background thread.
    pub fn iter_epoch(&self, epoch: u64) -> BatchIter {
        self.iter_epoch_part(epoch, Partition::WHOLE)
    }

    /// The same loader with other options (batch size, seed, ...); map packs and the manifest
    /// are shared, nothing is re-read.
    pub fn with_options(&self, opts: LoaderOptions) -> Result<Self> {
        if opts.batch_size == 0 {
            return Err(CacheError::Options("batch_size must be > 0".into()));
        }
        Ok(Self {
            dir: self.dir.clone(),
            manifest: Arc::clone(&self.manifest),
            packs: Arc::clone(&self.packs),
            opts,
            pool: self.pool.clone(),
        })
    }

    /// The same loader decoding on `pool` instead of rayon's global pool (a process forked
    /// after the global pool started, e.g. a PyTorch DataLoader worker, must not use it: its
    /// threads do not exist in the child).
    pub fn with_thread_pool(mut self, pool: Arc<rayon::ThreadPool>) -> Self {
        self.pool = Some(pool);
        self
    }

    /// Samples part `part` yields per epoch from [`Loader::iter_epoch_part`] (with `drop_last`,
    /// its full batches only).
    pub fn part_len(&self, part: Partition) -> u64 {
        let (n, c, i) = (
            self.manifest.samples,
            part.count.max(1) as u64,
            part.index as u64,
        );
        let b = self.opts.batch_size.max(1) as u64;
        if self.opts.drop_last {
            n / c / b * b
        } else {
            n / c + u64::from(i < n % c)
        }
    }

    /// Batches part `part` yields per epoch.
    pub fn part_batches(&self, part: Partition) -> u64 {
        let (n, b) = (self.part_len(part), self.opts.batch_size as u64);
        if self.opts.drop_last {
            n / b
        } else {
            n.div_ceil(b)
        }
    }

    /// Batches of one epoch holding only part `part.index` of `part.count` of its samples: the
    /// epoch's draw sequence is the same for every part (the same shard order, window draws
    /// and shuffles as [`Loader::iter_epoch`]) and part `i` keeps the samples at positions
    /// `p ≡ i (mod count)` of it, so the parts together deliver every sample once (data-parallel
    /// workers and ranks). With `drop_last` the last `samples % count` drawn samples are
    /// skipped so every part gets the same number of samples and batches. Each part still
    /// reads every shard; only its own rows are decoded and expanded.
    pub fn iter_epoch_part(&self, epoch: u64, part: Partition) -> BatchIter {
        let (tx, rx) = sync_channel(self.opts.prefetch.max(1));
        let order = self.order(epoch);
        let count = part.count.max(1) as u64;
        let keep_below = if self.opts.drop_last {
            self.manifest.samples / count * count
        } else {
            u64::MAX
        };
        let producer = Producer {
            dir: self.dir.clone(),
            manifest: Arc::clone(&self.manifest),
            packs: Arc::clone(&self.packs),
            opts: self.opts,
            part_index: part.index as u64,
            part_count: count,
            keep_below,
        };
        let draw_seed = mix(mix(self.opts.seed, epoch), 0xD1A5);
        let pool = self.pool.clone();
        let handle = std::thread::spawn(move || {
            let producer = Arc::new(producer);
            match pool {
                Some(pool) => pool.install(|| producer.run(order, draw_seed, tx)),
                None => producer.run(order, draw_seed, tx),
            }
        });
        BatchIter {
            rx,
            handle: Some(handle),
        }
    }
}

struct Producer {
    dir: PathBuf,
    manifest: Arc<Manifest>,
    packs: Arc<BTreeMap<String, Arc<PackGeometry>>>,
    opts: LoaderOptions,
    /// Keep only draws at positions ≡ `part_index` (mod `part_count`).
    part_index: u64,
    /// Number of parts (≥ 1).
    part_count: u64,
    /// Keep only draws at positions below this (`drop_last` with several parts).
    keep_below: u64,
}

impl Producer {
    /// Maps a shard and reads its record batches; rows are decoded one at a time when drawn.
    fn read_shard(&self, i: usize, rows: Vec<usize>) -> Result<OpenShard> {
        let entry = &self.manifest.shards[i];
        let path = self.dir.join(&entry.file);
        let map = map_file(&path)?;
        if map.len() as u64 != entry.bytes {
            return Err(CacheError::io(
                &path,
                format!(
                    "size {} differs from the manifest's {}",
                    map.len(),
                    entry.bytes
                ),
            ));
        }
        let batches = read_ipc(&map, &path)?;
        let mut starts = Vec::with_capacity(batches.len());
        let mut n = 0usize;
        for b in &batches {
            starts.push(n);
            n += b.num_rows();
        }
        if n as u64 != entry.rows {
            return Err(CacheError::Decode {
                path: path.clone(),
                row: n,
                column: "*".into(),
                message: format!("{n} rows, the manifest says {}", entry.rows),
            });
        }
        Ok(OpenShard {
            path: Arc::new(path),
            batches,
            starts,
            rows,
            next: 0,
        })
    }

    /// Reads shards in epoch order on its own thread, one shard ahead of the batcher.
    fn spawn_reader(
        self: &Arc<Self>,
        order: Vec<(usize, Vec<usize>)>,
    ) -> (Receiver<Result<OpenShard>>, JoinHandle<()>) {
        let (tx, rx) = sync_channel(1);
        let me = Arc::clone(self);
        let handle = std::thread::spawn(move || {
            for (i, rows) in order {
                let r = me.read_shard(i, rows);
                let stop = r.is_err();
                if tx.send(r).is_err() || stop {
                    return;
                }
            }
        });
        (rx, handle)
    }

    fn run(
        self: Arc<Self>,
        order: Vec<(usize, Vec<usize>)>,
        draw_seed: u64,
        tx: SyncSender<Result<Batch>>,
    ) {
        let cfg = &self.manifest.identity.feature_config;
        let layout = Layout::new(cfg);
        let d = layout.dims;
        let step = cfg.history_step_s;
        let bs = self.opts.batch_size;
        let window = if self.opts.shuffle { SHUFFLE_WINDOW } else { 1 };
        let mut rng = Rng::new(draw_seed);
        let (shards, reader) = self.spawn_reader(order);
        let mut incoming = shards.iter();
        let mut open: Vec<OpenShard> = Vec::with_capacity(window);
        let mut pending: Vec<Drawn> = Vec::with_capacity(bs);
        let mut drawn = 0u64;
        let mut failed = false;
        let mut shard_error = None;
        'draw: loop {
            while open.len() < window {
                match incoming.next() {
                    Some(Ok(sh)) if sh.rows.is_empty() => {}
                    Some(Ok(sh)) => open.push(sh),
                    Some(Err(e)) => {
                        shard_error = Some(e);
                        break 'draw;
                    }
                    None => break,
                }
            }
            if open.is_empty() {
                break;
            }
            let k = if open.len() == 1 {
                0
            } else {
                rng.below(open.len())
            };
            let sh = &mut open[k];
            let r = sh.rows[sh.next];
            sh.next += 1;
            let pos = drawn;
            drawn += 1;
            if pos < self.keep_below && pos % self.part_count == self.part_index {
                pending.push(sh.slice_row(r));
            }
            if sh.next == sh.rows.len() {
                open.remove(k);
            }
            if pending.len() == bs {
                let b = decode_drawn(&pending, &layout)
                    .and_then(|items| assemble_batch(&items, &d, step, &self.packs));
                pending.clear();
                let stop = b.is_err();
                if tx.send(b).is_err() || stop {
                    failed = true;
                    break;
                }
            }
        }
        drop(shards);
        let _ = reader.join();
        if let Some(e) = shard_error {
            // Rows drawn before the failing shard come first, as if decoded when drawn.
            let _ = tx.send(decode_drawn(&pending, &layout).and(Err(e)));
        } else if !failed && !pending.is_empty() {
            let items = decode_drawn(&pending, &layout);
            if !self.opts.drop_last {
                let _ = tx.send(items.and_then(|it| assemble_batch(&it, &d, step, &self.packs)));
            } else if let Err(e) = items {
                let _ = tx.send(Err(e));
            }
        }
    }
}

/// Shards the batcher draws from at once when shuffling: consecutive samples come from up to
/// this many shards (logs), so a batch is not one log. Memory: this many shards' buffers.
pub const SHUFFLE_WINDOW: usize = 4;

/// A shard being drawn from: its record batches and the epoch's row order.
struct OpenShard {
    path: Arc<PathBuf>,
    batches: Vec<arrow_array::RecordBatch>,
    starts: Vec<usize>,
    rows: Vec<usize>,
    next: usize,
}

impl OpenShard {
    /// Row `r` of the shard as a one-row record batch, decoded later (in parallel).
    fn slice_row(&self, r: usize) -> Drawn {
        let bi = self.starts.partition_point(|&s| s <= r).saturating_sub(1);
        let local = r - self.starts[bi];
        Drawn {
            one: self.batches[bi].slice(local, 1),
            path: Arc::clone(&self.path),
            row: r,
        }
    }
}

/// A drawn row not yet decoded: a one-row slice of its shard's record batch (shares the
/// shard's buffers, so memory stays bounded by the open shards).
struct Drawn {
    one: arrow_array::RecordBatch,
    path: Arc<PathBuf>,
    row: usize,
}

/// Decodes drawn rows in parallel; on failure the error of the first failing row (in draw
/// order) is returned, as if the rows had been decoded one at a time when drawn.
fn decode_drawn(drawn: &[Drawn], layout: &Layout) -> Result<Vec<Located>> {
    let decoded: Vec<Result<Located>> = drawn
        .par_iter()
        .map(|dr| {
            Ok(Located {
                sample: dr.decode(layout)?,
                path: Arc::clone(&dr.path),
                row: dr.row,
            })
        })
        .collect();
    decoded.into_iter().collect()
}

impl Drawn {
    /// Decodes the row.
    fn decode(&self, layout: &Layout) -> Result<Sample> {
        let r = self.row;
        let mut v = decode_batch(&self.one, layout, &self.path).map_err(|e| match e {
            CacheError::Decode {
                path,
                column,
                message,
                ..
            } => CacheError::Decode {
                path,
                row: r,
                column,
                message,
            },
            other => other,
        })?;
        v.pop().ok_or_else(|| CacheError::Decode {
            path: self.path.to_path_buf(),
            row: r,
            column: "*".into(),
            message: "row missing".into(),
        })
    }
}

/// Iterator over the batches of one epoch; dropping it stops the background thread.
pub struct BatchIter {
    rx: Receiver<Result<Batch>>,
    handle: Option<JoinHandle<()>>,
}

impl Iterator for BatchIter {
    type Item = Result<Batch>;

    fn next(&mut self) -> Option<Self::Item> {
        match self.rx.recv() {
            Ok(b) => Some(b),
            Err(_) => {
                if let Some(h) = self.handle.take() {
                    let _ = h.join();
                }
                None
            }
        }
    }
}

impl Drop for BatchIter {
    fn drop(&mut self) {
        // Unblock the producer (its next send fails) before joining it.
        let (_tx, rx) = sync_channel(1);
        let old = std::mem::replace(&mut self.rx, rx);
        drop(old);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
