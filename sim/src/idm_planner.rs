//! The devkit's `IDMPlanner` (nuplan `simulation/planner/idm_planner.py` and
//! `abstract_idm_planner.py`, parameters from `idm_planner.yaml`), reimplemented.
//!
//! - On its first call it plans a lane path once: the starting edge is the first lane or
//!   connector of the first two route roadblocks whose polygon contains the ego centre (else
//!   the one nearest the ego footprint), then a breadth-first search over the route's
//!   interior edges toward the last route roadblock, one roadblock per depth (the longest
//!   branch when none reaches it). The target speed is the first edge's speed limit (10 m/s
//!   when it has none), raised to the ego's speed when that is higher.
//! - Every call: the ego centre is projected onto the path; 16 samples 0.5 s apart are
//!   propagated by forward-Euler IDM against the nearest object (ego-footprint distance) that
//!   intersects the ego's path ahead (`target speed · 8 s`, buffered by half the ego width,
//!   square caps, plus the footprint) among the agents within 40 m and the red-light lane
//!   connectors of the route; with nothing there, the path's end is a stopped leader.
//!
//! Devkit quirks reproduced: the path drops the last baseline point and the first of any two
//! coincident points (`create_path_from_se2` zips n states with n−1 flags) while the
//! projection line keeps them; after the first sample the leader is searched from the
//! *projected* ego state on the path (its footprint centred on the path), not the real one;
//! the objects do not move during the 8 s; the desired gap `s*` is not clamped at zero;
//! the gap is floored at the minimum gap and the acceleration clipped to [−decel, accel]; the trajectory holds centre poses on the path
//! (converted to the rear axle) at `now + k · 0.5 s`.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use carp_ingest::log::Category;
use carp_ingest::map::{MapModel, Point2, TrafficLightStatus};

use crate::geometry::{
    OrientedBox, point_in_polygon, point_ring_distance, points_bounds, polygon_distance,
    polygons_intersect,
};
use crate::map_query::LaneRef;
use crate::path::{InterpolatedPath, discrete_path};
use crate::sim::PlannerInput;
use crate::trajectory::{Trajectory, TrajectoryPoint};
use crate::vehicle::principal_value;

/// IDM planner parameters (the devkit's `idm_planner.yaml`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdmConfig {
    /// Desired speed when the first lane has no limit, m/s (`target_velocity`).
    pub target_speed: f64,
    /// Minimum gap to the leader, m (`min_gap_to_lead_agent`).
    pub min_gap: f64,
    /// Desired time headway, s (`headway_time`).
    pub headway: f64,
    /// Maximum acceleration, m/s² (`accel_max`).
    pub accel_max: f64,
    /// Comfortable deceleration, m/s² (`decel_max`).
    pub decel_max: f64,
    /// Trajectory samples (`planned_trajectory_samples`).
    pub samples: usize,
    /// Time between samples, s (`planned_trajectory_sample_interval`).
    pub sample_interval: f64,
    /// Radius around the ego centre of the objects considered, m (`occupancy_map_radius`).
    pub occupancy_radius: f64,
}

impl Default for IdmConfig {
    fn default() -> Self {
        IdmConfig {
            target_speed: 10.0,
            min_gap: 1.0,
            headway: 1.5,
            accel_max: 1.0,
            decel_max: 3.0,
            samples: 16,
            sample_interval: 0.5,
            occupancy_radius: 40.0,
        }
    }
}

/// The lane path planned on the first call.
#[derive(Debug, Clone)]
struct EgoPath {
    /// The devkit's `InterpolatedPath` of the planned edges.
    path: InterpolatedPath,
    /// All baseline points, for projecting the ego centre.
    line: Vec<Point2>,
    /// Candidate edges (interior edges of the route blocks).
    candidates: BTreeSet<LaneRef>,
}

