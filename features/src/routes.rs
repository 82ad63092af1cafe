//! Candidate routes (lateral modes): the lane(s) the ego is on, a depth-first search over
//! successors from them and from their left/right neighbour lanes (lane changes), resampled at
//! `route_spacing_m` from the ego's projection onto each route.
//!
//! Rules:
//! - Start elements: lanes/connectors whose centreline is within [`START_RADIUS_M`] of the ego
//!   and whose direction at the projection agrees with the ego heading within
//!   [`START_MAX_ANGLE_RAD`]; an ego projecting onto the very end of an element with no
//!   successors (past a dead end / the map edge) is not on it. Plus the left/right neighbours of
//!   start lanes (lane changes), projected the same way.
//! - Search: every successor path from a start until the length ahead of the projection reaches
//!   `(route_points - 1) * route_spacing_m`, or a dead end (no successor), or
//!   [`MAX_DEPTH`] elements; at most [`MAX_PATHS`] paths per start. No element repeats in a path.
//! - Full-length routes win: shorter ones are kept only when no full-length one exists (their
//!   missing points are invalid).
//! - Ranking: routes whose every element lies on the scene's roadblock route first, then by
//!   lateral offset (ego distance to the route start), then by element ids.

use carp_ingest::mappack::MapPack;

use crate::config::FeatureConfig;
use crate::frame::{AnchorFrame, wrap_angle};
use crate::geom::{Projection, Pt, dist, polyline_length, project_polyline, sample_polyline};
use crate::sample::{FUT_CH, NO_ELEMENT, Sample};
use crate::spatial::MapIndex;

/// Max distance (m) from the ego rear axle to the centreline of an element it is "on".
pub const START_RADIUS_M: f64 = 3.0;
/// Max heading difference between the ego and the element direction at its projection.
pub const START_MAX_ANGLE_RAD: f64 = std::f64::consts::FRAC_PI_3;
/// Max elements followed by one path of the search.
pub const MAX_DEPTH: usize = 64;
/// Max paths enumerated per start element.
pub const MAX_PATHS: usize = 256;

/// One candidate route.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Route {
    /// Element ids in travel order (all of them, not truncated).
    pub ids: Vec<u32>,
    /// Valid resampled points (location frame) with headings, from the ego's projection on.
    pub points: Vec<(Pt, f64)>,
    /// Every element's roadblock is on the scene route.
    pub follows: bool,
    /// Distance from the ego to the route start.
    pub offset: f64,
    /// Length of the route geometry ahead of the start.
    pub length: f64,
}

#[derive(Debug, Clone, Copy)]
struct Start {
    id: u32,
    proj: Projection,
}

fn seg_heading(pts: &[Pt], seg: usize) -> f64 {
    let (a, b) = (pts[seg], pts[seg + 1]);
    (b[1] - a[1]).atan2(b[0] - a[0])
}

/// The start elements (see module rules), nearest first.
fn start_elements(pack: &MapPack, index: &MapIndex, ego: Pt, heading: f64) -> Vec<Start> {
    let mut starts: Vec<Start> = Vec::new();
    for (_, id) in index.lanes_within(ego, START_RADIUS_M) {
        let pts = index.polyline(id);
        let Some(proj) = project_polyline(ego, pts) else {
            continue;
        };
        if wrap_angle(seg_heading(pts, proj.seg) - heading).abs() > START_MAX_ANGLE_RAD {
            continue;
        }
        let e = &pack.elements[id as usize];
        let at_end = proj.seg + 2 == pts.len() && proj.t >= 1.0;
        if at_end && e.successors.is_empty() {
            continue;
        }
        starts.push(Start { id, proj });
    }
    let direct: Vec<u32> = starts.iter().map(|s| s.id).collect();
    for id in direct {
        let e = &pack.elements[id as usize];
        for n in [e.left_neighbor, e.right_neighbor].into_iter().flatten() {
            if starts.iter().any(|s| s.id == n) || n as usize >= pack.elements.len() {
                continue;
            }
            if let Some(proj) = project_polyline(ego, index.polyline(n)) {
                starts.push(Start { id: n, proj });
            }
        }
    }
    starts
}

