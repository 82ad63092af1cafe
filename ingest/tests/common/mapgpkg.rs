//! A small hand-built nuPlan-style map GeoPackage for the map reader and map pack tests.
//!
//! Layout in UTM 11N (EPSG:32611), metres relative to `BASE` = (664700, 3999400):
//! - roadblock 10: x 0..100, y 0..8 with lane 1 (index 0, y 4..8, centre y = 6, 13.41 m/s;
//!   its left boundary 201 is stored *reversed*) and lane 2 (index 1, y 0..4, centre y = 2,
//!   speed NULL);
//! - roadblock 20: x 120..220 with lane 3 (index 0, y 0..8, centre y = 4, 20.12 m/s);
//! - roadblock connector 30 (x 100..120) from 10 to 20 holding lane connectors 100 (exit lane 1
//!   -> entry lane 3, traffic light, scaled polygon) and 101 (lane 2 -> lane 3, speed NaN);
//! - crosswalk 40 (x 50..54, stored already projected, srs 32611), intersection 50 (x 100..120,
//!   type 1), stop line 60 (x 50..54, y 4..8, type 2).
//!
//! Geometry is stored as WGS84 lon/lat computed with pyproj (see `LONLAT`).

#![allow(dead_code)]

use std::path::Path;

use rusqlite::Connection;

/// UTM origin of the fixture's relative coordinates.
pub const BASE: [f64; 2] = [664_700.0, 3_999_400.0];

/// (dx, dy, lon, lat): `Transformer.from_crs('EPSG:32611', 'EPSG:4326', always_xy=True)
/// .transform(664700 + dx, 3999400 + dy)` with pyproj 3 (python 3.11), printed with repr.
pub const LONLAT: [(f64, f64, f64, f64); 30] = [
    (0.0, 0.0, -115.16978676218169, 36.1253239559348),
    (0.0, 2.0, -115.16978634368695, 36.125341978220376),
    (0.0, 4.0, -115.16978592519183, 36.12536000050589),
    (0.0, 6.0, -115.16978550669636, 36.12537802279135),
    (0.0, 8.0, -115.1697850882005, 36.12539604507674),
    (50.0, 0.0, -115.16923139721268, 36.1253154667313),
    (50.0, 2.0, -115.16923097859113, 36.125333489011304),
    (50.0, 4.0, -115.1692305599692, 36.125351511291235),
    (50.0, 6.0, -115.1692301413469, 36.125369533571124),
    (50.0, 8.0, -115.16922972272422, 36.12538755585094),
    (54.0, 0.0, -115.1691869680252, 36.12531478748387),
    (54.0, 2.0, -115.16918654939349, 36.12533280976342),
    (54.0, 4.0, -115.16918613076143, 36.12535083204291),
    (54.0, 6.0, -115.16918571212899, 36.12536885432235),
    (54.0, 8.0, -115.16918529349616, 36.12538687660172),
    (100.0, 0.0, -115.16867603247606, 36.12530697495478),
    (100.0, 2.0, -115.16867561372769, 36.125324997229214),
    (100.0, 4.0, -115.16867519497893, 36.125343019503575),
    (100.0, 6.0, -115.16867477622979, 36.12536104177788),
    (100.0, 8.0, -115.16867435748031, 36.12537906405212),
    (120.0, 0.0, -115.16845388664646, 36.12530357752374),
    (120.0, 2.0, -115.16845346784736, 36.125321599795924),
    (120.0, 4.0, -115.1684530490479, 36.12533962206807),
    (120.0, 6.0, -115.16845263024805, 36.125357644340134),
    (120.0, 8.0, -115.16845221144783, 36.12537566661215),
    (220.0, 0.0, -115.16734315805658, 36.125286584193255),
    (220.0, 2.0, -115.16734273900386, 36.12530460645431),
    (220.0, 4.0, -115.16734231995076, 36.125322628715274),
    (220.0, 6.0, -115.16734190089726, 36.125340650976185),
    (220.0, 8.0, -115.16734148184344, 36.12535867323705),
];

