//! What a KITTI run writes: the `--json` summary, `report.json`, poses, TUM, map files.

use crate::base::atomic::write_json;
use crate::base::out_dir::OutputDir;
use crate::base::tum::{StampedPose, write_tum};
use crate::dataset::kitti::{self};
use crate::error::Result;
use crate::eval::kitti::{FrameError, OdometryMetric};
use crate::geometry::Point;

use super::*;
use crate::loop_closing::ClosureAttempt;
use crate::maps::bev::render_bev;
use crate::outputs::ply::write_ply_binary;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The `--json` summary (and the head of `report.json`).
#[derive(Clone, Debug, Serialize)]
pub struct KittiSummary {
    pub frames: usize,
    pub first_frame: usize,
    pub last_frame: usize,
    /// Mean registration time per frame (s), excluding reading the file.
    pub seconds_per_frame: f64,
    pub load_seconds_per_frame: f64,
    pub non_finite_points_dropped: usize,
    pub fallback_frames: usize,
    /// Accepted loop closures, when loop closing ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loop_closures: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rpe_trans_mean_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rpe_trans_mean_percent: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rpe_rot_mean_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drift_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drift_percent: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t_rel_percent: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r_rel_deg_per_100m: Option<f64>,
    /// The output folder, when one was written.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub out: Option<PathBuf>,
}

impl KittiRun {
    pub fn summary(&self, out: Option<PathBuf>) -> KittiSummary {
        let eval = self.evaluation.as_ref();
        let official = eval.and_then(|e| e.official.as_ref());
        KittiSummary {
            frames: self.frames.len(),
            first_frame: self.frames.first().copied().unwrap_or(0),
            last_frame: self.frames.last().copied().unwrap_or(0),
            seconds_per_frame: self.seconds_per_frame,
            load_seconds_per_frame: self.load_seconds_per_frame,
            non_finite_points_dropped: self.non_finite_dropped,
            fallback_frames: self
                .stats
                .iter()
                .filter(|s| s.registration.fallback)
                .count(),
            loop_closures: self.loop_closure.as_ref().map(|l| l.accepted),
            rpe_trans_mean_m: eval.map(|e| e.run.rpe_trans_mean_m),
            rpe_trans_mean_percent: eval.map(|e| e.run.rpe_trans_mean_percent),
            rpe_rot_mean_deg: eval.map(|e| e.run.rpe_rot_mean_deg),
            drift_m: eval.map(|e| e.run.drift_m),
            drift_percent: eval.map(|e| e.run.drift_percent),
            t_rel_percent: official.map(|m| m.t_rel_percent),
            r_rel_deg_per_100m: official.map(|m| m.r_rel_deg_per_100m),
            out,
        }
    }
}

/// `report.json`.
#[derive(Serialize)]
struct KittiReport<'a> {
    summary: KittiSummary,
    sequence_dir: &'a Path,
    poses_frame: &'static str,
    map_ply_format: &'static str,
    map_points: usize,
    official_metric: Option<&'a OdometryMetric>,
    frame_errors: Option<&'a [FrameError]>,
    loop_closure: Option<&'a LoopClosureReport>,
    /// Every verified loop candidate (frame indices), when loop closing ran.
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    loop_closure_attempts: &'a [ClosureAttempt],
    per_frame: &'a [FrameStats],
    config: &'a KittiConfig,
}

/// Writes `poses.txt`, `trajectory.tum`, `map_bev.png`, `map.ply` and `report.json` into a
/// folder that appears at `out` only when all are written.
pub fn write_outputs(
    run: &KittiRun,
    seq_dir: &Path,
    config: &KittiConfig,
    out: &Path,
) -> Result<PathBuf> {
    let dir = OutputDir::create(out, &[seq_dir])?;
    let output_poses = run.output_poses();
    kitti::write_poses(&dir.file("poses.txt"), &output_poses)?;
    let stamped: Vec<StampedPose> = run
        .times_s
        .iter()
        .zip(&output_poses)
        .map(|(&time_s, &pose)| StampedPose { time_s, pose })
        .collect();
    write_tum(&dir.file("trajectory.tum"), &stamped)?;
    let trajectory: Vec<Point<3>> = run.poses_velo.iter().map(|p| p.translation).collect();
    render_bev(&run.map_points, &trajectory, &config.bev).write_png(&dir.file("map_bev.png"))?;
    let first = run.frames.first().copied().unwrap_or(0);
    write_ply_binary(
        &dir.file("map.ply"),
        &run.map_points,
        &format!("gridslam KITTI map, metres, Velodyne frame of frame {first} (z up)"),
    )?;
    let report = KittiReport {
        summary: run.summary(Some(out.to_path_buf())),
        sequence_dir: seq_dir,
        poses_frame: if run.tr.is_some() {
            "cam0 (Tr * T_velo * Tr^-1), world = cam0 of the first frame"
        } else {
            "velodyne, world = velodyne of the first frame (no calibration)"
        },
        map_ply_format: "binary_little_endian 1.0, float32 x y z, velodyne world frame",
        map_points: run.map_points.len(),
        official_metric: run.evaluation.as_ref().and_then(|e| e.official.as_ref()),
        frame_errors: run.evaluation.as_ref().map(|e| &e.frame_errors[..]),
        loop_closure: run.loop_closure.as_ref(),
        loop_closure_attempts: &run.loop_closure_attempts,
        per_frame: &run.stats,
        config,
    };
    write_json(&dir.file("report.json"), &report)?;
    dir.commit()
}
