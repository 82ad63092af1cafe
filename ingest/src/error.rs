//! Typed ingest errors. Every variant names the file and, where known, the table, row and field.

use std::path::PathBuf;

/// Result alias for ingest operations.
pub type Result<T> = std::result::Result<T, IngestError>;

/// What went wrong while reading or writing nuPlan-format data.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// The file could not be opened or read at all.
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    /// SQLite refused the file or a query (corrupt, truncated, not a database).
    #[error("{path}: sqlite error{}: {message}", table.as_ref().map(|t| format!(" in table `{t}`")).unwrap_or_default())]
    Sqlite {
        path: PathBuf,
        table: Option<String>,
        message: String,
    },
    /// A table the format requires is absent.
    #[error("{path}: missing table `{table}`")]
    MissingTable { path: PathBuf, table: String },
    /// A column the format requires is absent.
    #[error("{path}: table `{table}` has no column `{column}`")]
    MissingColumn {
        path: PathBuf,
        table: String,
        column: String,
    },
    /// A value has the wrong type or an impossible value (NaN pose, text token, ...).
    #[error("{path}: table `{table}` row {row}: field `{field}`: {message}")]
    BadValue {
        path: PathBuf,
        table: String,
        row: String,
        field: String,
        message: String,
    },
    /// The file is readable but unusable as a whole (empty log, unknown map version, ...).
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    /// A GeoPackage geometry blob could not be decoded.
    #[error("{path}: layer `{layer}` fid {fid}: geometry: {message}")]
    Geometry {
        path: PathBuf,
        layer: String,
        fid: i64,
        message: String,
    },
    /// An Arrow file (map pack, index) could not be written or read.
    #[error("{path}: arrow: {message}")]
    Arrow { path: PathBuf, message: String },
    /// A YAML filter or config file is malformed.
    #[error("{path}: {message}")]
    Config { path: PathBuf, message: String },
    /// An MCAP recording is corrupt, truncated or breaks the carp topic convention; names the
    /// topic (empty for file-level records) and the 0-based message index within that topic.
    #[error("{path}: mcap{}{}: {message}", if topic.is_empty() { String::new() } else { format!(" topic `{topic}`") }, index.map(|i| format!(" message {i}")).unwrap_or_default())]
    Mcap {
        path: PathBuf,
        topic: String,
        index: Option<u64>,
        message: String,
    },
}

impl IngestError {
    /// A short machine-readable reason code for summaries and manifests.
    pub fn reason_code(&self) -> &'static str {
        match self {
            IngestError::Io { .. } => "io",
            IngestError::Sqlite { .. } => "sqlite",
            IngestError::MissingTable { .. } => "missing_table",
            IngestError::MissingColumn { .. } => "missing_column",
            IngestError::BadValue { .. } => "bad_value",
            IngestError::Invalid { .. } => "invalid",
            IngestError::Geometry { .. } => "geometry",
            IngestError::Arrow { .. } => "arrow",
            IngestError::Config { .. } => "config",
            IngestError::Mcap { .. } => "mcap",
        }
    }
}
