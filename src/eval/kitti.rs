//! KITTI odometry metrics: per-frame relative pose errors, end-point drift, and the official
//! benchmark metric of the devkit's `evaluate_odometry.cpp` (t_rel in %, r_rel in deg/100 m
//! over 100–800 m segments).
//!
//! All functions take two equally long pose lists `T_world_sensor` (ground truth and estimate,
//! any common sensor frame and any world frames: only relative motions are compared).

use crate::error::{Error, Result};
use crate::geometry::Rigid3;
use serde::Serialize;

/// Segment lengths (m) of the official metric.
pub const SEGMENT_LENGTHS_M: [f64; 8] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0];

/// Segments start every this many frames (one second at 10 Hz), as in the devkit.
pub const SEGMENT_STEP_FRAMES: usize = 10;

/// The error of one frame-to-frame motion (frame i → i + 1).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct FrameError {
    /// ‖translation of `ΔT_gt⁻¹ · ΔT_est`‖ (m).
    pub trans_m: f64,
    /// `trans_m` as a percentage of the ground-truth step length (NaN for a zero step).
    pub trans_percent: f64,
    /// Rotation angle of `ΔT_gt⁻¹ · ΔT_est` (deg).
    pub rot_deg: f64,
    /// Ground-truth step length (m).
    pub gt_step_m: f64,
}

/// Per-frame errors of each consecutive pair, `gt.len() - 1` of them.
pub fn frame_errors(gt: &[Rigid3], est: &[Rigid3]) -> Vec<FrameError> {
    gt.windows(2)
        .zip(est.windows(2))
        .map(|(g, e)| {
            let delta_gt = g[0].between(&g[1]);
            let delta_est = e[0].between(&e[1]);
            let error = delta_gt.between(&delta_est);
            let trans_m = error.translation.norm();
            let gt_step_m = delta_gt.translation.norm();
            FrameError {
                trans_m,
                trans_percent: if gt_step_m > 0.0 {
                    100.0 * trans_m / gt_step_m
                } else {
                    f64::NAN
                },
                rot_deg: error.rotation_angle().to_degrees(),
                gt_step_m,
            }
        })
        .collect()
}

/// Means of the per-frame errors and the end-point drift of a run.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct RunErrors {
    /// Number of frame pairs averaged.
    pub pairs: usize,
    pub rpe_trans_mean_m: f64,
    /// Mean of the per-pair percentages (pairs with a zero ground-truth step skipped).
    pub rpe_trans_mean_percent: f64,
    pub rpe_rot_mean_deg: f64,
    /// ‖(T_gt_0⁻¹ T_gt_N).t − (T_est_0⁻¹ T_est_N).t‖ with both runs started at the same pose (m).
    pub drift_m: f64,
    /// `drift_m` over the ground-truth path length, in %.
    pub drift_percent: f64,
    /// Rotation angle between the two end poses (deg).
    pub drift_rot_deg: f64,
    /// Ground-truth path length (m).
    pub gt_path_m: f64,
}

/// Per-frame error means and drift; `None` with fewer than two poses.
pub fn run_errors(gt: &[Rigid3], est: &[Rigid3]) -> Option<RunErrors> {
    let n = gt.len().min(est.len());
    if n < 2 {
        return None;
    }
    let errors = frame_errors(&gt[..n], &est[..n]);
    let mean = |f: &dyn Fn(&FrameError) -> f64| {
        let values: Vec<f64> = errors.iter().map(f).filter(|v| v.is_finite()).collect();
        if values.is_empty() {
            f64::NAN
        } else {
            values.iter().sum::<f64>() / values.len() as f64
        }
    };
    let end_gt = gt[0].between(&gt[n - 1]);
    let end_est = est[0].between(&est[n - 1]);
    let drift_m = (end_gt.translation - end_est.translation).norm();
    let gt_path_m: f64 = errors.iter().map(|e| e.gt_step_m).sum();
    Some(RunErrors {
        pairs: errors.len(),
        rpe_trans_mean_m: mean(&|e| e.trans_m),
        rpe_trans_mean_percent: mean(&|e| e.trans_percent),
        rpe_rot_mean_deg: mean(&|e| e.rot_deg),
        drift_m,
        drift_percent: if gt_path_m > 0.0 {
            100.0 * drift_m / gt_path_m
        } else {
            f64::NAN
        },
        drift_rot_deg: end_gt.between(&end_est).rotation_angle().to_degrees(),
        gt_path_m,
    })
}

/// The errors of one segment length.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SegmentLengthErrors {
    pub length_m: f64,
    pub segments: usize,
    pub t_rel_percent: f64,
    pub r_rel_deg_per_100m: f64,
}