fn dfs(
    pack: &MapPack,
    index: &MapIndex,
    path: &mut Vec<u32>,
    len: f64,
    need: f64,
    out: &mut Vec<Vec<u32>>,
) {
    if out.len() >= MAX_PATHS {
        return;
    }
    if len >= need || path.len() >= MAX_DEPTH {
        out.push(path.clone());
        return;
    }
    let last = *path.last().expect("path starts non-empty");
    let mut succ: Vec<u32> = pack.elements[last as usize]
        .successors
        .iter()
        .copied()
        .filter(|&s| {
            (s as usize) < pack.elements.len()
                && pack.elements[s as usize].kind.is_lane_like()
                && index.polyline(s).len() >= 2
                && !path.contains(&s)
        })
        .collect();
    succ.sort_unstable();
    succ.dedup();
    if succ.is_empty() {
        out.push(path.clone());
        return;
    }
    for s in succ {
        path.push(s);
        dfs(
            pack,
            index,
            path,
            len + polyline_length(index.polyline(s)),
            need,
            out,
        );
        path.pop();
    }
}

/// Geometry of a path from the start projection on (consecutive duplicate joints dropped).
fn path_geometry(index: &MapIndex, start: &Start, ids: &[u32]) -> Vec<Pt> {
    let first = index.polyline(ids[0]);
    let mut g = vec![start.proj.point];
    g.extend_from_slice(&first[start.proj.seg + 1..]);
    for &id in &ids[1..] {
        for &p in index.polyline(id) {
            if dist(*g.last().expect("non-empty"), p) > 1e-3 {
                g.push(p);
            }
        }
    }
    g
}

/// Finds and ranks the candidate routes (at most `num_routes`).
pub(crate) fn find_routes(
    pack: &MapPack,
    index: &MapIndex,
    ego: Pt,
    heading: f64,
    scene_route: &[i64],
    cfg: &FeatureConfig,
) -> Vec<Route> {
    let need = (cfg.route_points.saturating_sub(1)) as f64 * cfg.route_spacing_m;
    let mut routes = Vec::new();
    for start in start_elements(pack, index, ego, heading) {
        let ahead = polyline_length(index.polyline(start.id)) - start.proj.s;
        let mut paths = Vec::new();
        dfs(pack, index, &mut vec![start.id], ahead, need, &mut paths);
        for ids in paths {
            let geom = path_geometry(index, &start, &ids);
            let points: Vec<(Pt, f64)> =
                sample_polyline(&geom, 0.0, cfg.route_spacing_m, cfg.route_points)
                    .into_iter()
                    .flatten()
                    .collect();
            let follows = !scene_route.is_empty()
                && ids.iter().all(|&i| {
                    scene_route
                        .binary_search(&pack.elements[i as usize].roadblock_fid)
                        .is_ok()
                });
            routes.push(Route {
                length: polyline_length(&geom),
                ids,
                points,
                follows,
                offset: start.proj.dist,
            });
        }
    }
    if routes.iter().any(|r| r.length >= need - 1e-6) {
        routes.retain(|r| r.length >= need - 1e-6);
    }
    routes.sort_by(|a, b| {
        (!a.follows)
            .cmp(&!b.follows)
            .then(a.offset.total_cmp(&b.offset))
            .then(a.ids.cmp(&b.ids))
    });
    routes.dedup_by(|a, b| a.ids == b.ids);
    routes.truncate(cfg.num_routes);
    routes
}

/// Writes the routes into the sample's route fields (anchor frame, padded).
pub(crate) fn write_routes(
    routes: &[Route],
    anchor: &AnchorFrame,
    cfg: &FeatureConfig,
    s: &mut Sample,
) {
    let (l, r, e) = (cfg.num_routes, cfg.route_points, cfg.route_max_elements);
    s.routes = vec![0.0; l * r * FUT_CH];
    s.routes_point_valid = vec![false; l * r];
    s.routes_valid = vec![false; l];
    s.route_element_ids = vec![NO_ELEMENT; l * e];
    for (i, route) in routes.iter().enumerate() {
        s.routes_valid[i] = true;
        for (j, &(p, h)) in route.points.iter().enumerate() {
            let a = anchor.point(p);
            let o = (i * r + j) * FUT_CH;
            s.routes[o..o + FUT_CH].copy_from_slice(&[
                a[0] as f32,
                a[1] as f32,
                anchor.heading(h) as f32,
            ]);
            s.routes_point_valid[i * r + j] = true;
        }
        for (j, &id) in route.ids.iter().take(e).enumerate() {
            s.route_element_ids[i * e + j] = id;
        }
    }
}
