//! Reads a nuPlan map GeoPackage into a [`MapModel`] projected to the map's UTM zone.
//!
//! Steps: open read-only; read each layer's geometry column and `srs_id` from
//! `gpkg_geometry_columns` (an `srs_id` is resolved to its EPSG code through
//! `gpkg_spatial_ref_sys` when that table says `organization = EPSG`); read
//! `meta.projectedCoordSystem` (`EPSG:32611`, any case) for the UTM zone; decode every geometry
//! and project it with [`wgs84_to_utm`] when the layer is EPSG:4326 (layers already in the
//! projected CRS are used as stored; any other CRS is an error). Then build lanes, connectors,
//! roadblocks, roadblock connectors and polygons and link the lane graph ([`link_lane_graph`]).
//!
//! MULTI geometries: a MultiPolygon becomes its member with the largest area (ties: the first);
//! a MultiLineString becomes its members concatenated in stored order, dropping a member's first
//! vertex when it repeats the previous member's last vertex. Ring closing vertices are removed.
//! SQL NULL and empty geometries give empty polylines / polygons.
//!
//! Required layers: `lanes_polygons`, `baseline_paths`, `lane_connectors`. Every other layer is
//! optional and read as empty when absent. A lane without a baseline path is an error; a
//! connector without one falls back to its own `lane_connectors` line.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use rusqlite::types::Value;
use rusqlite::{Connection, OpenFlags};

use super::graph::link_lane_graph;
use super::model::{
    Lane, LaneConnector, MapModel, MapPolygon, Point2, Polygon, PolygonKind, Roadblock,
    RoadblockConnector,
};
use super::planar::ring_signed_area;
use crate::error::{IngestError, Result};
use crate::gpkg::{Geometry, decode_gpkg};
use crate::proj::{UtmZone, wgs84_to_utm};

/// EPSG code of WGS84 lon/lat.
const EPSG_WGS84: u32 = 4326;

/// Reads the map GeoPackage of `location` / `version` (names are stored in the model as given).
pub fn read_map(gpkg: &Path, location: &str, version: &str) -> Result<MapModel> {
    let ctx = Ctx::open(gpkg)?;
    let mut model = MapModel {
        location: location.to_string(),
        version: version.to_string(),
        epsg: ctx.zone.epsg(),
        ..Default::default()
    };

    let boundaries = ctx.read_lines("boundaries", false)?;
    let baselines = ctx.read_baselines()?;
    model.lanes = ctx.read_lanes(&baselines, &boundaries)?;
    model.connectors = ctx.read_connectors(&baselines, &boundaries)?;
    model.roadblocks = ctx
        .read_layer("lane_groups_polygons", &[], &[], false)?
        .into_iter()
        .map(|r| {
            Ok(Roadblock {
                fid: r.fid,
                polygon: ctx.polygon("lane_groups_polygons", &r)?,
                ..Default::default()
            })
        })
        .collect::<Result<_>>()?;
    let layer = "lane_group_connectors";
    model.roadblock_connectors = ctx
        .read_layer(
            layer,
            &["from_lane_group_fid", "to_lane_group_fid"],
            &["intersection_fid"],
            false,
        )?
        .into_iter()
        .map(|r| {
            Ok(RoadblockConnector {
                fid: r.fid,
                polygon: ctx.polygon(layer, &r)?,
                from_roadblock_fid: ctx.req_i64(layer, &r, 0, "from_lane_group_fid")?,
                to_roadblock_fid: ctx.req_i64(layer, &r, 1, "to_lane_group_fid")?,
                connector_fids: Vec::new(),
                intersection_fid: ctx.opt_i64(layer, &r, 2, "intersection_fid")?,
            })
        })
        .collect::<Result<_>>()?;
    for kind in PolygonKind::ALL {
        let layer = kind.layer();
        let type_col = match kind {
            PolygonKind::StopLine => Some("stop_polygon_type_fid"),
            PolygonKind::Intersection => Some("intersection_type_fid"),
            _ => None,
        };
        let optional: Vec<&str> = type_col.into_iter().collect();
        for r in ctx.read_layer(layer, &[], &optional, false)? {
            let type_fid = match type_col {
                Some(c) => ctx.opt_i64(layer, &r, 0, c)?,
                None => None,
            };
            model.polygons.push(MapPolygon {
                kind,
                fid: r.fid,
                polygon: ctx.polygon(layer, &r)?,
                type_fid,
            });
        }
    }
    model.polygons.sort_by_key(|p| (p.kind, p.fid));
    link_lane_graph(&mut model);
    Ok(model)
}

