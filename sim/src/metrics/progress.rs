//! `ego_progress_along_expert_route` and `ego_is_making_progress` (nuplan-format §5.2), as the
//! devkit computes them (`ego_progress_along_expert_route.py`, `metrics/utils/route_extractor.py`
//! at devkit commit e9241677):
//!
//! 1. The expert route: per expert centre, the lane containing it (else all connectors
//!    containing it), tracked through the previous step's elements and their successors; stray
//!    connectors near the previous connector are kept as the previous one; sets of several
//!    connectors are culled with the later entries; consecutive repeats are dropped.
//! 2. Per new roadblock (or roadblock connector) of the route's *first* element, one
//!    (roadblock polygon, baseline of that first element) pair, in route order.
//! 3. Per-frame progress of a run: the change of the arc length of the closest baseline point
//!    while the centre stays in the current roadblock; on leaving it, the next roadblocks are
//!    searched in order (skipped ones count their baseline span); a centre in none of them adds 0.
//!
//! Progress of ego and expert are sums of the per-frame values; the ratio is
//! `min(1, max(ego, τ) / max(expert, τ))`, 0 when ego < −τ, 1 when the expert has no route.

use super::MetricInput;
use super::lanes::{current_route_objects, with_candidates as route_obj_with_candidates};
use crate::geometry::{point_in_polygon, point_polygon_distance, project_onto_polyline};
use crate::map_query::{LaneRef, MapQuery};
use carp_ingest::map::{Point2, Polygon};

/// τ: progress below this counts as this much (and below −τ scores 0), metres.
pub const SCORE_PROGRESS_THRESHOLD: f64 = 2.0;
/// Progress ratio at or above which ego "is making progress".
pub const MIN_PROGRESS_RATIO: f64 = 0.2;
/// Distance under which a stray connector is replaced by the previous step's one, metres.
const PROXIMAL_CONNECTOR_DIST: f64 = 5.0;

/// Result of the two progress metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct ProgressReport {
    /// First element of each simplified expert-route step, in order.
    pub route: Vec<LaneRef>,
    /// Ego progress along the route, metres.
    pub ego_progress: f64,
    /// Expert progress along the route, metres.
    pub expert_progress: f64,
    /// `ego_progress_along_expert_route` ratio in [0, 1].
    pub ratio: f64,
    /// `ego_is_making_progress` ∈ {0, 1}.
    pub making_progress: f64,
}

/// The devkit ratio: min(1, max(ego, τ)/max(expert, τ)); 0 when ego < −τ.
pub fn progress_ratio(ego: f64, expert: f64) -> f64 {
    if ego < -SCORE_PROGRESS_THRESHOLD {
        return 0.0;
    }
    (ego.max(SCORE_PROGRESS_THRESHOLD) / expert.max(SCORE_PROGRESS_THRESHOLD)).min(1.0)
}

fn remove_extra_lane_connectors(map: &MapQuery<'_>, route: Vec<Vec<LaneRef>>) -> Vec<Vec<LaneRef>> {
    let mut rev: Vec<Vec<LaneRef>> = route.into_iter().rev().collect();
    for ind in 1..rev.len() {
        // Devkit quirk: both length checks read the list as it was when the loop reached it.
        let cur = rev[ind].clone();
        if cur.len() <= 1 {
            continue;
        }
        if cur.len() > rev[ind - 1].len() && rev[ind - 1].iter().all(|o| cur.contains(o)) {
            rev[ind] = rev[ind - 1].clone();
        }
        if cur.len() <= 1 {
            continue;
        }
        if let Some(LaneRef::Lane(f)) = rev[ind - 1].first().copied() {
            let incoming: Vec<LaneRef> = map.map.lane(f).map_or(Vec::new(), |l| {
                l.incoming.iter().map(|c| LaneRef::Connector(*c)).collect()
            });
            let keep: Vec<LaneRef> = cur
                .iter()
                .copied()
                .filter(|o| incoming.contains(o))
                .collect();
            if !keep.is_empty() {
                rev[ind] = keep;
            }
        }
    }
    rev.reverse();
    rev
}

/// Devkit `get_route`: the lane/connector sets along a path of centres.
pub fn get_route(map: &MapQuery<'_>, poses: &[Point2]) -> Vec<Vec<LaneRef>> {
    let mut route: Vec<Vec<LaneRef>> = Vec::with_capacity(poses.len());
    let mut cur: Vec<LaneRef> = Vec::new();
    for (ind, &p) in poses.iter().enumerate() {
        if !cur.is_empty() {
            cur = route_obj_with_candidates(map, p, &cur);
        }
        if cur.is_empty() {
            cur = current_route_objects(map, p);
            if ind > 1
                && let Some(prev) = route.last()
                && matches!(prev.first(), Some(LaneRef::Connector(_)))
                && (matches!(cur.first(), Some(LaneRef::Connector(_)))
                    || (cur.is_empty() && map.in_intersection(p)))
            {
                let near: Vec<LaneRef> = prev
                    .iter()
                    .copied()
                    .filter(|o| {
                        map.polygon(*o).is_some_and(|poly| {
                            point_polygon_distance(p, poly) < PROXIMAL_CONNECTOR_DIST
                        })
                    })
                    .collect();
                if !near.is_empty() {
                    cur = near;
                }
            }
        }
        route.push(cur.clone());
    }
    remove_extra_lane_connectors(map, route)
}

