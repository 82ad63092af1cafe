//! Writes a map GeoPackage: the OGC bookkeeping tables, the `meta` table and the 16 nuPlan
//! vector layers (nuplan-format §2.3), geometry in WGS84 lon/lat (srs_id 4326).

use std::path::Path;

use carp_ingest::proj::{UtmZone, utm_to_wgs84};
use rusqlite::Connection;
use rusqlite::types::Value;

use crate::error::SynthError;
use crate::geom::{BASELINE_STEP_M, P, densify};
use crate::names::Location;
use crate::wkb_write::{gp_linestring, gp_point, gp_polygon};
use crate::world::World;

/// Fixed `last_change` stamp so files do not depend on the clock.
const LAST_CHANGE: &str = "2021-01-01T00:00:00.000Z";

/// Geometry kind of a layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeomKind {
    /// POINT
    Point,
    /// LINESTRING
    LineString,
    /// POLYGON
    Polygon,
}

impl GeomKind {
    /// `gpkg_geometry_columns.geometry_type_name`.
    pub fn name(&self) -> &'static str {
        match self {
            GeomKind::Point => "POINT",
            GeomKind::LineString => "LINESTRING",
            GeomKind::Polygon => "POLYGON",
        }
    }
}

/// A layer definition: name, geometry kind, attribute columns (name, SQL type).
pub type LayerDef = (
    &'static str,
    GeomKind,
    &'static [(&'static str, &'static str)],
);

/// The 16 vector layers of nuplan-format §2.3.
pub const LAYERS: [LayerDef; 16] = [
    (
        "lanes_polygons",
        GeomKind::Polygon,
        &[
            ("lane_group_fid", "INTEGER"),
            ("lane_fid", "INTEGER"),
            ("lane_index", "INTEGER"),
            ("creator_id", "INTEGER"),
            ("name", "TEXT"),
            ("road_type_fid", "INTEGER"),
            ("lane_type_fid", "INTEGER"),
            ("width", "REAL"),
            ("left_offset", "REAL"),
            ("right_offset", "REAL"),
            ("min_speed", "REAL"),
            ("max_speed", "REAL"),
            ("stops", "INTEGER"),
            ("left_boundary_fid", "INTEGER"),
            ("right_boundary_fid", "INTEGER"),
            ("speed_limit_mps", "REAL"),
            ("left_has_reflectors", "INTEGER"),
            ("right_has_reflectors", "INTEGER"),
            ("from_edge_fid", "INTEGER"),
            ("to_edge_fid", "INTEGER"),
        ],
    ),
    (
        "lane_groups_polygons",
        GeomKind::Polygon,
        &[
            ("creator_id", "INTEGER"),
            ("left_boundary_fid", "INTEGER"),
            ("right_boundary_fid", "INTEGER"),
            ("from_edge_fid", "INTEGER"),
            ("to_edge_fid", "INTEGER"),
        ],
    ),
    (
        "lane_connectors",
        GeomKind::LineString,
        &[
            ("exit_lane_group_fid", "INTEGER"),
            ("exit_lane_fid", "INTEGER"),
            ("entry_lane_group_fid", "INTEGER"),
            ("entry_lane_fid", "INTEGER"),
            ("lane_group_connector_fid", "INTEGER"),
            ("intersection_fid", "INTEGER"),
            ("turn_type_fid", "INTEGER"),
            ("bulb_fids", "TEXT"),
            ("traffic_light_stop_line_fids", "TEXT"),
            ("overlap", "INTEGER"),
            ("creator_id", "INTEGER"),
            ("reflector_side_fid", "INTEGER"),
            ("left_has_reflectors", "INTEGER"),
            ("right_has_reflectors", "INTEGER"),
            ("speed_limit_mps", "REAL"),
        ],
    ),
    (
        "gen_lane_connectors_scaled_width_polygons",
        GeomKind::Polygon,
        &[
            ("baseline_path_fid", "INTEGER"),
            ("lane_connector_fid", "INTEGER"),
            ("from_edge_fid", "INTEGER"),
            ("to_edge_fid", "INTEGER"),
            ("left_boundary_fid", "INTEGER"),
            ("right_boundary_fid", "INTEGER"),
        ],
    ),
    (
        "lane_group_connectors",
        GeomKind::Polygon,
        &[
            ("intersection_fid", "INTEGER"),
            ("from_lane_group_fid", "INTEGER"),
            ("to_lane_group_fid", "INTEGER"),
            ("creator_id", "INTEGER"),
            ("from_edge_fid", "INTEGER"),
            ("to_edge_fid", "INTEGER"),
            ("left_boundary_fid", "INTEGER"),
            ("right_boundary_fid", "INTEGER"),
        ],
    ),
    (
        "baseline_paths",
        GeomKind::LineString,
        &[
            ("path_type_fid", "INTEGER"),
            ("creator_id", "INTEGER"),
            ("lane_fid", "INTEGER"),
            ("lane_connector_fid", "INTEGER"),
            ("dubins_node_fids", "TEXT"),
        ],
    ),
    (
        "boundaries",
        GeomKind::LineString,
        &[
            ("boundary_segment_fids", "TEXT"),
            ("has_reflectors", "INTEGER"),
            ("boundary_type_fid", "INTEGER"),
            ("creator_id", "INTEGER"),
        ],
    ),
    (
        "stop_polygons",
        GeomKind::Polygon,
        &[
            ("stop_polygon_type_fid", "INTEGER"),
            ("lane_group_fid", "INTEGER"),
            ("lane_fids", "TEXT"),
            ("lane_connector_fids", "TEXT"),
            ("traffic_light_fids", "TEXT"),
            ("crosswalk_fids", "TEXT"),
            ("precedence_area_fids", "TEXT"),
            ("creator_id", "INTEGER"),
        ],
    ),
    (
        "intersections",
        GeomKind::Polygon,
        &[
            ("creator_id", "INTEGER"),
            ("intersection_type_fid", "INTEGER"),
            ("is_mini", "INTEGER"),
        ],
    ),
    (
        "crosswalks",
        GeomKind::Polygon,
        &[
            ("intersection_fids", "TEXT"),
            ("lane_fids", "TEXT"),
            ("creator_id", "INTEGER"),
            ("is_marked", "INTEGER"),
        ],
    ),
    ("walkways", GeomKind::Polygon, &[("creator_id", "INTEGER")]),
    (
        "carpark_areas",
        GeomKind::Polygon,
        &[("heading", "REAL"), ("creator_id", "INTEGER")],
    ),
    (
        "generic_drivable_areas",
        GeomKind::Polygon,
        &[("creator_id", "INTEGER")],
    ),
    (
        "road_segments",
        GeomKind::Polygon,
        &[("lane_group_fids", "TEXT")],
    ),
    (
        "traffic_lights",
        GeomKind::Point,
        &[("ori_mean_yaw", "REAL")],
    ),
    (
        "dubins_nodes",
        GeomKind::Point,
        &[
            ("radius", "REAL"),
            ("heading", "REAL"),
            ("creator_id", "INTEGER"),
        ],
    ),
];

