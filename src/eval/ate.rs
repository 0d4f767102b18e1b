//! Absolute trajectory error (ATE) and relative pose error (RPE) of an estimated trajectory
//! against a ground truth, in 3D (planar trajectories are the z = 0 case).
//!
//! - Association: each estimated pose (in time order) is paired with the ground-truth pose of
//!   nearest stamp if |Δt| ≤ `max_time_diff_s` (default 0.01 s, evo's default `t_max_diff`);
//!   as in evo, two estimated poses may pair with the same ground-truth pose.
//! - ATE: RMSE of ‖T_gt_est · p_est − p_gt‖ over the pairs after the rigid (no scale)
//!   least-squares alignment `T_gt_est` of the positions (Kabsch / Umeyama without scale,
//!   [`crate::matching::kabsch::kabsch`]).
//! - RPE (delta = 1 pair, evo's `--delta 1 --delta_unit f`): for consecutive pairs k, k+1,
//!   E = (gt_k⁻¹ gt_k+1)⁻¹ (est_k⁻¹ est_k+1); RMSE of ‖trans(E)‖ (m) and of the rotation angle
//!   of E (deg). Independent of the alignment.

use crate::base::time_index::TimeIndex;
use crate::base::tum::StampedPose;
use crate::geometry::{Point, Rigid3};
use crate::matching::kabsch::kabsch;

/// Association settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AteParams {
    /// Largest |t_est − t_gt| (s) for a pair.
    pub max_time_diff_s: f64,
}

impl Default for AteParams {
    fn default() -> Self {
        Self {
            max_time_diff_s: 0.01,
        }
    }
}

/// JSON keys: `matched`, `ate_rmse_m`, `rpe_trans_rmse_m`, `rpe_rot_rmse_deg`. NaN (JSON
/// `null`) when there are too few pairs (ATE needs 1, RPE 2).
#[derive(Clone, Debug, serde::Serialize)]
pub struct AteReport {
    pub matched: usize,
    pub ate_rmse_m: f64,
    pub rpe_trans_rmse_m: f64,
    pub rpe_rot_rmse_deg: f64,
    /// The alignment applied to the estimate (`T_gt_est`).
    #[serde(skip)]
    pub t_gt_est: Rigid3,
    /// (ground-truth index, estimate index) of each pair, in estimate time order.
    #[serde(skip)]
    pub pairs: Vec<(usize, usize)>,
}

/// [`evaluate_with`] with the default association (0.01 s).
pub fn evaluate(gt: &[StampedPose], est: &[StampedPose]) -> AteReport {
    evaluate_with(gt, est, &AteParams::default())
}

pub fn evaluate_with(gt: &[StampedPose], est: &[StampedPose], params: &AteParams) -> AteReport {
    let pairs = associate(gt, est, params.max_time_diff_s);
    let gt_positions: Vec<Point<3>> = pairs.iter().map(|&(g, _)| gt[g].pose.translation).collect();
    let est_positions: Vec<Point<3>> = pairs
        .iter()
        .map(|&(_, e)| est[e].pose.translation)
        .collect();
    let t_gt_est = kabsch(&est_positions, &gt_positions).unwrap_or_default();
    let ate_sq: Vec<f64> = est_positions
        .iter()
        .zip(&gt_positions)
        .map(|(e, g)| (t_gt_est.transform_point(e) - g).norm_squared())
        .collect();

    let mut rpe_trans_sq = Vec::with_capacity(pairs.len());
    let mut rpe_rot_sq = Vec::with_capacity(pairs.len());
    for w in pairs.windows(2) {
        let (g0, e0) = w[0];
        let (g1, e1) = w[1];
        let gt_motion = gt[g0].pose.between(&gt[g1].pose);
        let est_motion = est[e0].pose.between(&est[e1].pose);
        let error = gt_motion.between(&est_motion);
        rpe_trans_sq.push(error.translation.norm_squared());
        rpe_rot_sq.push(error.rotation_angle().to_degrees().powi(2));
    }
    AteReport {
        matched: pairs.len(),
        ate_rmse_m: rms(&ate_sq),
        rpe_trans_rmse_m: rms(&rpe_trans_sq),
        rpe_rot_rmse_deg: rms(&rpe_rot_sq),
        t_gt_est,
        pairs,
    }
}

/// (gt index, est index) pairs: each estimated pose, in time order, with the nearest
/// ground-truth stamp within `max_diff_s`.
pub fn associate(gt: &[StampedPose], est: &[StampedPose], max_diff_s: f64) -> Vec<(usize, usize)> {
    let index = TimeIndex::new(gt.iter().map(|p| p.time_s));
    let mut est_order: Vec<usize> = (0..est.len()).collect();
    est_order.sort_by(|&a, &b| est[a].time_s.total_cmp(&est[b].time_s));
    est_order
        .into_iter()
        .filter_map(|e| index.nearest(est[e].time_s, max_diff_s).map(|g| (g, e)))
        .collect()
}

/// sqrt(mean of squared values), NaN for none.
fn rms(squares: &[f64]) -> f64 {
    if squares.is_empty() {
        f64::NAN
    } else {
        (squares.iter().sum::<f64>() / squares.len() as f64).sqrt()
    }
}

/// The human-readable summary printed by `gridslam eval ate` without `--json`.
pub fn format_table(report: &AteReport) -> String {
    format!(
        "pairs matched:    {}\n\
         ATE RMSE:         {:.4} m\n\
         RPE trans RMSE:   {:.4} m\n\
         RPE rot RMSE:     {:.4} deg\n",
        report.matched, report.ate_rmse_m, report.rpe_trans_rmse_m, report.rpe_rot_rmse_deg
    )
}
