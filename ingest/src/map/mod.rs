//! The vector map of one location: model types, GeoPackage reader, lane graph, spatial index.

pub mod model;

pub use model::*;
