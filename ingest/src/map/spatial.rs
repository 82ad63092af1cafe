//! R-tree (rstar) over lanes, connectors and polygons with exact-geometry queries.
//!
//! The tree holds axis-aligned boxes; every query refines candidates with the exact distance:
//! for lanes and connectors the distance to their polygon (0 inside) or, when the polygon is
//! empty, to their centreline; for map polygons the distance to the polygon. Results are sorted
//! by (distance, element) so equal distances come out in a stable order. Containment uses
//! [`polygon_contains`]: a point on an edge shared by two lanes is inside both.

use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{AABB, RTree};

use super::model::{MapModel, Point2, Polygon};
use super::planar::{bounds, dist_point_polygon, dist_point_polyline, polygon_contains};

/// An element of the model: the index into `lanes`, `connectors` or `polygons`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ElementRef {
    /// `model.lanes[i]`.
    Lane(usize),
    /// `model.connectors[i]`.
    Connector(usize),
    /// `model.polygons[i]`.
    Polygon(usize),
}

type Entry = GeomWithData<Rectangle<[f64; 2]>, ElementRef>;

/// Spatial index of one [`MapModel`]; every query takes that same model.
#[derive(Debug, Clone)]
pub struct MapIndex {
    tree: RTree<Entry>,
}

/// Polygon and centreline of an element (either may be empty).
fn shapes(model: &MapModel, r: ElementRef) -> (&Polygon, &[Point2]) {
    match r {
        ElementRef::Lane(i) => (&model.lanes[i].polygon, &model.lanes[i].centerline),
        ElementRef::Connector(i) => (
            &model.connectors[i].polygon,
            &model.connectors[i].centerline,
        ),
        ElementRef::Polygon(i) => (&model.polygons[i].polygon, &[]),
    }
}

impl MapIndex {
    /// Bulk-loads the boxes of every element with at least one vertex.
    pub fn build(model: &MapModel) -> Self {
        let refs = (0..model.lanes.len())
            .map(ElementRef::Lane)
            .chain((0..model.connectors.len()).map(ElementRef::Connector))
            .chain((0..model.polygons.len()).map(ElementRef::Polygon));
        let entries = refs
            .filter_map(|r| {
                let (poly, line) = shapes(model, r);
                let (lo, hi) = bounds(poly.exterior.iter().chain(line.iter()))?;
                Some(GeomWithData::new(Rectangle::from_corners(lo, hi), r))
            })
            .collect();
        MapIndex {
            tree: RTree::bulk_load(entries),
        }
    }

    /// Exact distance from `p` to an element (see the module doc).
    pub fn distance(model: &MapModel, r: ElementRef, p: Point2) -> f64 {
        let (poly, line) = shapes(model, r);
        if poly.exterior.len() >= 3 {
            dist_point_polygon(p, poly)
        } else {
            dist_point_polyline(p, line)
        }
    }

    /// Elements within `radius` metres of `p` (exact distance), sorted by (distance, element).
    pub fn within_radius(
        &self,
        model: &MapModel,
        p: Point2,
        radius: f64,
    ) -> Vec<(ElementRef, f64)> {
        let env = AABB::from_corners(
            [p[0] - radius, p[1] - radius],
            [p[0] + radius, p[1] + radius],
        );
        let mut out: Vec<(ElementRef, f64)> = self
            .tree
            .locate_in_envelope_intersecting(env)
            .map(|e| (e.data, Self::distance(model, e.data, p)))
            .filter(|&(_, d)| d <= radius)
            .collect();
        sort_hits(&mut out);
        out
    }

    /// The `k` nearest elements accepted by `keep`, sorted by (distance, element).
    pub fn nearest(
        &self,
        model: &MapModel,
        p: Point2,
        k: usize,
        keep: impl Fn(ElementRef) -> bool,
    ) -> Vec<(ElementRef, f64)> {
        let mut out: Vec<(ElementRef, f64)> = Vec::new();
        if k == 0 {
            return out;
        }
        let mut kth = f64::INFINITY;
        for (e, box_d2) in self.tree.nearest_neighbor_iter_with_distance_2(p) {
            // Box distance is a lower bound of the exact distance: stop once it passes the k-th.
            if box_d2.sqrt() > kth {
                break;
            }
            if !keep(e.data) {
                continue;
            }
            out.push((e.data, Self::distance(model, e.data, p)));
            if out.len() >= k {
                sort_hits(&mut out);
                kth = out[k - 1].1;
            }
        }
        sort_hits(&mut out);
        out.truncate(k);
        out
    }

