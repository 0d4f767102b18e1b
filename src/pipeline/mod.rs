//! Pipelines: each wires the stages for one CLI command and does nothing else.

pub mod batch;
pub mod demo;
pub mod icp_warmup;
pub mod kitti;
pub mod odometry_only;
pub mod run2d;