/// Lon/lat of a fixture vertex (relative UTM metres), from `LONLAT`.
pub fn ll(p: [f64; 2]) -> [f64; 2] {
    let r = LONLAT
        .iter()
        .find(|r| r.0 == p[0] && r.1 == p[1])
        .unwrap_or_else(|| panic!("no lon/lat for {p:?}"));
    [r.2, r.3]
}

/// Absolute UTM of a relative fixture point.
pub fn utm(p: [f64; 2]) -> [f64; 2] {
    [BASE[0] + p[0], BASE[1] + p[1]]
}

/// WKB (little endian) of a LineString.
pub fn wkb_line(pts: &[[f64; 2]]) -> Vec<u8> {
    let mut w = vec![1u8];
    w.extend(2u32.to_le_bytes());
    w.extend((pts.len() as u32).to_le_bytes());
    for p in pts {
        w.extend(p[0].to_le_bytes());
        w.extend(p[1].to_le_bytes());
    }
    w
}

/// WKB (little endian) of a Polygon; rings are closed here.
pub fn wkb_polygon(rings: &[Vec<[f64; 2]>]) -> Vec<u8> {
    let mut w = vec![1u8];
    w.extend(3u32.to_le_bytes());
    w.extend((rings.len() as u32).to_le_bytes());
    for r in rings {
        w.extend((r.len() as u32 + 1).to_le_bytes());
        for p in r.iter().chain(std::iter::once(&r[0])) {
            w.extend(p[0].to_le_bytes());
            w.extend(p[1].to_le_bytes());
        }
    }
    w
}

/// WKB point.
pub fn wkb_point(p: [f64; 2]) -> Vec<u8> {
    let mut w = vec![1u8];
    w.extend(1u32.to_le_bytes());
    w.extend(p[0].to_le_bytes());
    w.extend(p[1].to_le_bytes());
    w
}

/// GeoPackage blob: little-endian header, no envelope.
pub fn gp(srs: i32, wkb: &[u8]) -> Vec<u8> {
    let mut b = vec![b'G', b'P', 0, 1];
    b.extend(srs.to_le_bytes());
    b.extend_from_slice(wkb);
    b
}

/// Axis-aligned rectangle ring (counter-clockwise) in relative coordinates.
pub fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<[f64; 2]> {
    vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
}

fn ll_line(pts: &[[f64; 2]]) -> Vec<u8> {
    gp(
        4326,
        &wkb_line(&pts.iter().map(|p| ll(*p)).collect::<Vec<_>>()),
    )
}

fn ll_rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<u8> {
    let r: Vec<_> = rect(x0, y0, x1, y1).into_iter().map(ll).collect();
    gp(4326, &wkb_polygon(&[r]))
}

