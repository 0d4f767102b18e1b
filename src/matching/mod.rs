//! Scan matching: the generic (`const D: usize`) point-to-point ICP core shared by the 2D robot,
//! the ICP warm-up clouds and KITTI.

pub mod adaptive;
pub mod correlative;
pub mod degeneracy;
pub mod grid;
pub mod icp;
pub mod kabsch;
pub mod local_map;
pub mod motion;
pub mod params;
pub mod scan_to_map;
pub mod voxel;

pub use adaptive::AdaptiveThreshold;
pub use correlative::CorrelativeParams;
pub use icp::{IcpParams, IcpResult, KdTarget, NearestNeighbours, RobustKernel, align};
pub use local_map::{LocalMap, LocalMapIndex};
pub use motion::{ConstantVelocity, OdometryCalibration, OdometryCorrection, PredictionConfig};
pub use params::{
    GateParams, KeyframeParams, PlausibilityParams, RegistrationParams, RetryParams, VoxelParams,
};
pub use scan_to_map::{Registered, ScanToMap, ScanToMapParams};
pub use voxel::{NeighbourSearch, VoxelDownsampler, VoxelFilter, VoxelMap, voxel_downsample};
