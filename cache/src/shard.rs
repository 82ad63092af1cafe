//! Shard files: Arrow IPC file format with zstd-compressed buffers, written atomically
//! (temp file in the same directory, fsync, rename, fsync of the directory) so a shard is
//! either absent or complete, and read back from memory-mapped bytes.

use std::fs::{self, File};
use std::io::{Cursor, Write};
use std::path::{Path, PathBuf};

use arrow_array::RecordBatch;
use arrow_ipc::CompressionType;
use arrow_ipc::reader::FileReader;
use arrow_ipc::writer::{FileWriter, IpcWriteOptions};

use crate::error::{CacheError, Result};

/// Suffix of temporary files; anything ending in it is an unfinished write.
pub const TMP_SUFFIX: &str = ".tmp";

/// Serialises record batches as an Arrow IPC file with zstd-compressed buffers.
pub fn ipc_bytes(batches: &[RecordBatch], path_for_errors: &Path) -> Result<Vec<u8>> {
    let first = batches
        .first()
        .ok_or_else(|| CacheError::arrow(path_for_errors, "no record batch to write"))?;
    let opts = IpcWriteOptions::default()
        .try_with_compression(Some(CompressionType::ZSTD))
        .map_err(|e| CacheError::arrow(path_for_errors, e))?;
    let mut buf = Vec::new();
    {
        let mut w = FileWriter::try_new_with_options(&mut buf, &first.schema(), opts)
            .map_err(|e| CacheError::arrow(path_for_errors, e))?;
        for b in batches {
            w.write(b)
                .map_err(|e| CacheError::arrow(path_for_errors, e))?;
        }
        w.finish()
            .map_err(|e| CacheError::arrow(path_for_errors, e))?;
    }
    Ok(buf)
}

/// Decodes every record batch of an Arrow IPC file held in memory.
pub fn read_ipc(bytes: &[u8], path: &Path) -> Result<Vec<RecordBatch>> {
    let reader =
        FileReader::try_new(Cursor::new(bytes), None).map_err(|e| CacheError::arrow(path, e))?;
    reader
        .map(|b| b.map_err(|e| CacheError::arrow(path, e)))
        .collect()
}

/// Memory-maps a file read-only.
pub fn map_file(path: &Path) -> Result<memmap2::Mmap> {
    let f = File::open(path).map_err(|e| CacheError::io(path, e))?;
    // SAFETY: shards are immutable once renamed into place; nobody writes a mapped file.
    unsafe { memmap2::Mmap::map(&f) }.map_err(|e| CacheError::io(path, e))
}

/// Temporary sibling path used while writing `path`.
pub fn tmp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}{TMP_SUFFIX}"))
}

/// Writes `bytes` to `path` atomically: temp file, fsync, rename, fsync of the directory.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .ok_or_else(|| CacheError::io(path, "no parent directory"))?;
    fs::create_dir_all(dir).map_err(|e| CacheError::io(dir, e))?;
    let tmp = tmp_path(path);
    {
        let mut f = File::create(&tmp).map_err(|e| CacheError::io(&tmp, e))?;
        f.write_all(bytes).map_err(|e| CacheError::io(&tmp, e))?;
        f.sync_all().map_err(|e| CacheError::io(&tmp, e))?;
    }
    fs::rename(&tmp, path).map_err(|e| CacheError::io(path, e))?;
    sync_dir(dir)
}

/// fsyncs a directory so a rename inside it is durable.
pub fn sync_dir(dir: &Path) -> Result<()> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| CacheError::io(dir, e))
}

/// blake3 of a byte slice, lowercase hex.
pub fn blake3_hex(bytes: &[u8]) -> String {
    blake3::hash(bytes).to_hex().to_string()
}

/// Size and blake3 of a file, streaming (constant memory).
pub fn hash_file(path: &Path) -> Result<(u64, String)> {
    let mut f = File::open(path).map_err(|e| CacheError::io(path, e))?;
    let mut h = blake3::Hasher::new();
    let n = std::io::copy(&mut f, &mut h).map_err(|e| CacheError::io(path, e))?;
    Ok((n, h.finalize().to_hex().to_string()))
}