/// Writes the fixture GeoPackage to `path`.
pub fn write_fixture(path: &Path) {
    let c = Connection::open(path).unwrap();
    // Test fixture: no need for durable commits (keeps the tests fast).
    c.execute_batch("PRAGMA synchronous = OFF; PRAGMA journal_mode = MEMORY;")
        .unwrap();
    c.execute_batch(
        "CREATE TABLE gpkg_spatial_ref_sys (srs_name TEXT, srs_id INTEGER PRIMARY KEY,
            organization TEXT, organization_coordsys_id INTEGER, definition TEXT, description TEXT);
         INSERT INTO gpkg_spatial_ref_sys VALUES ('WGS 84', 4326, 'EPSG', 4326, '', ''),
            ('WGS 84 / UTM zone 11N', 32611, 'EPSG', 32611, '', '');
         CREATE TABLE gpkg_contents (table_name TEXT PRIMARY KEY, data_type TEXT, identifier TEXT,
            srs_id INTEGER);
         CREATE TABLE gpkg_geometry_columns (table_name TEXT, column_name TEXT,
            geometry_type_name TEXT, srs_id INTEGER, z TINYINT, m TINYINT);
         CREATE TABLE meta (id INTEGER PRIMARY KEY, key TEXT, value TEXT);
         INSERT INTO meta (key, value) VALUES ('projectedCoordSystem', 'EPSG:32611'),
            ('geographicCoordSystem', 'epsg:4326');
         CREATE TABLE lanes_polygons (fid INTEGER PRIMARY KEY, geom BLOB, lane_group_fid INTEGER,
            lane_fid INTEGER, lane_index INTEGER, left_boundary_fid INTEGER,
            right_boundary_fid INTEGER, speed_limit_mps REAL);
         CREATE TABLE baseline_paths (fid INTEGER PRIMARY KEY, geom BLOB, lane_fid INTEGER,
            lane_connector_fid INTEGER);
         CREATE TABLE boundaries (fid INTEGER PRIMARY KEY, geom BLOB, boundary_type_fid INTEGER);
         CREATE TABLE lane_connectors (fid INTEGER PRIMARY KEY, geom BLOB,
            exit_lane_group_fid INTEGER, exit_lane_fid INTEGER, entry_lane_group_fid INTEGER,
            entry_lane_fid INTEGER, lane_group_connector_fid INTEGER, intersection_fid INTEGER,
            turn_type_fid INTEGER, traffic_light_stop_line_fids TEXT, speed_limit_mps REAL);
         CREATE TABLE gen_lane_connectors_scaled_width_polygons (fid INTEGER PRIMARY KEY,
            geom BLOB, lane_connector_fid INTEGER, left_boundary_fid INTEGER,
            right_boundary_fid INTEGER);
         CREATE TABLE lane_groups_polygons (fid INTEGER PRIMARY KEY, geom BLOB);
         CREATE TABLE lane_group_connectors (fid INTEGER PRIMARY KEY, geom BLOB,
            intersection_fid INTEGER, from_lane_group_fid INTEGER, to_lane_group_fid INTEGER);
         CREATE TABLE crosswalks (fid INTEGER PRIMARY KEY, geom BLOB);
         CREATE TABLE intersections (fid INTEGER PRIMARY KEY, geom BLOB,
            intersection_type_fid INTEGER);
         CREATE TABLE stop_polygons (fid INTEGER PRIMARY KEY, geom BLOB,
            stop_polygon_type_fid INTEGER);",
    )
    .unwrap();
    let layers = [
        ("lanes_polygons", "POLYGON", 4326),
        ("baseline_paths", "LINESTRING", 4326),
        ("boundaries", "LINESTRING", 4326),
        ("lane_connectors", "LINESTRING", 4326),
        ("gen_lane_connectors_scaled_width_polygons", "POLYGON", 4326),
        ("lane_groups_polygons", "POLYGON", 4326),
        ("lane_group_connectors", "POLYGON", 4326),
        ("crosswalks", "POLYGON", 32611),
        ("intersections", "POLYGON", 4326),
        ("stop_polygons", "POLYGON", 4326),
    ];
    for (t, g, srs) in layers {
        c.execute(
            "INSERT INTO gpkg_geometry_columns VALUES (?1, 'geom', ?2, ?3, 0, 0)",
            rusqlite::params![t, g, srs],
        )
        .unwrap();
        c.execute(
            "INSERT INTO gpkg_contents VALUES (?1, 'features', ?1, ?2)",
            rusqlite::params![t, srs],
        )
        .unwrap();
    }
    type LaneRow = (i64, [f64; 4], i64, i64, Option<i64>, i64, Option<f64>);
    let lanes: [LaneRow; 3] = [
        (
            1,
            [0.0, 4.0, 100.0, 8.0],
            10,
            0,
            Some(201),
            202,
            Some(13.41),
        ),
        (2, [0.0, 0.0, 100.0, 4.0], 10, 1, Some(202), 203, None),
        (3, [120.0, 0.0, 220.0, 8.0], 20, 0, None, 204, Some(20.12)),
    ];
    for (fid, r, rb, idx, lb, rbnd, speed) in lanes {
        c.execute(
            "INSERT INTO lanes_polygons VALUES (?1, ?2, ?3, ?1, ?4, ?5, ?6, ?7)",
            rusqlite::params![
                fid,
                ll_rect(r[0], r[1], r[2], r[3]),
                rb,
                idx,
                lb,
                rbnd,
                speed
            ],
        )
        .unwrap();
    }
    type BaselineRow = (i64, Vec<[f64; 2]>, Option<i64>, Option<i64>);
    let baselines: [BaselineRow; 5] = [
        (
            301,
            vec![[0.0, 6.0], [50.0, 6.0], [100.0, 6.0]],
            Some(1),
            None,
        ),
        (302, vec![[0.0, 2.0], [100.0, 2.0]], Some(2), None),
        (303, vec![[120.0, 4.0], [220.0, 4.0]], Some(3), None),
        (304, vec![[100.0, 6.0], [120.0, 4.0]], None, Some(100)),
        (305, vec![[100.0, 2.0], [120.0, 4.0]], None, Some(101)),
    ];
    for (fid, pts, lane, conn) in baselines {
        c.execute(
            "INSERT INTO baseline_paths VALUES (?1, ?2, ?3, ?4)",
            rusqlite::params![fid, ll_line(&pts), lane, conn],
        )
        .unwrap();
    }
    let boundaries: [(i64, Vec<[f64; 2]>); 6] = [
        (201, vec![[100.0, 8.0], [0.0, 8.0]]),
        (202, vec![[0.0, 4.0], [100.0, 4.0]]),
        (203, vec![[0.0, 0.0], [100.0, 0.0]]),
        (204, vec![[120.0, 0.0], [220.0, 0.0]]),
        (205, vec![[100.0, 8.0], [120.0, 8.0]]),
        (206, vec![[100.0, 4.0], [120.0, 0.0]]),
    ];
    for (fid, pts) in boundaries {
        c.execute(
            "INSERT INTO boundaries VALUES (?1, ?2, 0)",
            rusqlite::params![fid, ll_line(&pts)],
        )
        .unwrap();
    }
    c.execute(
        "INSERT INTO lane_connectors VALUES (100, ?1, 10, 1, 20, 3, 30, 50, 2, '60, 61', 13.41)",
        [ll_line(&[[100.0, 6.0], [120.0, 4.0]])],
    )
    .unwrap();
    c.execute(
        "INSERT INTO lane_connectors VALUES (101, ?1, 10, 2, 20, 3, 30, 50, NULL, '', ?2)",
        rusqlite::params![ll_line(&[[100.0, 2.0], [120.0, 4.0]]), f64::NAN],
    )
    .unwrap();
    c.execute(
        "INSERT INTO gen_lane_connectors_scaled_width_polygons VALUES (400, ?1, 100, 205, 206)",
        [ll_rect(100.0, 4.0, 120.0, 8.0)],
    )
    .unwrap();
    for (fid, r) in [(10, [0.0, 0.0, 100.0, 8.0]), (20, [120.0, 0.0, 220.0, 8.0])] {
        c.execute(
            "INSERT INTO lane_groups_polygons VALUES (?1, ?2)",
            rusqlite::params![fid, ll_rect(r[0], r[1], r[2], r[3])],
        )
        .unwrap();
    }
    c.execute(
        "INSERT INTO lane_group_connectors VALUES (30, ?1, 50, 10, 20)",
        [ll_rect(100.0, 0.0, 120.0, 8.0)],
    )
    .unwrap();
    // Crosswalk stored already projected (absolute UTM).
    let cw: Vec<_> = rect(50.0, 0.0, 54.0, 8.0).into_iter().map(utm).collect();
    c.execute(
        "INSERT INTO crosswalks VALUES (40, ?1)",
        [gp(32611, &wkb_polygon(&[cw]))],
    )
    .unwrap();
    c.execute(
        "INSERT INTO intersections VALUES (50, ?1, 1)",
        [ll_rect(100.0, 0.0, 120.0, 8.0)],
    )
    .unwrap();
    c.execute(
        "INSERT INTO stop_polygons VALUES (60, ?1, 2)",
        [ll_rect(50.0, 4.0, 54.0, 8.0)],
    )
    .unwrap();
}
