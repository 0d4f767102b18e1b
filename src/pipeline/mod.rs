//! pipeline stage.

pub mod kitti;
