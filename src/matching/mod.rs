//! Scan matching: the generic (`const D: usize`) point-to-point ICP core shared by the 2D robot,
//! the ICP warm-up clouds and KITTI.

pub mod adaptive;
pub mod icp;
pub mod kabsch;
pub mod scan_to_map;
pub mod voxel;

pub use icp::{IcpParams, IcpResult, KdTarget, RobustKernel, align};
pub use scan_to_map::{Registered, ScanToMap, ScanToMapParams};
