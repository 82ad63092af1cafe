//! Point queries on a [`MapModel`] for the metrics and planners: which lanes/connectors
//! contain a point, whether it is drivable, distance to the drivable area, speed limits and
//! lane-graph connectivity. Linear scans with bounding-box pruning (a scenario touches a few
//! hundred elements, so no spatial index is needed).

use carp_ingest::map::{MapModel, Point2, Polygon};

use crate::geometry::{
    point_in_polygon, point_polygon_distance, points_bounds, polygon_bounds, project_onto_polyline,
    wrap_angle,
};

/// A lane or lane connector, by fid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum LaneRef {
    /// `lanes_polygons.fid`.
    Lane(i64),
    /// `lane_connectors.fid`.
    Connector(i64),
}

/// Precomputed bounds over one map for fast point queries.
#[derive(Debug, Clone)]
pub struct MapQuery<'a> {
    /// The map queried.
    pub map: &'a MapModel,
    /// (index into `map.lanes`, bounds).
    lanes: Vec<(usize, [f64; 4])>,
    /// (index into `map.connectors`, bounds).
    connectors: Vec<(usize, [f64; 4])>,
    /// (index into `map.polygons`, bounds) for drivable-area layers.
    drivable: Vec<(usize, [f64; 4])>,
    /// (index into `map.polygons`, bounds) for intersections.
    intersections: Vec<(usize, [f64; 4])>,
}

fn in_bounds(b: &[f64; 4], p: Point2) -> bool {
    p[0] >= b[0] && p[0] <= b[2] && p[1] >= b[1] && p[1] <= b[3]
}

fn bounds_distance(b: &[f64; 4], p: Point2) -> f64 {
    let dx = (b[0] - p[0]).max(p[0] - b[2]).max(0.0);
    let dy = (b[1] - p[1]).max(p[1] - b[3]).max(0.0);
    dx.hypot(dy)
}

impl<'a> MapQuery<'a> {
    /// Indexes the whole of `map`.
    pub fn new(map: &'a MapModel) -> Self {
        Self::build(map, None)
    }

    /// Indexes only the elements whose bounds come within `margin` metres of the bounding box
    /// of `points` (e.g. a scenario's expert path), so point queries on a city-sized map scan a
    /// few hundred elements. Lookups by fid still see the whole map.
    pub fn around(map: &'a MapModel, points: &[Point2], margin: f64) -> Self {
        let b = points_bounds(points);
        Self::build(
            map,
            Some([b[0] - margin, b[1] - margin, b[2] + margin, b[3] + margin]),
        )
    }

    fn build(map: &'a MapModel, region: Option<[f64; 4]>) -> Self {
        let keep = |b: &[f64; 4]| {
            region.is_none_or(|r| b[0] <= r[2] && b[2] >= r[0] && b[1] <= r[3] && b[3] >= r[1])
        };
        let mut drivable = Vec::new();
        let mut intersections = Vec::new();
        for (i, p) in map.polygons.iter().enumerate() {
            let b = polygon_bounds(&p.polygon);
            if !keep(&b) {
                continue;
            }
            if p.kind.is_drivable() {
                drivable.push((i, b));
            }
            if p.kind == carp_ingest::map::PolygonKind::Intersection {
                intersections.push((i, b));
            }
        }
        let lanes = map
            .lanes
            .iter()
            .enumerate()
            .map(|(i, l)| (i, polygon_bounds(&l.polygon)))
            .filter(|(_, b)| keep(b))
            .collect();
        let connectors = map
            .connectors
            .iter()
            .enumerate()
            .map(|(i, c)| (i, polygon_bounds(&c.polygon)))
            .filter(|(_, b)| keep(b))
            .collect();
        MapQuery {
            map,
            lanes,
            connectors,
            drivable,
            intersections,
        }
    }

    /// Lanes then connectors whose polygon contains `p`, each in fid order.
    pub fn lanes_at(&self, p: Point2) -> Vec<LaneRef> {
        let mut out = Vec::new();
        for (i, b) in &self.lanes {
            let l = &self.map.lanes[*i];
            if in_bounds(b, p) && point_in_polygon(p, &l.polygon) {
                out.push(LaneRef::Lane(l.fid));
            }
        }
        for (i, b) in &self.connectors {
            let c = &self.map.connectors[*i];
            if in_bounds(b, p) && point_in_polygon(p, &c.polygon) {
                out.push(LaneRef::Connector(c.fid));
            }
        }
        out
    }

