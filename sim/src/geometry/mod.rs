//! Plain f64 planar geometry for the closed-loop metrics: oriented boxes and their
//! intersection (separating axis theorem), point-in-polygon, point–polygon distance and
//! polyline projection (arc-length progress, lateral offset, heading). The f32 pose and box
//! helpers of the model code (rewards, rule selector) live in [`f32`] beside them, so the crate
//! holds all the workspace's planar geometry in one place.

pub mod f32;

use carp_ingest::map::planar;
use carp_ingest::map::{Point2, Polygon};

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// An oriented rectangle: centre, heading of the length axis, full length and width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    /// Centre x.
    pub x: f64,
    /// Centre y.
    pub y: f64,
    /// Heading of the length axis, radians.
    pub heading: f64,
    /// Full extent along the heading.
    pub length: f64,
    /// Full extent across the heading.
    pub width: f64,
}

impl OrientedBox {
    /// Unit vector along the heading.
    pub fn forward(&self) -> Point2 {
        [self.heading.cos(), self.heading.sin()]
    }

    /// Unit vector to the left of the heading.
    pub fn left(&self) -> Point2 {
        [-self.heading.sin(), self.heading.cos()]
    }

    /// Corners in the devkit order: front-left, rear-left, rear-right, front-right.
    pub fn corners(&self) -> [Point2; 4] {
        let [fx, fy] = self.forward();
        let [lx, ly] = self.left();
        let hl = 0.5 * self.length;
        let hw = 0.5 * self.width;
        let c = |a: f64, b: f64| [self.x + a * fx + b * lx, self.y + a * fy + b * ly];
        [c(hl, hw), c(-hl, hw), c(-hl, -hw), c(hl, -hw)]
    }

    /// The front edge (front-left, front-right) as a segment.
    pub fn front_edge(&self) -> [Point2; 2] {
        let c = self.corners();
        [c[0], c[3]]
    }

    /// True iff the two boxes overlap (touching counts), by the separating axis theorem.
    pub fn intersects(&self, other: &OrientedBox) -> bool {
        let a = self.corners();
        let b = other.corners();
        let axes = [self.forward(), self.left(), other.forward(), other.left()];
        axes.iter().all(|ax| {
            let (amin, amax) = project_interval(&a, *ax);
            let (bmin, bmax) = project_interval(&b, *ax);
            amax >= bmin && bmax >= amin
        })
    }

    /// The box moved by `d` along its heading.
    pub fn advanced(&self, d: f64) -> OrientedBox {
        let [fx, fy] = self.forward();
        OrientedBox {
            x: self.x + d * fx,
            y: self.y + d * fy,
            ..*self
        }
    }

    /// Corners as a polygon (no holes).
    pub fn polygon(&self) -> Polygon {
        Polygon {
            exterior: self.corners().to_vec(),
            holes: Vec::new(),
        }
    }

    /// True iff the point lies inside or on the box.
    pub fn contains(&self, p: Point2) -> bool {
        let dx = p[0] - self.x;
        let dy = p[1] - self.y;
        let [fx, fy] = self.forward();
        let along = dx * fx + dy * fy;
        let across = -dx * fy + dy * fx;
        along.abs() <= 0.5 * self.length + 1e-12 && across.abs() <= 0.5 * self.width + 1e-12
    }
}

