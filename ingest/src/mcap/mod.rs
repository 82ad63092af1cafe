//! MCAP both ways: export of logs (and rollouts) for Foxglove, and ingest of fleet recordings.
//!
//! - [`export`]: [`export_log_mcap`] / [`McapLogWriter`] write Foxglove well-known JSON messages
//!   (`/map`, `/tf`, `/ego/pose`, `/agents`, `/traffic_lights/markers`, trajectory topics,
//!   `/metrics`) plus the carp convention topics, so an exported log reads back unchanged.
//! - [`convention`]: the recording topic convention (also in `docs/mcap-convention.md`) and the
//!   message types.
//! - [`ingest`]: [`read_mcap_log`] builds the same `LogData` as the DB reader.
//! - [`schemas`]: the JSON Schema texts of every schema written.
//! - [`dispatch`]: [`read_any`] / [`read_any_summary`] by file extension.

pub mod convention;
pub mod dispatch;
pub mod export;
pub mod ingest;
pub mod schemas;

pub use dispatch::{is_log_file, read_any, read_any_summary};
pub use export::{ExportStats, McapLogWriter, export_log_mcap};
pub use ingest::{McapReadStats, read_mcap_log, read_mcap_log_with_stats, read_mcap_summary};
