//! Arrow IPC file IO of a [`MapPack`]: `CACHE/maps/<location>.arrow`.
//!
//! File layout (Arrow IPC *file* format, buffers zstd-compressed, one record batch, one row per
//! element, row i = element id i):
//!
//! | column | type | notes |
//! |---|---|---|
//! | `id` | uint32 | = row index |
//! | `fid` | int64 | nuPlan fid in its layer |
//! | `kind` | uint8 | [`ElementKind`] value |
//! | `roadblock_fid` | int64 | -1 for polygons |
//! | `center`, `left`, `right` | fixed_size_list<fixed_size_list<float32, 2>, N_p>, nullable | location frame; null = empty (`left`/`right` of polygons, missing boundaries) |
//! | `speed_limit_mps` | float32, nullable | |
//! | `has_traffic_light` | bool | |
//! | `successors`, `predecessors` | list<uint32> | element ids |
//! | `left_neighbor`, `right_neighbor` | uint32, nullable | element ids |
//!
//! Schema metadata (all values are strings; floats in Rust's shortest round-trip form, so
//! `float(s)` in Python gives the same double): `carp.format` = `map_pack/1`,
//! `carp.location`, `carp.version`, `carp.epsg`, `carp.origin_x`, `carp.origin_y`,
//! `carp.points_per_element`, `carp.source_blake3`, and the raster: `carp.raster.origin_x`,
//! `carp.raster.origin_y`, `carp.raster.cell_m`, `carp.raster.width`, `carp.raster.height`,
//! `carp.raster.bits_len` (bytes) and `carp.raster.bits_zstd_hex` (hex of the zstd frame of
//! the row-major, LSB-first bit bytes). In pyarrow:
//! `md = pa.ipc.open_file(p).schema.metadata;
//! bits = pa.decompress(bytes.fromhex(md[b'carp.raster.bits_zstd_hex'].decode()),
//! int(md[b'carp.raster.bits_len']), codec='zstd')` (checked with pyarrow).
//!
//! Writes go to a temporary file in the same folder, are fsynced, then renamed over the target,
//! so a reader never sees a partial pack. Output bytes depend only on the pack.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Int64Type, UInt8Type, UInt32Type};
use arrow_array::{
    Array, ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Int64Array, ListArray,
    RecordBatch, UInt8Array, UInt32Array,
};
use arrow_buffer::{NullBuffer, OffsetBuffer};
use arrow_ipc::CompressionType;
use arrow_ipc::reader::FileReader;
use arrow_ipc::writer::{FileWriter, IpcWriteOptions};
use arrow_schema::{DataType, Field, Schema};

use super::types::{DrivableRaster, ElementKind, MapElement, MapPack};
use crate::error::{IngestError, Result};

/// Value of the `carp.format` metadata key.
pub const FORMAT: &str = "map_pack/1";
/// zstd level of the raster bits.
const RASTER_ZSTD_LEVEL: i32 = 9;

fn point_type() -> DataType {
    DataType::FixedSizeList(Arc::new(Field::new("item", DataType::Float32, false)), 2)
}

fn polyline_type(n: usize) -> DataType {
    DataType::FixedSizeList(Arc::new(Field::new("item", point_type(), false)), n as i32)
}

fn ids_type() -> DataType {
    DataType::List(Arc::new(Field::new("item", DataType::UInt32, false)))
}

/// The element columns for `N_p` = `n` (no metadata).
pub fn pack_fields(n: usize) -> Vec<Field> {
    vec![
        Field::new("id", DataType::UInt32, false),
        Field::new("fid", DataType::Int64, false),
        Field::new("kind", DataType::UInt8, false),
        Field::new("roadblock_fid", DataType::Int64, false),
        Field::new("center", polyline_type(n), true),
        Field::new("left", polyline_type(n), true),
        Field::new("right", polyline_type(n), true),
        Field::new("speed_limit_mps", DataType::Float32, true),
        Field::new("has_traffic_light", DataType::Boolean, false),
        Field::new("successors", ids_type(), false),
        Field::new("predecessors", ids_type(), false),
        Field::new("left_neighbor", DataType::UInt32, true),
        Field::new("right_neighbor", DataType::UInt32, true),
    ]
}