/// The geometry of one feature row, local metres.
enum Geom {
    Point(P),
    Line(Vec<P>),
    Poly(Vec<P>),
}

struct Row {
    fid: i64,
    geom: Geom,
    values: Vec<Value>,
}

fn i(v: i64) -> Value {
    Value::Integer(v)
}
fn r(v: f64) -> Value {
    Value::Real(v)
}
fn t(v: &str) -> Value {
    Value::Text(v.to_string())
}
fn oi(v: Option<i64>) -> Value {
    v.map_or(Value::Null, Value::Integer)
}

/// WKT of the UTM zone's CRS (short but complete OGC WKT 1).
fn utm_wkt(zone: UtmZone) -> String {
    let cm = zone.central_meridian_deg();
    let fnorth = if zone.north { 0 } else { 10_000_000 };
    format!(
        "PROJCS[\"WGS 84 / UTM zone {}{}\",GEOGCS[\"WGS 84\",DATUM[\"WGS_1984\",SPHEROID[\"WGS 84\",6378137,298.257223563]],PRIMEM[\"Greenwich\",0],UNIT[\"degree\",0.0174532925199433]],PROJECTION[\"Transverse_Mercator\"],PARAMETER[\"latitude_of_origin\",0],PARAMETER[\"central_meridian\",{cm}],PARAMETER[\"scale_factor\",0.9996],PARAMETER[\"false_easting\",500000],PARAMETER[\"false_northing\",{fnorth}],UNIT[\"metre\",1],AUTHORITY[\"EPSG\",\"{}\"]]",
        zone.zone,
        if zone.north { "N" } else { "S" },
        zone.epsg()
    )
}

const WGS84_WKT: &str = "GEOGCS[\"WGS 84\",DATUM[\"WGS_1984\",SPHEROID[\"WGS 84\",6378137,298.257223563]],PRIMEM[\"Greenwich\",0],UNIT[\"degree\",0.0174532925199433],AUTHORITY[\"EPSG\",\"4326\"]]";

