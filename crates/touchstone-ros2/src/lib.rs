//! Touchstone in the robot's loop: `touchstone ros2 node` (a trained model on live topics),
//! `play` (a bag onto live topics) and `echo` (a String topic to JSON lines), speaking ROS 2's
//! wire protocol (DDS/RTPS + CDR) from pure Rust through `ros2-client`, with no ROS install.
//!
//! Messages are read with `touchstone_data::formats::rosmsg`, the structs the `rosbag:` loader
//! reads bags with, and live topics go onto one clock as the loader puts a bag's topics onto it
//! ([`live`]), so a live window equals the offline window of the same messages.
//!
//! Discovery reaches this host only unless `--discovery subnet` (or
//! `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`) widens it ([`dds`]).
#![deny(missing_docs)]
// Every dependency is used (checked here for normal dependencies; dev-dependencies by the tests).
#![cfg_attr(not(test), deny(unused_crate_dependencies))]

pub mod dds;
pub mod echo;
pub mod live;
pub mod node;
pub mod play;
