//! The loop-closing configuration: one struct, one naming scheme, used by the 2D run
//! (`[loop_closure]`) and by KITTI (`[kitti.loop_closure]`, other defaults).

use crate::graph::OptimizerConfig;
use serde::{Deserialize, Serialize};

pub use super::candidates::CandidateConfig;
pub use super::consistency::ConsistencyConfig;

/// Loop closing: keyframes, candidates, verification by ICP, the acceptance gate, the pose
/// graph's edges and its optimiser.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct LoopClosureConfig {
    /// Build and optimise the pose graph at all.
    pub enabled: bool,
    /// Candidate search + verification + optimisation rounds (poses improve each round).
    pub rounds: usize,
    /// Only every this-many-th place looks for proximity closures: neighbouring keyframes
    /// see the same place, so denser checks add run time, not information.
    pub proximity_stride: usize,
    /// Which scans are places that closures connect.
    pub keyframes: KeyframeConfig,
    /// Where candidates come from (indices count keyframes).
    pub candidates: CandidateConfig,
    /// How a candidate is registered.
    pub verification: VerificationConfig,
    /// When a registered candidate is accepted.
    pub gate: GateConfig,
    /// Which of a round's gated closures agree with each other (the others are rejected).
    pub consistency: ConsistencyConfig,
    /// The pose graph's edges.
    pub edges: EdgeConfig,
    /// The optimiser.
    pub optimizer: OptimizerConfig,
}

/// Keyframe selection. A scan is a keyframe when it is the first one, or when it passes any
/// enabled test against the previous keyframe (0 disables a test; with all three disabled
/// every scan is a keyframe).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct KeyframeConfig {
    /// Moved at least this far along the track (m) ...
    pub translation_m: f64,
    /// ... or turned at least this much (rad) ...
    pub rotation_rad: f64,
    /// ... or at least this many scans later.
    pub every_frames: usize,
}

/// Verification: the newer place's points (source) are aligned by ICP to the older place's
/// points (target, in the older place's frame), from the current relative estimate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct VerificationConfig {
    /// 2D: the target is a submap of this many keyframes either side of the older one.
    pub submap_half_width: usize,
    /// 2D: the source too is a submap, keyframes `newer ± source_half_width` (0 = its scan
    /// alone). More of the place seen from the second pass overlaps the first pass's submap.
    pub source_half_width: usize,
    /// 2D: voxel size (m) of submaps and sources (KITTI's keyframes are downsampled by the
    /// registration's voxels instead).
    pub voxel_m: f64,
    /// Coarse ICP gate (m), before the fine stage.
    pub coarse_gate_m: f64,
    /// Most iterations of the coarse ICP (0 = no coarse stage). From a metre off,
    /// point-to-point ICP can need 60–90 to slide into place, but allowing 100 in 2D also let
    /// wrong corridor slides pass (measured: ACES optimised 0.050 m instead of 0.045, Intel
    /// worse), so a slow slide is rejected.
    pub coarse_max_iterations: usize,
    /// The coarse ICP uses every this-many-th source point (1 = all).
    pub coarse_source_stride: usize,
    /// Fine ICP gate (m); the acceptance tests use it.
    pub fine_gate_m: f64,
    /// Most iterations of the fine ICP.
    pub fine_max_iterations: usize,
    /// 2D, wide candidates (beyond `[candidates] radius_m`): the correlative search that
    /// seeds their ICP covers the candidate's grown radius in translation and this half-width
    /// (rad) in rotation: drift that moved two views of a place metres apart also turned
    /// them, beyond the reach of ICP from the prior.
    pub wide_window_rad: f64,
    /// 2D, wide candidates: angle step (rad) of the search (ICP refines what lies between).
    pub wide_angular_step_rad: f64,
    /// 2D, wide candidates: cell size (m) of the search's likelihood field (its translation
    /// step; ICP refines what lies between).
    pub wide_cell_m: f64,
    /// 2D, wide candidates: verified only when no pose of the search a metre or more from its
    /// best one scores this fraction of the best score or more (1 = no check): two doors or
    /// pillars alike, metres apart, fit a view equally well, and then the best is chance.
    pub wide_max_runner_up_ratio: f64,
    /// 2D, wide candidates: the search returns no seed (the candidate is rejected without ICP)
    /// when no pose of its window reaches this mean likelihood (0..1), and prunes every block
    /// of poses whose bound is below it (0 = no floor): most wide candidates are two
    /// different places, and without a floor the branch and bound must still find their best
    /// poor fit.
    pub wide_min_score: f64,
}

