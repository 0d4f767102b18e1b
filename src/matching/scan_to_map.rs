//! Scan-to-local-map registration (the KISS-ICP loop), generic over the dimension: predict,
//! align the downsampled scan to a voxel map of recent scans with an adaptive gate, reject
//! implausible results in favour of the prediction, and grow the map at keyframes.

use crate::geometry::{Point, Rigid};
use crate::matching::adaptive::AdaptiveThreshold;
use crate::matching::icp::{IcpParams, IcpResult, KdTarget, NearestNeighbours, align};
use crate::matching::voxel::{NeighbourSearch, VoxelDownsampler, VoxelMap};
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
    /// Largest gate the adaptive threshold may return (m); 0 = no bound.
    pub max_threshold_m: f64,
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
    /// Scans join the map downsampled to this fraction of `map_voxel_m` (KISS-ICP: 0.5, so a
    /// map voxel can hold several points; 1 = one point per map voxel per scan).
    pub insert_voxel_fraction: f64,
    /// Downsample the registration source from the map-insert points instead of the raw scan
    /// (KISS-ICP's two-stage voxelisation: cheaper on 120k-point scans, same voxel size).
    pub two_stage_downsampling: bool,
    /// A point closer than this (m) to one already in its map voxel is not added; 0 = off
    /// (KISS-ICP uses √(map_voxel_m² / max_points_per_voxel)).
    pub map_min_point_spacing_m: f64,
    /// How correspondences are found in the map.
    pub neighbour_search: NeighbourSearch,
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
            max_threshold_m: 0.0,
            min_motion_m: 0.01,
            max_range_m: 20.0,
            min_inlier_fraction: 0.3,
            max_correction_m: 0.5,
            max_correction_rad: 0.35,
            insert_voxel_fraction: 1.0,
            two_stage_downsampling: false,
            map_min_point_spacing_m: 0.0,
            neighbour_search: NeighbourSearch::KdTree,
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
    /// Reused per scan so the loop does not allocate hash tables and point buffers.
    downsampler: VoxelDownsampler<D>,
    source_buffer: Vec<Point<D>>,
    insert_buffer: Vec<Point<D>>,
}

impl<const D: usize> ScanToMap<D> {
    pub fn new(params: ScanToMapParams) -> Self {
        Self {
            params,
            map: VoxelMap::new(params.map_voxel_m, params.max_points_per_voxel)
                .with_min_point_spacing(params.map_min_point_spacing_m),
            target: None,
            threshold: AdaptiveThreshold::new(
                params.initial_threshold_m,
                params.min_motion_m,
                params.max_range_m,
                params.min_threshold_m,
            )
            .with_max_threshold(params.max_threshold_m),
            last_keyframe: None,
            downsampler: VoxelDownsampler::default(),
            source_buffer: Vec::new(),
            insert_buffer: Vec::new(),
        }
    }

    pub fn params(&self) -> &ScanToMapParams {
        &self.params
    }

    /// Registers `scan_sensor` (points in the sensor frame) given the predicted
    /// `T_world_sensor`; returns the chosen pose and updates the map.
    pub fn register(&mut self, scan_sensor: &[Point<D>], predicted: &Rigid<D>) -> Registered<D> {
        let mut source = std::mem::take(&mut self.source_buffer);
        let mut insert = std::mem::take(&mut self.insert_buffer);
        let insert_voxel_m = self.params.map_voxel_m * self.params.insert_voxel_fraction;
        if self.params.two_stage_downsampling {
            self.downsampler
                .downsample_into(scan_sensor, insert_voxel_m, &mut insert);
            self.downsampler
                .downsample_into(&insert, self.params.scan_voxel_m, &mut source);
        } else {
            self.downsampler
                .downsample_into(scan_sensor, self.params.scan_voxel_m, &mut source);
        }
        let first_scan = Registered {
            pose: *predicted,
            icp: None,
            fallback: false,
        };
        let registered = match (self.params.neighbour_search, &self.target) {
            (NeighbourSearch::KdTree, Some(target)) => {
                self.align_to_map(&source, target, predicted)
            }
            (NeighbourSearch::VoxelNeighbourhood, _) if !self.map.is_empty() => {
                self.align_to_map(&source, &self.map, predicted)
            }
            _ => first_scan,
        };
        if self.is_keyframe(&registered.pose) {
            if !self.params.two_stage_downsampling {
                self.downsampler
                    .downsample_into(scan_sensor, insert_voxel_m, &mut insert);
            }
            self.add_to_map(&insert, &registered.pose);
        }
        self.source_buffer = source;
        self.insert_buffer = insert;
        registered
    }

    /// How many points the last registered scan had after downsampling (the ICP source).
    pub fn last_source_len(&self) -> usize {
        self.source_buffer.len()
    }

    fn align_to_map<T: NearestNeighbours<D> + Sync>(
        &self,
        source: &[Point<D>],
        target: &T,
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

    fn is_keyframe(&self, pose: &Rigid<D>) -> bool {
        match &self.last_keyframe {
            None => true,
            Some(last) => {
                let moved = last.between(pose);
                moved.translation.norm() >= self.params.keyframe_translation_m
                    || moved.rotation_angle() >= self.params.keyframe_rotation_rad
            }
        }
    }

    /// Adds the (already downsampled) scan at `pose`, prunes far voxels, rebuilds the target.
    fn add_to_map(&mut self, insert_sensor: &[Point<D>], pose: &Rigid<D>) {
        let points_world = pose.transform_points(insert_sensor);
        self.map.add_points(&points_world);
        self.map
            .remove_far(&pose.translation, self.params.local_map_radius_m);
        if self.params.neighbour_search == NeighbourSearch::KdTree {
            self.target = Some(KdTarget::new(self.map.points()));
        }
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