/// Parses `meta.projectedCoordSystem` text such as `EPSG:32611` / `epsg:32611` / `32611`.
pub fn parse_projected_crs(text: &str) -> Option<UtmZone> {
    let t = text.trim();
    let code = if t.len() > 5 && t[..5].eq_ignore_ascii_case("epsg:") {
        &t[5..]
    } else {
        t
    };
    UtmZone::from_epsg(code.trim().parse().ok()?)
}

/// One layer's registration in `gpkg_geometry_columns`.
struct LayerInfo {
    geom_column: String,
    /// EPSG code of the layer's CRS.
    epsg: u32,
    /// Raw `srs_id` (what geometry headers carry).
    srs_id: i32,
}

/// One feature row: fid, decoded and projected geometry, then the requested columns in order.
struct Row {
    fid: i64,
    geom: Option<Geometry>,
    vals: Vec<Value>,
}

/// Open connection plus the file-wide facts every layer read needs.
struct Ctx<'a> {
    path: &'a Path,
    conn: Connection,
    layers: HashMap<String, LayerInfo>,
    zone: UtmZone,
}

impl<'a> Ctx<'a> {
    fn open(path: &'a Path) -> Result<Self> {
        if !path.is_file() {
            return Err(IngestError::Io {
                path: path.to_path_buf(),
                message: "map GeoPackage not found".into(),
            });
        }
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|e| sql_err(path, None, e))?;
        let mut ctx = Ctx {
            path,
            conn,
            layers: HashMap::new(),
            zone: UtmZone {
                zone: 1,
                north: true,
            },
        };
        ctx.zone = ctx.read_zone()?;
        ctx.layers = ctx.read_geometry_columns()?;
        Ok(ctx)
    }

    fn table_exists(&self, name: &str) -> Result<bool> {
        self.conn
            .query_row(
                "SELECT count(*) FROM sqlite_master WHERE type IN ('table','view') AND name = ?1",
                [name],
                |r| r.get::<_, i64>(0),
            )
            .map(|n| n > 0)
            .map_err(|e| sql_err(self.path, None, e))
    }

    fn read_zone(&self) -> Result<UtmZone> {
        if !self.table_exists("meta")? {
            return Err(self.missing("meta"));
        }
        let text: Option<String> = self
            .conn
            .query_row(
                "SELECT value FROM meta WHERE key = 'projectedCoordSystem'",
                [],
                |r| r.get(0),
            )
            .map_err(|e| match e {
                rusqlite::Error::QueryReturnedNoRows => self.bad(
                    "meta",
                    "projectedCoordSystem",
                    "value",
                    "no projectedCoordSystem row".into(),
                ),
                e => sql_err(self.path, Some("meta"), e),
            })?;
        let text = text.unwrap_or_default();
        parse_projected_crs(&text).ok_or_else(|| {
            self.bad(
                "meta",
                "projectedCoordSystem",
                "value",
                format!("`{text}` is not a UTM EPSG code (EPSG:326xx / EPSG:327xx)"),
            )
        })
    }

    fn read_geometry_columns(&self) -> Result<HashMap<String, LayerInfo>> {
        let gc = "gpkg_geometry_columns";
        if !self.table_exists(gc)? {
            return Err(self.missing(gc));
        }
        let srs_epsg = self.read_srs_table()?;
        let mut stmt = self
            .conn
            .prepare("SELECT table_name, column_name, srs_id FROM gpkg_geometry_columns")
            .map_err(|e| sql_err(self.path, Some(gc), e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, String>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, i64>(2)?,
                ))
            })
            .map_err(|e| sql_err(self.path, Some(gc), e))?;
        let mut out = HashMap::new();
        for row in rows {
            let (table, column, srs_id) = row.map_err(|e| sql_err(self.path, Some(gc), e))?;
            let srs_id = i32::try_from(srs_id)
                .map_err(|_| self.bad(gc, &table, "srs_id", format!("{srs_id} out of range")))?;
            let epsg = srs_epsg
                .get(&srs_id)
                .copied()
                .unwrap_or(u32::try_from(srs_id).unwrap_or(0));
            out.insert(
                table,
                LayerInfo {
                    geom_column: column,
                    epsg,
                    srs_id,
                },
            );
        }
        Ok(out)
    }

    /// `srs_id` -> EPSG code for rows of `gpkg_spatial_ref_sys` whose organization is EPSG.
    fn read_srs_table(&self) -> Result<HashMap<i32, u32>> {
        let t = "gpkg_spatial_ref_sys";
        let mut out = HashMap::new();
        if !self.table_exists(t)? {
            return Ok(out);
        }
        let mut stmt = self
            .conn
            .prepare(
                "SELECT srs_id, organization, organization_coordsys_id FROM gpkg_spatial_ref_sys",
            )
            .map_err(|e| sql_err(self.path, Some(t), e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, Option<String>>(1)?,
                    r.get::<_, Option<i64>>(2)?,
                ))
            })
            .map_err(|e| sql_err(self.path, Some(t), e))?;
        for row in rows {
            let (srs, org, code) = row.map_err(|e| sql_err(self.path, Some(t), e))?;
            if let (Ok(srs), Some(org), Some(code)) = (i32::try_from(srs), org, code)
                && org.eq_ignore_ascii_case("epsg")
                && let Ok(code) = u32::try_from(code)
            {
                out.insert(srs, code);
            }
        }
        Ok(out)
    }

    fn missing(&self, table: &str) -> IngestError {
        IngestError::MissingTable {
            path: self.path.to_path_buf(),
            table: table.into(),
        }
    }

    fn bad(&self, table: &str, row: &str, field: &str, message: String) -> IngestError {
        IngestError::BadValue {
            path: self.path.to_path_buf(),
            table: table.into(),
            row: row.into(),
            field: field.into(),
            message,
        }
    }

    fn geom_err(&self, layer: &str, fid: i64, message: String) -> IngestError {
        IngestError::Geometry {
            path: self.path.to_path_buf(),
            layer: layer.into(),
            fid,
            message,
        }
    }

    /// Reads `fid`, the geometry and the named columns of a layer, ordered by fid.
    /// Missing `optional` columns read as NULL; a missing layer is empty unless `required`.
    fn read_layer(
        &self,
        layer: &str,
        required: &[&str],
        optional: &[&str],
        layer_required: bool,
    ) -> Result<Vec<Row>> {
        if !self.table_exists(layer)? {
            return if layer_required {
                Err(self.missing(layer))
            } else {
                Ok(Vec::new())
            };
        }
        let info = self.layers.get(layer).ok_or_else(|| IngestError::Invalid {
            path: self.path.to_path_buf(),
            message: format!("layer `{layer}` is not registered in gpkg_geometry_columns"),
        })?;
        let project = if info.epsg == EPSG_WGS84 {
            true
        } else if info.epsg == self.zone.epsg() {
            false
        } else {
            return Err(IngestError::Invalid {
                path: self.path.to_path_buf(),
                message: format!(
                    "layer `{layer}`: srs_id {} (EPSG:{}) is neither EPSG:4326 nor the projected \
                     EPSG:{}",
                    info.srs_id,
                    info.epsg,
                    self.zone.epsg()
                ),
            });
        };
        let cols = self.columns(layer)?;
        let mut select = vec![quote(&info.geom_column)];
        if !cols.contains_key(&info.geom_column) {
            return Err(IngestError::MissingColumn {
                path: self.path.to_path_buf(),
                table: layer.into(),
                column: info.geom_column.clone(),
            });
        }
        for c in required {
            if !cols.contains_key(*c) {
                return Err(IngestError::MissingColumn {
                    path: self.path.to_path_buf(),
                    table: layer.into(),
                    column: (*c).into(),
                });
            }
            select.push(quote(c));
        }
        for c in optional {
            select.push(if cols.contains_key(*c) {
                quote(c)
            } else {
                "NULL".into()
            });
        }
        let sql = format!(
            "SELECT fid, {} FROM {} ORDER BY fid",
            select.join(", "),
            quote(layer)
        );
        let sq = |e| sql_err(self.path, Some(layer), e);
        let mut stmt = self.conn.prepare(&sql).map_err(sq)?;
        let n = select.len();
        let raw = stmt
            .query_map([], |r| {
                let fid: i64 = r.get(0)?;
                let vals = (1..=n)
                    .map(|i| r.get::<_, Value>(i))
                    .collect::<rusqlite::Result<Vec<_>>>()?;
                Ok((fid, vals))
            })
            .map_err(sq)?;
        let mut rows = Vec::new();
        for item in raw {
            let (fid, mut vals) = item.map_err(sq)?;
            let geom_val = vals.remove(0);
            let geom = match geom_val {
                Value::Null => None,
                Value::Blob(b) => {
                    let g =
                        decode_gpkg(&b).map_err(|e| self.geom_err(layer, fid, e.to_string()))?;
                    if g.header.srs_id != info.srs_id {
                        return Err(self.geom_err(
                            layer,
                            fid,
                            format!(
                                "header srs_id {} differs from the layer's srs_id {}",
                                g.header.srs_id, info.srs_id
                            ),
                        ));
                    }
                    g.geometry.map(|g| {
                        if project {
                            map_coords(g, &|[lon, lat]| {
                                let (x, y) = wgs84_to_utm(lon, lat, self.zone);
                                [x, y]
                            })
                        } else {
                            g
                        }
                    })
                }
                other => {
                    return Err(self.geom_err(
                        layer,
                        fid,
                        format!("geometry column holds {:?}, not a blob", other.data_type()),
                    ));
                }
            };
            rows.push(Row { fid, geom, vals });
        }
        Ok(rows)
    }

    fn columns(&self, layer: &str) -> Result<HashMap<String, ()>> {
        let sq = |e| sql_err(self.path, Some(layer), e);
        let mut stmt = self
            .conn
            .prepare(&format!("PRAGMA table_info({})", quote(layer)))
            .map_err(sq)?;
        let names = stmt.query_map([], |r| r.get::<_, String>(1)).map_err(sq)?;
        names.map(|n| n.map(|n| (n, ())).map_err(sq)).collect()
    }

    fn opt_i64(&self, layer: &str, r: &Row, i: usize, field: &str) -> Result<Option<i64>> {
        match &r.vals[i] {
            Value::Null => Ok(None),
            Value::Integer(v) => Ok(Some(*v)),
            Value::Real(v) if v.fract() == 0.0 && v.abs() < 9.0e15 => Ok(Some(*v as i64)),
            Value::Text(t) if t.trim().parse::<i64>().is_ok() => Ok(t.trim().parse().ok()),
            other => Err(self.bad(
                layer,
                &format!("fid {}", r.fid),
                field,
                format!("expected an integer, found {:?}", other.data_type()),
            )),
        }
    }

    fn req_i64(&self, layer: &str, r: &Row, i: usize, field: &str) -> Result<i64> {
        self.opt_i64(layer, r, i, field)?
            .ok_or_else(|| self.bad(layer, &format!("fid {}", r.fid), field, "is NULL".into()))
    }

    /// A speed-limit style REAL: NULL and NaN are `None`.
    fn opt_f64(&self, layer: &str, r: &Row, i: usize, field: &str) -> Result<Option<f64>> {
        match &r.vals[i] {
            Value::Null => Ok(None),
            Value::Integer(v) => Ok(Some(*v as f64)),
            Value::Real(v) => Ok((!v.is_nan()).then_some(*v)),
            other => Err(self.bad(
                layer,
                &format!("fid {}", r.fid),
                field,
                format!("expected a number, found {:?}", other.data_type()),
            )),
        }
    }

    fn polygon(&self, layer: &str, r: &Row) -> Result<Polygon> {
        Ok(match &r.geom {
            None => Polygon::default(),
            Some(Geometry::Polygon(rings)) => polygon_from_rings(rings),
            Some(Geometry::MultiPolygon(polys)) => largest_polygon(polys),
            Some(g) if g.is_empty() => Polygon::default(),
            Some(g) => {
                return Err(self.geom_err(
                    layer,
                    r.fid,
                    format!("expected Polygon or MultiPolygon, found {}", g.type_name()),
                ));
            }
        })
    }

    fn line(&self, layer: &str, r: &Row) -> Result<Vec<Point2>> {
        Ok(match &r.geom {
            None => Vec::new(),
            Some(Geometry::LineString(pts)) => pts.clone(),
            Some(Geometry::MultiLineString(parts)) => concat_lines(parts),
            Some(g) if g.is_empty() => Vec::new(),
            Some(g) => {
                return Err(self.geom_err(
                    layer,
                    r.fid,
                    format!(
                        "expected LineString or MultiLineString, found {}",
                        g.type_name()
                    ),
                ));
            }
        })
    }

    /// Every line of a layer by fid.
    fn read_lines(&self, layer: &str, required: bool) -> Result<BTreeMap<i64, Vec<Point2>>> {
        self.read_layer(layer, &[], &[], required)?
            .iter()
            .map(|r| Ok((r.fid, self.line(layer, r)?)))
            .collect()
    }

    /// Baseline paths: (lane_fid -> line, lane_connector_fid -> line); the smallest baseline
    /// fid wins when several rows name the same lane or connector.
    fn read_baselines(&self) -> Result<Baselines> {
        let layer = "baseline_paths";
        let mut b = Baselines::default();
        for r in self.read_layer(layer, &[], &["lane_fid", "lane_connector_fid"], true)? {
            let line = self.line(layer, &r)?;
            if let Some(l) = self.opt_i64(layer, &r, 0, "lane_fid")? {
                b.lanes.entry(l).or_insert_with(|| line.clone());
            }
            if let Some(c) = self.opt_i64(layer, &r, 1, "lane_connector_fid")? {
                b.connectors.entry(c).or_insert(line);
            }
        }
        Ok(b)
    }

    /// The boundary polyline a `*_boundary_fid` column points to (empty when NULL).
    fn boundary(
        &self,
        boundaries: &BTreeMap<i64, Vec<Point2>>,
        layer: &str,
        r: &Row,
        i: usize,
        field: &str,
    ) -> Result<Vec<Point2>> {
        match self.opt_i64(layer, r, i, field)? {
            None => Ok(Vec::new()),
            Some(b) => boundaries.get(&b).cloned().ok_or_else(|| {
                self.bad(
                    layer,
                    &format!("fid {}", r.fid),
                    field,
                    format!("boundary {b} not found in layer `boundaries`"),
                )
            }),
        }
    }

    fn read_lanes(
        &self,
        baselines: &Baselines,
        boundaries: &BTreeMap<i64, Vec<Point2>>,
    ) -> Result<Vec<Lane>> {
        let layer = "lanes_polygons";
        let rows = self.read_layer(
            layer,
            &["lane_group_fid", "lane_index"],
            &["left_boundary_fid", "right_boundary_fid", "speed_limit_mps"],
            true,
        )?;
        rows.iter()
            .map(|r| {
                let lane_index = self.req_i64(layer, r, 1, "lane_index")?;
                let lane_index = i32::try_from(lane_index).map_err(|_| {
                    self.bad(
                        layer,
                        &format!("fid {}", r.fid),
                        "lane_index",
                        "out of range".into(),
                    )
                })?;
                let centerline = baselines.lanes.get(&r.fid).cloned().ok_or_else(|| {
                    self.bad(
                        "baseline_paths",
                        &format!("lane_fid {}", r.fid),
                        "lane_fid",
                        format!("lane {} has no baseline path", r.fid),
                    )
                })?;
                Ok(Lane {
                    fid: r.fid,
                    roadblock_fid: self.req_i64(layer, r, 0, "lane_group_fid")?,
                    lane_index,
                    centerline,
                    left_boundary: self.boundary(boundaries, layer, r, 2, "left_boundary_fid")?,
                    right_boundary: self.boundary(boundaries, layer, r, 3, "right_boundary_fid")?,
                    polygon: self.polygon(layer, r)?,
                    speed_limit_mps: self.opt_f64(layer, r, 4, "speed_limit_mps")?,
                    ..Default::default()
                })
            })
            .collect()
    }

    fn read_connectors(
        &self,
        baselines: &Baselines,
        boundaries: &BTreeMap<i64, Vec<Point2>>,
    ) -> Result<Vec<LaneConnector>> {
        // Scaled-width polygons and their boundaries, by lane_connector_fid (smallest fid wins).
        let pl = "gen_lane_connectors_scaled_width_polygons";
        let mut shapes: BTreeMap<i64, (Polygon, Vec<Point2>, Vec<Point2>)> = BTreeMap::new();
        for r in self.read_layer(
            pl,
            &["lane_connector_fid"],
            &["left_boundary_fid", "right_boundary_fid"],
            false,
        )? {
            let c = self.req_i64(pl, &r, 0, "lane_connector_fid")?;
            if shapes.contains_key(&c) {
                continue;
            }
            let shape = (
                self.polygon(pl, &r)?,
                self.boundary(boundaries, pl, &r, 1, "left_boundary_fid")?,
                self.boundary(boundaries, pl, &r, 2, "right_boundary_fid")?,
            );
            shapes.insert(c, shape);
        }

        let layer = "lane_connectors";
        let rows = self.read_layer(
            layer,
            &["exit_lane_fid", "entry_lane_fid"],
            &[
                "lane_group_connector_fid",
                "intersection_fid",
                "turn_type_fid",
                "traffic_light_stop_line_fids",
                "speed_limit_mps",
            ],
            true,
        )?;
        rows.iter()
            .map(|r| {
                let centerline = match baselines.connectors.get(&r.fid) {
                    Some(l) => l.clone(),
                    None => self.line(layer, r)?,
                };
                // Validate the geometry type even when the baseline path is used.
                self.line(layer, r)?;
                let (polygon, left_boundary, right_boundary) =
                    shapes.remove(&r.fid).unwrap_or_default();
                // The devkit's `has_traffic_lights` is `bool(text)`; its `stop_lines` look the
                // comma-separated ids up in `stop_polygons`. An id that is not an integer can
                // match no stop polygon fid, so it is left out (not an error: unverified data).
                let (has_traffic_light, stop_line_fids) = match &r.vals[5] {
                    Value::Null => (false, Vec::new()),
                    Value::Text(t) => (
                        t.split(',').any(|s| !s.trim().is_empty()),
                        t.split(',')
                            .filter_map(|s| s.trim().parse::<i64>().ok())
                            .collect(),
                    ),
                    Value::Integer(i) => (true, vec![*i]),
                    other => {
                        return Err(self.bad(
                            layer,
                            &format!("fid {}", r.fid),
                            "traffic_light_stop_line_fids",
                            format!("expected text, found {:?}", other.data_type()),
                        ));
                    }
                };
                Ok(LaneConnector {
                    fid: r.fid,
                    roadblock_connector_fid: self
                        .opt_i64(layer, r, 2, "lane_group_connector_fid")?
                        .unwrap_or(-1),
                    exit_lane_fid: self.req_i64(layer, r, 0, "exit_lane_fid")?,
                    entry_lane_fid: self.req_i64(layer, r, 1, "entry_lane_fid")?,
                    centerline,
                    left_boundary,
                    right_boundary,
                    polygon,
                    speed_limit_mps: self.opt_f64(layer, r, 6, "speed_limit_mps")?,
                    has_traffic_light,
                    stop_line_fids,
                    intersection_fid: self.opt_i64(layer, r, 3, "intersection_fid")?,
                    turn_type_fid: self.opt_i64(layer, r, 4, "turn_type_fid")?,
                })
            })
            .collect()
    }
}

