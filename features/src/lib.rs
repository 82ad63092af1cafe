//! carp-features: pure CarPlanner feature computation (no I/O).
//!
//! Input: one anchor frame of a [`carp_ingest::log::LogData`], the location's
//! [`carp_ingest::map::MapModel`] (with its compiled element ids) and a [`FeatureConfig`].
//! Output: one [`Sample`] (SPEC §3 row) in the anchor frame.

pub mod config;
pub mod sample;

pub use config::FeatureConfig;
pub use sample::{Sample, SampleId};
