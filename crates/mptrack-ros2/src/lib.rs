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
#![warn(missing_docs)]

pub mod cli;
pub mod follower;
pub mod msgs;
pub mod node;