fn project_interval(pts: &[Point2], ax: Point2) -> (f64, f64) {
    pts.iter()
        .map(|p| p[0] * ax[0] + p[1] * ax[1])
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

fn cross(o: Point2, a: Point2, b: Point2) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

fn on_segment(p: Point2, a: Point2, b: Point2) -> bool {
    cross(a, b, p).abs() <= 1e-12 * (1.0 + dist(a, b))
        && p[0] >= a[0].min(b[0]) - 1e-12
        && p[0] <= a[0].max(b[0]) + 1e-12
        && p[1] >= a[1].min(b[1]) - 1e-12
        && p[1] <= a[1].max(b[1]) + 1e-12
}

/// True iff segments `a0–a1` and `b0–b1` share a point (touching counts).
pub fn segments_intersect(a0: Point2, a1: Point2, b0: Point2, b1: Point2) -> bool {
    let d1 = cross(b0, b1, a0);
    let d2 = cross(b0, b1, a1);
    let d3 = cross(a0, a1, b0);
    let d4 = cross(a0, a1, b1);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    on_segment(a0, b0, b1)
        || on_segment(a1, b0, b1)
        || on_segment(b0, a0, a1)
        || on_segment(b1, a0, a1)
}

/// True iff the segment `a–b` touches the box (crosses an edge or lies inside it).
pub fn segment_intersects_box(a: Point2, b: Point2, bx: &OrientedBox) -> bool {
    if bx.contains(a) || bx.contains(b) {
        return true;
    }
    let c = bx.corners();
    (0..4).any(|i| segments_intersect(a, b, c[i], c[(i + 1) % 4]))
}

/// Euclidean distance between two points.
pub fn dist(a: Point2, b: Point2) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Distance from `p` to the segment `a–b` (the map crate's planar helper).
pub fn point_segment_distance(p: Point2, a: Point2, b: Point2) -> f64 {
    planar::dist_point_segment(p, a, b)
}

/// True iff `p` lies in the polygon's exterior and in none of its holes; a point on any edge
/// counts as inside (nuplan-format §6b rule, the map crate's `polygon_contains`).
pub fn point_in_polygon(p: Point2, poly: &Polygon) -> bool {
    planar::polygon_contains(poly, p)
}

/// Distance from `p` to the polygon area: 0 inside, else the distance to the nearest edge.
pub fn point_polygon_distance(p: Point2, poly: &Polygon) -> f64 {
    planar::dist_point_polygon(p, poly)
}

/// Axis-aligned bounds `[min_x, min_y, max_x, max_y]` of points (inverted infinities when
/// empty, so they meet nothing).
pub fn points_bounds(pts: &[Point2]) -> [f64; 4] {
    pts.iter().fold(
        [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, p| {
            [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ]
        },
    )
}

/// Axis-aligned bounds `[min_x, min_y, max_x, max_y]` of a polygon's exterior.
pub fn polygon_bounds(poly: &Polygon) -> [f64; 4] {
    points_bounds(&poly.exterior)
}

/// True iff the two simple polygons (vertex rings, open or closed) overlap or touch.
pub fn polygons_intersect(a: &[Point2], b: &[Point2]) -> bool {
    let seg = |r: &[Point2], i: usize| (r[i], r[(i + 1) % r.len()]);
    for i in 0..a.len() {
        let (a0, a1) = seg(a, i);
        for j in 0..b.len() {
            let (b0, b1) = seg(b, j);
            if segments_intersect(a0, a1, b0, b1) {
                return true;
            }
        }
    }
    let inside = |p: Point2, r: &[Point2]| {
        let poly = Polygon {
            exterior: r.to_vec(),
            holes: Vec::new(),
        };
        point_in_polygon(p, &poly)
    };
    (!a.is_empty() && inside(a[0], b)) || (!b.is_empty() && inside(b[0], a))
}

/// Distance between two simple polygons: 0 when they intersect, else the least
/// vertex-to-edge distance (shapely's `nearest_points` distance).
pub fn polygon_distance(a: &[Point2], b: &[Point2]) -> f64 {
    if polygons_intersect(a, b) {
        return 0.0;
    }
    let one_way = |p: &[Point2], q: &[Point2]| {
        p.iter()
            .flat_map(|v| {
                (0..q.len()).map(move |j| point_segment_distance(*v, q[j], q[(j + 1) % q.len()]))
            })
            .fold(f64::INFINITY, f64::min)
    };
    one_way(a, b).min(one_way(b, a))
}

/// Distance from a point to a polygon ring (0 inside).
pub fn point_ring_distance(p: Point2, r: &[Point2]) -> f64 {
    if polygons_intersect(&[p], r) {
        return 0.0;
    }
    (0..r.len())
        .map(|j| point_segment_distance(p, r[j], r[(j + 1) % r.len()]))
        .fold(f64::INFINITY, f64::min)
}

/// The projection of a point onto a polyline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length from the polyline start to the foot point.
    pub s: f64,
    /// Signed lateral offset, positive to the left of the travel direction.
    pub lateral: f64,
    /// Heading of the segment the foot point lies on.
    pub heading: f64,
    /// Unsigned distance from the point to the foot point.
    pub distance: f64,
}

/// Cumulative arc lengths of the polyline vertices (first is 0).
pub fn cumulative_lengths(line: &[Point2]) -> Vec<f64> {
    let mut out = Vec::with_capacity(line.len());
    let mut s = 0.0;
    for (i, p) in line.iter().enumerate() {
        if i > 0 {
            s += dist(line[i - 1], *p);
        }
        out.push(s);
    }
    out
}

/// Total length of a polyline.
pub fn polyline_length(line: &[Point2]) -> f64 {
    line.windows(2).map(|w| dist(w[0], w[1])).sum()
}

/// Projects `p` onto the nearest point of `line` (ties: first segment). `None` for fewer than
/// two vertices.
pub fn project_onto_polyline(line: &[Point2], p: Point2) -> Option<Projection> {
    if line.len() < 2 {
        return None;
    }
    let mut best: Option<Projection> = None;
    let mut s0 = 0.0;
    for w in line.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let seg_len = l2.sqrt();
        if seg_len <= 0.0 {
            continue;
        }
        let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0);
        let foot = [a[0] + t * dx, a[1] + t * dy];
        let d = dist(p, foot);
        let lateral_sign = dx * (p[1] - a[1]) - dy * (p[0] - a[0]);
        let cand = Projection {
            s: s0 + t * seg_len,
            lateral: if lateral_sign >= 0.0 { d } else { -d },
            heading: dy.atan2(dx),
            distance: d,
        };
        if best.is_none_or(|bp| d < bp.distance - 1e-12) {
            best = Some(cand);
        }
        s0 += seg_len;
    }
    best
}

/// Point and heading at arc length `s` along the polyline (clamped to its ends).
pub fn point_at_arc_length(line: &[Point2], s: f64) -> Option<(Point2, f64)> {
    if line.len() < 2 {
        return line.first().map(|p| (*p, 0.0));
    }
    let mut acc = 0.0;
    let mut last = None;
    for w in line.windows(2) {
        let seg = dist(w[0], w[1]);
        if seg <= 0.0 {
            continue;
        }
        let h = (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0]);
        last = Some((w[1], h));
        if s <= acc + seg {
            let t = ((s - acc) / seg).clamp(0.0, 1.0);
            return Some((
                [
                    w[0][0] + t * (w[1][0] - w[0][0]),
                    w[0][1] + t * (w[1][1] - w[0][1]),
                ],
                h,
            ));
        }
        acc += seg;
    }
    last.or(line.first().map(|p| (*p, 0.0)))
}
