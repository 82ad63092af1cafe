//! nuPlan log databases: plain data model and the SQLite reader.

pub mod model;

pub use model::*;
