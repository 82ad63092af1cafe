//! Reactive agents for CLS-R: the devkit's `IDMAgents` observation (nuplan
//! `simulation/observation/idm_agents.py` and `observation/idm/`, parameters from
//! `idm_agents_observation.yaml`), reimplemented.
//!
//! - **Build** (scenario start): every vehicle of the first iteration that stands in a lane (or,
//!   in an intersection, in a lane connector) is snapped to the baseline whose heading at the
//!   foot point is closest to its own; it is dropped when its snapped box overlaps the ego, an
//!   open-loop object or an earlier agent. Its speed is the magnitude of its velocity, its path
//!   the baseline's, its target speed that edge's limit (10 m/s without one).
//! - **Each step**, in build order and each seeing the others' updates so far: agents farther
//!   than 100 m from the ego are removed for good; the route is extended edge by edge (the
//!   least curved allowed successor; a signalised connector only when green, any other edge
//!   unless its id is red) until 20 m + target speed · 1.5 s lie ahead; the stop lines of red
//!   connectors on the route are added to the occupancy map; the leader is the nearest entry
//!   (ego footprint, other agents' projected footprints, open-loop objects, stop lines) that
//!   touches the path ahead buffered by half the width (flat caps), its distance measured from
//!   this agent's own projected footprint; one forward-Euler IDM step follows.
//! - **Observation**: the agents' boxes on their paths and the log's open-loop objects
//!   (pedestrians, barriers, czone signs, cones, generic objects). Bicycles are neither, so
//!   they vanish in CLS-R, as in the devkit.
//!
//! Devkit quirks reproduced: the heading match at build compares raw (unwrapped) differences;
//! an agent's reported pose interpolates the path's vertex headings; the leader distance starts
//! from the agent's projected footprint (box + 1.5 s of travel), not its box; the path is
//! rebuilt from the remaining path plus the new edge with the progress reset to 0 (an overshoot
//! past the old end is lost); lane and connector ids are compared as plain numbers against the
//! traffic-light lists (a lane whose fid equals a red connector's is treated as red); the target
//! speed follows the route's last edge; the lights used are those of the next iteration.

use std::collections::{BTreeMap, VecDeque};

use carp_ingest::log::{Category, LogData, TrafficLight};
use carp_ingest::map::{Point2, PolygonKind, TrafficLightStatus};

use crate::geometry::{
    OrientedBox, point_at_arc_length, point_ring_distance, points_bounds, polygon_distance,
    polygons_intersect, polyline_length, project_onto_polyline,
};
use crate::map_query::{LaneRef, MapQuery};
use crate::metrics::AgentBox;
use crate::path::{InterpolatedPath, discrete_path};
use crate::vehicle::{VehicleParams, VehicleState, principal_value};

/// IDM agents parameters (the devkit's `idm_agents_observation.yaml`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdmAgentsConfig {
    /// Desired speed when the agent's edge has no limit, m/s (`target_velocity`).
    pub target_speed: f64,
    /// Minimum gap to the leader, m (`min_gap_to_lead_agent`).
    pub min_gap: f64,
    /// Desired time headway, s (`headway_time`).
    pub headway: f64,
    /// Maximum acceleration, m/s² (`accel_max`).
    pub accel_max: f64,
    /// Maximum deceleration, m/s² (`decel_max`).
    pub decel_max: f64,
    /// Path length to keep ahead beyond target speed · headway, m (`minimum_path_length`).
    pub minimum_path_length: f64,
    /// Agents farther than this from the ego centre are removed, m (`radius`).
    pub radius: f64,
}

impl Default for IdmAgentsConfig {
    fn default() -> Self {
        IdmAgentsConfig {
            target_speed: 10.0,
            min_gap: 1.0,
            headway: 1.5,
            accel_max: 1.0,
            decel_max: 2.0,
            minimum_path_length: 20.0,
            radius: 100.0,
        }
    }
}