/// Arc length of the point of `line` nearest `p` (shapely's `project`: the first nearest).
fn project(line: &[Point2], p: Point2) -> f64 {
    let mut best = (f64::INFINITY, 0.0);
    let mut acc = 0.0;
    for w in line.windows(2) {
        let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
        let l2 = dx * dx + dy * dy;
        let l = l2.sqrt();
        let t = if l2 > 0.0 {
            (((p[0] - w[0][0]) * dx + (p[1] - w[0][1]) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = (p[0] - w[0][0] - t * dx).hypot(p[1] - w[0][1] - t * dy);
        if d < best.0 {
            best = (d, acc + t * l);
        }
        acc += l;
    }
    best.1
}

/// The ego's expanded path: the trimmed path buffered by `half` (round joins, square caps)
/// as rectangles per segment and discs at the inner vertices, plus the ego footprint.
struct Corridor {
    rects: Vec<([Point2; 4], [f64; 4])>,
    discs: Vec<Point2>,
    half: f64,
    footprint: [Point2; 4],
    /// Bounds of everything above, for a quick reject.
    bounds: [f64; 4],
}

/// True iff two bounds overlap or touch after growing `a` by `pad`.
fn bounds_meet(a: &[f64; 4], b: &[f64; 4], pad: f64) -> bool {
    a[0] - pad <= b[2] && b[0] <= a[2] + pad && a[1] - pad <= b[3] && b[1] <= a[3] + pad
}

impl Corridor {
    fn new(line: &[Point2], half: f64, footprint: [Point2; 4]) -> Self {
        let segs: Vec<(Point2, Point2)> = line
            .windows(2)
            .filter(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) > 1e-9)
            .map(|w| (w[0], w[1]))
            .collect();
        let n = segs.len();
        let rects: Vec<[Point2; 4]> = segs
            .iter()
            .enumerate()
            .map(|(i, &(a, b))| {
                let l = (b[0] - a[0]).hypot(b[1] - a[1]);
                let (ux, uy) = ((b[0] - a[0]) / l, (b[1] - a[1]) / l);
                // Square caps extend the first and last segments by `half`.
                let ea = if i == 0 { half } else { 0.0 };
                let eb = if i + 1 == n { half } else { 0.0 };
                let a2 = [a[0] - ux * ea, a[1] - uy * ea];
                let b2 = [b[0] + ux * eb, b[1] + uy * eb];
                let (nx, ny) = (-uy * half, ux * half);
                [
                    [a2[0] + nx, a2[1] + ny],
                    [b2[0] + nx, b2[1] + ny],
                    [b2[0] - nx, b2[1] - ny],
                    [a2[0] - nx, a2[1] - ny],
                ]
            })
            .collect();
        let rects: Vec<([Point2; 4], [f64; 4])> = rects
            .into_iter()
            .map(|r: [Point2; 4]| (r, points_bounds(&r)))
            .collect();
        let discs: Vec<Point2> = segs.iter().skip(1).map(|s| s.0).collect();
        let mut all: Vec<Point2> = footprint.to_vec();
        all.extend(rects.iter().flat_map(|r| r.0));
        let mut bounds = points_bounds(&all);
        let d = points_bounds(&discs);
        if !discs.is_empty() {
            bounds = [
                bounds[0].min(d[0] - half),
                bounds[1].min(d[1] - half),
                bounds[2].max(d[2] + half),
                bounds[3].max(d[3] + half),
            ];
        }
        Corridor {
            rects,
            discs,
            half,
            footprint,
            bounds,
        }
    }

    fn intersects(&self, poly: &[Point2]) -> bool {
        let pb = points_bounds(poly);
        if !bounds_meet(&self.bounds, &pb, 0.0) {
            return false;
        }
        polygons_intersect(&self.footprint, poly)
            || self
                .rects
                .iter()
                .any(|(r, b)| bounds_meet(b, &pb, 0.0) && polygons_intersect(r, poly))
            || self.discs.iter().any(|c| {
                bounds_meet(&[c[0], c[1], c[0], c[1]], &pb, self.half)
                    && point_ring_distance(*c, poly) <= self.half
            })
    }
}

fn ring(b: &OrientedBox) -> [Point2; 4] {
    b.corners()
}

/// Interior edges of a route roadblock or roadblock connector id.
fn interior_edges(map: &MapModel, id: i64) -> Option<Vec<LaneRef>> {
    if let Some(&i) = map.roadblock_by_fid.get(&id) {
        return Some(
            map.roadblocks[i]
                .lane_fids
                .iter()
                .map(|f| LaneRef::Lane(*f))
                .collect(),
        );
    }
    map.roadblock_connector_by_fid.get(&id).map(|&i| {
        map.roadblock_connectors[i]
            .connector_fids
            .iter()
            .map(|f| LaneRef::Connector(*f))
            .collect()
    })
}

/// Why the planner could not plan (the devkit raises an assertion in these cases).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IdmFailure {
    /// The route has fewer than two roadblocks (devkit: `_route_roadblocks should have at
    /// least 2 elements`).
    ShortRoute,
    /// No route block was found in the map, or no starting edge.
    NoStart,
    /// The planned path has fewer than two points.
    ShortPath,
}

/// The devkit's `IDMPlanner`: plans its path on the first call, then IDM along it.
#[derive(Debug, Clone)]
pub struct IdmPlanner {
    cfg: IdmConfig,
    path: Option<EgoPath>,
    target_speed: f64,
    failure: Option<IdmFailure>,
}

impl IdmPlanner {
    /// A planner that has not planned its path yet.
    pub fn new(cfg: IdmConfig) -> Self {
        IdmPlanner {
            cfg,
            path: None,
            target_speed: cfg.target_speed,
            failure: None,
        }
    }

    /// Why the first call could not plan a path, if it could not (the devkit fails the run;
    /// carp then falls back to constant velocity so the simulation still completes).
    pub fn failure(&self) -> Option<IdmFailure> {
        self.failure
    }

    fn init(&mut self, input: &PlannerInput<'_>) -> Result<EgoPath, IdmFailure> {
        let map = input.map.map;
        let q = input.map;
        let blocks: Vec<(i64, Vec<LaneRef>)> = input
            .route_roadblocks
            .iter()
            .filter_map(|&id| interior_edges(map, id).map(|e| (id, e)))
            .collect();
        if input.route_roadblocks.len() < 2 {
            return Err(IdmFailure::ShortRoute);
        }
        if blocks.len() < 2 {
            return Err(IdmFailure::NoStart);
        }
        let candidates: BTreeSet<LaneRef> =
            blocks.iter().flat_map(|b| b.1.iter().copied()).collect();
        let p = input.params;
        let center = input.ego.center(&p);
        let footprint = ring(&input.ego.footprint(&p));
        // Starting edge.
        let mut start = None;
        let mut closest = f64::INFINITY;
        for &e in blocks[0].1.iter().chain(&blocks[1].1) {
            let Some(poly) = q.polygon(e) else { continue };
            if point_in_polygon(center, poly) {
                start = Some(e);
                break;
            }
            let d = polygon_distance(&poly.exterior, &footprint);
            if d < closest {
                start = Some(e);
                closest = d;
            }
        }
        let start = start.ok_or(IdmFailure::NoStart)?;
        // Breadth-first search, one roadblock per depth.
        let offset = usize::from(q.parent(start) == Some(blocks[1].0));
        let target = blocks[blocks.len() - 1].0;
        let target_depth = blocks.len() - offset;
        let mut queue: VecDeque<Option<LaneRef>> = VecDeque::from([Some(start), None]);
        let mut parent: BTreeMap<(LaneRef, usize), Option<LaneRef>> = BTreeMap::new();
        parent.insert((start, 1), None);
        let (mut end, mut end_depth, mut depth) = (start, 1usize, 1usize);
        while let Some(cur) = queue.pop_front() {
            if depth > target_depth {
                break;
            }
            let Some(cur) = cur else {
                depth += 1;
                queue.push_back(None);
                if queue.front() == Some(&None) {
                    break;
                }
                continue;
            };
            if q.parent(cur) == Some(target) && depth == target_depth {
                end = cur;
                end_depth = depth;
                break;
            }
            for next in q.successors(cur) {
                if candidates.contains(&next) {
                    queue.push_back(Some(next));
                    parent.insert((next, depth + 1), Some(cur));
                    end = next;
                    end_depth = depth + 1;
                }
            }
        }
        let mut plan = vec![end];
        let (mut e, mut d) = (end, end_depth);
        while let Some(Some(p)) = parent.get(&(e, d)) {
            plan.push(*p);
            e = *p;
            d -= 1;
        }
        plan.reverse();
        // Target speed: the first edge's limit (or the default), at least the ego's speed.
        let limit = q
            .speed_limit(plan[0])
            .filter(|v| *v != 0.0)
            .unwrap_or(self.cfg.target_speed);
        let ego_speed = input.ego.v.abs();
        self.target_speed = if limit > ego_speed { limit } else { ego_speed };
        // Discrete path: every baseline point with its heading to the next point.
        let pts: Vec<[f64; 3]> = plan
            .iter()
            .flat_map(|e| discrete_path(q.baseline(*e)))
            .collect();
        let line: Vec<Point2> = pts.iter().map(|p| [p[0], p[1]]).collect();
        let path = InterpolatedPath::from_poses(&pts).ok_or(IdmFailure::ShortPath)?;
        Ok(EgoPath {
            path,
            line,
            candidates,
        })
    }

    /// The devkit's `compute_planner_trajectory` for this iteration.
    pub fn plan(&mut self, input: &PlannerInput<'_>) -> Trajectory {
        if self.path.is_none() && self.failure.is_none() {
            match self.init(input) {
                Ok(p) => self.path = Some(p),
                Err(f) => self.failure = Some(f),
            }
        }
        let Some(ego_path) = &self.path else {
            return crate::planners::constant_velocity(input);
        };
        let path = &ego_path.path;
        let cfg = &self.cfg;
        let p = input.params;
        let center = input.ego.center(&p);
        // Occupancy map: agents within the radius, then red-light connectors of the route.
        struct Obj {
            poly: Vec<Point2>,
            heading: f64,
            speed: f64,
            red_light: bool,
        }
        let mut objs: Vec<Obj> = input
            .agents
            .iter()
            .filter(|a| (a.bx.x - center[0]).hypot(a.bx.y - center[1]) < cfg.occupancy_radius)
            .map(|a| Obj {
                poly: ring(&a.bx).to_vec(),
                heading: a.bx.heading,
                // Static objects are not `Agent`s: their projected speed is 0.
                speed: match a.category {
                    Category::Vehicle | Category::Pedestrian | Category::Bicycle => a.speed,
                    _ => 0.0,
                },
                red_light: false,
            })
            .collect();
        for l in input.lights {
            let r = LaneRef::Connector(l.connector_fid);
            if l.status == TrafficLightStatus::Red
                && ego_path.candidates.contains(&r)
                && let Some(poly) = input.map.polygon(r)
            {
                objs.push(Obj {
                    poly: poly.exterior.clone(),
                    heading: 0.0,
                    speed: 0.0,
                    red_light: true,
                });
            }
        }
        let horizon = cfg.samples as f64 * cfg.sample_interval;
        let mut progress = project(&ego_path.line, center);
        let mut v = input.ego.v;
        let d = p.rear_axle_to_center;
        let pose_at = |prog: f64| path.at(path.clamp(prog));
        let to_point = |c: [f64; 3], t: f64, v: f64| TrajectoryPoint {
            t,
            x: c[0] - d * c[2].cos(),
            y: c[1] - d * c[2].sin(),
            heading: c[2],
            v,
        };
        let mut pts = vec![to_point(pose_at(progress), input.time_s, v)];
        // The state whose footprint the leader search uses: the real ego, then the projections.
        let mut ego_box = input.ego.footprint(&p);
        let t0_us = (input.time_s * 1e6).round() as i64;
        let step_us = (cfg.sample_interval * 1e6) as i64;
        for k in 1..=cfg.samples {
            let fp = ring(&ego_box);
            let trimmed = path.trim(
                path.clamp(progress),
                path.clamp(progress + self.target_speed.abs() * horizon),
            );
            let corridor = Corridor::new(&trimmed, p.width / 2.0, fp);
            let mut nearest: Option<(f64, usize)> = None;
            for (i, o) in objs.iter().enumerate() {
                if corridor.intersects(&o.poly) {
                    let dist = polygon_distance(&fp, &o.poly);
                    if nearest.is_none_or(|(best, _)| dist < best) {
                        nearest = Some((dist, i));
                    }
                }
            }
            // (gap to the leader's rear, leader speed along the ego heading, leader rear length)
            let (lead_x, lead_v, lead_lr) = match nearest {
                Some((dist, i)) if objs[i].red_light => (dist, 0.0, 0.0),
                Some((dist, i)) => {
                    let rel = principal_value(objs[i].heading - ego_box.heading);
                    (dist, objs[i].speed * rel.cos(), 0.0)
                }
                None => (path.end() - progress, 0.0, p.length() / 2.0),
            };
            // Forward-Euler IDM over one sample interval from progress 0.
            let s_star = cfg.min_gap
                + v * cfg.headway
                + v * (v - lead_v) / (2.0 * (cfg.accel_max * cfg.decel_max).sqrt());
            let s_alpha = (lead_x - lead_lr).max(cfg.min_gap);
            let accel = cfg.accel_max
                * (1.0 - (v / self.target_speed).powi(4) - (s_star / s_alpha).powi(2));
            progress += cfg.sample_interval * v;
            // `solve_forward_euler_idm_policy` clips the acceleration to [−decel, accel].
            let accel = accel.clamp(-cfg.decel_max, cfg.accel_max);
            v = (v + cfg.sample_interval * accel).max(0.0);
            let c = pose_at(progress);
            let t = (t0_us + k as i64 * step_us) as f64 * 1e-6;
            pts.push(to_point(c, t, v));
            ego_box = OrientedBox {
                x: c[0],
                y: c[1],
                heading: c[2],
                length: p.length(),
                width: p.width,
            };
        }
        Trajectory::new(pts)
    }
}