/// Centre lines of lanes and connectors from `baseline_paths`.
#[derive(Default)]
struct Baselines {
    lanes: BTreeMap<i64, Vec<Point2>>,
    connectors: BTreeMap<i64, Vec<Point2>>,
}

fn sql_err(path: &Path, table: Option<&str>, e: rusqlite::Error) -> IngestError {
    IngestError::Sqlite {
        path: path.to_path_buf(),
        table: table.map(str::to_string),
        message: e.to_string(),
    }
}

/// SQL identifier quoting.
fn quote(name: &str) -> String {
    format!("\"{}\"", name.replace('"', "\"\""))
}

/// Applies `f` to every coordinate.
fn map_coords(g: Geometry, f: &dyn Fn(Point2) -> Point2) -> Geometry {
    let line = |v: Vec<Point2>| v.into_iter().map(f).collect::<Vec<_>>();
    let rings = |v: Vec<Vec<Point2>>| v.into_iter().map(line).collect::<Vec<_>>();
    match g {
        Geometry::Point(p) => Geometry::Point(p.map(f)),
        Geometry::LineString(v) => Geometry::LineString(line(v)),
        Geometry::MultiPoint(v) => Geometry::MultiPoint(line(v)),
        Geometry::Polygon(r) => Geometry::Polygon(rings(r)),
        Geometry::MultiLineString(r) => Geometry::MultiLineString(rings(r)),
        Geometry::MultiPolygon(p) => Geometry::MultiPolygon(p.into_iter().map(rings).collect()),
        Geometry::GeometryCollection(v) => {
            Geometry::GeometryCollection(v.into_iter().map(|g| map_coords(g, f)).collect())
        }
    }
}