/// The log categories replayed open loop beside the IDM agents (`open_loop_detections_types`,
/// in its order: the devkit lists the objects type by type in this order).
pub const OPEN_LOOP: [Category; 5] = [
    Category::Pedestrian,
    Category::Barrier,
    Category::CzoneSign,
    Category::TrafficCone,
    Category::GenericObject,
];

/// True for the categories replayed open loop.
pub fn is_open_loop(c: Category) -> bool {
    OPEN_LOOP.contains(&c)
}

/// The log's open-loop objects of a frame, type by type in [`OPEN_LOOP`] order, then row order.
fn open_loop_boxes(log: &LogData, frame: usize) -> Vec<AgentBox> {
    let mut v: Vec<AgentBox> = log_boxes(log, frame)
        .filter(|a| is_open_loop(a.category))
        .collect();
    v.sort_by_key(|a| OPEN_LOOP.iter().position(|c| *c == a.category));
    v
}

/// Arc length subdivision of shapely's round joins (`quad_segs` = 16 per quarter circle).
const JOIN_QUANTUM: f64 = std::f64::consts::FRAC_PI_2 / 16.0;

/// A planar region as a union of simple polygons (boxes, buffer rectangles, join wedges, stop
/// polygons), with bounds for a quick reject.
#[derive(Debug, Clone, Default)]
struct Shape {
    parts: Vec<(Vec<Point2>, [f64; 4])>,
    bounds: [f64; 4],
}

fn bounds_gap(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let dx = (b[0] - a[2]).max(a[0] - b[2]).max(0.0);
    let dy = (b[1] - a[3]).max(a[1] - b[3]).max(0.0);
    dx.hypot(dy)
}

impl Shape {
    fn empty() -> Self {
        Shape {
            parts: Vec::new(),
            bounds: [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ],
        }
    }

    fn push(&mut self, ring: Vec<Point2>) {
        let b = points_bounds(&ring);
        self.bounds = [
            self.bounds[0].min(b[0]),
            self.bounds[1].min(b[1]),
            self.bounds[2].max(b[2]),
            self.bounds[3].max(b[3]),
        ];
        self.parts.push((ring, b));
    }

    fn polygon(ring: Vec<Point2>) -> Self {
        let mut s = Shape::empty();
        s.push(ring);
        s
    }

    fn boxed(b: &OrientedBox) -> Self {
        Shape::polygon(b.corners().to_vec())
    }

    fn union(mut self, other: Shape) -> Self {
        for (r, _) in other.parts {
            self.push(r);
        }
        self
    }

    fn intersects(&self, o: &Shape) -> bool {
        if bounds_gap(&self.bounds, &o.bounds) > 0.0 {
            return false;
        }
        self.parts.iter().any(|(a, ab)| {
            o.parts
                .iter()
                .any(|(b, bb)| bounds_gap(ab, bb) <= 0.0 && polygons_intersect(a, b))
        })
    }

    fn distance(&self, o: &Shape) -> f64 {
        let mut best = f64::INFINITY;
        for (a, ab) in &self.parts {
            for (b, bb) in &o.parts {
                if bounds_gap(ab, bb) < best {
                    best = best.min(polygon_distance(a, b));
                }
            }
        }
        best
    }
}

