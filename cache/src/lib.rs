//! carp-cache: Arrow IPC feature shards, `manifest.json`, the streaming loader that delivers
//! SPEC §4 [`Batch`]es, and integrity verification.

pub mod batch;

pub use batch::{Batch, Dims};
