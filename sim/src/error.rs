//! Errors of the closed-loop evaluation.

/// What can go wrong when simulating or reporting a scenario.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The scenario's tagged frame index is outside the log.
    #[error("log {log}: scenario frame {frame} out of range (log has {frames} frames)")]
    FrameOutOfRange {
        /// Log name.
        log: String,
        /// Requested frame index.
        frame: usize,
        /// Number of frames in the log.
        frames: usize,
    },
    /// The extraction window holds fewer than two iterations.
    #[error(
        "log {log}: scenario {token}: extraction window has {iterations} iteration(s), need ≥ 2"
    )]
    WindowTooShort {
        /// Log name.
        log: String,
        /// Scenario token.
        token: String,
        /// Iterations found.
        iterations: usize,
    },
    /// `frame_boxes` / `frame_lights` do not match `frames` (call `LogData::rebuild_ranges`).
    #[error("log {log}: per-frame ranges cover {ranges} frames, log has {frames}")]
    RangesMismatch {
        /// Log name.
        log: String,
        /// Length of the range table.
        ranges: usize,
        /// Number of frames.
        frames: usize,
    },
    /// Writing a report failed.
    #[error("writing {what}: {source}")]
    Io {
        /// What was being written.
        what: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// The open-loop score's inputs do not fit (no frames, too few expert states, a trajectory
    /// shorter than a comparison horizon).
    #[error("open-loop score: {0}")]
    OpenLoop(String),
}