/// Devkit `get_route_simplified`: drops empty steps and steps sharing an element with the last kept.
pub fn route_simplified(route: &[Vec<LaneRef>]) -> Vec<Vec<LaneRef>> {
    let mut out: Vec<Vec<LaneRef>> = Vec::new();
    for step in route {
        if step.is_empty() {
            continue;
        }
        match out.last() {
            None => out.push(step.clone()),
            Some(last) if !last.iter().any(|o| step.contains(o)) => out.push(step.clone()),
            _ => {}
        }
    }
    out
}

/// One roadblock of the route with the baseline progress is measured on.
#[derive(Debug, Clone)]
struct RoadblockPair<'a> {
    polygon: Option<&'a Polygon>,
    baseline: &'a [Point2],
}

fn roadblock_pairs<'a>(map: &MapQuery<'a>, route: &[Vec<LaneRef>]) -> Vec<RoadblockPair<'a>> {
    let mut out = Vec::new();
    let mut prev: Option<i64> = None;
    for step in route {
        let first = step[0];
        // Devkit quirk: roadblock and roadblock-connector ids are compared as plain ids.
        let key = map.parent(first);
        if key == prev {
            continue;
        }
        prev = key;
        let polygon = match first {
            LaneRef::Lane(_) => map
                .parent(first)
                .and_then(|f| map.map.roadblock_by_fid.get(&f))
                .map(|&i| &map.map.roadblocks[i].polygon),
            LaneRef::Connector(_) => map
                .parent(first)
                .and_then(|f| map.map.roadblock_connector_by_fid.get(&f))
                .map(|&i| &map.map.roadblock_connectors[i].polygon),
        };
        out.push(RoadblockPair {
            polygon,
            baseline: map.baseline(first),
        });
    }
    out
}

fn dist_to_start(line: &[Point2], p: Point2) -> f64 {
    project_onto_polyline(line, p).map_or(0.0, |pr| pr.s)
}

fn length(line: &[Point2]) -> f64 {
    crate::geometry::polyline_length(line)
}

fn in_block(b: &RoadblockPair<'_>, p: Point2) -> bool {
    b.polygon.is_some_and(|poly| point_in_polygon(p, poly))
}

/// Devkit `PerFrameProgressAlongRouteComputer`: progress per frame (first is 0).
fn per_frame_progress(blocks: &[RoadblockPair<'_>], poses: &[Point2]) -> Vec<f64> {
    let mut progress = vec![0.0];
    let Some(first) = poses.first() else {
        return progress;
    };
    let mut cur = 0usize;
    let mut prev_d = dist_to_start(blocks[cur].baseline, *first);
    for &p in &poses[1..] {
        if in_block(&blocks[cur], p) {
            let d = dist_to_start(blocks[cur].baseline, p);
            progress.push(d - prev_d);
            prev_d = d;
            continue;
        }
        // Search the following roadblocks; the last one is never "skipped".
        let mut multi = 0.0;
        let mut skipped_sum = 0.0;
        let mut next = cur + 1;
        let mut skipped: Option<usize> = None;
        while next < blocks.len() {
            if in_block(&blocks[next], p) {
                let in_prev = length(blocks[cur].baseline) - prev_d;
                let last_pt = *blocks[cur].baseline.last().unwrap_or(&p);
                cur = next;
                let d = dist_to_start(blocks[cur].baseline, p);
                let last_d = dist_to_start(blocks[cur].baseline, last_pt);
                multi = in_prev + (d - last_d) + skipped_sum;
                prev_d = d;
                break;
            } else if next + 1 >= blocks.len() {
                break;
            } else {
                let from = skipped.unwrap_or(cur);
                let prev_last = *blocks[from].baseline.last().unwrap_or(&p);
                skipped = Some(next);
                let sk = blocks[next].baseline;
                let skipped_d = dist_to_start(sk, prev_last);
                let next_first = *blocks[next + 1].baseline.first().unwrap_or(&p);
                let next_d = dist_to_start(sk, next_first);
                skipped_sum += next_d - skipped_d;
                next += 1;
            }
        }
        progress.push(multi);
    }
    progress
}

/// Runs both progress metrics.
pub fn progress_metrics(input: &MetricInput<'_>) -> ProgressReport {
    let p = &input.params;
    let expert_c: Vec<Point2> = input.expert.iter().map(|s| s.center(p)).collect();
    let ego_c: Vec<Point2> = input.ego.iter().map(|s| s.center(p)).collect();
    let simplified = route_simplified(&get_route(input.map, &expert_c));
    let route: Vec<LaneRef> = simplified.iter().map(|s| s[0]).collect();
    let (ego_progress, expert_progress, ratio) = if simplified.is_empty() {
        (0.0, 0.0, 1.0)
    } else {
        let blocks = roadblock_pairs(input.map, &simplified);
        let e: f64 = per_frame_progress(&blocks, &ego_c).iter().sum();
        let x: f64 = per_frame_progress(&blocks, &expert_c).iter().sum();
        (e, x, progress_ratio(e, x))
    };
    ProgressReport {
        route,
        ego_progress,
        expert_progress,
        ratio,
        making_progress: if ratio >= MIN_PROGRESS_RATIO {
            1.0
        } else {
            0.0
        },
    }
}
