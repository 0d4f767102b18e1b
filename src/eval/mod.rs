//! Built-in evaluation: the Kümmerle et al. relations metric ([`relations`]), ATE / RPE
//! against a ground-truth trajectory ([`ate`]), occupancy-map IoU ([`map`]), the KITTI
//! odometry metric ([`kitti`]) and the GMapping references ([`reference`]); the
//! `gridslam eval` glue is in `crate::cli::eval`.

pub mod ate;
pub mod ground_truth;
pub mod kitti;
pub mod map;
pub mod reference;
pub mod relations;