/// shapely's `LineString.buffer(half, cap_style=flat)` (round joins, 16 segments a quarter):
/// a rectangle per segment and, on the outer side of every turn, the join's circular wedge.
fn buffer_flat(line: &[Point2], half: f64) -> Shape {
    let mut pts: Vec<Point2> = Vec::with_capacity(line.len());
    for &p in line {
        if pts
            .last()
            .is_none_or(|q: &Point2| (p[0] - q[0]).hypot(p[1] - q[1]) > 1e-12)
        {
            pts.push(p);
        }
    }
    let mut s = Shape::empty();
    let dirs: Vec<Point2> = pts
        .windows(2)
        .map(|w| {
            let l = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            [(w[1][0] - w[0][0]) / l, (w[1][1] - w[0][1]) / l]
        })
        .collect();
    for (i, w) in pts.windows(2).enumerate() {
        let n = [-dirs[i][1] * half, dirs[i][0] * half];
        let (a, b) = (w[0], w[1]);
        s.push(vec![
            [a[0] + n[0], a[1] + n[1]],
            [b[0] + n[0], b[1] + n[1]],
            [b[0] - n[0], b[1] - n[1]],
            [a[0] - n[0], a[1] - n[1]],
        ]);
    }
    for i in 1..dirs.len() {
        let (d1, d2) = (dirs[i - 1], dirs[i]);
        let turn = (d1[0] * d2[1] - d1[1] * d2[0]).atan2(d1[0] * d2[0] + d1[1] * d2[1]);
        if turn.abs() < 1e-12 {
            continue;
        }
        // Outer side: the right of a left turn, the left of a right turn.
        let side = if turn > 0.0 { -1.0 } else { 1.0 };
        let a0 = (d1[0] * side).atan2(-d1[1] * side);
        let v = pts[i];
        let n_seg = (turn.abs() / JOIN_QUANTUM + 0.5) as usize;
        let mut ring = vec![v];
        for k in 0..n_seg.max(1) {
            let a = a0 + turn * k as f64 / n_seg.max(1) as f64;
            ring.push([v[0] + half * a.cos(), v[1] + half * a.sin()]);
        }
        let a1 = a0 + turn;
        ring.push([v[0] + half * a1.cos(), v[1] + half * a1.sin()]);
        s.push(ring);
    }
    s
}

/// An occupancy-map key (the devkit's string ids).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Key {
    Ego,
    Agent(u32),
    Open(u32),
    StopLine(i64),
}

/// The devkit's `STRTreeOccupancyMap`: shapes by key in insertion order (a dict).
#[derive(Debug, Clone, Default)]
struct Occupancy {
    entries: Vec<(Key, Shape)>,
}

impl Occupancy {
    fn set(&mut self, k: Key, s: Shape) {
        match self.entries.iter_mut().find(|e| e.0 == k) {
            Some(e) => e.1 = s,
            None => self.entries.push((k, s)),
        }
    }

    fn remove(&mut self, k: Key) {
        self.entries.retain(|e| e.0 != k);
    }

    fn contains(&self, k: Key) -> bool {
        self.entries.iter().any(|e| e.0 == k)
    }

    fn get(&self, k: Key) -> Option<&Shape> {
        self.entries.iter().find(|e| e.0 == k).map(|e| &e.1)
    }

    fn intersects_any(&self, s: &Shape) -> bool {
        self.entries.iter().any(|e| e.1.intersects(s))
    }
}

/// The lane-graph facts the agents read, with the devkit's semantics.
fn edge_fid(r: LaneRef) -> i64 {
    match r {
        LaneRef::Lane(f) | LaneRef::Connector(f) => f,
    }
}

/// The edge's own `speed_limit_mps` (lane or connector column).
fn own_speed_limit(q: &MapQuery<'_>, r: LaneRef) -> Option<f64> {
    match r {
        LaneRef::Lane(f) => q.map.lane(f).and_then(|l| l.speed_limit_mps),
        LaneRef::Connector(f) => q.map.connector(f).and_then(|c| c.speed_limit_mps),
    }
}

fn has_traffic_lights(q: &MapQuery<'_>, r: LaneRef) -> bool {
    match r {
        LaneRef::Lane(_) => false,
        LaneRef::Connector(f) => q.map.connector(f).is_some_and(|c| c.has_traffic_light),
    }
}

/// shapely `interpolate(s)` on a baseline (clamped; the exact end point at or past the end).
fn interpolate(line: &[Point2], len: f64, s: f64) -> Point2 {
    if s >= len {
        return line[line.len() - 1];
    }
    point_at_arc_length(line, s.max(0.0)).map_or(line[0], |(p, _)| p)
}

