//! `RUN/metrics.jsonl`: one JSON object per line, per step and per epoch (losses, lr, samples/s).

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Result, TrainError};

/// One line of the metrics log.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricRecord {
    /// "step" or "epoch".
    pub kind: &'static str,
    /// Stage name.
    pub stage: String,
    /// Global optimiser step (after the update).
    pub step: u64,
    /// Epoch.
    pub epoch: usize,
    /// Learning rate.
    pub lr: f64,
    /// Total loss (train for steps, validation for epochs).
    pub loss: f32,
    /// Training throughput (samples per second of compute: forward, backward, optimiser).
    pub samples_per_s: f64,
    /// Seconds the step waited for its batch from the loader (0 for epoch records).
    pub data_wait_s: f64,
    /// Seconds of the step's compute (0 for epoch records).
    pub compute_s: f64,
    /// Named loss terms in a stable order.
    pub terms: Vec<(String, f32)>,
}

/// Appends records to a jsonl file and flushes each line.
#[derive(Debug)]
pub struct MetricsLog {
    path: PathBuf,
    file: std::fs::File,
}

impl MetricsLog {
    /// Opens (creating) `path`, truncated to `keep_bytes` (the length recorded in the checkpoint
    /// being resumed, so no line from after it survives).
    pub fn open(path: &Path, keep_bytes: u64) -> Result<Self> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(path)
            .map_err(|e| TrainError::io(path, e))?;
        file.set_len(keep_bytes)
            .map_err(|e| TrainError::io(path, e))?;
        let mut log = Self {
            path: path.to_path_buf(),
            file,
        };
        use std::io::Seek;
        log.file
            .seek(std::io::SeekFrom::End(0))
            .map_err(|e| TrainError::io(path, e))?;
        Ok(log)
    }

    /// Writes one record.
    pub fn write(&mut self, r: &MetricRecord) -> Result<()> {
        let mut line = serde_json::to_string(r).map_err(|e| TrainError::Data(e.to_string()))?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .map_err(|e| TrainError::io(&self.path, e))?;
        self.file.flush().map_err(|e| TrainError::io(&self.path, e))
    }

    /// Current length in bytes (stored in checkpoints).
    pub fn len(&self) -> u64 {
        self.file.metadata().map(|m| m.len()).unwrap_or(0)
    }

    /// Whether nothing was written yet.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
