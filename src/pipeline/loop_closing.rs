//! Loop closing for the 2D pipeline: pick keyframes, propose candidates (fixed-interval and
//! proximity, from `graph::loop_closure`), verify each by ICP against a local submap, and keep
//! only those that pass as robust-kernel edges of the pose graph.

use crate::geometry::{Point, Rigid2};
use crate::matching::icp::{IcpParams, KdTarget, RobustKernel, align};
use crate::matching::voxel::voxel_downsample;
use serde::{Deserialize, Serialize};

/// Loop-closure parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct LoopClosureConfig {
    /// Build and optimise the pose graph at all.
    pub enabled: bool,
    /// Graph nodes are keyframes at least this far apart along the ICP track (m) ...
    pub keyframe_translation_m: f64,
    /// ... or this much turned (rad); scans in between follow their keyframe rigidly.
    pub keyframe_rotation_rad: f64,
    /// Fixed-interval closures: every K keyframes, against the keyframe K back (0 = off).
    pub fixed_interval_k: usize,
    /// Proximity closures: keyframes within this distance (m) ...
    pub proximity_radius_m: f64,
    /// ... and more than this many keyframes apart.
    pub proximity_min_separation: usize,
    /// At most this many proximity candidates per keyframe (nearest first).
    pub proximity_max_per_keyframe: usize,
    /// The submap a candidate is matched against: this many keyframes either side of the target.
    pub submap_half_width: usize,
    /// Voxel size (m) of submaps and sources.
    pub voxel_m: f64,
    /// Coarse ICP gate (m), then the fine one.
    pub coarse_gate_m: f64,
    /// Fine ICP gate (m); the acceptance tests use it.
    pub fine_gate_m: f64,
    /// Accept only when at least this fraction of the scan lies within the fine gate ...
    pub min_inlier_fraction: f64,
    /// ... with at most this inlier RMS residual (m) ...
    pub max_inlier_rmse_m: f64,
    /// ... and the result agrees with the prior to within this distance (m) ...
    pub max_prior_deviation_m: f64,
    /// ... and this angle (rad).
    pub max_prior_deviation_rad: f64,
    /// Standard deviation (m) of odometry (consecutive keyframe) edges' translation.
    pub odometry_sigma_m: f64,
    /// Standard deviation (rad) of odometry edges' rotation.
    pub odometry_sigma_rad: f64,
    /// Standard deviation (m) of loop-closure edges' translation.
    pub closure_sigma_m: f64,
    /// Standard deviation (rad) of loop-closure edges' rotation.
    pub closure_sigma_rad: f64,
    /// Cauchy kernel width on loop-closure edges, in units of their standard deviation.
    pub closure_kernel_width: f64,
    /// Candidate search + verification + optimisation rounds (poses improve each round).
    pub rounds: usize,
}

impl Default for LoopClosureConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            keyframe_translation_m: 0.3,
            keyframe_rotation_rad: 0.2,
            fixed_interval_k: 10,
            proximity_radius_m: 2.0,
            proximity_min_separation: 30,
            proximity_max_per_keyframe: 2,
            submap_half_width: 4,
            voxel_m: 0.05,
            coarse_gate_m: 1.0,
            fine_gate_m: 0.15,
            min_inlier_fraction: 0.6,
            max_inlier_rmse_m: 0.06,
            max_prior_deviation_m: 1.5,
            max_prior_deviation_rad: 0.4,
            odometry_sigma_m: 0.02,
            odometry_sigma_rad: 0.005,
            closure_sigma_m: 0.03,
            closure_sigma_rad: 0.01,
            closure_kernel_width: 3.0,
            rounds: 3,
        }
    }
}

/// Indices of keyframe scans: the first scan, then every scan that moved far enough from the
/// previous keyframe.
pub fn select_keyframes(poses: &[Rigid2], config: &LoopClosureConfig) -> Vec<usize> {
    let mut keyframes = Vec::new();
    for (i, pose) in poses.iter().enumerate() {
        let keep = keyframes.last().is_none_or(|&k: &usize| {
            let moved = poses[k].between(pose);
            moved.translation.norm() >= config.keyframe_translation_m
                || moved.rotation_angle() >= config.keyframe_rotation_rad
        });
        if keep {
            keyframes.push(i);
        }
    }
    keyframes
}

