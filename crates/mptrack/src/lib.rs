//! # mptrack
//!
//! Model predictive trajectory optimization and tracking for on-road autonomous vehicles,
//! after P. Liu, B. Paden and U. Ozguner, "Model Predictive Trajectory Optimization and
//! Tracking for On-Road Autonomous Vehicles".
//!
//! The data flow of one control step is
//! `reference → linearize (eq. 3) → qp::condense (eqs. 5-8) → QpSolver → nominal +
//! feedforward`, then the TVLQR feedback around the nominal at a higher rate.
//!
//! This is the controller alone: it does no I/O, never prints, and pulls in no file
//! formats, plotting, planner, plant or simulator (those are in `mptrack-sim` and the
//! `mptrack` binary). The Clarabel QP backend is the optional feature `clarabel`.
//!
//! A controller in your own loop: [`control::FeedbackFeedforward::new`] from one
//! [`control::ControllerConfig`], then [`control::FeedbackFeedforward::set_reference`]
//! whenever the planner publishes and [`control::Controller::step`] every tick (see
//! `examples/own_loop.rs`).
#![warn(missing_docs)]
// Numeric kernels index several arrays in lockstep with the paper's indices (k, i, j);
// iterator chains would hide the notation the module docs state.
#![allow(clippy::needless_range_loop)]

pub mod baseline;
pub mod control;
pub mod error;
pub mod estimate;
pub mod kernels;
pub mod linearize;
pub mod lqr;
pub mod margins;
pub mod model;
pub mod optimizer;
pub mod path;
pub mod qp;
pub mod reference;
pub mod serde_len;

pub use error::{ConvexityError, Error, ParseError, ReferenceError, SettingsError};
