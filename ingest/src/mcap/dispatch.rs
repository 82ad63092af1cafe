//! Reading a log from either format, chosen by the file extension (`.db` or `.mcap`).

use std::path::Path;

use crate::error::{IngestError, Result};
use crate::log::{LogData, LogSummary, read_log, read_log_summary};

/// True for paths with an extension [`read_any`] understands.
pub fn is_log_file(path: &Path) -> bool {
    matches!(
        path.extension().and_then(|e| e.to_str()),
        Some("db" | "mcap")
    )
}

fn unknown(path: &Path) -> IngestError {
    IngestError::Invalid {
        path: path.to_path_buf(),
        message: "unknown log file extension (expected `.db` or `.mcap`)".into(),
    }
}

/// Reads a nuPlan log DB (`.db`) or a carp-convention MCAP recording (`.mcap`).
pub fn read_any(path: &Path) -> Result<LogData> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("db") => read_log(path),
        Some("mcap") => super::read_mcap_log(path),
        _ => Err(unknown(path)),
    }
}

/// The scenario index's summary of a `.db` or `.mcap` log.
pub fn read_any_summary(path: &Path) -> Result<LogSummary> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("db") => read_log_summary(path),
        Some("mcap") => super::read_mcap_summary(path),
        _ => Err(unknown(path)),
    }
}
