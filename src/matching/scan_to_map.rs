//! Scan-to-local-map registration (the KISS-ICP loop), generic over the dimension: predict,
//! align the downsampled scan to a voxel map of recent scans with an adaptive gate, reject
//! implausible results in favour of the prediction, and grow the map at keyframes.

use crate::geometry::{Point, Rigid};
use crate::matching::adaptive::AdaptiveThreshold;
use crate::matching::icp::{IcpParams, IcpResult, KdTarget, align};
use crate::matching::voxel::{VoxelMap, voxel_downsample};
use serde::{Deserialize, Serialize};

/// Parameters of [`ScanToMap`]; defaults suit a 2D indoor laser (see the config for 3D ones).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct ScanToMapParams {
    /// Voxel size (m) of the local map.
    pub map_voxel_m: f64,
    /// Voxel size (m) the scan is downsampled to before it is registered.
    pub scan_voxel_m: f64,
    /// Points kept per map voxel.
    pub max_points_per_voxel: usize,
    /// Map voxels farther than this from the sensor are dropped (m).
    pub local_map_radius_m: f64,
    /// A scan joins the map once the robot moved this far since the last one that did (m) ...
    pub keyframe_translation_m: f64,
    /// ... or turned this much (rad).
    pub keyframe_rotation_rad: f64,
    /// Correspondence gate (m) before the adaptive threshold has data.
    pub initial_threshold_m: f64,
    /// Smallest gate the adaptive threshold may return (m).
    pub min_threshold_m: f64,
    /// Prediction errors below this (m) do not feed the adaptive threshold.
    pub min_motion_m: f64,
    /// Sensor range (m) used to weigh rotation errors in the adaptive threshold.
    pub max_range_m: f64,
    /// Results with fewer inliers than this fraction of the scan fall back to the prediction.
    pub min_inlier_fraction: f64,
    /// Results farther than this (m) from the prediction fall back to it ...
    pub max_correction_m: f64,
    /// ... or turned more than this (rad) away from it.
    pub max_correction_rad: f64,
    /// ICP settings (its gate is replaced by the adaptive threshold each scan).
    pub icp: IcpParams,
}

impl Default for ScanToMapParams {
    fn default() -> Self {
        Self {
            map_voxel_m: 0.05,
            scan_voxel_m: 0.05,
            max_points_per_voxel: 2,
            local_map_radius_m: 20.0,
            keyframe_translation_m: 0.1,
            keyframe_rotation_rad: 0.05,
            initial_threshold_m: 0.5,
            min_threshold_m: 0.1,
            min_motion_m: 0.01,
            max_range_m: 20.0,
            min_inlier_fraction: 0.3,
            max_correction_m: 0.5,
            max_correction_rad: 0.35,
            icp: IcpParams::default(),
        }
    }
}

/// The outcome of registering one scan.
#[derive(Clone, Copy, Debug)]
pub struct Registered<const D: usize> {
    /// `T_world_sensor` chosen for the scan.
    pub pose: Rigid<D>,
    /// The ICP run, when one was done (not for the very first scan).
    pub icp: Option<IcpResult<D>>,
    /// True when the ICP result was implausible and the prediction was kept instead.
    pub fallback: bool,
}

pub struct ScanToMap<const D: usize> {
    params: ScanToMapParams,
    map: VoxelMap<D>,
    target: Option<KdTarget<D>>,
    threshold: AdaptiveThreshold,
    last_keyframe: Option<Rigid<D>>,
}

impl<const D: usize> ScanToMap<D> {
    pub fn new(params: ScanToMapParams) -> Self {
        Self {
            params,
            map: VoxelMap::new(params.map_voxel_m, params.max_points_per_voxel),
            target: None,
            threshold: AdaptiveThreshold::new(
                params.initial_threshold_m,
                params.min_motion_m,
                params.max_range_m,
                params.min_threshold_m,
            ),
            last_keyframe: None,
        }
    }

    /// Registers `scan_sensor` (points in the sensor frame) given the predicted
    /// `T_world_sensor`; returns the chosen pose and updates the map.
    pub fn register(&mut self, scan_sensor: &[Point<D>], predicted: &Rigid<D>) -> Registered<D> {
        let source = voxel_downsample(scan_sensor, self.params.scan_voxel_m);
        let registered = match &self.target {
            None => Registered {
                pose: *predicted,
                icp: None,
                fallback: false,
            },
            Some(target) => self.align_to_map(&source, target, predicted),
        };
        self.maybe_add_keyframe(scan_sensor, &registered.pose);
        registered
    }

    fn align_to_map(
        &self,
        source: &[Point<D>],
        target: &KdTarget<D>,
        predicted: &Rigid<D>,
    ) -> Registered<D> {
        let icp_params = IcpParams {
            max_correspondence_m: self.threshold.threshold_m(),
            ..self.params.icp
        };
        let result = align(source, target, predicted, &icp_params);
        let correction = predicted.between(&result.transform);
        let plausible = result.inlier_fraction >= self.params.min_inlier_fraction
            && correction.translation.norm() <= self.params.max_correction_m
            && correction.rotation_angle() <= self.params.max_correction_rad;
        Registered {
            pose: if plausible {
                result.transform
            } else {
                *predicted
            },
            icp: Some(result),
            fallback: !plausible,
        }
    }

    /// Feeds the adaptive gate with how far the prediction was off (call once per scan, after
    /// [`ScanToMap::register`], with the prediction and the chosen pose).
    pub fn update_threshold(&mut self, predicted: &Rigid<D>, chosen: &Rigid<D>) {
        self.threshold.update(&predicted.between(chosen));
    }

    fn maybe_add_keyframe(&mut self, scan_sensor: &[Point<D>], pose: &Rigid<D>) {
        let is_keyframe = match &self.last_keyframe {
            None => true,
            Some(last) => {
                let moved = last.between(pose);
                moved.translation.norm() >= self.params.keyframe_translation_m
                    || moved.rotation_angle() >= self.params.keyframe_rotation_rad
            }
        };
        if !is_keyframe {
            return;
        }
        let points_world =
            pose.transform_points(&voxel_downsample(scan_sensor, self.params.map_voxel_m));
        self.map.add_points(&points_world);
        self.map
            .remove_far(&pose.translation, self.params.local_map_radius_m);
        self.target = Some(KdTarget::new(self.map.points()));
        self.last_keyframe = Some(*pose);
    }

    /// The current gate (m).
    pub fn threshold_m(&self) -> f64 {
        self.threshold.threshold_m()
    }

    pub fn map_points(&self) -> Vec<Point<D>> {
        self.map.points()
    }
}