/// Drops the closing duplicate vertex of a ring.
fn open_ring(ring: &[Point2]) -> Vec<Point2> {
    let mut r = ring.to_vec();
    if r.len() > 1 && r.first() == r.last() {
        r.pop();
    }
    r
}

fn polygon_from_rings(rings: &[Vec<Point2>]) -> Polygon {
    let mut it = rings.iter();
    Polygon {
        exterior: it.next().map(|r| open_ring(r)).unwrap_or_default(),
        holes: it.map(|r| open_ring(r)).filter(|r| !r.is_empty()).collect(),
    }
}

/// The member with the largest area (exterior minus holes); the first one on ties.
fn largest_polygon(polys: &[Vec<Vec<Point2>>]) -> Polygon {
    let mut best: Option<(f64, Polygon)> = None;
    for rings in polys {
        let p = polygon_from_rings(rings);
        let area = ring_signed_area(&p.exterior).abs()
            - p.holes
                .iter()
                .map(|h| ring_signed_area(h).abs())
                .sum::<f64>();
        if best.as_ref().is_none_or(|(a, _)| area > *a) {
            best = Some((area, p));
        }
    }
    best.map(|(_, p)| p).unwrap_or_default()
}

/// Concatenates line parts in stored order, merging a repeated joint vertex.
fn concat_lines(parts: &[Vec<Point2>]) -> Vec<Point2> {
    let mut out: Vec<Point2> = Vec::new();
    for part in parts {
        let skip = usize::from(!part.is_empty() && out.last() == part.first());
        out.extend_from_slice(&part[skip..]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crs_text_variants() {
        for t in ["EPSG:32611", "epsg:32611", "Epsg:32611 ", "32611"] {
            assert_eq!(parse_projected_crs(t).map(|z| z.epsg()), Some(32611), "{t}");
        }
        assert_eq!(parse_projected_crs("EPSG:4326"), None);
        assert_eq!(parse_projected_crs("utm"), None);
    }

    #[test]
    fn multi_geometry_rules() {
        let small = vec![vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0]]];
        let big = vec![vec![[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [0.0, 0.0]]];
        let p = largest_polygon(&[small, big]);
        assert_eq!(p.exterior, vec![[0.0, 0.0], [3.0, 0.0], [3.0, 3.0]]);
        let l = concat_lines(&[
            vec![[0.0, 0.0], [1.0, 0.0]],
            vec![[1.0, 0.0], [2.0, 0.0]],
            vec![[5.0, 0.0]],
        ]);
        assert_eq!(l, vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [5.0, 0.0]]);
    }
}
