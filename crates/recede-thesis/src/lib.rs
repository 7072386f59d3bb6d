//! # recede-thesis: the reproduction of the thesis
//!
//! Every table and figure of *Model Predictive Control with Application to
//! Real-Time Hardware and a Guided Parafoil* (Alaniz, 2004) as an
//! experiment: [`experiments`] holds one function per table or figure and
//! the registry of their IDs; [`report`] turns their results into
//! `results.json`, SVG figures and a self-contained `index.html`.
//!
//! This crate sits on top of [`recede_sim`] (scenarios, the closed-loop
//! simulator, the real-time loop, plots): a user who simulates their own
//! plant needs `recede-sim` only, never this crate.
#![deny(missing_docs)]

pub mod error;
pub mod experiments;
pub mod report;

pub use error::{Result, ThesisError};
