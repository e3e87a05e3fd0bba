//! # mptrack-sim
//!
//! The world around the controller of [`mptrack`]: the nonlinear test vehicles (`plant`),
//! roads and actors (`road`) on reference lines (`reference_line`), the sampling motion planner (`planner`), the closed loop with
//! its log and metrics (`sim`), clearances and headway (`safety`), the run summary of
//! `metrics.json` (`summary`), scenario files (`scenario`, with `toml_pos` locating keys), the model verification
//! experiment (`model_check`) and reference CSVs (`reference_csv`). No I/O: parsers take
//! text.
#![warn(missing_docs)]
#![allow(clippy::needless_range_loop)]

pub mod commonroad;
pub mod error;
pub mod faults;
pub mod lanelet_graph;
pub mod model_check;
pub mod planner;
pub mod plant;
pub mod reference_csv;
pub mod reference_line;
pub mod road;
pub mod route;
pub mod safety;
pub mod scenario;
pub mod sim;
pub mod summary;
pub mod toml_pos;

pub use error::{Error, ParseError};

/// The README's Rust example, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeDoctests;
