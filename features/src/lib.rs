//! carp-features: pure CarPlanner feature computation (no I/O).
//!
//! Input: one anchor frame of a [`carp_ingest::log::LogData`] (wrapped in a [`LogContext`]
//! holding per-log lookups), the location's [`carp_ingest::mappack::MapPack`] with its
//! [`MapIndex`], and a [`FeatureConfig`]. Output: one [`Sample`] (SPEC §3 row) in the anchor
//! frame, via [`compute_sample`]. Only the map pack is used, never the GeoPackage.

#![warn(missing_docs)]

pub mod agents;
pub mod compute;
pub mod config;
pub mod ego;
pub mod error;
pub mod frame;
pub mod geom;
pub mod knn;
pub mod map_select;
pub mod modes;
pub mod routes;
pub mod sample;
pub mod spatial;
pub mod testkit;

#[cfg(test)]
mod tests;

pub use agents::{LogContext, LogIndex};
pub use compute::compute_sample;
pub use config::FeatureConfig;
pub use error::FeatureError;
pub use sample::{Sample, SampleId};
pub use spatial::MapIndex;
