//! [`MapIndex`]: R-trees over a map pack's elements, built once per location, answering
//! "which lanes / polygons are within r of this point, nearest first" by true distance to the
//! element geometry (centreline segments for lanes, ring edges or containment for polygons).

use carp_ingest::mappack::MapPack;
use rstar::primitives::{GeomWithData, Line, Rectangle};
use rstar::{PointDistance, RTree};

use crate::geom::{Pt, point_in_ring, ring_edges};

type Seg = GeomWithData<Line<Pt>, u32>;
type BoxItem = GeomWithData<Rectangle<Pt>, u32>;

/// Spatial index over one map pack (location frame, f64). Elements with fewer than two
/// points or non-finite coordinates are left out (they are never selected).
#[derive(Debug, Clone)]
pub struct MapIndex {
    lane_segments: RTree<Seg>,
    polygon_edges: RTree<Seg>,
    polygon_boxes: RTree<BoxItem>,
    /// Centreline / ring per element id, f64; empty for skipped elements.
    polylines: Vec<Vec<Pt>>,
}

impl MapIndex {
    /// Builds the index over every element of `pack`.
    pub fn new(pack: &MapPack) -> Self {
        let mut lane_segs = Vec::new();
        let mut poly_edges = Vec::new();
        let mut poly_boxes = Vec::new();
        let mut polylines = Vec::with_capacity(pack.elements.len());
        for (id, e) in pack.elements.iter().enumerate() {
            let id = id as u32;
            let pts: Vec<Pt> = e
                .center
                .iter()
                .map(|p| [p[0] as f64, p[1] as f64])
                .collect();
            if pts.len() < 2 || !pts.iter().all(|p| p[0].is_finite() && p[1].is_finite()) {
                polylines.push(Vec::new());
                continue;
            }
            if e.kind.is_lane_like() {
                for w in pts.windows(2) {
                    lane_segs.push(GeomWithData::new(Line::new(w[0], w[1]), id));
                }
            } else {
                for (a, b) in ring_edges(&pts) {
                    poly_edges.push(GeomWithData::new(Line::new(a, b), id));
                }
                let (mut lo, mut hi) = (pts[0], pts[0]);
                for p in &pts {
                    lo = [lo[0].min(p[0]), lo[1].min(p[1])];
                    hi = [hi[0].max(p[0]), hi[1].max(p[1])];
                }
                poly_boxes.push(GeomWithData::new(Rectangle::from_corners(lo, hi), id));
            }
            polylines.push(pts);
        }
        Self {
            lane_segments: RTree::bulk_load(lane_segs),
            polygon_edges: RTree::bulk_load(poly_edges),
            polygon_boxes: RTree::bulk_load(poly_boxes),
            polylines,
        }
    }

    /// Number of pack elements the index was built over (skipped ones included).
    pub fn num_elements(&self) -> usize {
        self.polylines.len()
    }

    /// The f64 centreline (lanes, connectors) or ring (polygons) of element `id`; empty for
    /// unknown or skipped elements.
    pub fn polyline(&self, id: u32) -> &[Pt] {
        self.polylines
            .get(id as usize)
            .map_or(&[], |v| v.as_slice())
    }

    /// Lanes and connectors whose centreline passes within `radius` of `p`, as
    /// `(distance, id)` sorted by distance then id.
    pub fn lanes_within(&self, p: Pt, radius: f64) -> Vec<(f64, u32)> {
        let hits = self
            .lane_segments
            .locate_within_distance(p, radius * radius)
            .map(|s| (s.geom().distance_2(&p), s.data));
        min_per_id(hits)
    }

    /// Polygons within `radius` of `p` (distance 0 when `p` is inside), as `(distance, id)`
    /// sorted by distance then id.
    pub fn polygons_within(&self, p: Pt, radius: f64) -> Vec<(f64, u32)> {
        let edges = self
            .polygon_edges
            .locate_within_distance(p, radius * radius)
            .map(|s| (s.geom().distance_2(&p), s.data));
        let inside = self
            .polygon_boxes
            .locate_all_at_point(p)
            .filter(|b| point_in_ring(p, self.polyline(b.data)))
            .map(|b| (0.0, b.data));
        min_per_id(edges.chain(inside))
    }

    /// The `k` lanes / connectors nearest to `p` (any distance), as `(distance, id)` sorted by
    /// distance then id.
    pub fn nearest_lanes(&self, p: Pt, k: usize) -> Vec<(f64, u32)> {
        let mut seen: Vec<(f64, u32)> = Vec::new();
        let mut kth: Option<f64> = None;
        for (s, d2) in self.lane_segments.nearest_neighbor_iter_with_distance_2(p) {
            if let Some(limit) = kth
                && d2 > limit
            {
                break;
            }
            if !seen.iter().any(|x| x.1 == s.data) {
                seen.push((d2, s.data));
                if seen.len() == k {
                    // Keep going only for ties at the k-th distance.
                    kth = Some(d2);
                }
            }
        }
        let mut out = min_per_id(seen.into_iter());
        out.truncate(k);
        out
    }
}

/// Reduces `(squared distance, id)` hits to the minimum per id, returned as
/// `(distance, id)` sorted by distance then id.
fn min_per_id(hits: impl Iterator<Item = (f64, u32)>) -> Vec<(f64, u32)> {
    let mut v: Vec<(f64, u32)> = hits.collect();
    v.sort_by(|a, b| a.1.cmp(&b.1).then(a.0.total_cmp(&b.0)));
    v.dedup_by_key(|x| x.1);
    let mut out: Vec<(f64, u32)> = v.into_iter().map(|(d2, id)| (d2.sqrt(), id)).collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    out
}
