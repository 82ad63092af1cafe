//! The vector map of one location: model types, GeoPackage reader, lane graph, spatial index.

pub mod catalog;
pub mod graph;
pub mod model;
pub mod planar;
pub mod reader;
pub mod spatial;

pub use catalog::{MapSource, discover_maps, resolve_map};
pub use graph::link_lane_graph;
pub use model::*;
pub use reader::{parse_projected_crs, read_map};
pub use spatial::{ElementRef, MapIndex};
