//! carp-cache: Arrow IPC feature shards, `manifest.json`, the streaming loader that delivers
//! SPEC §4 [`Batch`]es, and integrity verification.
//!
//! Layout of a cache directory:
//! - `manifest.json`: [`manifest::Manifest`] (the only file read to open a cache);
//! - `maps/<location>.arrow`: map packs;
//! - `shards/shard-LLLLL-CCCC.arrow`: samples of log ordinal `LLLLL`, chunk `CCCC`;
//! - `.progress/`: resume records of the build (not needed to read the cache).

#![warn(missing_docs)]

pub mod batch;
pub mod build;
pub mod encode;
pub mod error;
pub mod inspect;
pub mod loader;
pub mod manifest;
pub mod merge;
pub mod rng;
pub mod schema;
pub mod shard;
pub mod source;
pub mod testkit;
pub mod verify;

pub use batch::{Batch, Dims};
pub use build::{BuildOptions, BuildReport, Progress, build_cache, build_with};
pub use error::{CacheError, Result};
pub use inspect::{InspectReport, inspect};
pub use loader::{BatchIter, Loader, LoaderOptions};
pub use manifest::{Manifest, Partition};
pub use merge::{MergeReport, merge_caches};
pub use verify::{VerifyOptions, VerifyReport, verify};