/// `get_nearest_pose_from_position`: the foot point and the heading to the point 0.5 m on (or
/// from 0.5 m back, at the end). Also returns the foot point's arc length.
fn nearest_pose(line: &[Point2], p: Point2) -> Option<([f64; 3], f64)> {
    let arc = project_onto_polyline(line, p)?.s;
    let len = polyline_length(line);
    let s1 = interpolate(line, len, arc);
    let s2 = interpolate(line, len, arc + 0.5);
    let h = if s1 == s2 {
        let b = interpolate(line, len, arc - 0.5);
        (s1[1] - b[1]).atan2(s1[0] - b[0])
    } else {
        (s2[1] - s1[1]).atan2(s2[0] - s1[0])
    };
    Some(([s1[0], s1[1], h], arc))
}

/// `compute_curvature` (Heron's formula, signed) of three points.
fn three_point_curvature(p1: Point2, p2: Point2, p3: Point2) -> f64 {
    let d = |a: Point2, b: Point2| (a[0] - b[0]).hypot(a[1] - b[1]);
    let (a, b, c) = (d(p1, p2), d(p2, p3), d(p3, p1));
    let surface_2 = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c));
    if surface_2 < 1e-6 {
        return 0.0;
    }
    let k = surface_2.sqrt() / 4.0;
    let den = a * b * c;
    let curvature = if den.abs() <= 1e-8 {
        0.0
    } else {
        4.0 * k / den
    };
    let side = ((p2[0] - p1[0]) * (p3[1] - p1[1]) - (p2[1] - p1[1]) * (p3[0] - p1[0])).signum();
    side * curvature
}

/// `get_curvature_at_arc_length(0.0)` with the 2 m estimation distance.
fn curvature_at_start(line: &[Point2]) -> f64 {
    let len = polyline_length(line);
    let (s1, s2, s3) = if len < 4.0 {
        (0.0, len / 2.0, len)
    } else {
        (0.0, 2.0, 4.0)
    };
    three_point_curvature(
        interpolate(line, len, s1),
        interpolate(line, len, s2),
        interpolate(line, len, s3),
    )
}

/// Traffic-light lists of one iteration, by status (connector ids as stored).
#[derive(Debug, Clone, Default)]
struct Lights {
    green: Vec<i64>,
    red: Vec<i64>,
}

impl Lights {
    fn of(rows: &[TrafficLight]) -> Self {
        let mut l = Lights::default();
        for r in rows {
            match r.status {
                TrafficLightStatus::Green => l.green.push(r.connector_fid),
                TrafficLightStatus::Red => l.red.push(r.connector_fid),
                _ => {}
            }
        }
        l
    }
}

/// One IDM agent.
#[derive(Debug, Clone)]
struct Agent {
    track: u32,
    length: f64,
    width: f64,
    route: VecDeque<LaneRef>,
    path: InterpolatedPath,
    progress: f64,
    speed: f64,
    target_speed: f64,
    /// The devkit's cached `_full_agent_state` pose (box centre), refreshed after each step.
    pose: [f64; 3],
}

impl Agent {
    fn bounded(&self) -> f64 {
        self.path.clamp(self.progress)
    }

    fn refresh_pose(&mut self) {
        self.pose = self.path.at(self.bounded());
    }

    fn bx(&self) -> OrientedBox {
        OrientedBox {
            x: self.pose[0],
            y: self.pose[1],
            heading: self.pose[2],
            length: self.length,
            width: self.width,
        }
    }

    /// `projected_footprint`: the path from half a length behind to half a length plus
    /// speed · headway ahead, buffered by half the width (flat caps), with the box.
    fn projected_footprint(&self, headway: f64) -> Shape {
        let a = self.path.clamp(self.progress - self.length / 2.0);
        let b = self
            .path
            .clamp(self.progress + self.length / 2.0 + self.speed * headway);
        buffer_flat(&self.path.trim(a, b), self.width / 2.0).union(Shape::boxed(&self.bx()))
    }

