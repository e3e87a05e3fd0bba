//! # mptrack
//!
//! Model predictive trajectory optimization and tracking for on-road autonomous vehicles,
//! after P. Liu, B. Paden and U. Ozguner, "Model Predictive Trajectory Optimization and
//! Tracking for On-Road Autonomous Vehicles".
//!
//! The data flow of one control step is
//! `reference → linearize (eq. 3) → qp::condense (eqs. 5-7) → QpSolver → nominal +
//! feedforward`, then the TVLQR feedback around the nominal at a higher rate.
//!
//! The library does no I/O and never prints; parsing functions take text.
#![warn(missing_docs)]
// Numeric kernels index several arrays in lockstep with the paper's indices (k, i, j);
// iterator chains would hide the notation the module docs state.
#![allow(clippy::needless_range_loop)]

pub mod baseline;
pub mod control;
pub mod error;
pub mod estimate;
pub mod linearize;
pub mod lqr;
pub mod model;
pub mod model_check;
pub mod optimizer;
pub mod path;
pub mod planner;
pub mod plant;
pub mod qp;
pub mod reference;
pub mod road;
pub mod safety;
pub mod scenario;
pub mod sim;

pub use error::{Error, SettingsError};

/// The README's Rust example, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeDoctests;
