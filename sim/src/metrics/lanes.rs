//! The devkit's `ego_lane_change` corner analysis (`metrics/utils/route_extractor.py`, devkit
//! commit e9241677): per step, the lanes/connectors of each footprint corner (tracked through
//! the previous step's candidates and their successors), and whether the four corners share a
//! lane/connector or lie in connected ones. Steps where they do not (or some corner is off
//! every lane) count as "in multiple lanes or non-drivable area" for the collision and TTC
//! metrics.

use std::collections::BTreeSet;

use super::MetricInput;
use crate::geometry::point_in_polygon;
use crate::map_query::{LaneRef, MapQuery};
use carp_ingest::map::Point2;

/// Whether the polygon of lane or connector `r` contains `p`.
pub(super) fn contains(map: &MapQuery<'_>, r: LaneRef, p: Point2) -> bool {
    map.polygon(r).is_some_and(|poly| point_in_polygon(p, poly))
}

/// The lane containing `p` (devkit `get_one_map_object`; the first one if several), else every
/// connector containing it.
pub(super) fn current_route_objects(map: &MapQuery<'_>, p: Point2) -> Vec<LaneRef> {
    let all = map.lanes_at(p);
    if let Some(l) = all.iter().find(|r| matches!(r, LaneRef::Lane(_))) {
        return vec![*l];
    }
    all.into_iter()
        .filter(|r| matches!(r, LaneRef::Connector(_)))
        .collect()
}

/// Candidates containing `p`; failing that, with a single candidate, its successors containing `p`.
pub(super) fn with_candidates(map: &MapQuery<'_>, p: Point2, cands: &[LaneRef]) -> Vec<LaneRef> {
    let mut out: Vec<LaneRef> = cands
        .iter()
        .copied()
        .filter(|r| contains(map, *r, p))
        .collect();
    if out.is_empty() && cands.len() == 1 {
        out = map
            .successors(cands[0])
            .into_iter()
            .filter(|r| contains(map, *r, p))
            .collect();
    }
    out
}

/// Devkit `extract_corners_route`: per step, the route objects of the corners (FL, RL, RR, FR).
pub fn corners_route(map: &MapQuery<'_>, corners: &[[Point2; 4]]) -> Vec<[Vec<LaneRef>; 4]> {
    let mut out = Vec::with_capacity(corners.len());
    let mut cand: Vec<LaneRef> = Vec::new();
    for (ind, cs) in corners.iter().enumerate() {
        let mut step: [Vec<LaneRef>; 4] = Default::default();
        let mut next: Vec<LaneRef> = Vec::new();
        for (k, c) in cs.iter().enumerate() {
            let mut objs = Vec::new();
            if !cand.is_empty() {
                objs = with_candidates(map, *c, &cand);
            }
            if objs.is_empty() {
                objs = current_route_objects(map, *c);
                // Devkit quirk: only at the second pose (ind == 1) does a re-search add to the
                // current candidate set.
                if ind == 1 {
                    for o in &objs {
                        if !cand.contains(o) {
                            cand.push(*o);
                        }
                    }
                }
            }
            for o in &objs {
                if !next.contains(o) {
                    next.push(*o);
                }
            }
            step[k] = objs;
        }
        out.push(step);
        cand = next;
    }
    out
}

fn outgoing(map: &MapQuery<'_>, objs: &[LaneRef]) -> BTreeSet<LaneRef> {
    objs.iter().flat_map(|o| map.successors(*o)).collect()
}

fn incoming(map: &MapQuery<'_>, objs: &[LaneRef]) -> BTreeSet<LaneRef> {
    objs.iter()
        .flat_map(|o| match o {
            LaneRef::Lane(f) => map.map.lane(*f).map_or(Vec::new(), |l| {
                l.incoming.iter().map(|c| LaneRef::Connector(*c)).collect()
            }),
            LaneRef::Connector(f) => map
                .map
                .connector(*f)
                .map_or(Vec::new(), |c| vec![LaneRef::Lane(c.exit_lane_fid)]),
        })
        .collect()
}

/// Devkit `extract_common_or_connecting_route_objs`, as "non-empty set" (true) or not.
fn common_or_connected(map: &MapQuery<'_>, c: &[Vec<LaneRef>; 4]) -> bool {
    if c.iter().any(|o| o.is_empty()) {
        return false;
    }
    let ids: Vec<BTreeSet<LaneRef>> = c.iter().map(|o| o.iter().copied().collect()).collect();
    let common = ids[1..]
        .iter()
        .fold(ids[0].clone(), |a, b| a.intersection(b).copied().collect());
    if !common.is_empty() {
        return true;
    }
    let [fl, rl, rr, fr] = [&ids[0], &ids[1], &ids[2], &ids[3]];
    let rr_or_out: BTreeSet<LaneRef> = rr.union(&outgoing(map, &c[2])).copied().collect();
    let rl_or_out: BTreeSet<LaneRef> = rl.union(&outgoing(map, &c[1])).copied().collect();
    let rear_connected = !rl.is_disjoint(&rr_or_out) || !rr.is_disjoint(&rl_or_out);
    if !rear_connected {
        return false;
    }
    let fl_or_in: BTreeSet<LaneRef> = fl.union(&incoming(map, &c[0])).copied().collect();
    let fr_or_in: BTreeSet<LaneRef> = fr.union(&incoming(map, &c[3])).copied().collect();
    let a: BTreeSet<LaneRef> = fl_or_in.intersection(&rr_or_out).copied().collect();
    let b: BTreeSet<LaneRef> = fr_or_in.intersection(&rl_or_out).copied().collect();
    !a.is_disjoint(&b)
}

/// Per step: true when the footprint corners are in common or connected lanes/connectors
/// (devkit `timestamps_in_common_or_connected_route_objs`).
pub fn in_common_or_connected(input: &MetricInput<'_>) -> Vec<bool> {
    let corners: Vec<[Point2; 4]> = input
        .ego
        .iter()
        .map(|s| s.footprint(&input.params).corners())
        .collect();
    let route = corners_route(input.map, &corners);
    let mut out = Vec::with_capacity(route.len());
    let mut prev: Option<(&[Vec<LaneRef>; 4], bool)> = None;
    for r in &route {
        // Devkit: recomputed only when the corner objects change from the previous step.
        let v = match prev {
            Some((p, v)) if p == r => v,
            _ => common_or_connected(input.map, r),
        };
        out.push(v);
        prev = Some((r, v));
    }
    out
}
