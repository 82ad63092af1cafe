//! Plane-geometry helpers on UTM points: areas, containment, distances, arc-length resampling.
//!
//! Containment rule for points exactly on an edge (nuplan-format §6b): Shapely's `contains`
//! puts such points in *neither* polygon; here a point within [`EDGE_EPS_M`] of any edge of a
//! polygon (exterior or hole) counts as *inside* it, so a point on an edge shared by two lanes is
//! in both. That never loses the ego between two adjacent lanes.

use super::model::{Point2, Polygon};

/// Distance (m) under which a point counts as lying on a polygon edge.
pub const EDGE_EPS_M: f64 = 1e-9;

/// Signed shoelace area of a ring (positive when counter-clockwise); closing vertex optional.
pub fn ring_signed_area(ring: &[Point2]) -> f64 {
    let n = ring.len();
    if n < 3 {
        return 0.0;
    }
    let mut s = 0.0;
    for i in 0..n {
        let a = ring[i];
        let b = ring[(i + 1) % n];
        s += a[0] * b[1] - b[0] * a[1];
    }
    0.5 * s
}

/// Area of a polygon: |exterior| minus |holes|.
pub fn polygon_area(p: &Polygon) -> f64 {
    ring_signed_area(&p.exterior).abs()
        - p.holes
            .iter()
            .map(|h| ring_signed_area(h).abs())
            .sum::<f64>()
}

/// Even-odd crossing test of a point against one ring (edges half-open in y).
pub fn point_in_ring(p: Point2, ring: &[Point2]) -> bool {
    let n = ring.len();
    let mut inside = false;
    if n < 3 {
        return false;
    }
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (ring[i], ring[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Distance from a point to the segment a-b.
pub fn dist_point_segment(p: Point2, a: Point2, b: Point2) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a[0] + t * dx, a[1] + t * dy);
    ((p[0] - qx).powi(2) + (p[1] - qy).powi(2)).sqrt()
}

/// Distance from a point to an open polyline (`f64::INFINITY` when empty).
pub fn dist_point_polyline(p: Point2, line: &[Point2]) -> f64 {
    match line {
        [] => f64::INFINITY,
        [a] => dist_point_segment(p, *a, *a),
        _ => line
            .windows(2)
            .map(|w| dist_point_segment(p, w[0], w[1]))
            .fold(f64::INFINITY, f64::min),
    }
}

/// Distance from a point to the edges of a closed ring.
pub fn dist_point_ring_edges(p: Point2, ring: &[Point2]) -> f64 {
    let n = ring.len();
    (0..n)
        .map(|i| dist_point_segment(p, ring[i], ring[(i + 1) % n]))
        .fold(f64::INFINITY, f64::min)
}

/// True if the point is inside the polygon or on its boundary (see the module rule).
pub fn polygon_contains(poly: &Polygon, p: Point2) -> bool {
    if poly.exterior.len() < 3 {
        return false;
    }
    let on_edge = dist_point_ring_edges(p, &poly.exterior) <= EDGE_EPS_M
        || poly
            .holes
            .iter()
            .any(|h| dist_point_ring_edges(p, h) <= EDGE_EPS_M);
    if on_edge {
        return true;
    }
    point_in_ring(p, &poly.exterior) && !poly.holes.iter().any(|h| point_in_ring(p, h))
}

/// Distance from a point to a polygon: 0 inside, else the distance to its nearest edge.
pub fn dist_point_polygon(p: Point2, poly: &Polygon) -> f64 {
    if polygon_contains(poly, p) {
        return 0.0;
    }
    std::iter::once(&poly.exterior)
        .chain(poly.holes.iter())
        .map(|r| dist_point_ring_edges(p, r))
        .fold(f64::INFINITY, f64::min)
}

/// Axis-aligned bounds `(min, max)` of a point set, `None` when empty.
pub fn bounds<'a>(pts: impl IntoIterator<Item = &'a Point2>) -> Option<(Point2, Point2)> {
    let mut it = pts.into_iter();
    let first = *it.next()?;
    Some(it.fold((first, first), |(lo, hi), p| {
        (
            [lo[0].min(p[0]), lo[1].min(p[1])],
            [hi[0].max(p[0]), hi[1].max(p[1])],
        )
    }))
}

/// Resamples an open polyline to `n` points equally spaced by arc length, both ends kept.
/// A single point (or a zero-length line) gives `n` copies; an empty line gives an empty vec.
pub fn resample_polyline(line: &[Point2], n: usize) -> Vec<Point2> {
    if line.is_empty() || n == 0 {
        return Vec::new();
    }
    let mut cum = Vec::with_capacity(line.len());
    let mut total = 0.0;
    cum.push(0.0);
    for w in line.windows(2) {
        total += ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
        cum.push(total);
    }
    if total <= 0.0 || n == 1 {
        return vec![line[0]; n];
    }
    let mut out = Vec::with_capacity(n);
    let mut seg = 0;
    for i in 0..n {
        let s = total * i as f64 / (n - 1) as f64;
        while seg + 2 < line.len() && cum[seg + 1] < s {
            seg += 1;
        }
        let (a, b) = (line[seg], line[seg + 1]);
        let len = cum[seg + 1] - cum[seg];
        let t = if len > 0.0 {
            ((s - cum[seg]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
    }
    out[n - 1] = line[line.len() - 1];
    out
}

/// Resamples a closed ring (no closing duplicate) to `n` points at arc lengths
/// `i * perimeter / n`, starting at the first vertex; the start is not repeated at the end.
pub fn resample_ring(ring: &[Point2], n: usize) -> Vec<Point2> {
    if ring.is_empty() || n == 0 {
        return Vec::new();
    }
    let mut closed = ring.to_vec();
    closed.push(ring[0]);
    // n+1 points on the closed path; the last equals the first and is dropped.
    let mut pts = resample_polyline(&closed, n + 1);
    pts.truncate(n);
    pts
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Polygon {
        Polygon {
            exterior: vec![[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]],
            holes: vec![vec![[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]]],
        }
    }

    #[test]
    fn area_and_containment_with_hole() {
        let p = square();
        assert_eq!(polygon_area(&p), 16.0 - 1.0);
        assert!(polygon_contains(&p, [3.0, 3.0]));
        assert!(!polygon_contains(&p, [1.5, 1.5]), "inside the hole");
        assert!(!polygon_contains(&p, [5.0, 1.0]));
        // On the outer edge and on the hole edge: inside by the inclusive rule.
        assert!(polygon_contains(&p, [4.0, 2.0]));
        assert!(polygon_contains(&p, [1.5, 1.0]));
        assert_eq!(dist_point_polygon([7.0, 4.0], &p), 3.0);
        assert_eq!(dist_point_polygon([1.5, 1.5], &p), 0.5);
    }

    #[test]
    fn resampling_by_arc_length() {
        // L-shaped line of length 4 (2 along x, 2 along y): 5 points every 1 m.
        let line = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]];
        let r = resample_polyline(&line, 5);
        assert_eq!(
            r,
            vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [2.0, 2.0]]
        );
        assert_eq!(resample_polyline(&[[1.0, 1.0]], 3), vec![[1.0, 1.0]; 3]);
        // Unit square perimeter 4, 8 points every 0.5 m starting at the first vertex.
        let ring = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let r = resample_ring(&ring, 8);
        assert_eq!(r.len(), 8);
        assert_eq!(r[1], [0.5, 0.0]);
        assert_eq!(r[5], [0.5, 1.0]);
        assert_eq!(r[7], [0.0, 0.5]);
    }
}
