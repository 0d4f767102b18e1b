//! eval stage.

pub mod kitti;
