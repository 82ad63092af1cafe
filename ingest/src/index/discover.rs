//! Finding log DBs under a data folder: `DIR/*.db`, `DIR/<split>/*.db` and
//! `DIR/splits/<split>/*.db` (nuplan-format §1.1).

use std::path::{Path, PathBuf};

use crate::error::{IngestError, Result};

/// Folder names never descended into (sensor data holds millions of files).
const SKIP_DIRS: &[&str] = &["sensor_blobs", "maps"];

/// All `*.db` files in `data_dir` and up to two folder levels below it, sorted by path.
/// A path that is itself a `.db` file is returned alone.
pub fn find_log_dbs(data_dir: &Path) -> Result<Vec<PathBuf>> {
    find_with(data_dir, &["db"])
}

/// Like [`find_log_dbs`], but also lists `*.mcap` recordings (read with
/// [`crate::log::read_any`]).
pub fn find_log_files(data_dir: &Path) -> Result<Vec<PathBuf>> {
    find_with(data_dir, &["db", "mcap"])
}

fn find_with(data_dir: &Path, exts: &[&str]) -> Result<Vec<PathBuf>> {
    if data_dir.is_file() {
        return Ok(vec![data_dir.to_path_buf()]);
    }
    let mut out = Vec::new();
    walk(data_dir, 2, exts, &mut out)?;
    out.sort();
    out.dedup();
    Ok(out)
}

fn walk(dir: &Path, depth_left: u32, exts: &[&str], out: &mut Vec<PathBuf>) -> Result<()> {
    let io = |e: std::io::Error| IngestError::Io {
        path: dir.to_path_buf(),
        message: e.to_string(),
    };
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let path = entry.path();
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let ty = entry.file_type().map_err(io)?;
        let is_dir = ty.is_dir() || (ty.is_symlink() && path.is_dir());
        if is_dir {
            if depth_left > 0 && !name.starts_with('.') && !SKIP_DIRS.contains(&name.as_ref()) {
                walk(&path, depth_left - 1, exts, out)?;
            }
        } else if path
            .extension()
            .is_some_and(|e| exts.iter().any(|x| e == *x))
            && path.is_file()
        {
            out.push(path);
        }
    }
    Ok(())
}
