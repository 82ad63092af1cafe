//! [`MapPack::build`]: compiles a [`MapModel`] into dense-id elements, resampled polylines, the
//! lane graph in id space and the drivable raster.

use std::collections::HashMap;

use super::raster::rasterize;
use super::types::{ElementKind, MapElement, MapPack};
use crate::map::planar::{resample_polyline, resample_ring};
use crate::map::{MapModel, Point2, Polygon, PolygonKind};

/// Grid the pack origin is floored to, metres.
pub const ORIGIN_GRID_M: f64 = 100.0;

/// The pack's element kind of a feature polygon kind (`None` for non-feature kinds).
pub fn element_kind(kind: PolygonKind) -> Option<ElementKind> {
    Some(match kind {
        PolygonKind::Crosswalk => ElementKind::Crosswalk,
        PolygonKind::StopLine => ElementKind::StopLine,
        PolygonKind::Intersection => ElementKind::Intersection,
        PolygonKind::CarPark => ElementKind::CarPark,
        PolygonKind::Walkway => ElementKind::Walkway,
        PolygonKind::GenericDrivable | PolygonKind::RoadSegment => return None,
    })
}

/// Location-frame origin: the minimum x / y over every vertex of the model floored to
/// [`ORIGIN_GRID_M`]; `[0, 0]` for an empty map. A minimum within 0.1 mm below a grid line
/// (projection noise of a vertex that sits on it) floors to that grid line.
pub fn pack_origin(model: &MapModel) -> [f64; 2] {
    let poly_pts = |p: &Polygon| -> Vec<Point2> {
        p.exterior
            .iter()
            .chain(p.holes.iter().flatten())
            .copied()
            .collect()
    };
    let mut lo = [f64::INFINITY, f64::INFINITY];
    let mut see = |pts: &[Point2]| {
        for p in pts {
            lo = [lo[0].min(p[0]), lo[1].min(p[1])];
        }
    };
    for l in &model.lanes {
        see(&l.centerline);
        see(&l.left_boundary);
        see(&l.right_boundary);
        see(&poly_pts(&l.polygon));
    }
    for c in &model.connectors {
        see(&c.centerline);
        see(&c.left_boundary);
        see(&c.right_boundary);
        see(&poly_pts(&c.polygon));
    }
    for r in &model.roadblocks {
        see(&poly_pts(&r.polygon));
    }
    for r in &model.roadblock_connectors {
        see(&poly_pts(&r.polygon));
    }
    for p in &model.polygons {
        see(&poly_pts(&p.polygon));
    }
    if !(lo[0].is_finite() && lo[1].is_finite()) {
        return [0.0, 0.0];
    }
    let snap = |v: f64| (v / ORIGIN_GRID_M + 1e-6).floor() * ORIGIN_GRID_M;
    [snap(lo[0]), snap(lo[1])]
}

/// The boundary reversed when it runs against the centreline: it is flipped when
/// `|b0 - c0| + |bn - cn| > |b0 - cn| + |bn - c0|` (start/end distances). Empty inputs pass.
pub fn orient_boundary(boundary: &[Point2], center: &[Point2]) -> Vec<Point2> {
    let (Some(b0), Some(bn), Some(c0), Some(cn)) = (
        boundary.first(),
        boundary.last(),
        center.first(),
        center.last(),
    ) else {
        return boundary.to_vec();
    };
    let d = |a: &Point2, b: &Point2| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    let mut out = boundary.to_vec();
    if d(b0, c0) + d(bn, cn) > d(b0, cn) + d(bn, c0) {
        out.reverse();
    }
    out
}

