//! Typed errors of feature computation; each names the log and, where known, the sample token.

/// Why a sample could not be computed. Every variant names the log (and the anchor token where
/// one exists) so a cache build can record the failure per sample.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FeatureError {
    /// The anchor frame index is not a frame of the log.
    #[error("log `{log}`: frame {frame} out of range (the log has {len} frames)")]
    FrameOutOfRange {
        /// Log name.
        log: String,
        /// Requested frame index.
        frame: usize,
        /// Number of frames in the log.
        len: usize,
    },
    /// A NaN or infinite value in an input the sample uses.
    #[error("log `{log}`, sample {token}: non-finite value in {what}")]
    NonFinite {
        /// Log name.
        log: String,
        /// Anchor lidar_pc token (hex).
        token: String,
        /// Which table / row / field held it.
        what: String,
    },
    /// The log's indexes are inconsistent (dangling track or scene index, missing ranges).
    #[error("log `{log}`, sample {token}: inconsistent log data: {what}")]
    BadLog {
        /// Log name.
        log: String,
        /// Anchor lidar_pc token (hex).
        token: String,
        /// What is wrong.
        what: String,
    },
    /// The map pack does not fit the feature configuration.
    #[error("map pack `{location}`: {what}")]
    BadMap {
        /// Location of the pack.
        location: String,
        /// What is wrong.
        what: String,
    },
    /// The feature configuration is invalid.
    #[error("{0}")]
    Config(String),
}

/// Names the sample being computed, to build errors.
#[derive(Debug, Clone)]
pub(crate) struct ErrCtx<'a> {
    pub log: &'a str,
    pub token: String,
}

impl ErrCtx<'_> {
    /// A [`FeatureError::NonFinite`] for this sample.
    pub fn non_finite(&self, what: impl Into<String>) -> FeatureError {
        FeatureError::NonFinite {
            log: self.log.to_string(),
            token: self.token.clone(),
            what: what.into(),
        }
    }

    /// A [`FeatureError::BadLog`] for this sample.
    pub fn bad_log(&self, what: impl Into<String>) -> FeatureError {
        FeatureError::BadLog {
            log: self.log.to_string(),
            token: self.token.clone(),
            what: what.into(),
        }
    }
}

/// True when every value is finite.
pub(crate) fn all_finite(vals: &[f64]) -> bool {
    vals.iter().all(|v| v.is_finite())
}