/// A verified relative pose between two keyframes.
#[derive(Clone, Copy, Debug)]
pub struct VerifiedClosure {
    /// Keyframe positions (indices into the keyframe list).
    pub from: usize,
    pub to: usize,
    /// `T_from_to` measured by ICP.
    pub t_from_to: Rigid2,
    pub inlier_fraction: f64,
    pub inlier_rmse_m: f64,
}

/// Verifies the candidate "keyframe `to` seen from keyframe `from`" by ICP: the scan of `to`
/// (source) is aligned to a submap around `from` (target, in `from`'s frame), starting from the
/// current relative estimate. Returns the closure if every acceptance test passes.
pub fn verify_candidate(
    scans_robot: &[Vec<Point<2>>],
    keyframe_scans: &[usize],
    keyframe_poses: &[Rigid2],
    from: usize,
    to: usize,
    config: &LoopClosureConfig,
) -> Option<VerifiedClosure> {
    let target = submap_around(scans_robot, keyframe_scans, keyframe_poses, from, config);
    if target.len() < 10 {
        return None;
    }
    let source = voxel_downsample(&scans_robot[keyframe_scans[to]], config.voxel_m);
    if source.len() < 10 {
        return None;
    }
    let prior = keyframe_poses[from].between(&keyframe_poses[to]);
    let coarse = IcpParams {
        max_iterations: 30,
        max_correspondence_m: config.coarse_gate_m,
        kernel: RobustKernel::GemanMcClure,
        ..IcpParams::default()
    };
    let fine = IcpParams {
        max_correspondence_m: config.fine_gate_m,
        ..coarse
    };
    let r1 = align(&source, &target, &prior, &coarse);
    let r2 = align(&source, &target, &r1.transform, &fine);
    let deviation = prior.between(&r2.transform);
    let accepted = r2.inlier_fraction >= config.min_inlier_fraction
        && r2.inlier_rmse_m <= config.max_inlier_rmse_m
        && deviation.translation.norm() <= config.max_prior_deviation_m
        && deviation.rotation_angle() <= config.max_prior_deviation_rad;
    accepted.then_some(VerifiedClosure {
        from,
        to,
        t_from_to: r2.transform,
        inlier_fraction: r2.inlier_fraction,
        inlier_rmse_m: r2.inlier_rmse_m,
    })
}

/// The scans of keyframes `center ± submap_half_width`, in keyframe `center`'s frame.
fn submap_around(
    scans_robot: &[Vec<Point<2>>],
    keyframe_scans: &[usize],
    keyframe_poses: &[Rigid2],
    center: usize,
    config: &LoopClosureConfig,
) -> KdTarget<2> {
    let lo = center.saturating_sub(config.submap_half_width);
    let hi = (center + config.submap_half_width).min(keyframe_scans.len() - 1);
    let t_center_world = keyframe_poses[center].inverse();
    let mut points = Vec::new();
    for k in lo..=hi {
        let t_center_k = t_center_world.compose(&keyframe_poses[k]);
        points.extend(scans_robot[keyframe_scans[k]].iter().map(|p| t_center_k.transform_point(p)));
    }
    KdTarget::new(voxel_downsample(&points, config.voxel_m))
}

/// Poses of every scan from optimised keyframe poses: each scan keeps its ICP offset to the
/// keyframe at or before it.
pub fn propagate_to_scans(icp_poses: &[Rigid2], keyframe_scans: &[usize], keyframe_optimized: &[Rigid2]) -> Vec<Rigid2> {
    let mut out = Vec::with_capacity(icp_poses.len());
    let mut k = 0;
    for (i, pose) in icp_poses.iter().enumerate() {
        while k + 1 < keyframe_scans.len() && keyframe_scans[k + 1] <= i {
            k += 1;
        }
        let offset = icp_poses[keyframe_scans[k]].between(pose);
        out.push(keyframe_optimized[k].compose(&offset));
    }
    out
}
