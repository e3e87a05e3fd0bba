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
//! `mptrack` binary). The types a user writes are at the crate root; the modules hold the
//! rest, for those who go further.
//!
//! # The controller in your own loop
//!
//! Construct a [`FeedbackFeedforward`] once from one [`ControllerConfig`], call
//! [`FeedbackFeedforward::set_reference`] whenever the planner publishes, and
//! [`Controller::step`] every tick with the measured state; apply
//! [`StepOutput::u_cmd`] until the next tick. Every step reports a [`StepStatus`]; a solver
//! that fails is a status, never an `Err` or a panic. (`examples/own_loop.rs` adds a plant
//! of its own and a replan mid-run.)
//!
//! ```
//! use mptrack::{Controller, ControllerConfig, FeedbackFeedforward, Reference, Segment, State};
//!
//! // 10 s straight at 20 m/s, sampled every 0.1 s (wheelbase 2.8 m).
//! let straight = [Segment { duration: 10.0, speed: 20.0, steer: 0.0 }];
//! let reference = Reference::from_segments([0.0, 0.0, 0.0], &straight, 0.1, 2.8)?;
//! let config = ControllerConfig::default(); // the paper's settings
//! let mut ctl = FeedbackFeedforward::new(&config, reference, &[])?;
//! let mut x = State::new(0.0, 0.2, 0.0, 0.0, 20.0, 0.0); // 0.2 m left of the reference
//! for k in 0..50 {
//!     let t = k as f64 * ctl.dt();
//!     let out = ctl.step(t, &x); // `x` would be your measurement
//!     assert!(out.u_cmd.iter().all(|u| u.is_finite()));
//!     x[0] += 20.0 * ctl.dt(); // ... and your vehicle would move
//! }
//! # Ok::<(), mptrack::Error>(())
//! ```
//!
//! # One trajectory optimization
//!
//! The QP of Sec. III.A alone, in the reference's working frame ([`WorkingFrame`]):
//!
//! ```
//! use mptrack::{
//!     OptimizerSettings, Reference, Segment, SolveStatus, State, TrajectoryOptimizer,
//!     WorkingFrame, KinematicParams,
//! };
//!
//! let lane_change = [
//!     Segment { duration: 1.0, speed: 20.0, steer: 0.0 },
//!     Segment { duration: 1.5, speed: 20.0, steer: 0.01 },
//!     Segment { duration: 1.5, speed: 20.0, steer: -0.01 },
//!     Segment { duration: 4.0, speed: 20.0, steer: 0.0 },
//! ];
//! let reference = Reference::from_segments([0.0, 0.0, 0.0], &lane_change, 0.1, 2.8)?;
//! let settings = OptimizerSettings::default(); // N = 50 stages of 0.1 s
//! let frame = WorkingFrame::new(settings.frame, &reference)?;
//! let x0 = frame.to_local(&State::new(0.0, 0.0, 0.0, 0.0, 20.0, 0.0));
//! let mut opt = TrajectoryOptimizer::new(settings, KinematicParams::default())?;
//! let info = opt.solve(frame.reference(), 0.0, &x0, &[])?;
//! assert_eq!(info.status, SolveStatus::Solved);
//! let (nominal, feedforward) = (opt.nominal(), opt.feedforward()); // N + 1 states, N inputs
//! assert_eq!((nominal.len(), feedforward.len()), (51, 50));
//! let end = frame.to_world(&nominal[50]); // back in the reference's coordinates
//! assert!(end[1] > 0.1, "5 s on, the car has moved over to the left: y = {}", end[1]);
//! # Ok::<(), mptrack::Error>(())
//! ```
//!
//! # From Python
//!
//! The `mptrack` Python package (`crates/mptrack-py`, docs/python.md) wraps the same
//! controller; statuses are the `str`-valued enum `mptrack.StepStatus`:
//!
//! ```python
//! import mptrack
//! ctl = mptrack.Controller({"optimizer": {"horizon": 30}})
//! ctl.set_reference(ref)              # (K, 5) rows t, s, y, theta, v
//! out = ctl.step(t, x)                # x = [s, y, theta, delta, v, alpha]
//! if out.status is mptrack.StepStatus.SOLVED: ...
//! ```
//!
//! # In ROS 2
//!
//! The `mptrack-ros2` node (`crates/mptrack-ros2`, docs/ros2.md) runs this controller in
//! place of Autoware's trajectory follower: Autoware's trajectory and odometry in,
//! `autoware_control_msgs/Control` out at the feedback rate.
//!
//! ```sh
//! cargo build --release -p mptrack-ros2
//! target/release/mptrack-ros2 --config scenarios/evasive_lane_change.toml --domain-id 0
//! ```
//!
//! `--config` takes the controller's sections of a TOML file, as [`ControllerConfig`] does.
//! The front page of `mptrack_ros2` runs the node's logic without DDS (its `Follower`:
//! Autoware's trajectory and odometry in, the `Control` command out) as a doctest.
//!
//! # Features
//!
//! * `clarabel`: the Clarabel interior-point QP backend (`optimizer.solver = "clarabel"`),
//!   the reference backend of the tests. Off by default: the controller then needs nothing
//!   but nalgebra.
//! * `fault-injection`: `FeedbackFeedforward::with_solve_faults`, the test hook that makes
//!   chosen solves fail ([`StepStatus::InjectedFailure`]); `mptrack-sim` enables it for the
//!   `[faults]` of a scenario.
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
#[doc(hidden)]
pub mod test_support;

pub use control::{
    BaselineKind, Controller, ControllerConfig, ControllerSettings, FeedbackFeedforward, Layers,
    Scheme, StepOutput, StepStatus,
};
pub use error::{ConvexityError, Error, ReferenceError, SettingsError};
pub use estimate::FilterParams;
pub use linearize::Frame;
pub use lqr::LqrSettings;
pub use model::{Input, KinematicParams, State};
pub use optimizer::{OptimizerSettings, TrajectoryOptimizer, WorkingFrame};
pub use qp::{SolveInfo, SolveStatus, SolverKind};
pub use reference::{Reference, Segment};
