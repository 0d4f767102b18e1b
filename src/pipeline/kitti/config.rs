//! KITTI settings (`[kitti]` of the configuration). Defaults follow KISS-ICP's KITTI
//! configuration.

use crate::dataset::kitti::KITTI_VERTICAL_ANGLE_OFFSET_DEG;

use crate::loop_closing::LoopClosureConfig;
use crate::maps::bev::BevParams;
use crate::matching::{
    CorrelativeParams, GateParams, IcpParams, KeyframeParams, NeighbourSearch, PlausibilityParams,
    RegistrationParams, RetryParams, RobustKernel, ScanToMapParams, VoxelParams,
};
use serde::{Deserialize, Serialize};

/// KITTI odometry settings. Defaults follow KISS-ICP's KITTI configuration (max range 100 m,
/// voxel 1 m, 20 points per voxel, initial σ 2 m, min motion 0.1 m).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct KittiConfig {
    /// Apply KISS-ICP's vertical-angle correction to every scan as it is read.
    pub vertical_correction: bool,
    /// The correction (deg): each point's elevation is raised by this much.
    pub vertical_correction_deg: f64,
    /// Points closer than this to the sensor are dropped before registration (m).
    pub min_range_m: f64,
    /// Points farther than this from the sensor are dropped before registration (m).
    pub max_range_m: f64,
    /// The scan-to-map registration (the same generic core as 2D, instantiated for 3D).
    pub registration: ScanToMapParams,
    /// Voxel size (m) of the global map written to `map.ply` / `map_bev.png`.
    pub output_map_voxel_m: f64,
    /// The bird's-eye view.
    pub bev: BevParams,
    /// The optional SE(3) pose graph with proximity loop closures (the same loop closing
    /// as 2D, with KITTI defaults: see [`LoopClosureConfig::kitti`]).
    pub loop_closure: LoopClosureConfig,
}

impl Default for KittiConfig {
    fn default() -> Self {
        let max_range_m = 100.0;
        let map_voxel_m = max_range_m / 100.0;
        let max_points_per_voxel = 20;
        Self {
            vertical_correction: true,
            vertical_correction_deg: KITTI_VERTICAL_ANGLE_OFFSET_DEG,
            min_range_m: 0.0,
            max_range_m,
            registration: ScanToMapParams {
                neighbour_search: NeighbourSearch::KdTree,
                voxels: VoxelParams {
                    map_voxel_m,
                    // KISS-ICP: registration points on a 1.5-voxel grid, map points on 0.5.
                    scan_voxel_m: 1.5 * map_voxel_m,
                    insert_voxel_fraction: 0.5,
                    two_stage_downsampling: true,
                    max_points_per_voxel,
                    map_min_point_spacing_m: (map_voxel_m * map_voxel_m
                        / max_points_per_voxel as f64)
                        .sqrt(),
                    local_map_radius_m: max_range_m,
                    // KISS-ICP keeps the whole map within range.
                    max_age_keyframes: 0,
                    max_age_m: 0.0,
                },
                // Every scan joins the map.
                keyframes: KeyframeParams {
                    translation_m: 0.0,
                    rotation_rad: 0.0,
                    full_rebuild_keyframes: 1,
                },
                registration: RegistrationParams {
                    min_translation_m: 0.0,
                    min_rotation_rad: 0.0,
                    // Constant-velocity predictions carry no independent measurement.
                    translation_prior_weight: 0.0,
                    translation_prior_half_weight_m: 0.0,
                    refine_threshold_m: 0.0,
                    refine_gate_ratio: 0.0,
                    // First ICP on every 8th point: on 01 frame 1 (no velocity yet, highway
                    // speed) the slide to the basin took 75 full iterations, a third of the run.
                    sparse_stage_stride: 8,
                },
                retry: RetryParams {
                    inlier_fraction: 0.0,
                    yaw_step_rad: 0.04,
                    yaw_steps: 3,
                    greedy: false,
                    gate_m: 0.0,
                },
                // The correlative search is 2D only.
                correlative: CorrelativeParams {
                    enabled: false,
                    ..CorrelativeParams::default()
                },
                gate: GateParams {
                    // Our gate is 3σ: KISS-ICP's initial σ = 2 m.
                    initial_threshold_m: 3.0 * 2.0,
                    min_threshold_m: 0.0,
                    max_threshold_m: 1.5,
                    min_motion_m: 0.1,
                    max_range_m,
                },
                // Only absurd results fall back to the prediction.
                plausibility: PlausibilityParams {
                    min_inlier_fraction: 0.05,
                    // KISS-ICP: every frame joins the map.
                    unmatched_scans_join_map: true,
                    max_correction_m: 10.0,
                    max_correction_rad: 0.5,
                },
                icp: IcpParams {
                    max_iterations: 500,
                    max_correspondence_m: 6.0,
                    kernel: RobustKernel::GemanMcClure,
                    kernel_scale_fraction: 1.0 / 3.0,
                    convergence_translation_m: 1e-4,
                    convergence_rotation_rad: 1e-4,
                    // 512-point chunks merged in order; one thread by default: on the shared
                    // 2-core machine, spawning threads per iteration did not pay (20-run
                    // medians 0.0115 vs 0.0094 s/frame on 00). `threads = 0` uses every core;
                    // the result is the same bit for bit.
                    parallel_chunk_points: 512,
                    threads: 1,
                    // Exact: a search is skipped only when its answer cannot have changed.
                    reuse_correspondences: true,
                    // 2D only (normals from the beam order).
                    point_to_line: false,
                    line_along_fraction: 0.0,
                },
            },
            output_map_voxel_m: 0.5,
            bev: BevParams {
                metres_per_pixel: 0.5,
                ..BevParams::default()
            },
            loop_closure: LoopClosureConfig::kitti(),
        }
    }
}
