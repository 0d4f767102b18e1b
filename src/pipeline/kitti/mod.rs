//! `gridslam kitti`: LiDAR odometry on a KITTI odometry sequence with the generic ICP core
//! instantiated in 3D (`ScanToMap<3>`: voxel downsampling, constant-velocity prediction,
//! point-to-point Kabsch ICP against a voxel-hashed local map, adaptive gate, Geman–McClure
//! weights), then per-frame and official KITTI errors against the ground truth.
//!
//! Frames: estimated poses are `T_world_velo` with world = the Velodyne frame of the first
//! selected frame. `poses.txt` / `trajectory.tum` hold cam0 poses `Tr · T_world_velo · Tr⁻¹`
//! when a calibration is known, Velodyne poses otherwise; `map.ply` and `map_bev.png` are in the
//! Velodyne world frame (z up).

mod config;
mod odometry;
mod report;

use crate::loop_closing::{
    self, ClosedLoops, KeyframeScan, KeyframeScans, KeyframeSelector, LoopClosureConfig,
    LoopClosureReport, odometry_chain,
};

pub use crate::outputs::results::{FrameStats, RegistrationStats};
pub use crate::outputs::results::{KittiEvaluation, KittiRun};
pub use config::KittiConfig;
pub use odometry::{KittiOdometry, OdometryStep};
pub use report::{KittiSummary, write_outputs};

use crate::dataset::kitti::{
    self, FrameRange, ScanFile, correct_vertical_angle, read_velodyne_bin_into,
};
use crate::error::{Error, Result};
use crate::eval::kitti::{RunErrors, frame_errors, odometry_metric, run_errors};
use crate::geometry::{Point, Rigid3};

use crate::graph::Se3;
use crate::matching::{VoxelDownsampler, VoxelFilter};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to run.
#[derive(Clone, Debug, Default)]
pub struct KittiRunOptions {
    /// Frames to run (all scans present when `None`).
    pub frames: Option<FrameRange>,
    /// Ground-truth cam0 poses (KITTI format, line i = frame i).
    pub gt: Option<PathBuf>,
    /// `calib.txt` with the `Tr:` line; `None` = `SEQ_DIR/calib.txt` if it exists.
    pub calib: Option<PathBuf>,
    /// Keep a global downsampled map for `map.ply` / `map_bev.png`.
    pub build_map: bool,
    pub config: KittiConfig,
    /// Where the run shows its progress (hidden by default).
    pub progress: crate::outputs::progress::Progress,
}

/// Reads the calibration: the given file, else `SEQ_DIR/calib.txt` when it exists.
fn load_calibration(seq_dir: &Path, calib: Option<&Path>) -> Result<Option<Rigid3>> {
    match calib {
        Some(path) => kitti::read_calib_tr(path).map(Some),
        None => {
            let default = seq_dir.join("calib.txt");
            if default.exists() {
                kitti::read_calib_tr(&default).map(Some)
            } else {
                Ok(None)
            }
        }
    }
}

/// Ground-truth Velodyne poses of `frames`, relative to the first one.
fn load_ground_truth(path: &Path, tr: Option<&Rigid3>, frames: &[usize]) -> Result<Vec<Rigid3>> {
    let cam = kitti::read_poses(path)?;
    let Some(tr) = tr else {
        return Err(Error::file(
            path,
            "ground-truth poses are cam0 poses: a calibration with a Tr: line is needed \
             (--calib, or calib.txt in the sequence folder)",
        ));
    };
    let last = frames.last().copied().unwrap_or(0);
    if cam.len() <= last {
        return Err(Error::file(
            path,
            format!(
                "has {} poses but frame {last} was selected (line i = frame i)",
                cam.len()
            ),
        ));
    }
    let selected: Vec<Rigid3> = frames.iter().map(|&f| cam[f]).collect();
    Ok(kitti::lidar_poses_from_cam(&selected, tr))
}

/// Frame times: `SEQ_DIR/times.txt` when present (it must cover the frames), else 0.1 s steps.
fn load_times(seq_dir: &Path, frames: &[usize]) -> Result<Vec<f64>> {
    let path = seq_dir.join("times.txt");
    if !path.exists() {
        return Ok(frames.iter().map(|&f| 0.1 * f as f64).collect());
    }
    let times = kitti::read_times(&path)?;
    frames
        .iter()
        .map(|&f| {
            times.get(f).copied().ok_or_else(|| {
                Error::file(
                    &path,
                    format!("has {} times, frame {f} has none", times.len()),
                )
            })
        })
        .collect()
}