/// The official KITTI odometry metric.
#[derive(Clone, Debug, Serialize)]
pub struct OdometryMetric {
    /// Mean over all segments of ‖translation error‖ / length, in %.
    pub t_rel_percent: f64,
    /// Mean over all segments of rotation error / length, in deg per 100 m.
    pub r_rel_deg_per_100m: f64,
    /// Number of segments averaged.
    pub segments: usize,
    /// The same per segment length (lengths with no segment are left out).
    pub per_length: Vec<SegmentLengthErrors>,
}

/// Cumulative ground-truth path length at each frame (m), as the devkit's
/// `trajectoryDistances`.
fn trajectory_distances(poses: &[Rigid3]) -> Vec<f64> {
    crate::geometry::cumulative_distance_m(poses.iter().map(|p| p.translation))
}

/// The devkit's `calcSequenceErrors` + averaging: for every 10th first frame and every length,
/// the first frame whose path distance exceeds the length ends the segment; the error is
/// `(ΔT_est)⁻¹ · ΔT_gt`. `None` when no segment fits (path shorter than 100 m).
pub fn odometry_metric(gt: &[Rigid3], est: &[Rigid3]) -> Option<OdometryMetric> {
    let n = gt.len().min(est.len());
    let dist = trajectory_distances(&gt[..n]);
    // (sum of t_err / len, sum of r_err / len, count) per length.
    let mut sums = [(0.0f64, 0.0f64, 0usize); SEGMENT_LENGTHS_M.len()];
    for first in (0..n).step_by(SEGMENT_STEP_FRAMES) {
        for (slot, &length) in sums.iter_mut().zip(&SEGMENT_LENGTHS_M) {
            let Some(last) = (first..n).find(|&i| dist[i] > dist[first] + length) else {
                continue;
            };
            let delta_gt = gt[first].between(&gt[last]);
            let delta_est = est[first].between(&est[last]);
            let error = delta_est.between(&delta_gt);
            slot.0 += error.translation.norm() / length;
            slot.1 += error.rotation_angle() / length;
            slot.2 += 1;
        }
    }
    let segments: usize = sums.iter().map(|s| s.2).sum();
    if segments == 0 {
        return None;
    }
    let to_percent = 100.0;
    let to_deg_per_100m = 100.0 * 180.0 / std::f64::consts::PI;
    let per_length = sums
        .iter()
        .zip(&SEGMENT_LENGTHS_M)
        .filter(|(s, _)| s.2 > 0)
        .map(|(s, &length_m)| SegmentLengthErrors {
            length_m,
            segments: s.2,
            t_rel_percent: to_percent * s.0 / s.2 as f64,
            r_rel_deg_per_100m: to_deg_per_100m * s.1 / s.2 as f64,
        })
        .collect();
    Some(OdometryMetric {
        t_rel_percent: to_percent * sums.iter().map(|s| s.0).sum::<f64>() / segments as f64,
        r_rel_deg_per_100m: to_deg_per_100m * sums.iter().map(|s| s.1).sum::<f64>()
            / segments as f64,
        segments,
        per_length,
    })
}

/// What `eval kitti` prints.
#[derive(Clone, Debug, Serialize)]
pub struct EvalKittiReport {
    pub frames: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t_rel_percent: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r_rel_deg_per_100m: Option<f64>,
    pub segments: usize,
    pub per_length: Vec<SegmentLengthErrors>,
    pub rpe_trans_mean_m: f64,
    pub rpe_trans_mean_percent: f64,
    pub rpe_rot_mean_deg: f64,
    pub drift_m: f64,
    pub drift_percent: f64,
    pub gt_path_m: f64,
}

/// Scores two pose lists of equal length.
pub fn evaluate(gt: &[Rigid3], est: &[Rigid3]) -> Result<EvalKittiReport> {
    if gt.len() != est.len() {
        return Err(Error::msg(format!(
            "ground truth has {} poses but the estimate has {}: they must match line by line",
            gt.len(),
            est.len()
        )));
    }
    let run =
        run_errors(gt, est).ok_or_else(|| Error::msg("need at least two poses to evaluate"))?;
    let metric = odometry_metric(gt, est);
    Ok(EvalKittiReport {
        frames: gt.len(),
        t_rel_percent: metric.as_ref().map(|m| m.t_rel_percent),
        r_rel_deg_per_100m: metric.as_ref().map(|m| m.r_rel_deg_per_100m),
        segments: metric.as_ref().map_or(0, |m| m.segments),
        per_length: metric.map(|m| m.per_length).unwrap_or_default(),
        rpe_trans_mean_m: run.rpe_trans_mean_m,
        rpe_trans_mean_percent: run.rpe_trans_mean_percent,
        rpe_rot_mean_deg: run.rpe_rot_mean_deg,
        drift_m: run.drift_m,
        drift_percent: run.drift_percent,
        gt_path_m: run.gt_path_m,
    })
}
