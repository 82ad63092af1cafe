//! `read_map` on the hand-built GeoPackage fixture: projection, lane graph, attributes, errors.

#[path = "common/mapgpkg.rs"]
mod mapgpkg;

use carp_ingest::IngestError;
use carp_ingest::map::{MapIndex, PolygonKind, read_map};
use mapgpkg::*;
use rusqlite::Connection;

fn fixture() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.gpkg");
    write_fixture(&path);
    (dir, path)
}

fn assert_mm(got: [f64; 2], rel: [f64; 2]) {
    let want = utm(rel);
    let d = ((got[0] - want[0]).powi(2) + (got[1] - want[1]).powi(2)).sqrt();
    assert!(d < 1e-3, "{got:?} vs {want:?}: {d} m");
}

#[test]
fn reads_lanes_connectors_and_projects_within_a_millimetre() {
    let (_d, path) = fixture();
    let m = read_map(&path, "us-nv-las-vegas-strip", "9.15.1915").unwrap();
    assert_eq!(m.epsg, 32611);
    assert_eq!(m.location, "us-nv-las-vegas-strip");
    assert_eq!(
        m.lanes.iter().map(|l| l.fid).collect::<Vec<_>>(),
        vec![1, 2, 3]
    );
    assert_eq!(
        m.connectors.iter().map(|c| c.fid).collect::<Vec<_>>(),
        vec![100, 101]
    );

    let l1 = m.lane(1).unwrap();
    assert_eq!(l1.centerline.len(), 3);
    for (got, rel) in l1
        .centerline
        .iter()
        .zip([[0.0, 6.0], [50.0, 6.0], [100.0, 6.0]])
    {
        assert_mm(*got, rel);
    }
    // Polygon ring without the closing vertex.
    assert_eq!(l1.polygon.exterior.len(), 4);
    assert_mm(l1.polygon.exterior[2], [100.0, 8.0]);
    // Left boundary as stored (reversed), right boundary forward.
    assert_mm(l1.left_boundary[0], [100.0, 8.0]);
    assert_mm(l1.right_boundary[1], [100.0, 4.0]);
    assert_eq!(l1.speed_limit_mps, Some(13.41));
    assert_eq!(m.lane(2).unwrap().speed_limit_mps, None);
    assert!(m.lane(3).unwrap().left_boundary.is_empty());

    // Connector direction: traffic 1 -> 100 -> 3 and 2 -> 101 -> 3.
    let c100 = m.connector(100).unwrap();
    assert_eq!((c100.exit_lane_fid, c100.entry_lane_fid), (1, 3));
    assert!(c100.has_traffic_light);
    assert_eq!(c100.speed_limit_mps, Some(13.41));
    assert_eq!(c100.roadblock_connector_fid, 30);
    assert_eq!(c100.intersection_fid, Some(50));
    assert_eq!(c100.turn_type_fid, Some(2));
    assert_mm(c100.centerline[0], [100.0, 6.0]);
    assert_mm(c100.polygon.exterior[0], [100.0, 4.0]);
    assert_mm(c100.left_boundary[1], [120.0, 8.0]);
    let c101 = m.connector(101).unwrap();
    assert!(!c101.has_traffic_light);
    assert_eq!(c101.speed_limit_mps, None, "NaN speed limit");
    assert!(
        c101.polygon.exterior.is_empty(),
        "no scaled-width polygon row"
    );
    assert_eq!(c101.turn_type_fid, None);

    assert_eq!(l1.outgoing, vec![100]);
    assert!(l1.incoming.is_empty());
    assert_eq!(m.lane(3).unwrap().incoming, vec![100, 101]);
    assert!(m.lane(3).unwrap().outgoing.is_empty());
    assert_eq!((l1.left_neighbor, l1.right_neighbor), (None, Some(2)));
    assert_eq!(m.lane(2).unwrap().left_neighbor, Some(1));
    assert_eq!(m.lane(3).unwrap().right_neighbor, None);

    assert_eq!(m.roadblocks.len(), 2);
    assert_eq!(m.roadblocks[0].lane_fids, vec![1, 2]);
    assert_eq!(m.roadblocks[0].outgoing, vec![30]);
    assert_eq!(m.roadblocks[1].incoming, vec![30]);
    let rbc = &m.roadblock_connectors[0];
    assert_eq!((rbc.from_roadblock_fid, rbc.to_roadblock_fid), (10, 20));
    assert_eq!(rbc.connector_fids, vec![100, 101]);
    assert_eq!(rbc.intersection_fid, Some(50));

    let kinds: Vec<_> = m
        .polygons
        .iter()
        .map(|p| (p.kind, p.fid, p.type_fid))
        .collect();
    assert_eq!(
        kinds,
        vec![
            (PolygonKind::Crosswalk, 40, None),
            (PolygonKind::StopLine, 60, Some(2)),
            (PolygonKind::Intersection, 50, Some(1)),
        ]
    );
    // The crosswalk was stored in UTM and used as is.
    assert_eq!(m.polygons[0].polygon.exterior[1], utm([54.0, 0.0]));
}

