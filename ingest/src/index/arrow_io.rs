//! The index as an Arrow IPC file (zstd), written atomically: temp file, fsync, rename.
//!
//! Log paths (`db_path`) are stored absolute, so an index (and every cache built from it) works
//! from any working directory. A relative path found in an index file (written by hand, or by an
//! older carp) is taken relative to the folder of that index file, never to the current
//! directory.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{Int64Builder, ListBuilder, StringBuilder};
use arrow_array::{Array, ArrayRef, Int64Array, ListArray, RecordBatch, StringArray};
use arrow_ipc::CompressionType;
use arrow_ipc::reader::FileReader;
use arrow_ipc::writer::{FileWriter, IpcWriteOptions};
use arrow_schema::{DataType, Field, Schema};

use super::IndexRow;
use crate::error::{IngestError, Result};

/// Rows per record batch in the written file.
const BATCH_ROWS: usize = 65_536;

/// The Arrow schema of the index file.
pub fn index_schema() -> Schema {
    let utf8 = |n: &str| Field::new(n, DataType::Utf8, false);
    Schema::new(vec![
        utf8("token"),
        utf8("log_name"),
        utf8("db_path"),
        utf8("location"),
        utf8("scenario_type"),
        Field::new("timestamp_us", DataType::Int64, false),
        utf8("scene_name"),
        Field::new(
            "roadblock_ids",
            DataType::List(Arc::new(Field::new("item", DataType::Int64, true))),
            false,
        ),
    ])
}

fn arrow_err(path: &Path) -> impl Fn(String) -> IngestError + '_ {
    move |message| IngestError::Arrow {
        path: path.to_path_buf(),
        message,
    }
}

fn to_batch(schema: &Arc<Schema>, rows: &[IndexRow]) -> std::result::Result<RecordBatch, String> {
    let text = |f: fn(&IndexRow) -> &str| -> ArrayRef {
        let mut b = StringBuilder::new();
        for r in rows {
            b.append_value(f(r));
        }
        Arc::new(b.finish())
    };
    let ts: ArrayRef = Arc::new(Int64Array::from_iter_values(
        rows.iter().map(|r| r.timestamp_us),
    ));
    let mut rb = ListBuilder::new(Int64Builder::new());
    for r in rows {
        rb.values().append_slice(&r.roadblock_ids);
        rb.append(true);
    }
    let columns: Vec<ArrayRef> = vec![
        text(|r| &r.token),
        text(|r| &r.log_name),
        text(|r| &r.db_path),
        text(|r| &r.location),
        text(|r| &r.scenario_type),
        ts,
        text(|r| &r.scene_name),
        Arc::new(rb.finish()),
    ];
    RecordBatch::try_new(schema.clone(), columns).map_err(|e| e.to_string())
}

/// `p` made absolute against the current directory (lexically: symlinks are kept, the file
/// need not exist). Returns `p` unchanged when the current directory cannot be read.
pub fn absolute_path(p: &str) -> String {
    std::path::absolute(p)
        .map(|a| a.to_string_lossy().into_owned())
        .unwrap_or_else(|_| p.to_string())
}

/// `p` as stored in a file inside `base_dir`: absolute paths unchanged, relative ones joined
/// onto `base_dir` (the folder of the file that stores them).
pub fn resolve_stored_path(p: &str, base_dir: &Path) -> String {
    if Path::new(p).is_absolute() || p.is_empty() {
        p.to_string()
    } else {
        base_dir.join(p).to_string_lossy().into_owned()
    }
}

/// Writes the index to `path` atomically (a reader never sees a partial file). Relative
/// `db_path`s are made absolute against the current directory first.
pub fn write_index(rows: &[IndexRow], path: &Path) -> Result<()> {
    let rows: Vec<IndexRow> = rows
        .iter()
        .map(|r| IndexRow {
            db_path: absolute_path(&r.db_path),
            ..r.clone()
        })
        .collect();
    let rows = rows.as_slice();
    let err = arrow_err(path);
    let io = |e: std::io::Error| IngestError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let file_name = path
        .file_name()
        .ok_or_else(|| err("index path has no file name".into()))?;
    let tmp = path.with_file_name(format!(
        ".{}.tmp-{}",
        file_name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| -> Result<()> {
        let schema = Arc::new(index_schema());
        let options = IpcWriteOptions::default()
            .try_with_compression(Some(CompressionType::ZSTD))
            .map_err(|e| err(e.to_string()))?;
        let file = File::create(&tmp).map_err(io)?;
        let mut writer = FileWriter::try_new_with_options(BufWriter::new(file), &schema, options)
            .map_err(|e| err(e.to_string()))?;
        for chunk in rows.chunks(BATCH_ROWS) {
            let batch = to_batch(&schema, chunk).map_err(&err)?;
            writer.write(&batch).map_err(|e| err(e.to_string()))?;
        }
        writer.finish().map_err(|e| err(e.to_string()))?;
        let mut buf = writer.into_inner().map_err(|e| err(e.to_string()))?;
        buf.flush().map_err(io)?;
        let file = buf.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        Ok(())
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && let Ok(d) = File::open(dir)
    {
        let _ = d.sync_all();
    }
    Ok(())
}

fn column<'a, T: 'static>(batch: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a T> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| IngestError::Arrow {
            path: path.to_path_buf(),
            message: format!("column `{name}` is missing or has the wrong type"),
        })
}

/// Reads an index file written by [`write_index`]; relative `db_path`s are resolved against
/// the index file's folder.
pub fn read_index(path: &Path) -> Result<Vec<IndexRow>> {
    let base_dir = std::path::absolute(path)
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_default();
    let err = arrow_err(path);
    let file = File::open(path).map_err(|e| IngestError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let reader = FileReader::try_new(file, None).map_err(|e| err(e.to_string()))?;
    let mut rows = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| err(e.to_string()))?;
        let s = |n: &str| column::<StringArray>(&batch, n, path);
        let (token, log_name, db_path) = (s("token")?, s("log_name")?, s("db_path")?);
        let (location, scenario_type, scene_name) =
            (s("location")?, s("scenario_type")?, s("scene_name")?);
        let ts = column::<Int64Array>(&batch, "timestamp_us", path)?;
        let rb = column::<ListArray>(&batch, "roadblock_ids", path)?;
        let rb_values = rb
            .values()
            .as_any()
            .downcast_ref::<Int64Array>()
            .ok_or_else(|| err("column `roadblock_ids` items are not Int64".into()))?;
        let offsets = rb.value_offsets();
        for i in 0..batch.num_rows() {
            let (a, b) = (offsets[i] as usize, offsets[i + 1] as usize);
            rows.push(IndexRow {
                token: token.value(i).to_string(),
                log_name: log_name.value(i).to_string(),
                db_path: resolve_stored_path(db_path.value(i), &base_dir),
                location: location.value(i).to_string(),
                scenario_type: scenario_type.value(i).to_string(),
                timestamp_us: ts.value(i),
                scene_name: scene_name.value(i).to_string(),
                roadblock_ids: rb_values.values()[a..b].to_vec(),
            });
        }
    }
    Ok(rows)
}
