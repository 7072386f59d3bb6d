//! The guided parafoil of Chapter 9: drops, guidance, drop studies.
//!
//! [`mod@drop`] flies one drop against a [`Guidance`] law; [`mod@reference`] holds
//! the line-of-sight heading and radius references of 9.2 (and a baseline
//! guidance law); [`study`] runs a grid of drops (drop points x winds x
//! look-ahead x LIDAR x seeds) in parallel and writes CSV, a summary table
//! and plots; [`shard`] splits a study into shards and merges their outputs.

pub mod drop;
pub mod guidance;
pub mod nmpc;
pub mod outputs;
pub mod reference;
pub mod shard;
pub mod study;

pub use drop::{fly, DropResult, DropSettings, DropStart, Guidance};
pub use guidance::GuidanceSpec;
pub use nmpc::{NmpcGuidance, NmpcGuidanceSettings};
pub use reference::{heading_reference, radius_reference, LineOfSight};