/// The acceptance gate on the fine ICP's result.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct GateConfig {
    /// Accept only when at least this fraction of the source lies within the fine gate ...
    pub min_inlier_fraction: f64,
    /// ... with at most this inlier RMS residual (m) ...
    pub max_inlier_rmse_m: f64,
    /// ... and the registration moved the prior by at most this distance (m) ...
    pub max_correction_m: f64,
    /// ... and this angle (rad; π = no limit).
    pub max_correction_rad: f64,
}

/// The pose graph's edges: the odometry chain between consecutive nodes and the closures.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct EdgeConfig {
    /// Standard deviation (m) of chain edges' translation (2D: between keyframes; KITTI:
    /// between frames).
    pub odometry_sigma_m: f64,
    /// Standard deviation (rad) of chain edges' rotation.
    pub odometry_sigma_rad: f64,
    /// Standard deviation (m) of loop-closure edges' translation.
    pub closure_sigma_m: f64,
    /// Standard deviation (rad) of loop-closure edges' rotation.
    pub closure_sigma_rad: f64,
    /// Cauchy kernel width on loop-closure edges, in units of their standard deviation.
    pub closure_kernel_width: f64,
    /// Each round first optimises with the closures' kernel this many times wider (1 = off),
    /// then with `closure_kernel_width`: from the drifted ICP track a correct closure can be
    /// a metre (30σ) off, where the narrow kernel alone would treat it as an outlier and
    /// let the odometry chain win.
    pub closure_kernel_widening: f64,
    /// 2D: also constrain consecutive keyframes by the wheel odometry (a second edge beside
    /// ICP's), as the front-end predicted with it: through its online calibration. On by
    /// default for the translation only (`wheel_sigma_rad` 1 rad): the wheels measure the
    /// distance driven independently of the scans, which slide along walls and repeat
    /// their seed where the map is thin, while their heading is what Intel's and MIT
    /// CSAIL's odometry gets wrong. Measured with scripts/bench_perturbed.sh (session 18):
    /// simulations 0.179 → 0.173 m, none worse; ACES relations 0.0438 → 0.0435 m; Intel
    /// 0.069 → 0.070 m, MIT CSAIL 0.191 → 0.193 m (within their spread).
    pub wheel_odometry_edges: bool,
    /// 2D: standard deviation (m) of wheel-odometry edges' translation.
    pub wheel_sigma_m: f64,
    /// 2D: standard deviation (rad) of wheel-odometry edges' rotation (1 rad: the heading
    /// is left to the scans; heading edges of 0.01 rad, translation 1 m, made edmonton-s1
    /// 0.583 → 0.649 m in one run).
    pub wheel_sigma_rad: f64,
    /// 2D: Cauchy kernel width on wheel-odometry edges, in units of their standard deviation.
    pub wheel_kernel_width: f64,
    /// 2D: place the scans between keyframes by wheel odometry rather than by ICP: over a
    /// few decimetres odometry is the smoother of the two (on ACES's short relations: 3.7 cm
    /// vs 4.5 cm mean error).
    pub wheel_offsets_between_keyframes: bool,
    /// Shape each closure's translation information by the surface normals its registration
    /// met (`closure_sigma_m` where walls face every way, none along a corridor's length):
    /// point-to-point ICP slides along walls, so an aliased corridor closure would otherwise
    /// assert its seed's position along the corridor with full weight. On in 2D (measured
    /// with scripts/bench_perturbed.sh, session 15: Intel 0.074 → 0.069 m, MIT CSAIL 0.206 →
    /// 0.200 m, ACES relations 0.0440 → 0.0439 m, no simulation worse by more than 2 mm);
    /// off for KITTI, where it was not measured (the shared KITTI runs, 16 and 10 frames, close
    /// no loop).
    pub closure_information_from_normals: bool,
    /// 2D: shape each chain edge's translation information by the newer keyframe scan's own
    /// walls the same way (`odometry_sigma_m` across walls facing every way, 10× that along
    /// a corridor): the front-end's point-to-point ICP slides along walls as well, so its
    /// step along a corridor is the seed's, and the wheels' edges (`wheel_odometry_edges`)
    /// and the closures should set it instead.
    pub chain_information_from_normals: bool,
    /// 2D: scale each chain edge's rotation deviation (`odometry_sigma_rad`) by how well the
    /// front-end's registrations over that edge fit: the worst inlier RMS residual of its
    /// scans over the run's median, clamped to [1 / this, this] (1 = off; a scan that fell
    /// back to the prediction counts as the worst). A scan that fits its map badly (a fast
    /// turn, clutter, a thin map) is the one whose heading is least sure.
    pub chain_rotation_fit_spread: f64,
}

