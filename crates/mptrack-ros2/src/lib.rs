//! # mptrack-ros2
//!
//! The mptrack controller (the paper's trajectory optimization and TVLQR,
//! [`mptrack::control::FeedbackFeedforward`]) as a ROS 2 node that stands in for Autoware's
//! trajectory follower: Autoware's trajectory, odometry, steering and acceleration in,
//! `autoware_control_msgs/Control` out at the feedback rate, the nominal trajectory and a
//! diagnostic beside it. Pure Rust on ros2-client (RustDDS): no ROS installation.
//! docs/ros2.md is the guide (topics, QoS, the field mapping with units, launch).
//!
//! A thin binding: [`msgs`] are the messages, [`follower`] maps them to the controller and
//! back and checks the inputs, [`node`] is DDS; the control logic is the library's.
//!
//! The node's logic without DDS, [`follower::Follower`]: Autoware's messages in, the
//! `Control` command out (the node does this on every odometry):
//!
//! ```
//! use std::time::Instant;
//!
//! use mptrack::{ControllerConfig, StepStatus};
//! use mptrack_ros2::follower::{Follower, Outcome, Timeouts, quaternion};
//! use mptrack_ros2::msgs::{
//!     AccelWithCovarianceStamped, Duration, Header, Odometry, Point, Pose, SteeringReport,
//!     Time, Trajectory, TrajectoryPoint,
//! };
//!
//! let now = Instant::now();
//! let mut f = Follower::new(ControllerConfig::default(), Timeouts::default(), "map");
//! // The planner's trajectory: 12 s straight along x at 10 m/s, stamped at 1000 s.
//! let point = |k: i32| TrajectoryPoint {
//!     time_from_start: Duration { sec: k / 10, nanosec: (k % 10) as u32 * 100_000_000 },
//!     pose: Pose {
//!         position: Point { x: k as f64, y: 0.0, z: 0.0 },
//!         orientation: quaternion(0.0),
//!     },
//!     longitudinal_velocity_mps: 10.0,
//!     ..TrajectoryPoint::default()
//! };
//! let stamp = Time { sec: 1000, nanosec: 0 };
//! let header = Header { stamp, frame_id: "map".into() };
//! f.on_trajectory(&Trajectory { header, points: (0..=120).map(point).collect() }, now)?;
//! f.on_steering(SteeringReport::default(), now);
//! f.on_acceleration(AccelWithCovarianceStamped::default(), now);
//! // The vehicle's odometry: 0.1 m left of the trajectory at 10 m/s.
//! let mut odom = Odometry::default();
//! odom.header.stamp = stamp;
//! odom.pose.pose.position.y = 0.1;
//! odom.twist.twist.linear.x = 10.0;
//! let Outcome::Command { command, output, .. } = f.on_odometry(&odom, now) else {
//!     panic!("every input has arrived: the controller steps");
//! };
//! assert_eq!(output.status, StepStatus::Solved);
//! assert!(command.lateral.steering_tire_angle < 0.0, "steers back to the right");
//! # Ok::<(), mptrack_ros2::follower::TrajectoryError>(())
//! ```
#![warn(missing_docs)]

pub mod cli;
pub mod follower;
pub mod msgs;
pub mod node;
