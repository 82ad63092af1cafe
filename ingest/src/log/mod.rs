//! nuPlan log databases: plain data model and the SQLite reader.

pub mod model;
pub mod quat;
pub mod reader;
pub mod schema;
mod values;

/// Reading `.db` or `.mcap` logs by extension (implemented in [`crate::mcap::dispatch`]).
pub use crate::mcap::{read_any, read_any_summary};
pub use model::*;
pub use quat::yaw_from_quaternion;
pub use reader::{
    FrameStamp, LogSummary, ReadStats, log_name_of, open_log_db, parse_roadblock_ids, read_log,
    read_log_summary, read_log_with_stats,
};
