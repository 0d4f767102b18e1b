//! The KITTI LiDAR odometry: a range crop, then the generic `ScanToMap<3>` driven by a
//! constant-velocity prediction.

use crate::geometry::{Point, Rigid3};

use super::KittiConfig;
use crate::matching::{ConstantVelocity, ScanToMap};
use crate::outputs::results::RegistrationStats;

/// The KITTI LiDAR odometry: a range crop, then the generic `ScanToMap<3>` driven by a
/// constant-velocity prediction.
pub struct KittiOdometry {
    scan_to_map: ScanToMap<3>,
    motion: ConstantVelocity<3>,
    min_range_m: f64,
    max_range_m: f64,
    cropped: Vec<Point<3>>,
}

/// One registered scan.
#[derive(Clone, Copy, Debug)]
pub struct OdometryStep {
    /// `T_world_velo`.
    pub pose: Rigid3,
    pub registration: RegistrationStats,
}

impl KittiOdometry {
    pub fn new(config: &KittiConfig) -> Self {
        Self {
            scan_to_map: ScanToMap::new(config.registration),
            motion: ConstantVelocity::new(),
            min_range_m: config.min_range_m,
            max_range_m: config.max_range_m,
            cropped: Vec::new(),
        }
    }

    /// Registers the next scan (Velodyne frame, already corrected) and returns its pose.
    pub fn register(&mut self, scan_velo: &[Point<3>]) -> OdometryStep {
        let in_range = |p: &Point<3>| in_range(p, self.min_range_m, self.max_range_m);
        // KITTI scans reach ~80 m: with the 100 m crop usually nothing is dropped, and the
        // copy is skipped.
        let scan_in_range: &[Point<3>] = if scan_velo.iter().all(in_range) {
            scan_velo
        } else {
            self.cropped.clear();
            self.cropped
                .extend(scan_velo.iter().filter(|p| in_range(p)));
            &self.cropped
        };
        let points_in_range = scan_in_range.len();
        let gate_m = self.scan_to_map.threshold_m();
        let predicted = self.motion.predict();
        let registered = self.scan_to_map.register(scan_in_range, &predicted);
        self.scan_to_map
            .update_threshold(&predicted, &registered.pose);
        self.motion.update(&registered.pose);
        OdometryStep {
            pose: registered.pose,
            registration: RegistrationStats {
                points_in_range,
                source_points: self.scan_to_map.last_source_len(),
                icp_iterations: registered.icp.map_or(0, |r| r.iterations),
                inlier_fraction: registered.icp.map_or(f64::NAN, |r| r.inlier_fraction),
                gate_m,
                fallback: registered.fallback,
            },
        }
    }

    /// The local map (world frame).
    pub fn local_map_points(&self) -> Vec<Point<3>> {
        self.scan_to_map.map_points()
    }
}

/// The range crop: strictly between `min_range_m` and `max_range_m` from the sensor.
pub fn in_range(point: &Point<3>, min_range_m: f64, max_range_m: f64) -> bool {
    let r2 = point.norm_squared();
    r2 > min_range_m.powi(2) && r2 < max_range_m.powi(2)
}