    /// `plan_route`: extend the route while less than `min_len + target · headway` is ahead.
    fn plan_route(&mut self, q: &MapQuery<'_>, lights: &Lights, cfg: &IdmAgentsConfig) {
        while self.path.end() - self.progress
            < cfg.minimum_path_length + self.target_speed * cfg.headway
        {
            let Some(&last) = self.route.back() else {
                break;
            };
            let allowed: Vec<LaneRef> = q
                .successors(last)
                .into_iter()
                .filter(|&e| {
                    if has_traffic_lights(q, e) {
                        lights.green.contains(&edge_fid(e))
                    } else {
                        !lights.red.contains(&edge_fid(e))
                    }
                })
                .collect();
            let mut best: Option<(f64, LaneRef)> = None;
            for e in allowed {
                let line = q.baseline(e);
                if line.len() < 2 {
                    continue;
                }
                let k = curvature_at_start(line).abs();
                if best.is_none_or(|(b, _)| k < b) {
                    best = Some((k, e));
                }
            }
            let Some((_, next)) = best else { break };
            let mut poses = self.path.trim_up_to(self.bounded());
            poses.extend(discrete_path(q.baseline(next)));
            let Some(path) = InterpolatedPath::from_poses(&poses) else {
                break;
            };
            if self.route.len() == 5 {
                self.route.pop_front();
            }
            self.route.push_back(next);
            self.path = path;
            self.progress = 0.0;
        }
    }
}

/// Counts of what the build did, for reports and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IdmAgentsBuild {
    /// Vehicles of the first iteration.
    pub vehicles: usize,
    /// Of them, not in a lane or connector (dropped).
    pub off_map: usize,
    /// Of them, overlapping the ego, an open-loop object or an earlier agent once snapped.
    pub overlapping: usize,
    /// Of them, on a baseline too short for a path (the devkit raises here).
    pub short_path: usize,
}

/// The devkit's `IDMAgents`: IDM vehicles on map rails plus the log's open-loop objects.
#[derive(Debug, Clone)]
pub struct IdmAgents {
    cfg: IdmAgentsConfig,
    agents: Vec<Agent>,
    occupancy: Occupancy,
    stop_lines: BTreeMap<i64, Vec<Point2>>,
    /// What the build kept and dropped.
    pub build: IdmAgentsBuild,
}

/// The log's boxes of one frame as metric boxes, in the order the devkit reads them (the
/// `lidar_box` row order).
fn log_boxes(log: &LogData, frame: usize) -> impl Iterator<Item = AgentBox> + '_ {
    let mut rows: Vec<&carp_ingest::log::TrackedBox> = log.boxes_of(frame).iter().collect();
    rows.sort_by_key(|b| b.row);
    rows.into_iter()
        .filter_map(|b| crate::sim::box_agent(log, b))
}