    /// Lanes and connectors whose polygon contains `p` (edges inclusive), sorted.
    pub fn containing_lanes(&self, model: &MapModel, p: Point2) -> Vec<ElementRef> {
        self.containing(model, p, |r| !matches!(r, ElementRef::Polygon(_)))
    }

    /// Map polygons (any kind) containing `p` (edges inclusive), sorted.
    pub fn containing_polygons(&self, model: &MapModel, p: Point2) -> Vec<ElementRef> {
        self.containing(model, p, |r| matches!(r, ElementRef::Polygon(_)))
    }

    fn containing(
        &self,
        model: &MapModel,
        p: Point2,
        keep: impl Fn(ElementRef) -> bool,
    ) -> Vec<ElementRef> {
        let mut out: Vec<ElementRef> = self
            .tree
            .locate_in_envelope_intersecting(AABB::from_point(p))
            .map(|e| e.data)
            .filter(|&r| keep(r) && polygon_contains(shapes(model, r).0, p))
            .collect();
        out.sort_unstable();
        out
    }
}

fn sort_hits(v: &mut [(ElementRef, f64)]) {
    v.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::model::{Lane, MapPolygon, PolygonKind};

    fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Polygon {
        Polygon {
            exterior: vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
            holes: vec![],
        }
    }

    fn model() -> MapModel {
        // Two adjacent lanes sharing the edge x = 4, and a crosswalk further east.
        let lane = |fid, poly| Lane {
            fid,
            polygon: poly,
            ..Default::default()
        };
        MapModel {
            lanes: vec![
                lane(1, rect(0.0, 0.0, 4.0, 10.0)),
                lane(2, rect(4.0, 0.0, 8.0, 10.0)),
            ],
            polygons: vec![MapPolygon {
                kind: PolygonKind::Crosswalk,
                fid: 7,
                polygon: rect(20.0, 0.0, 22.0, 10.0),
                type_fid: None,
            }],
            ..Default::default()
        }
    }

    #[test]
    fn containment_on_shared_edge_is_both() {
        let m = model();
        let idx = MapIndex::build(&m);
        assert_eq!(
            idx.containing_lanes(&m, [2.0, 5.0]),
            vec![ElementRef::Lane(0)]
        );
        assert_eq!(
            idx.containing_lanes(&m, [4.0, 5.0]),
            vec![ElementRef::Lane(0), ElementRef::Lane(1)]
        );
        assert!(idx.containing_lanes(&m, [9.0, 5.0]).is_empty());
        assert_eq!(
            idx.containing_polygons(&m, [21.0, 1.0]),
            vec![ElementRef::Polygon(0)]
        );
    }

    #[test]
    fn radius_and_nearest_use_exact_distance() {
        let m = model();
        let idx = MapIndex::build(&m);
        // From (12, 5): lane 2 at 4 m, crosswalk at 8 m, lane 1 at 8 m.
        let hits = idx.within_radius(&m, [12.0, 5.0], 8.0);
        assert_eq!(
            hits,
            vec![
                (ElementRef::Lane(1), 4.0),
                (ElementRef::Lane(0), 8.0),
                (ElementRef::Polygon(0), 8.0)
            ]
        );
        assert_eq!(idx.within_radius(&m, [12.0, 5.0], 7.9).len(), 1);
        let near = idx.nearest(&m, [30.0, 5.0], 2, |_| true);
        assert_eq!(
            near,
            vec![(ElementRef::Polygon(0), 8.0), (ElementRef::Lane(1), 22.0)]
        );
        let lanes_only = idx.nearest(&m, [30.0, 5.0], 1, |r| !matches!(r, ElementRef::Polygon(_)));
        assert_eq!(lanes_only, vec![(ElementRef::Lane(1), 22.0)]);
    }
}