/// Writes `world` (local metres, anchored at UTM `origin`) as a GeoPackage at `path`
/// (via `path.tmp` then rename).
pub fn write_gpkg(path: &Path, world: &World, loc: &Location, origin: P) -> Result<(), SynthError> {
    let tmp = path.with_extension("gpkg.tmp");
    if tmp.exists() {
        std::fs::remove_file(&tmp).map_err(|e| SynthError::io(&tmp, e))?;
    }
    let zone = loc.zone();
    let to_ll = |p: P| {
        let (lon, lat) = utm_to_wgs84(p[0] + origin[0], p[1] + origin[1], zone);
        [lon, lat]
    };
    let conn = Connection::open(&tmp).map_err(|e| SynthError::sqlite(&tmp, "-", e))?;
    let sq = |table: &str| {
        let tmp = tmp.clone();
        let table = table.to_string();
        move |e: rusqlite::Error| SynthError::sqlite(&tmp, &table, e)
    };
    conn.execute_batch(
        "PRAGMA foreign_keys = OFF; PRAGMA application_id = 1196444487; PRAGMA user_version = 10300; PRAGMA journal_mode = OFF; PRAGMA synchronous = OFF;
         CREATE TABLE gpkg_spatial_ref_sys (srs_name TEXT NOT NULL, srs_id INTEGER PRIMARY KEY, organization TEXT NOT NULL, organization_coordsys_id INTEGER NOT NULL, definition TEXT NOT NULL, description TEXT);
         CREATE TABLE gpkg_contents (table_name TEXT NOT NULL PRIMARY KEY, data_type TEXT NOT NULL, identifier TEXT UNIQUE, description TEXT DEFAULT '', last_change DATETIME NOT NULL, min_x DOUBLE, min_y DOUBLE, max_x DOUBLE, max_y DOUBLE, srs_id INTEGER, CONSTRAINT fk_gc_r_srs_id FOREIGN KEY (srs_id) REFERENCES gpkg_spatial_ref_sys(srs_id));
         CREATE TABLE gpkg_geometry_columns (table_name TEXT NOT NULL, column_name TEXT NOT NULL, geometry_type_name TEXT NOT NULL, srs_id INTEGER NOT NULL, z TINYINT NOT NULL, m TINYINT NOT NULL, CONSTRAINT pk_geom_cols PRIMARY KEY (table_name, column_name), CONSTRAINT fk_gc_tn FOREIGN KEY (table_name) REFERENCES gpkg_contents(table_name), CONSTRAINT fk_gc_srs FOREIGN KEY (srs_id) REFERENCES gpkg_spatial_ref_sys (srs_id));
         BEGIN;",
    )
    .map_err(sq("gpkg_spatial_ref_sys"))?;
    {
        let mut st = conn
            .prepare("INSERT INTO gpkg_spatial_ref_sys VALUES (?1, ?2, ?3, ?4, ?5, ?6)")
            .map_err(sq("gpkg_spatial_ref_sys"))?;
        let utm = utm_wkt(zone);
        let rows: [(&str, i64, &str, i64, &str, &str); 4] = [
            (
                "Undefined cartesian SRS",
                -1,
                "NONE",
                -1,
                "undefined",
                "undefined cartesian coordinate reference system",
            ),
            (
                "Undefined geographic SRS",
                0,
                "NONE",
                0,
                "undefined",
                "undefined geographic coordinate reference system",
            ),
            (
                "WGS 84 geodetic",
                4326,
                "EPSG",
                4326,
                WGS84_WKT,
                "longitude/latitude coordinates in decimal degrees on the WGS 84 spheroid",
            ),
            (
                "WGS 84 / UTM",
                zone.epsg() as i64,
                "EPSG",
                zone.epsg() as i64,
                &utm,
                "projected coordinate system of the map",
            ),
        ];
        for row in rows {
            st.execute(rusqlite::params![row.0, row.1, row.2, row.3, row.4, row.5])
                .map_err(sq("gpkg_spatial_ref_sys"))?;
        }
    }
    // meta (attributes table)
    conn.execute_batch(
        "CREATE TABLE meta (id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, key TEXT, value TEXT);",
    )
    .map_err(sq("meta"))?;
    for (k, v) in [
        ("projectedCoordSystem", format!("EPSG:{}", zone.epsg())),
        ("geographicCoordSystem", "epsg:4326".to_string()),
        ("location", loc.name.to_string()),
        ("version", loc.version.to_string()),
    ] {
        conn.execute(
            "INSERT INTO meta (key, value) VALUES (?1, ?2)",
            rusqlite::params![k, v],
        )
        .map_err(sq("meta"))?;
    }
    conn.execute(
        "INSERT INTO gpkg_contents (table_name, data_type, identifier, description, last_change, srs_id) VALUES ('meta', 'attributes', 'meta', '', ?1, NULL)",
        [LAST_CHANGE],
    )
    .map_err(sq("gpkg_contents"))?;

    for (name, kind, cols) in LAYERS {
        let rows = layer_rows(world, name);
        let mut ddl = format!(
            "CREATE TABLE \"{name}\" (fid INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL, geom {}",
            kind.name()
        );
        for (c, ty) in cols {
            ddl.push_str(&format!(", \"{c}\" {ty}"));
        }
        ddl.push_str(");");
        conn.execute_batch(&ddl).map_err(sq(name))?;
        let placeholders: Vec<String> = (1..=cols.len() + 2).map(|k| format!("?{k}")).collect();
        let mut st = conn
            .prepare(&format!(
                "INSERT INTO \"{name}\" VALUES ({})",
                placeholders.join(", ")
            ))
            .map_err(sq(name))?;
        let mut env = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for row in rows {
            let pts: Vec<P> = match &row.geom {
                Geom::Point(p) => vec![to_ll(*p)],
                Geom::Line(l) | Geom::Poly(l) => l.iter().map(|&p| to_ll(p)).collect(),
            };
            for p in &pts {
                env = [
                    env[0].min(p[0]),
                    env[1].min(p[1]),
                    env[2].max(p[0]),
                    env[3].max(p[1]),
                ];
            }
            let blob = match row.geom {
                Geom::Point(_) => gp_point(4326, pts[0]),
                Geom::Line(_) => gp_linestring(4326, &pts),
                Geom::Poly(_) => gp_polygon(4326, &pts),
            };
            debug_assert_eq!(row.values.len(), cols.len(), "{name}");
            let mut vals = vec![Value::Integer(row.fid), Value::Blob(blob)];
            vals.extend(row.values);
            st.execute(rusqlite::params_from_iter(vals))
                .map_err(sq(name))?;
        }
        let env: [Value; 4] = if env[0].is_finite() {
            env.map(Value::Real)
        } else {
            [Value::Null, Value::Null, Value::Null, Value::Null]
        };
        let [a, b, c, d] = env;
        conn.execute(
            "INSERT INTO gpkg_contents VALUES (?1, 'features', ?1, '', ?2, ?3, ?4, ?5, ?6, 4326)",
            rusqlite::params![name, LAST_CHANGE, a, b, c, d],
        )
        .map_err(sq("gpkg_contents"))?;
        conn.execute(
            "INSERT INTO gpkg_geometry_columns VALUES (?1, 'geom', ?2, 4326, 0, 0)",
            rusqlite::params![name, kind.name()],
        )
        .map_err(sq("gpkg_geometry_columns"))?;
    }
    conn.execute_batch("COMMIT;").map_err(sq("-"))?;
    drop(conn);
    std::fs::rename(&tmp, path).map_err(|e| SynthError::io(path, e))?;
    Ok(())
}