impl IdmAgents {
    /// `build_idm_agents_on_map_rails` at the scenario's first frame, with the ego there.
    pub fn build(
        log: &LogData,
        q: &MapQuery<'_>,
        frame: usize,
        ego: &VehicleState,
        params: &VehicleParams,
        cfg: IdmAgentsConfig,
    ) -> Self {
        let mut build = IdmAgentsBuild::default();
        let mut init = Occupancy::default();
        for a in open_loop_boxes(log, frame) {
            init.set(Key::Open(a.track), Shape::boxed(&a.bx));
        }
        init.set(Key::Ego, Shape::boxed(&ego.footprint(params)));
        let mut occupancy = Occupancy::default();
        let mut agents = Vec::new();
        for a in log_boxes(log, frame).filter(|a| a.category == Category::Vehicle) {
            build.vehicles += 1;
            let c = [a.bx.x, a.bx.y];
            let here = q.lanes_at(c);
            let segments: Vec<LaneRef> = if here.iter().any(|r| matches!(r, LaneRef::Lane(_))) {
                here.into_iter()
                    .filter(|r| matches!(r, LaneRef::Lane(_)))
                    .collect()
            } else if q.in_intersection(c) {
                here.into_iter()
                    .filter(|r| matches!(r, LaneRef::Connector(_)))
                    .collect()
            } else {
                Vec::new()
            };
            // The segment whose heading at the foot point is closest (raw difference).
            let mut best: Option<(f64, LaneRef, [f64; 3], f64)> = None;
            for r in segments {
                let Some((pose, arc)) = nearest_pose(q.baseline(r), c) else {
                    continue;
                };
                let diff = (pose[2] - a.bx.heading).abs();
                if best.is_none_or(|b| diff < b.0) {
                    best = Some((diff, r, pose, arc));
                }
            }
            let Some((_, edge, snap, progress)) = best else {
                build.off_map += 1;
                continue;
            };
            let snapped = OrientedBox {
                x: snap[0],
                y: snap[1],
                heading: snap[2],
                ..a.bx
            };
            let shape = Shape::boxed(&snapped);
            if init.intersects_any(&shape) {
                build.overlapping += 1;
                continue;
            }
            let Some(path) = InterpolatedPath::from_poses(&discrete_path(q.baseline(edge))) else {
                build.short_path += 1;
                continue;
            };
            init.set(Key::Agent(a.track), shape.clone());
            occupancy.set(Key::Agent(a.track), shape);
            let speed = if a.speed.is_nan() {
                ego.v.abs()
            } else {
                a.speed
            };
            let target_speed = own_speed_limit(q, edge)
                .filter(|v| *v != 0.0)
                .unwrap_or(cfg.target_speed);
            let mut agent = Agent {
                track: a.track,
                length: a.bx.length,
                width: a.bx.width,
                route: VecDeque::from([edge]),
                path,
                progress,
                speed,
                target_speed,
                pose: [0.0; 3],
            };
            agent.refresh_pose();
            agents.push(agent);
        }
        let stop_lines = q
            .map
            .polygons
            .iter()
            .filter(|p| p.kind == PolygonKind::StopLine)
            .map(|p| (p.fid, p.polygon.exterior.clone()))
            .collect();
        IdmAgents {
            cfg,
            agents,
            occupancy,
            stop_lines,
            build,
        }
    }

    /// Number of agents still simulated.
    pub fn len(&self) -> usize {
        self.agents.len()
    }

    /// True when no agent is left.
    pub fn is_empty(&self) -> bool {
        self.agents.is_empty()
    }

    /// `get_observation`: the agents (build order) then the log's open-loop objects of `frame`.
    pub fn observation(&self, log: &LogData, frame: usize) -> Vec<AgentBox> {
        let mut out: Vec<AgentBox> = self
            .agents
            .iter()
            .map(|a| AgentBox {
                track: a.track,
                category: Category::Vehicle,
                bx: a.bx(),
                speed: a.speed,
            })
            .collect();
        out.extend(open_loop_boxes(log, frame));
        out
    }

