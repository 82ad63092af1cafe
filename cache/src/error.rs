//! Typed cache errors. Every variant names the file (and where known the shard row and column).

use std::path::PathBuf;

/// Result alias for cache operations.
pub type Result<T> = std::result::Result<T, CacheError>;

/// What went wrong while building, merging, loading or verifying a cache.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// A file or directory could not be read, written, renamed or synced.
    #[error("{path}: {message}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        message: String,
    },
    /// An Arrow IPC file could not be written or decoded.
    #[error("{path}: arrow: {message}")]
    Arrow {
        /// The shard or map pack.
        path: PathBuf,
        /// Arrow's message.
        message: String,
    },
    /// `manifest.json` (or a progress record) is missing, unparsable or inconsistent.
    #[error("{path}: manifest: {message}")]
    Manifest {
        /// The manifest or progress record.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The existing cache was built with a different config, code version or layout.
    #[error("{path}: existing cache is stale, refusing to reuse it (pass rebuild to overwrite): {}", differences.join("; "))]
    Stale {
        /// The cache directory.
        path: PathBuf,
        /// One entry per difference, e.g. "feature_config.num_agents: 48 -> 32".
        differences: Vec<String>,
    },
    /// A sample cannot be stored in the shard format (wrong length, value out of range, NaN).
    #[error("sample {token}: column `{column}`: {message}")]
    Encode {
        /// Scenario token of the sample.
        token: String,
        /// Shard column.
        column: String,
        /// What is wrong.
        message: String,
    },
    /// A shard row does not decode into a sample of the manifest's dimensions.
    #[error("{path}: row {row}: column `{column}`: {message}")]
    Decode {
        /// The shard.
        path: PathBuf,
        /// Row within the shard.
        row: usize,
        /// Shard column.
        column: String,
        /// What is wrong.
        message: String,
    },
    /// Invalid options (feature config, partition, batch size, ...).
    #[error("invalid options: {0}")]
    Options(String),
    /// Partition caches cannot be merged.
    #[error("merge: {0}")]
    Merge(String),
    /// An upstream stage (index, log reader, map pack reader) failed as a whole.
    #[error("{path}: {message}")]
    Upstream {
        /// The upstream file.
        path: PathBuf,
        /// Upstream error message.
        message: String,
    },
}

impl CacheError {
    /// Builds an [`CacheError::Io`] from a path and an OS error.
    pub fn io(path: impl Into<PathBuf>, err: impl std::fmt::Display) -> Self {
        CacheError::Io {
            path: path.into(),
            message: err.to_string(),
        }
    }

    /// Builds an [`CacheError::Arrow`] from a path and an Arrow error.
    pub fn arrow(path: impl Into<PathBuf>, err: impl std::fmt::Display) -> Self {
        CacheError::Arrow {
            path: path.into(),
            message: err.to_string(),
        }
    }

    /// Short machine-readable reason code, used for failures recorded in the manifest.
    pub fn reason_code(&self) -> &'static str {
        match self {
            CacheError::Io { .. } => "io",
            CacheError::Arrow { .. } => "arrow",
            CacheError::Manifest { .. } => "manifest",
            CacheError::Stale { .. } => "stale",
            CacheError::Encode { .. } => "encode",
            CacheError::Decode { .. } => "decode",
            CacheError::Options(_) => "options",
            CacheError::Merge(_) => "merge",
            CacheError::Upstream { .. } => "upstream",
        }
    }
}
