//! Typed generator errors; each names the file (and table) it concerns.

use std::path::PathBuf;

/// What went wrong while generating nuPlan-format data.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// The options are unusable (unknown location, zero logs, non-positive duration, ...).
    #[error("bad synth options: {0}")]
    Options(String),
    /// A file or folder could not be created, written or renamed.
    #[error("{path}: {message}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS error text.
        message: String,
    },
    /// SQLite refused a statement while writing a log DB or a GeoPackage.
    #[error("{path}: sqlite error in table `{table}`: {message}")]
    Sqlite {
        /// The database file being written.
        path: PathBuf,
        /// The table being written.
        table: String,
        /// SQLite's message.
        message: String,
    },
}

impl SynthError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: &std::path::Path, e: std::io::Error) -> Self {
        SynthError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }

    /// Wraps a SQLite error with the file and table it concerns.
    pub fn sqlite(path: &std::path::Path, table: &str, e: rusqlite::Error) -> Self {
        SynthError::Sqlite {
            path: path.to_path_buf(),
            table: table.to_string(),
            message: e.to_string(),
        }
    }
}