    /// `LaneConnector.stop_lines`: the listed stop polygons that touch the baseline, else the
    /// one nearest its first point.
    fn connector_stop_lines(&self, q: &MapQuery<'_>, fid: i64) -> Vec<(i64, Vec<Point2>)> {
        let Some(c) = q.map.connector(fid) else {
            return Vec::new();
        };
        let cands: Vec<(i64, &Vec<Point2>)> = c
            .stop_line_fids
            .iter()
            .filter_map(|f| self.stop_lines.get(f).map(|r| (*f, r)))
            .collect();
        if cands.is_empty() || c.centerline.is_empty() {
            return Vec::new();
        }
        let touching: Vec<(i64, Vec<Point2>)> = cands
            .iter()
            .filter(|(_, r)| line_touches(&c.centerline, r))
            .map(|(f, r)| (*f, (*r).clone()))
            .collect();
        if !touching.is_empty() {
            return touching;
        }
        let start = c.centerline[0];
        let mut best: Option<(f64, usize)> = None;
        for (i, (_, r)) in cands.iter().enumerate() {
            let d = point_ring_distance(start, r);
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, i));
            }
        }
        best.map(|(_, i)| vec![(cands[i].0, cands[i].1.clone())])
            .unwrap_or_default()
    }

    /// `propagate_agents` over `dt` seconds with the ego at the current iteration; `frame` is
    /// the next iteration's log frame (its lights and open-loop objects).
    pub fn propagate(
        &mut self,
        q: &MapQuery<'_>,
        log: &LogData,
        frame: usize,
        ego: &VehicleState,
        params: &VehicleParams,
        dt: f64,
    ) {
        let cfg = self.cfg;
        let lights = Lights::of(log.lights_of(frame));
        self.occupancy
            .set(Key::Ego, Shape::boxed(&ego.footprint(params)));
        let open = open_loop_boxes(log, frame);
        for a in &open {
            self.occupancy.set(Key::Open(a.track), Shape::boxed(&a.bx));
        }
        // Out of range: removed for good.
        let c = ego.center(params);
        let (keep, gone): (Vec<Agent>, Vec<Agent>) = std::mem::take(&mut self.agents)
            .into_iter()
            .partition(|a| (a.pose[0] - c[0]).hypot(a.pose[1] - c[1]) <= cfg.radius);
        for a in &gone {
            self.occupancy.remove(Key::Agent(a.track));
        }
        self.agents = keep;
        for i in 0..self.agents.len() {
            self.agents[i].plan_route(q, &lights, &cfg);
            // Stop lines of red connectors on the route (ids compared as numbers).
            let mut inserted = Vec::new();
            let route: Vec<i64> = self.agents[i].route.iter().map(|r| edge_fid(*r)).collect();
            let mut red: Vec<i64> = route
                .iter()
                .copied()
                .filter(|f| lights.red.contains(f))
                .collect();
            red.sort_unstable();
            red.dedup();
            for fid in red {
                for (sl, ring) in self.connector_stop_lines(q, fid) {
                    let k = Key::StopLine(sl);
                    if !self.occupancy.contains(k) {
                        self.occupancy.set(k, Shape::polygon(ring));
                        inserted.push(k);
                    }
                }
            }
            let agent = &self.agents[i];
            let me = Key::Agent(agent.track);
            let ahead: Vec<Point2> = agent
                .path
                .trim_up_to(agent.bounded())
                .iter()
                .map(|p| [p[0], p[1]])
                .collect();
            let corridor = buffer_flat(&ahead, agent.width / 2.0);
            let mine = self.occupancy.get(me).cloned().unwrap_or_default();
            let mut nearest: Option<(f64, Key)> = None;
            for (k, s) in &self.occupancy.entries {
                if *k == me || !s.intersects(&corridor) {
                    continue;
                }
                let d = mine.distance(s);
                if nearest.is_none_or(|n| d < n.0) {
                    nearest = Some((d, *k));
                }
            }
            let heading = agent.pose[2];
            let (gap, lead_speed, lead_rear) = match nearest {
                Some((d, k)) => {
                    let (v, h) = match k {
                        Key::Ego => (ego.v.abs(), ego.heading - heading),
                        Key::Agent(t) => self
                            .agents
                            .iter()
                            .find(|a| a.track == t)
                            .map_or((0.0, 0.0), |a| (a.speed, a.pose[2] - heading)),
                        Key::Open(_) | Key::StopLine(_) => (0.0, 0.0),
                    };
                    (d, v * principal_value(h).cos(), 0.0)
                }
                None => (agent.path.end() - agent.progress, 0.0, agent.length / 2.0),
            };
            let agent = &mut self.agents[i];
            if let Some(limit) = agent.route.back().and_then(|r| own_speed_limit(q, *r))
                && limit > 0.0
            {
                agent.target_speed = limit;
            }
            // `solve_forward_euler_idm_policy` from progress 0.
            let v = agent.speed;
            let s_star = cfg.min_gap
                + v * cfg.headway
                + v * (v - lead_speed) / (2.0 * (cfg.accel_max * cfg.decel_max).sqrt());
            let s_alpha = (gap - lead_rear).max(cfg.min_gap);
            let accel = cfg.accel_max
                * (1.0 - (v / agent.target_speed).powi(4) - (s_star / s_alpha).powi(2));
            agent.progress += dt * v;
            agent.speed = (v + dt * accel.clamp(-cfg.decel_max, cfg.accel_max)).max(0.0);
            agent.refresh_pose();
            let fp = agent.projected_footprint(cfg.headway);
            self.occupancy.set(me, fp);
            for k in inserted {
                self.occupancy.remove(k);
            }
        }
        for a in &open {
            self.occupancy.remove(Key::Open(a.track));
        }
    }
}