impl MapPack {
    /// Compiles `model`. Ids are dense: lanes by fid, then connectors by fid, then the feature
    /// polygons ([`PolygonKind::is_feature_element`]) by (kind, fid); polygons with fewer than
    /// three exterior vertices are left out. Lanes and connectors get centre, left and right
    /// polylines resampled by arc length to `points_per_element` points, boundaries flipped
    /// to the centreline's direction ([`orient_boundary`]); a missing boundary stays empty.
    /// Polygons get their exterior ring resampled ([`resample_ring`]) as `center`.
    /// Graph: lane successors = its outgoing connectors, predecessors = its incoming ones;
    /// connector successor = its entry lane, predecessor = its exit lane. The raster is the
    /// union of road segments, intersections, generic drivable areas, car parks and every lane
    /// and connector polygon at `raster_cell_m` ([`rasterize`]).
    pub fn build(
        model: &MapModel,
        points_per_element: usize,
        raster_cell_m: f64,
        source_blake3: String,
    ) -> MapPack {
        let origin = pack_origin(model);
        let n = points_per_element;
        let local = |pts: &[Point2]| -> Vec<[f32; 2]> {
            pts.iter()
                .map(|p| [(p[0] - origin[0]) as f32, (p[1] - origin[1]) as f32])
                .collect()
        };

        let mut lanes: Vec<&crate::map::Lane> = model.lanes.iter().collect();
        lanes.sort_by_key(|l| l.fid);
        let mut conns: Vec<&crate::map::LaneConnector> = model.connectors.iter().collect();
        conns.sort_by_key(|c| c.fid);
        let mut polys: Vec<&crate::map::MapPolygon> = model
            .polygons
            .iter()
            .filter(|p| p.kind.is_feature_element() && p.polygon.exterior.len() >= 3)
            .collect();
        polys.sort_by_key(|p| (p.kind, p.fid));

        let lane_id: HashMap<i64, u32> = lanes
            .iter()
            .enumerate()
            .map(|(i, l)| (l.fid, i as u32))
            .collect();
        let conn_id: HashMap<i64, u32> = conns
            .iter()
            .enumerate()
            .map(|(i, c)| (c.fid, (lanes.len() + i) as u32))
            .collect();
        let ids = |fids: &[i64], map: &HashMap<i64, u32>| -> Vec<u32> {
            let mut v: Vec<u32> = fids.iter().filter_map(|f| map.get(f).copied()).collect();
            v.sort_unstable();
            v.dedup();
            v
        };
        let lane_like = |center: &[Point2], left: &[Point2], right: &[Point2]| {
            (
                local(&resample_polyline(center, n)),
                local(&resample_polyline(&orient_boundary(left, center), n)),
                local(&resample_polyline(&orient_boundary(right, center), n)),
            )
        };

        let mut elements = Vec::with_capacity(lanes.len() + conns.len() + polys.len());
        for l in &lanes {
            let (center, left, right) =
                lane_like(&l.centerline, &l.left_boundary, &l.right_boundary);
            elements.push(MapElement {
                id: elements.len() as u32,
                fid: l.fid,
                kind: ElementKind::Lane,
                roadblock_fid: l.roadblock_fid,
                center,
                left,
                right,
                speed_limit_mps: l.speed_limit_mps.map(|v| v as f32),
                has_traffic_light: false,
                successors: ids(&l.outgoing, &conn_id),
                predecessors: ids(&l.incoming, &conn_id),
                left_neighbor: l.left_neighbor.and_then(|f| lane_id.get(&f).copied()),
                right_neighbor: l.right_neighbor.and_then(|f| lane_id.get(&f).copied()),
            });
        }
        for c in &conns {
            let (center, left, right) =
                lane_like(&c.centerline, &c.left_boundary, &c.right_boundary);
            elements.push(MapElement {
                id: elements.len() as u32,
                fid: c.fid,
                kind: ElementKind::LaneConnector,
                roadblock_fid: c.roadblock_connector_fid,
                center,
                left,
                right,
                speed_limit_mps: c.speed_limit_mps.map(|v| v as f32),
                has_traffic_light: c.has_traffic_light,
                successors: ids(&[c.entry_lane_fid], &lane_id),
                predecessors: ids(&[c.exit_lane_fid], &lane_id),
                left_neighbor: None,
                right_neighbor: None,
            });
        }
        for p in &polys {
            let Some(kind) = element_kind(p.kind) else {
                continue;
            };
            elements.push(MapElement {
                id: elements.len() as u32,
                fid: p.fid,
                kind,
                roadblock_fid: -1,
                center: local(&resample_ring(&p.polygon.exterior, n)),
                left: Vec::new(),
                right: Vec::new(),
                speed_limit_mps: None,
                has_traffic_light: false,
                successors: Vec::new(),
                predecessors: Vec::new(),
                left_neighbor: None,
                right_neighbor: None,
            });
        }

        let to_local = |p: &Polygon| Polygon {
            exterior: p
                .exterior
                .iter()
                .map(|q| [q[0] - origin[0], q[1] - origin[1]])
                .collect(),
            holes: p
                .holes
                .iter()
                .map(|h| {
                    h.iter()
                        .map(|q| [q[0] - origin[0], q[1] - origin[1]])
                        .collect()
                })
                .collect(),
        };
        let drivable: Vec<Polygon> = model
            .polygons
            .iter()
            .filter(|p| p.kind.is_drivable())
            .map(|p| &p.polygon)
            .chain(model.lanes.iter().map(|l| &l.polygon))
            .chain(model.connectors.iter().map(|c| &c.polygon))
            .map(to_local)
            .collect();

        MapPack {
            location: model.location.clone(),
            version: model.version.clone(),
            epsg: model.epsg,
            origin,
            points_per_element,
            elements,
            raster: rasterize(&drivable, raster_cell_m),
            source_blake3,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundary_flip_rule() {
        let c = [[0.0, 0.0], [10.0, 0.0]];
        let fwd = [[0.0, 2.0], [10.0, 2.0]];
        let rev = [[10.0, 2.0], [0.0, 2.0]];
        assert_eq!(orient_boundary(&fwd, &c), fwd.to_vec());
        assert_eq!(orient_boundary(&rev, &c), fwd.to_vec());
        assert!(orient_boundary(&[], &c).is_empty());
    }

    #[test]
    fn origin_floors_to_100_m() {
        let model = MapModel {
            lanes: vec![crate::map::Lane {
                fid: 1,
                centerline: vec![[664_712.5, 3_999_401.0], [664_950.0, 3_999_300.0]],
                ..Default::default()
            }],
            ..Default::default()
        };
        assert_eq!(pack_origin(&model), [664_700.0, 3_999_300.0]);
        assert_eq!(pack_origin(&MapModel::default()), [0.0, 0.0]);
        let mut noisy = model.clone();
        noisy.lanes[0].centerline[0] = [664_699.999_999_9, 3_999_299.999_999_9];
        assert_eq!(pack_origin(&noisy), [664_700.0, 3_999_300.0]);
        noisy.lanes[0].centerline[0] = [664_699.99, 3_999_300.0];
        assert_eq!(pack_origin(&noisy), [664_600.0, 3_999_300.0]);
    }
}
