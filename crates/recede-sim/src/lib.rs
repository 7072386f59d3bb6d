//! # recede-sim: closed-loop simulation for recede
//!
//! What any user of the library needs around a controller: a [`scenario`]
//! (plain data) builds a [`plant`] and a controller; the simulator ([`sim`])
//! steps them and records a result; [`output`] writes it as CSV and [`plot`]
//! draws SVG figures. [`realtime`] runs a controller at a fixed rate against a
//! plant in-process or over the UDP plant [`link`]; [`parafoil`] flies drops
//! and drop studies; [`qpseq`] and [`bench`](mod@bench) record and replay QP sequences.
//! [`error`] holds the crate's one error type. The thesis reproduction lives
//! in the separate `recede-thesis` crate, on top of this one.
#![deny(missing_docs)]

pub mod bench;
pub mod error;
pub mod helicopter;
pub mod link;
pub mod output;
pub mod parafoil;
pub mod plant;
pub mod plot;
pub mod qpseq;
pub mod realtime;
pub mod scenario;
pub mod sim;

pub mod numfmt;

pub use error::{Result, SimError};