fn join(v: &[i64]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// Rows of one layer, in fid order.
fn layer_rows(w: &World, layer: &str) -> Vec<Row> {
    let poly = |p: &crate::world::PolyRec, values: Vec<Value>| Row {
        fid: p.fid,
        geom: Geom::Poly(p.ring.clone()),
        values,
    };
    let mut rows: Vec<Row> = match layer {
        "lanes_polygons" => w
            .lanes
            .iter()
            .map(|l| {
                let ring = crate::geom::ring_from_sides(&l.left, &l.right);
                Row {
                    fid: l.fid,
                    geom: Geom::Poly(ring),
                    values: vec![
                        i(l.roadblock),
                        i(l.fid),
                        i(l.index as i64),
                        i(0),
                        t(&format!("lane_{}", l.fid)),
                        i(0),
                        i(0),
                        r(crate::world::LANE_WIDTH),
                        r(crate::world::LANE_WIDTH / 2.0),
                        r(crate::world::LANE_WIDTH / 2.0),
                        r(0.0),
                        r(l.speed),
                        i(0),
                        i(l.left_bnd),
                        i(l.right_bnd),
                        r(l.speed),
                        i(0),
                        i(0),
                        Value::Null,
                        Value::Null,
                    ],
                }
            })
            .collect(),
        "lane_groups_polygons" => w
            .roadblocks
            .iter()
            .map(|b| Row {
                fid: b.fid,
                geom: Geom::Poly(b.ring.clone()),
                values: vec![
                    i(0),
                    i(b.left_bnd),
                    i(b.right_bnd),
                    Value::Null,
                    Value::Null,
                ],
            })
            .collect(),
        "lane_connectors" => w
            .connectors
            .iter()
            .map(|c| Row {
                fid: c.fid,
                geom: Geom::Line(densify(&c.center, BASELINE_STEP_M)),
                values: vec![
                    i(c.exit_group),
                    i(c.exit_lane),
                    i(c.entry_group),
                    i(c.entry_lane),
                    i(c.group),
                    oi(c.intersection),
                    i(c.turn as i64),
                    t(""),
                    t(&join(&c.stop_lines)),
                    i(0),
                    i(0),
                    Value::Null,
                    i(0),
                    i(0),
                    r(c.speed),
                ],
            })
            .collect(),
        "gen_lane_connectors_scaled_width_polygons" => w
            .connectors
            .iter()
            .map(|c| {
                let ring = crate::geom::ring_from_sides(&c.left, &c.right);
                Row {
                    fid: c.poly_fid,
                    geom: Geom::Poly(ring),
                    values: vec![
                        i(c.baseline_fid),
                        i(c.fid),
                        Value::Null,
                        Value::Null,
                        i(c.left_bnd),
                        i(c.right_bnd),
                    ],
                }
            })
            .collect(),
        "lane_group_connectors" => w
            .group_connectors
            .iter()
            .map(|g| Row {
                fid: g.fid,
                geom: Geom::Poly(g.ring.clone()),
                values: vec![
                    oi(g.intersection),
                    i(g.from),
                    i(g.to),
                    i(0),
                    Value::Null,
                    Value::Null,
                    i(g.left_bnd),
                    i(g.right_bnd),
                ],
            })
            .collect(),
        "baseline_paths" => {
            let mut v: Vec<Row> = w
                .lanes
                .iter()
                .map(|l| Row {
                    fid: l.baseline_fid,
                    geom: Geom::Line(densify(&l.center, BASELINE_STEP_M)),
                    values: vec![i(0), i(0), i(l.fid), Value::Null, t("")],
                })
                .collect();
            v.extend(w.connectors.iter().map(|c| Row {
                fid: c.baseline_fid,
                geom: Geom::Line(densify(&c.center, BASELINE_STEP_M)),
                values: vec![i(1), i(0), Value::Null, i(c.fid), t("")],
            }));
            v
        }
        "boundaries" => w
            .boundaries
            .iter()
            .map(|b| Row {
                fid: b.fid,
                geom: Geom::Line(b.line.clone()),
                values: vec![t(""), i(0), i(b.type_fid), i(0)],
            })
            .collect(),
        "stop_polygons" => w
            .stop_polygons
            .iter()
            .map(|s| {
                let l = |k: usize| s.lists.get(k).cloned().unwrap_or_default();
                poly(
                    s,
                    vec![
                        i(s.type_fid),
                        l(0).parse().map_or(Value::Null, Value::Integer),
                        t(&l(1)),
                        t(&l(2)),
                        t(&l(3)),
                        t(&l(4)),
                        t(&l(5)),
                        i(0),
                    ],
                )
            })
            .collect(),
        "intersections" => w
            .intersections
            .iter()
            .map(|p| poly(p, vec![i(0), i(p.type_fid), i(0)]))
            .collect(),
        "crosswalks" => w
            .crosswalks
            .iter()
            .map(|p| {
                let l = |k: usize| p.lists.get(k).cloned().unwrap_or_default();
                poly(p, vec![t(&l(0)), t(&l(1)), i(0), i(1)])
            })
            .collect(),
        "walkways" => w.walkways.iter().map(|p| poly(p, vec![i(0)])).collect(),
        "carpark_areas" => w
            .carparks
            .iter()
            .map(|p| poly(p, vec![r(p.value), i(0)]))
            .collect(),
        "generic_drivable_areas" => w.generic.iter().map(|p| poly(p, vec![i(0)])).collect(),
        "road_segments" => w
            .road_segments
            .iter()
            .map(|p| poly(p, vec![t(&p.lists.first().cloned().unwrap_or_default())]))
            .collect(),
        "traffic_lights" => w
            .traffic_lights
            .iter()
            .map(|p| Row {
                fid: p.fid,
                geom: Geom::Point(p.p),
                values: vec![r(p.heading)],
            })
            .collect(),
        "dubins_nodes" => w
            .dubins
            .iter()
            .map(|p| Row {
                fid: p.fid,
                geom: Geom::Point(p.p),
                values: vec![r(0.0), r(p.heading), i(0)],
            })
            .collect(),
        _ => vec![],
    };
    rows.sort_by_key(|r| r.fid);
    rows
}
