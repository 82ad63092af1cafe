//! The compiled map pack of one location (SPEC §3): every map element with a dense u32 id,
//! polylines resampled to N_p points in a location frame (UTM minus `origin`, f32), the lane
//! graph in id space, and the drivable-area raster. Written once by `carp ingest` as
//! `CACHE/maps/<location>.arrow` so later stages never reparse a GeoPackage.
//!
//! - [`types`]: the plain pack types (re-exported here).
//! - [`build`]: [`MapPack::build`] from a [`crate::map::MapModel`].
//! - [`raster`]: the scanline rasteriser of the drivable area.
//! - [`io`]: Arrow IPC [`write_pack`] / [`read_pack`].

pub mod build;
pub mod io;
pub mod raster;
pub mod types;

pub use io::{read_pack, write_pack};
pub use raster::rasterize;
pub use types::*;
