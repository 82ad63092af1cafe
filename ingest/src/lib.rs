//! carp-ingest: everything that touches nuPlan's on-disk formats.
//!
//! - [`log`]: read a nuPlan log database (SQLite) into plain [`log::LogData`].
//! - [`gpkg`] + [`map`]: read a map GeoPackage (GP header + WKB, WGS84) into a projected
//!   [`map::MapModel`] with the devkit's lane-graph semantics and an R-tree.
//! - [`mappack`]: the compiled per-location map pack (Arrow IPC) later stages load instead of GPKGs.
//! - [`index`]: the devkit-style scenario index with YAML filters.
//! - [`proj`]: WGS84 <-> UTM.
//! - [`mcap`]: MCAP export (Foxglove) and ingest of carp-convention recordings.

pub mod error;
pub mod gpkg;
pub mod index;
pub mod log;
pub mod map;
pub mod mappack;
pub mod mcap;
pub mod proj;
pub mod token;

pub use error::{IngestError, Result};
pub use token::Token;
