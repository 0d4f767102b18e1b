//! gridslam: 2D occupancy-grid LiDAR SLAM with a 3D mode on the same generic core.
//!
//! Data flows one way through one module per stage:
//! `dataset → odometry → matching → graph → maps → outputs`, with `eval` scoring the results,
//! `sim` writing synthetic datasets, and `pipeline` wiring the stages for each CLI command.

pub mod base;
pub mod cli;
pub mod config;
pub mod dataset;
pub mod error;
pub mod eval;
pub mod geometry;
pub mod graph;
pub mod loop_closing;
pub mod maps;
pub mod matching;
pub mod odometry;
pub mod outputs;
pub mod pipeline;
pub mod sim;
pub mod validate;

pub use error::{Error, Result};