impl Default for LoopClosureConfig {
    /// The 2D defaults.
    fn default() -> Self {
        Self {
            enabled: true,
            rounds: 2,
            proximity_stride: 3,
            keyframes: KeyframeConfig {
                translation_m: 0.3,
                rotation_rad: 0.2,
                every_frames: 0,
            },
            candidates: CandidateConfig {
                interval: 10,
                radius_m: 2.0,
                min_index_gap: 30,
                max_per_pose: 2,
                radius_per_m: 0.03,
                max_radius_m: 4.0,
                wide_max_per_pose: 0,
                wide_spacing_m: 1.0,
            },
            verification: VerificationConfig::default(),
            gate: GateConfig::default(),
            consistency: ConsistencyConfig::default(),
            edges: EdgeConfig::default(),
            optimizer: OptimizerConfig::default(),
        }
    }
}

impl LoopClosureConfig {
    /// KITTI's defaults: off; every 10th frame a keyframe, proximity candidates within 10 m
    /// verified by one ICP stage against the keyframe's own scan, the chain over every frame.
    pub fn kitti() -> Self {
        Self {
            enabled: false,
            rounds: 1,
            proximity_stride: 1,
            keyframes: KeyframeConfig {
                translation_m: 0.0,
                rotation_rad: 0.0,
                every_frames: 10,
            },
            candidates: CandidateConfig {
                interval: 0,
                radius_m: 10.0,
                min_index_gap: 10,
                max_per_pose: 1,
                radius_per_m: 0.0,
                max_radius_m: 10.0,
                ..CandidateConfig::default()
            },
            verification: VerificationConfig {
                submap_half_width: 0,
                source_half_width: 0,
                voxel_m: 0.0,
                coarse_gate_m: 0.0,
                coarse_max_iterations: 0,
                coarse_source_stride: 1,
                fine_gate_m: 2.0,
                fine_max_iterations: 100,
                ..VerificationConfig::default()
            },
            gate: GateConfig {
                min_inlier_fraction: 0.6,
                max_inlier_rmse_m: 0.5,
                max_correction_m: 5.0,
                max_correction_rad: std::f64::consts::PI,
            },
            consistency: ConsistencyConfig::default(),
            edges: EdgeConfig {
                odometry_sigma_m: 0.05,
                odometry_sigma_rad: 0.002,
                closure_sigma_m: 0.1,
                closure_sigma_rad: 0.005,
                closure_kernel_width: 3.0,
                closure_kernel_widening: 1.0,
                // Not measured on KITTI (the shared runs close no loop): its closures keep
                // the isotropic information.
                closure_information_from_normals: false,
                // No wheels: the KITTI graph has the chain and the closures only.
                wheel_odometry_edges: false,
                ..EdgeConfig::default()
            },
            optimizer: OptimizerConfig::default(),
        }
    }
}

impl Default for KeyframeConfig {
    fn default() -> Self {
        LoopClosureConfig::default().keyframes
    }
}

impl Default for VerificationConfig {
    fn default() -> Self {
        Self {
            submap_half_width: 4,
            source_half_width: 1,
            voxel_m: 0.05,
            coarse_gate_m: 1.0,
            coarse_max_iterations: 30,
            coarse_source_stride: 3,
            fine_gate_m: 0.15,
            fine_max_iterations: 30,
            wide_window_rad: 0.5,
            wide_angular_step_rad: 0.02,
            wide_cell_m: 0.1,
            wide_max_runner_up_ratio: 0.87,
            wide_min_score: 0.5,
        }
    }
}

impl Default for GateConfig {
    fn default() -> Self {
        Self {
            min_inlier_fraction: 0.6,
            max_inlier_rmse_m: 0.06,
            max_correction_m: 1.5,
            max_correction_rad: 0.4,
        }
    }
}

impl Default for EdgeConfig {
    fn default() -> Self {
        Self {
            odometry_sigma_m: 0.02,
            odometry_sigma_rad: 0.005,
            closure_sigma_m: 0.03,
            closure_sigma_rad: 0.01,
            closure_kernel_width: 3.0,
            closure_kernel_widening: 10.0,
            wheel_odometry_edges: true,
            wheel_sigma_m: 0.05,
            wheel_sigma_rad: 1.0,
            wheel_kernel_width: 1.0,
            wheel_offsets_between_keyframes: false,
            closure_information_from_normals: true,
            chain_information_from_normals: false,
            chain_rotation_fit_spread: 1.0,
        }
    }
}