/// True iff a polyline crosses or lies inside a polygon ring (shapely `intersects`).
fn line_touches(line: &[Point2], ring: &[Point2]) -> bool {
    line.windows(2).any(|w| polygons_intersect(w, ring))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_buffer_of_a_right_angle() {
        // An L: (0,0) → (10,0) → (10,10), half width 1. Flat caps: nothing behind x = 0 or
        // above y = 10; the outer corner (right of a left turn) is rounded.
        let s = buffer_flat(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]], 1.0);
        let pt = |x: f64, y: f64| Shape::polygon(vec![[x, y], [x + 1e-6, y], [x, y + 1e-6]]);
        assert!(s.intersects(&pt(5.0, 0.9)));
        assert!(!s.intersects(&pt(-0.1, 0.0)), "flat start cap");
        assert!(!s.intersects(&pt(10.0, 10.1)), "flat end cap");
        // Outer corner: (10.7, -0.7) is 0.99 m from the vertex, inside the round join;
        // (10.9, -0.9) is 1.27 m away, outside.
        assert!(s.intersects(&pt(10.7, -0.7)));
        assert!(!s.intersects(&pt(10.9, -0.9)));
        // Distance from a box 3 m right of the first leg: 3 − 1 = 2.
        let b = Shape::boxed(&OrientedBox {
            x: 5.0,
            y: -4.0,
            heading: 0.0,
            length: 2.0,
            width: 2.0,
        });
        assert!((s.distance(&b) - 2.0).abs() < 1e-9);
    }

    #[test]
    fn heron_curvature_of_a_circle() {
        // Three points on a circle of radius 5, counter-clockwise: curvature +0.2.
        let p = |a: f64| [5.0 * a.cos(), 5.0 * a.sin()];
        assert!((three_point_curvature(p(0.0), p(0.4), p(0.8)) - 0.2).abs() < 1e-9);
        assert!((three_point_curvature(p(0.8), p(0.4), p(0.0)) + 0.2).abs() < 1e-9);
        assert_eq!(
            three_point_curvature([0.0, 0.0], [1.0, 0.0], [2.0, 0.0]),
            0.0
        );
    }

    #[test]
    fn nearest_pose_heading_looks_ahead_and_back_at_the_end() {
        let line = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]];
        let (p, arc) = nearest_pose(&line, [9.8, -1.0]).unwrap();
        // Foot (9.8, 0); 0.5 m on is (10, 0.3): heading atan2(0.3, 0.2).
        assert!((arc - 9.8).abs() < 1e-12);
        assert!((p[2] - 0.3f64.atan2(0.2)).abs() < 1e-12);
        let (p, _) = nearest_pose(&line, [10.0, 12.0]).unwrap();
        assert_eq!([p[0], p[1]], [10.0, 10.0]);
        assert!((p[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