#[test]
fn spatial_queries_on_the_fixture() {
    let (_d, path) = fixture();
    let m = read_map(&path, "loc", "v").unwrap();
    let idx = MapIndex::build(&m);
    let lanes_at = |rel| {
        idx.containing_lanes(&m, utm(rel))
            .into_iter()
            .map(|r| match r {
                carp_ingest::map::ElementRef::Lane(i) => m.lanes[i].fid,
                carp_ingest::map::ElementRef::Connector(i) => m.connectors[i].fid,
                carp_ingest::map::ElementRef::Polygon(i) => m.polygons[i].fid,
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(lanes_at([20.0, 6.0]), vec![1]);
    assert_eq!(lanes_at([20.0, 1.0]), vec![2]);
    assert_eq!(lanes_at([110.0, 6.0]), vec![100]);
    assert!(
        lanes_at([110.0, 1.0]).is_empty(),
        "connector 101 has no polygon"
    );
}

/// Applies SQL to a fresh fixture and returns read_map's error.
fn error_after(sql: &str) -> IngestError {
    let (_d, path) = fixture();
    Connection::open(&path).unwrap().execute_batch(sql).unwrap();
    read_map(&path, "loc", "v").unwrap_err()
}

#[test]
fn unknown_srs_names_layer_and_srs() {
    let e = error_after(
        "UPDATE gpkg_geometry_columns SET srs_id = 3857 WHERE table_name = 'intersections';",
    );
    let s = e.to_string();
    assert!(
        s.contains("map.gpkg") && s.contains("intersections") && s.contains("3857"),
        "{s}"
    );
}

#[test]
fn unexpected_geometry_type_names_layer_and_fid() {
    let (_d, path) = fixture();
    let c = Connection::open(&path).unwrap();
    c.execute(
        "UPDATE lanes_polygons SET geom = ?1 WHERE fid = 2",
        [gp(4326, &wkb_point(ll([0.0, 0.0])))],
    )
    .unwrap();
    match read_map(&path, "loc", "v").unwrap_err() {
        IngestError::Geometry {
            layer,
            fid,
            message,
            ..
        } => {
            assert_eq!((layer.as_str(), fid), ("lanes_polygons", 2));
            assert!(message.contains("Point"), "{message}");
        }
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn garbage_blob_names_layer_and_fid() {
    let e = error_after("UPDATE baseline_paths SET geom = x'4750000100' WHERE fid = 303;");
    assert!(
        matches!(&e, IngestError::Geometry { layer, fid: 303, .. } if layer == "baseline_paths"),
        "{e}"
    );
}

#[test]
fn missing_required_layer_is_an_error_optional_is_not() {
    let e = error_after("DROP TABLE lane_connectors;");
    assert!(
        matches!(&e, IngestError::MissingTable { table, .. } if table == "lane_connectors"),
        "{e}"
    );
    let (_d, path) = fixture();
    Connection::open(&path)
        .unwrap()
        .execute_batch("DROP TABLE crosswalks; DROP TABLE lane_group_connectors;")
        .unwrap();
    let m = read_map(&path, "loc", "v").unwrap();
    assert_eq!(m.polygons.len(), 2);
    assert!(m.roadblock_connectors.is_empty());
    assert!(m.roadblocks[0].outgoing.is_empty());
}

#[test]
fn bad_meta_and_missing_baseline() {
    let e = error_after("UPDATE meta SET value = 'EPSG:3857' WHERE key = 'projectedCoordSystem';");
    assert!(e.to_string().contains("projectedCoordSystem"), "{e}");
    let e = error_after("DELETE FROM baseline_paths WHERE fid = 302;");
    assert!(e.to_string().contains("lane 2 has no baseline path"), "{e}");
    let e = error_after("UPDATE lanes_polygons SET lane_group_fid = NULL WHERE fid = 3;");
    assert!(
        matches!(&e, IngestError::BadValue { table, field, .. } if table == "lanes_polygons" && field == "lane_group_fid"),
        "{e}"
    );
}

#[test]
fn header_srs_mismatch_is_an_error() {
    let (_d, path) = fixture();
    let c = Connection::open(&path).unwrap();
    let r: Vec<_> = rect(0.0, 0.0, 100.0, 8.0).into_iter().map(ll).collect();
    c.execute(
        "UPDATE lane_groups_polygons SET geom = ?1 WHERE fid = 10",
        [gp(32611, &wkb_polygon(&[r]))],
    )
    .unwrap();
    let e = read_map(&path, "loc", "v").unwrap_err();
    assert!(e.to_string().contains("header srs_id 32611"), "{e}");
}