    /// Of the lanes/connectors containing `p`, the one whose baseline heading at the foot point
    /// is closest to `heading` (ties: first in [`Self::lanes_at`] order).
    pub fn best_lane_at(&self, p: Point2, heading: f64) -> Option<LaneRef> {
        let mut best: Option<(f64, LaneRef)> = None;
        for r in self.lanes_at(p) {
            let diff = project_onto_polyline(self.baseline(r), p)
                .map_or(f64::INFINITY, |pr| wrap_angle(pr.heading - heading).abs());
            if best.is_none_or(|(d, _)| diff < d - 1e-12) {
                best = Some((diff, r));
            }
        }
        best.map(|(_, r)| r)
    }

    /// True iff `p` is on a lane, a connector or a drivable-area polygon.
    pub fn on_drivable(&self, p: Point2) -> bool {
        if !self.lanes_at(p).is_empty() {
            return true;
        }
        self.drivable
            .iter()
            .any(|(i, b)| in_bounds(b, p) && point_in_polygon(p, &self.map.polygons[*i].polygon))
    }

    /// Distance from `p` to the nearest lane, connector or drivable-area polygon (0 on it;
    /// infinite on a map without any).
    pub fn distance_to_drivable(&self, p: Point2) -> f64 {
        let mut best = f64::INFINITY;
        let mut visit = |b: &[f64; 4], poly: &Polygon| {
            if bounds_distance(b, p) < best {
                best = best.min(point_polygon_distance(p, poly));
            }
        };
        for (i, b) in &self.lanes {
            visit(b, &self.map.lanes[*i].polygon);
        }
        for (i, b) in &self.connectors {
            visit(b, &self.map.connectors[*i].polygon);
        }
        for (i, b) in &self.drivable {
            visit(b, &self.map.polygons[*i].polygon);
        }
        best
    }

    /// True iff `p` lies in an intersection polygon.
    pub fn in_intersection(&self, p: Point2) -> bool {
        self.intersections
            .iter()
            .any(|(i, b)| in_bounds(b, p) && point_in_polygon(p, &self.map.polygons[*i].polygon))
    }

    /// Baseline (centreline) of a lane or connector; empty when the fid is unknown.
    pub fn baseline(&self, r: LaneRef) -> &'a [Point2] {
        match r {
            LaneRef::Lane(f) => self.map.lane(f).map_or(&[], |l| l.centerline.as_slice()),
            LaneRef::Connector(f) => self
                .map
                .connector(f)
                .map_or(&[], |c| c.centerline.as_slice()),
        }
    }

    /// Polygon of a lane or connector.
    pub fn polygon(&self, r: LaneRef) -> Option<&'a Polygon> {
        match r {
            LaneRef::Lane(f) => self.map.lane(f).map(|l| &l.polygon),
            LaneRef::Connector(f) => self.map.connector(f).map(|c| &c.polygon),
        }
    }

    /// Parent roadblock (lane) or roadblock connector (connector) fid.
    pub fn parent(&self, r: LaneRef) -> Option<i64> {
        match r {
            LaneRef::Lane(f) => self.map.lane(f).map(|l| l.roadblock_fid),
            LaneRef::Connector(f) => self.map.connector(f).map(|c| c.roadblock_connector_fid),
        }
    }

    /// Speed limit: a lane's own; a connector's is the max of its incoming and outgoing
    /// lanes' limits when both are known (devkit rule), else `None`.
    pub fn speed_limit(&self, r: LaneRef) -> Option<f64> {
        match r {
            LaneRef::Lane(f) => self.map.lane(f).and_then(|l| l.speed_limit_mps),
            LaneRef::Connector(f) => {
                let c = self.map.connector(f)?;
                let a = self.map.lane(c.exit_lane_fid)?.speed_limit_mps?;
                let b = self.map.lane(c.entry_lane_fid)?.speed_limit_mps?;
                Some(a.max(b))
            }
        }
    }

    /// Successors in the travel direction: a lane's outgoing connectors, a connector's entry lane.
    pub fn successors(&self, r: LaneRef) -> Vec<LaneRef> {
        match r {
            LaneRef::Lane(f) => self.map.lane(f).map_or(Vec::new(), |l| {
                let mut v: Vec<LaneRef> =
                    l.outgoing.iter().map(|c| LaneRef::Connector(*c)).collect();
                v.sort();
                v
            }),
            LaneRef::Connector(f) => self
                .map
                .connector(f)
                .map_or(Vec::new(), |c| vec![LaneRef::Lane(c.entry_lane_fid)]),
        }
    }

    /// True iff `a` and `b` are the same element or one directly follows the other.
    pub fn connected(&self, a: LaneRef, b: LaneRef) -> bool {
        a == b || self.successors(a).contains(&b) || self.successors(b).contains(&a)
    }
}