/// Runs the odometry over a sequence folder (`SEQ_DIR/velodyne/*.bin`). All inputs are checked
/// before the first scan is registered.
pub fn run_sequence(seq_dir: &Path, options: &KittiRunOptions) -> Result<KittiRun> {
    let all_scans = kitti::list_scans(seq_dir)?;
    let scans: Vec<ScanFile> = kitti::select_scans(&all_scans, options.frames)?;
    let frames: Vec<usize> = scans.iter().map(|s| s.frame).collect();
    let tr = load_calibration(seq_dir, options.calib.as_deref())?;
    let gt_velo = match &options.gt {
        Some(path) => Some(load_ground_truth(path, tr.as_ref(), &frames)?),
        None => None,
    };
    let times_s = load_times(seq_dir, &frames)?;

    let config = &options.config;
    let mut odometry = KittiOdometry::new(config);
    let mut global_map = VoxelFilter::new(config.output_map_voxel_m);
    let mut map_sampler = VoxelDownsampler::default();
    let (mut bytes, mut points, mut map_scan) = (Vec::new(), Vec::new(), Vec::new());
    let mut poses_velo = Vec::with_capacity(scans.len());
    let mut stats = Vec::with_capacity(scans.len());
    let loop_config = &config.loop_closure;
    let mut keyframes = Vec::new();
    let mut keyframe_selector = KeyframeSelector::new(&loop_config.keyframes);
    let vertical_offset_rad = config.vertical_correction_deg.to_radians();
    let bar = options.progress.counted("odometry", scans.len() as u64);
    for scan in &scans {
        bar.inc(1);
        let load_start = Instant::now();
        let non_finite_dropped = read_velodyne_bin_into(&scan.path, &mut bytes, &mut points)?;
        if config.vertical_correction {
            correct_vertical_angle(&mut points, vertical_offset_rad);
        }
        let load_s = load_start.elapsed().as_secs_f64();
        let register_start = Instant::now();
        let step = odometry.register(&points);
        let register_s = register_start.elapsed().as_secs_f64();
        if options.build_map {
            map_sampler.downsample_into(&points, config.output_map_voxel_m, &mut map_scan);
            global_map.add_points(&step.pose.transform_points(&map_scan));
        }
        if loop_config.enabled && keyframe_selector.is_keyframe(poses_velo.len(), &step.pose) {
            keyframes.push(keyframe_of(poses_velo.len(), &points, config));
        }
        poses_velo.push(step.pose);
        stats.push(FrameStats {
            frame: scan.frame,
            points: points.len(),
            non_finite_dropped,
            registration: step.registration,
            register_s,
            load_s,
        });
    }
    options.progress.stage("loop closure");
    let mut loop_closure_attempts = Vec::new();
    let loop_closure = if loop_config.enabled {
        let (corrected, closed) = close_loops(&poses_velo, &keyframes, loop_config)?;
        poses_velo = corrected;
        loop_closure_attempts = closed.attempts;
        Some(closed.report)
    } else {
        None
    };
    options.progress.finish();
    let n = stats.len().max(1) as f64;
    let evaluation = gt_velo.map(|gt_velo| {
        let run = run_errors(&gt_velo, &poses_velo);
        KittiEvaluation {
            frame_errors: frame_errors(&gt_velo, &poses_velo),
            official: odometry_metric(&gt_velo, &poses_velo),
            run: run.unwrap_or(RunErrors {
                pairs: 0,
                rpe_trans_mean_m: f64::NAN,
                rpe_trans_mean_percent: f64::NAN,
                rpe_rot_mean_deg: f64::NAN,
                drift_m: f64::NAN,
                drift_percent: f64::NAN,
                drift_rot_deg: f64::NAN,
                gt_path_m: 0.0,
            }),
            gt_velo,
        }
    });
    Ok(KittiRun {
        frames,
        poses_velo,
        tr,
        times_s,
        non_finite_dropped: stats.iter().map(|s| s.non_finite_dropped).sum(),
        seconds_per_frame: stats.iter().map(|s| s.register_s).sum::<f64>() / n,
        load_seconds_per_frame: stats.iter().map(|s| s.load_s).sum::<f64>() / n,
        stats,
        map_points: global_map.points().to_vec(),
        evaluation,
        loop_closure,
        loop_closure_attempts,
    })
}

/// The scans of a loop-closure keyframe, downsampled as the odometry does (cropped, map-insert
/// voxels for the target, ICP-source voxels for the source).
fn keyframe_of(pose_index: usize, points: &[Point<3>], config: &KittiConfig) -> KeyframeScan<3> {
    let cropped: Vec<Point<3>> = points
        .iter()
        .filter(|p| odometry::in_range(p, config.min_range_m, config.max_range_m))
        .copied()
        .collect();
    let registration = &config.registration;
    let target_points =
        crate::matching::voxel_downsample(&cropped, registration.voxels.insert_voxel_m());
    let source_points =
        crate::matching::voxel_downsample(&target_points, registration.voxels.scan_voxel_m);
    KeyframeScan {
        pose_index,
        target_points,
        source_points,
    }
}

/// Loop closing over the odometry: the SE(3) chain over every frame, closures between
/// `keyframes` verified against their own scans. Returns the poses (`T_world_velo`,
/// re-orthonormalised when the graph was optimised) and what loop closing did.
pub fn close_loops(
    poses_velo: &[Rigid3],
    keyframes: &[KeyframeScan<3>],
    config: &LoopClosureConfig,
) -> Result<(Vec<Rigid3>, ClosedLoops<Se3>)> {
    let graph = odometry_chain::<Se3, 3>(poses_velo, &config.edges);
    let closed = loop_closing::close_loops(
        graph,
        &KeyframeScans(keyframes),
        config,
        loop_closing::Preverified::default(),
    )?;
    let corrected = match closed.report.optimizer {
        Some(_) => closed
            .graph
            .poses
            .iter()
            .map(|p| p.renormalized())
            .collect(),
        None => poses_velo.to_vec(),
    };
    Ok((corrected, closed))
}