fn arrow_err(path: &Path, message: impl std::fmt::Display) -> IngestError {
    IngestError::Arrow {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// A nullable polyline column; every non-empty polyline must have exactly `n` points.
fn polyline_column(
    path: &Path,
    n: usize,
    rows: &[MapElement],
    get: impl Fn(&MapElement) -> &Vec<[f32; 2]>,
    name: &str,
) -> Result<ArrayRef> {
    let mut flat = Vec::with_capacity(rows.len() * n * 2);
    let mut valid = Vec::with_capacity(rows.len());
    for e in rows {
        let pts = get(e);
        if pts.is_empty() {
            flat.extend(std::iter::repeat_n(0.0f32, n * 2));
            valid.push(false);
        } else if pts.len() == n {
            flat.extend(pts.iter().flatten());
            valid.push(true);
        } else {
            return Err(arrow_err(
                path,
                format!(
                    "element {} `{name}` has {} points, N_p is {n}",
                    e.id,
                    pts.len()
                ),
            ));
        }
    }
    let values = Float32Array::from(flat);
    let points = FixedSizeListArray::try_new(
        Arc::new(Field::new("item", DataType::Float32, false)),
        2,
        Arc::new(values),
        None,
    )
    .map_err(|e| arrow_err(path, e))?;
    let lines = FixedSizeListArray::try_new(
        Arc::new(Field::new("item", point_type(), false)),
        n as i32,
        Arc::new(points),
        Some(NullBuffer::from(valid)),
    )
    .map_err(|e| arrow_err(path, e))?;
    Ok(Arc::new(lines))
}

fn ids_column(rows: &[MapElement], get: impl Fn(&MapElement) -> &Vec<u32>) -> Result<ArrayRef> {
    let values: Vec<u32> = rows.iter().flat_map(|e| get(e).iter().copied()).collect();
    let offsets = OffsetBuffer::<i32>::from_lengths(rows.iter().map(|e| get(e).len()));
    let list = ListArray::try_new(
        Arc::new(Field::new("item", DataType::UInt32, false)),
        offsets,
        Arc::new(UInt32Array::from(values)),
        None,
    )
    .map_err(|e| arrow_err(Path::new(""), e))?;
    Ok(Arc::new(list))
}

/// Builds the schema (with metadata) and the single record batch of a pack.
fn to_batch(pack: &MapPack, path: &Path) -> Result<RecordBatch> {
    let n = pack.points_per_element;
    if n == 0 || n > i32::MAX as usize {
        return Err(arrow_err(
            path,
            format!("points_per_element {n} is not usable"),
        ));
    }
    let r = &pack.raster;
    let bits = zstd::bulk::compress(&r.bits, RASTER_ZSTD_LEVEL).map_err(|e| arrow_err(path, e))?;
    let md: Vec<(&str, String)> = vec![
        ("carp.format", FORMAT.to_string()),
        ("carp.location", pack.location.clone()),
        ("carp.version", pack.version.clone()),
        ("carp.epsg", pack.epsg.to_string()),
        ("carp.origin_x", pack.origin[0].to_string()),
        ("carp.origin_y", pack.origin[1].to_string()),
        ("carp.points_per_element", n.to_string()),
        ("carp.source_blake3", pack.source_blake3.clone()),
        ("carp.raster.origin_x", r.origin[0].to_string()),
        ("carp.raster.origin_y", r.origin[1].to_string()),
        ("carp.raster.cell_m", r.cell_m.to_string()),
        ("carp.raster.width", r.width.to_string()),
        ("carp.raster.height", r.height.to_string()),
        ("carp.raster.bits_len", r.bits.len().to_string()),
        ("carp.raster.bits_zstd_hex", hex::encode(bits)),
    ];
    let md: std::collections::BTreeMap<String, String> =
        md.into_iter().map(|(k, v)| (k.to_string(), v)).collect();
    let schema = Arc::new(Schema::new_with_metadata(pack_fields(n), md));
    let els = &pack.elements;
    for (i, e) in els.iter().enumerate() {
        if e.id as usize != i {
            return Err(arrow_err(
                path,
                format!("element at index {i} has id {}", e.id),
            ));
        }
    }
    let columns: Vec<ArrayRef> = vec![
        Arc::new(UInt32Array::from_iter_values(els.iter().map(|e| e.id))),
        Arc::new(Int64Array::from_iter_values(els.iter().map(|e| e.fid))),
        Arc::new(UInt8Array::from_iter_values(
            els.iter().map(|e| e.kind as u8),
        )),
        Arc::new(Int64Array::from_iter_values(
            els.iter().map(|e| e.roadblock_fid),
        )),
        polyline_column(path, n, els, |e| &e.center, "center")?,
        polyline_column(path, n, els, |e| &e.left, "left")?,
        polyline_column(path, n, els, |e| &e.right, "right")?,
        Arc::new(Float32Array::from_iter(
            els.iter().map(|e| e.speed_limit_mps),
        )),
        Arc::new(BooleanArray::from_iter(
            els.iter().map(|e| Some(e.has_traffic_light)),
        )),
        ids_column(els, |e| &e.successors)?,
        ids_column(els, |e| &e.predecessors)?,
        Arc::new(UInt32Array::from_iter(els.iter().map(|e| e.left_neighbor))),
        Arc::new(UInt32Array::from_iter(els.iter().map(|e| e.right_neighbor))),
    ];
    RecordBatch::try_new(schema, columns).map_err(|e| arrow_err(path, e))
}

/// Writes the pack atomically (temp file + fsync + rename); see the module doc for the schema.
pub fn write_pack(pack: &MapPack, path: &Path) -> Result<()> {
    let batch = to_batch(pack, path)?;
    let name = path
        .file_name()
        .ok_or_else(|| arrow_err(path, "no file name"))?
        .to_string_lossy();
    let tmp: PathBuf = path.with_file_name(format!(".{name}.tmp.{}", std::process::id()));
    let io = |p: &Path, e: std::io::Error| IngestError::Io {
        path: p.to_path_buf(),
        message: e.to_string(),
    };
    let result = (|| -> Result<()> {
        let file = File::create(&tmp).map_err(|e| io(&tmp, e))?;
        let opts = IpcWriteOptions::default()
            .try_with_compression(Some(CompressionType::ZSTD))
            .map_err(|e| arrow_err(path, e))?;
        let mut w = FileWriter::try_new_with_options(BufWriter::new(file), &batch.schema(), opts)
            .map_err(|e| arrow_err(path, e))?;
        w.write(&batch).map_err(|e| arrow_err(path, e))?;
        w.finish().map_err(|e| arrow_err(path, e))?;
        let mut buf = w.into_inner().map_err(|e| arrow_err(path, e))?;
        buf.flush().map_err(|e| io(&tmp, e))?;
        let file = buf.into_inner().map_err(|e| io(&tmp, e.into_error()))?;
        file.sync_all().map_err(|e| io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| io(path, e))?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
            && let Ok(d) = File::open(dir)
        {
            // Persist the rename; failure to sync a directory is not fatal on every platform.
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Metadata lookup helpers for [`read_pack`].
struct Meta<'a> {
    path: &'a Path,
    schema: &'a Schema,
}

impl Meta<'_> {
    fn text(&self, key: &str) -> Result<String> {
        self.schema
            .metadata()
            .get(key)
            .cloned()
            .ok_or_else(|| arrow_err(self.path, format!("schema metadata lacks `{key}`")))
    }

    fn parse<T: std::str::FromStr>(&self, key: &str) -> Result<T> {
        let s = self.text(key)?;
        s.parse().map_err(|_| {
            arrow_err(
                self.path,
                format!("metadata `{key}` = `{s}` does not parse"),
            )
        })
    }
}

/// Reads a pack written by [`write_pack`]; any deviation from the schema is an error.
pub fn read_pack(path: &Path) -> Result<MapPack> {
    let file = File::open(path).map_err(|e| IngestError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let reader = FileReader::try_new(file, None).map_err(|e| arrow_err(path, e))?;
    let schema = reader.schema();
    let meta = Meta {
        path,
        schema: &schema,
    };
    let format = meta.text("carp.format")?;
    if format != FORMAT {
        return Err(arrow_err(
            path,
            format!("format `{format}`, expected `{FORMAT}`"),
        ));
    }
    let n: usize = meta.parse("carp.points_per_element")?;
    if n == 0 || n > i32::MAX as usize {
        return Err(arrow_err(
            path,
            format!("points_per_element {n} is not usable"),
        ));
    }
    let want = pack_fields(n);
    if schema.fields().len() != want.len()
        || schema
            .fields()
            .iter()
            .zip(&want)
            .any(|(a, b)| a.as_ref() != b)
    {
        return Err(arrow_err(path, "columns differ from the map pack schema"));
    }
    let bits_len: usize = meta.parse("carp.raster.bits_len")?;
    let zbits = hex::decode(meta.text("carp.raster.bits_zstd_hex")?)
        .map_err(|e| arrow_err(path, format!("raster bits: {e}")))?;
    let bits = zstd::bulk::decompress(&zbits, bits_len)
        .map_err(|e| arrow_err(path, format!("raster bits: {e}")))?;
    let raster = DrivableRaster {
        origin: [
            meta.parse("carp.raster.origin_x")?,
            meta.parse("carp.raster.origin_y")?,
        ],
        cell_m: meta.parse("carp.raster.cell_m")?,
        width: meta.parse("carp.raster.width")?,
        height: meta.parse("carp.raster.height")?,
        bits,
    };
    let cells = raster.width as usize * raster.height as usize;
    if raster.bits.len() != cells.div_ceil(8) {
        return Err(arrow_err(
            path,
            format!(
                "raster {}x{} needs {} bytes, found {}",
                raster.width,
                raster.height,
                cells.div_ceil(8),
                raster.bits.len()
            ),
        ));
    }
    let mut elements = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| arrow_err(path, e))?;
        read_batch(path, n, &batch, &mut elements)?;
    }
    Ok(MapPack {
        location: meta.text("carp.location")?,
        version: meta.text("carp.version")?,
        epsg: meta.parse("carp.epsg")?,
        origin: [meta.parse("carp.origin_x")?, meta.parse("carp.origin_y")?],
        points_per_element: n,
        elements,
        raster,
        source_blake3: meta.text("carp.source_blake3")?,
    })
}

/// Appends the elements of one batch (its columns already match [`pack_fields`]).
fn read_batch(path: &Path, n: usize, b: &RecordBatch, out: &mut Vec<MapElement>) -> Result<()> {
    let col = |i: usize| b.column(i);
    let id = col(0).as_primitive::<UInt32Type>();
    let fid = col(1).as_primitive::<Int64Type>();
    let kind = col(2).as_primitive::<UInt8Type>();
    let rb = col(3).as_primitive::<Int64Type>();
    let lines = [4, 5, 6].map(|i| col(i).as_fixed_size_list());
    let speed = col(7).as_primitive::<Float32Type>();
    let tl = col(8).as_boolean();
    let succ = col(9).as_list::<i32>();
    let pred = col(10).as_list::<i32>();
    let ln = col(11).as_primitive::<UInt32Type>();
    let rn = col(12).as_primitive::<UInt32Type>();
    let bad = |row: usize, what: &str| arrow_err(path, format!("row {row}: {what}"));
    let polyline = |a: &FixedSizeListArray, row: usize| -> Result<Vec<[f32; 2]>> {
        if a.is_null(row) {
            return Ok(Vec::new());
        }
        let pts = a.value(row);
        let pts = pts.as_fixed_size_list();
        let vals = pts.values().as_primitive::<Float32Type>();
        if vals.len() != n * 2 {
            return Err(bad(row, "polyline values out of range"));
        }
        Ok((0..n)
            .map(|k| [vals.value(2 * k), vals.value(2 * k + 1)])
            .collect())
    };
    let ids = |a: &ListArray, row: usize| -> Vec<u32> {
        let v = a.value(row);
        v.as_primitive::<UInt32Type>().values().to_vec()
    };
    let opt = |a: &UInt32Array, row: usize| a.is_valid(row).then(|| a.value(row));
    for row in 0..b.num_rows() {
        let want = out.len() as u32;
        if id.value(row) != want {
            return Err(bad(
                row,
                &format!("id {} where {want} was expected", id.value(row)),
            ));
        }
        let kind = ElementKind::from_u8(kind.value(row))
            .ok_or_else(|| bad(row, &format!("unknown kind {}", kind.value(row))))?;
        out.push(MapElement {
            id: want,
            fid: fid.value(row),
            kind,
            roadblock_fid: rb.value(row),
            center: polyline(lines[0], row)?,
            left: polyline(lines[1], row)?,
            right: polyline(lines[2], row)?,
            speed_limit_mps: speed.is_valid(row).then(|| speed.value(row)),
            has_traffic_light: tl.value(row),
            successors: ids(succ, row),
            predecessors: ids(pred, row),
            left_neighbor: opt(ln, row),
            right_neighbor: opt(rn, row),
        });
    }
    Ok(())
}
