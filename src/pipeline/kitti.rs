//! `gridslam kitti`: LiDAR odometry on a KITTI odometry sequence with the generic ICP core
//! instantiated in 3D (`ScanToMap<3>`: voxel downsampling, constant-velocity prediction,
//! point-to-point Kabsch ICP against a voxel-hashed local map, adaptive gate, Geman–McClure
//! weights), then per-frame and official KITTI errors against the ground truth.
//!
//! Frames: estimated poses are `T_world_velo` with world = the Velodyne frame of the first
//! selected frame. `poses.txt` / `trajectory.tum` hold cam0 poses `Tr · T_world_velo · Tr⁻¹`
//! when a calibration is known, Velodyne poses otherwise; `map.ply` and `map_bev.png` are in the
//! Velodyne world frame (z up).

use crate::base::atomic::write_json;
use crate::base::out_dir::{OutputDir, check_target};
use crate::base::tum::{StampedPose, write_tum};
use crate::dataset::kitti::{
    self, FrameRange, KITTI_VERTICAL_ANGLE_OFFSET_DEG, ScanFile, correct_vertical_angle,
    read_velodyne_bin_into,
};
use crate::error::{Error, Result};
use crate::eval::kitti::{
    FrameError, OdometryMetric, RunErrors, frame_errors, odometry_metric, run_errors,
};
use crate::geometry::{Point, Rigid3};
use crate::graph::loop_closure::proximity_candidates;
use crate::graph::{
    Edge, Kernel, OptimizeReport, OptimizerConfig, PoseGraph, PoseGroup, Se3, optimize,
};
use crate::maps::bev::{BevParams, render_bev};
use crate::matching::{
    ConstantVelocity, IcpParams, KdTarget, NeighbourSearch, RobustKernel, ScanToMap,
    ScanToMapParams, VoxelDownsampler, VoxelFilter, align,
};
use crate::outputs::ply::write_ply_binary;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    /// The optional SE(3) pose graph with proximity loop closures.
    pub loop_closure: KittiLoopClosureConfig,
}

/// Loop closing after the odometry: keyframe scans near an older keyframe are registered to
/// it (the same generic ICP), and accepted pairs join the odometry chain in an SE(3) pose
/// graph solved by `crate::graph::optimize`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct KittiLoopClosureConfig {
    /// Build and optimise the pose graph (off: the poses are the odometry's).
    pub enabled: bool,
    /// Every this many frames is a keyframe whose scan is kept for verification.
    pub keyframe_every: usize,
    /// Candidate pairs: keyframe positions closer than this (m) ...
    pub radius_m: f64,
    /// ... and more than this many keyframes apart ...
    pub min_keyframe_gap: usize,
    /// ... at most this many per newer keyframe, nearest first.
    pub max_per_keyframe: usize,
    /// Verification ICP: correspondence gate (m); the kernel is a third of it.
    pub icp_max_correspondence_m: f64,
    /// Verification ICP: most iterations.
    pub icp_max_iterations: usize,
    /// Accept a pair when at least this fraction of the newer scan has a correspondence ...
    pub min_inlier_fraction: f64,
    /// ... their RMS distance is at most this (m) ...
    pub max_inlier_rmse_m: f64,
    /// ... and the registration moved the odometry guess by at most this (m).
    pub max_correction_m: f64,
    /// Odometry edges: translation standard deviation per frame (m) ...
    pub odometry_sigma_m: f64,
    /// ... and rotation standard deviation per frame (rad).
    pub odometry_sigma_rad: f64,
    /// Loop edges: translation standard deviation (m) ...
    pub loop_sigma_m: f64,
    /// ... and rotation standard deviation (rad).
    pub loop_sigma_rad: f64,
    /// Cauchy kernel width on loop edges (whitened units) so a wrong one cannot pull the map.
    pub loop_cauchy_scale: f64,
    /// The optimiser (the same as the 2D pose graph's).
    pub optimizer: OptimizerConfig,
}

impl Default for KittiLoopClosureConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            keyframe_every: 10,
            radius_m: 10.0,
            min_keyframe_gap: 10,
            max_per_keyframe: 1,
            icp_max_correspondence_m: 2.0,
            icp_max_iterations: 100,
            min_inlier_fraction: 0.6,
            max_inlier_rmse_m: 0.5,
            max_correction_m: 5.0,
            odometry_sigma_m: 0.05,
            odometry_sigma_rad: 0.002,
            loop_sigma_m: 0.1,
            loop_sigma_rad: 0.005,
            loop_cauchy_scale: 3.0,
            optimizer: OptimizerConfig::default(),
        }
    }
}

/// A keyframe kept for loop closing: its frame index in the run and its scan (sensor frame).
#[derive(Clone, Debug)]
pub struct LoopKeyframe {
    /// Index into the run's poses.
    pub pose_index: usize,
    /// Registration target when this keyframe is the older one (map-insert density).
    pub target_points: Vec<Point<3>>,
    /// Registration source when it is the newer one (ICP-source density).
    pub source_points: Vec<Point<3>>,
}

/// One verified or rejected loop candidate.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct LoopPair {
    /// Frame indices (into the run) of the older and newer keyframes.
    pub older: usize,
    pub newer: usize,
    pub inlier_fraction: f64,
    pub inlier_rmse_m: f64,
    /// How far the registration moved the odometry guess (m).
    pub correction_m: f64,
    pub accepted: bool,
}

/// What loop closing did.
#[derive(Clone, Debug, Serialize)]
pub struct LoopClosureReport {
    pub keyframes: usize,
    pub pairs: Vec<LoopPair>,
    pub accepted: usize,
    /// The optimisation, when at least one loop was accepted.
    pub optimizer: Option<OptimizeReport>,
    pub seconds: f64,
}

/// A diagonal SE(3) information matrix (g2o error order: translation, quaternion vector part
/// ≈ θ/2, hence the factor 4 on the rotation rows).
fn se3_information(sigma_m: f64, sigma_rad: f64) -> <Se3 as PoseGroup>::Information {
    let (it, ir) = (1.0 / (sigma_m * sigma_m), 4.0 / (sigma_rad * sigma_rad));
    Se3::information_from_fn(|r, c| match (r == c, r < 3) {
        (true, true) => it,
        (true, false) => ir,
        _ => 0.0,
    })
}

/// Verifies proximity candidates between keyframes and, if any loop is accepted, optimises the
/// SE(3) pose graph of all `poses` (`T_world_velo`). Returns the (possibly) corrected poses.
pub fn close_loops(
    poses: &[Rigid3],
    keyframes: &[LoopKeyframe],
    config: &KittiLoopClosureConfig,
) -> Result<(Vec<Rigid3>, LoopClosureReport)> {
    let start = Instant::now();
    let positions: Vec<Point<3>> = keyframes
        .iter()
        .map(|k| poses[k.pose_index].translation)
        .collect();
    let candidates = proximity_candidates(
        &positions,
        config.radius_m,
        config.min_keyframe_gap,
        config.max_per_keyframe,
    );
    let icp = IcpParams {
        max_iterations: config.icp_max_iterations,
        max_correspondence_m: config.icp_max_correspondence_m,
        ..IcpParams::default()
    };
    let mut pairs = Vec::new();
    let mut graph = PoseGraph::<Se3>::new();
    graph.poses = poses.to_vec();
    let odometry_information = se3_information(config.odometry_sigma_m, config.odometry_sigma_rad);
    for k in 1..poses.len() {
        graph.edges.push(Edge::new(
            k - 1,
            k,
            poses[k - 1].between(&poses[k]),
            odometry_information,
        ));
    }
    let loop_information = se3_information(config.loop_sigma_m, config.loop_sigma_rad);
    for c in &candidates {
        let (older, newer) = (&keyframes[c.older], &keyframes[c.newer]);
        let guess = poses[older.pose_index].between(&poses[newer.pose_index]);
        let target = KdTarget::new(older.target_points.clone());
        let result = align(&newer.source_points, &target, &guess, &icp);
        let correction_m = guess.between(&result.transform).translation.norm();
        let accepted = result.inlier_fraction >= config.min_inlier_fraction
            && result.inlier_rmse_m <= config.max_inlier_rmse_m
            && correction_m <= config.max_correction_m;
        pairs.push(LoopPair {
            older: older.pose_index,
            newer: newer.pose_index,
            inlier_fraction: result.inlier_fraction,
            inlier_rmse_m: result.inlier_rmse_m,
            correction_m,
            accepted,
        });
        if accepted {
            let mut edge = Edge::new(
                older.pose_index,
                newer.pose_index,
                result.transform,
                loop_information,
            );
            edge.kernel = Some(Kernel::Cauchy {
                scale: config.loop_cauchy_scale,
            });
            graph.edges.push(edge);
        }
    }
    let accepted = pairs.iter().filter(|p| p.accepted).count();
    let optimizer = if accepted > 0 {
        Some(optimize(&mut graph, &config.optimizer)?)
    } else {
        None
    };
    let corrected = match optimizer {
        Some(_) => graph.poses.iter().map(|p| p.renormalized()).collect(),
        None => poses.to_vec(),
    };
    Ok((
        corrected,
        LoopClosureReport {
            keyframes: keyframes.len(),
            pairs,
            accepted,
            optimizer,
            seconds: start.elapsed().as_secs_f64(),
        },
    ))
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
                map_voxel_m,
                // KISS-ICP: registration points on a 1.5-voxel grid, map points on 0.5.
                scan_voxel_m: 1.5 * map_voxel_m,
                insert_voxel_fraction: 0.5,
                two_stage_downsampling: true,
                max_points_per_voxel,
                map_min_point_spacing_m: (map_voxel_m * map_voxel_m / max_points_per_voxel as f64)
                    .sqrt(),
                neighbour_search: NeighbourSearch::KdTree,
                // Constant-velocity predictions carry no independent measurement.
                translation_prior_weight: 0.0,
                local_map_radius_m: max_range_m,
                // Every scan joins the map.
                keyframe_translation_m: 0.0,
                keyframe_rotation_rad: 0.0,
                full_rebuild_keyframes: 1,
                register_min_translation_m: 0.0,
                register_min_rotation_rad: 0.0,
                refine_threshold_m: 0.0,
                // First ICP on every 8th point: on 01 frame 1 (no velocity yet, highway speed)
                // the slide to the basin took 75 full iterations, a third of the run.
                sparse_stage_stride: 8,
                retry_inlier_fraction: 0.0,
                retry_yaw_step_rad: 0.04,
                retry_yaw_steps: 3,
                // Our gate is 3σ: KISS-ICP's initial σ = 2 m.
                initial_threshold_m: 3.0 * 2.0,
                min_threshold_m: 0.0,
                max_threshold_m: 1.5,
                min_motion_m: 0.1,
                max_range_m,
                // Only absurd results fall back to the prediction.
                min_inlier_fraction: 0.05,
                max_correction_m: 10.0,
                max_correction_rad: 0.5,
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
                },
            },
            output_map_voxel_m: 0.5,
            bev: BevParams {
                metres_per_pixel: 0.5,
                ..BevParams::default()
            },
            loop_closure: KittiLoopClosureConfig::default(),
        }
    }
}

/// What registering one scan did.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct FrameStats {
    pub frame: usize,
    /// Points read from the file (finite ones).
    pub points: usize,
    /// Points dropped for a non-finite coordinate.
    pub non_finite_dropped: usize,
    /// Points left after the range crop.
    pub points_in_range: usize,
    /// ICP source points after downsampling.
    pub source_points: usize,
    pub icp_iterations: usize,
    pub inlier_fraction: f64,
    /// The correspondence gate used (m).
    pub gate_m: f64,
    /// True when the ICP result was implausible and the prediction was kept.
    pub fallback: bool,
    /// Registration time (s): crop, downsampling, ICP, map update.
    pub register_s: f64,
    /// Time to read the file and apply the vertical correction (s).
    pub load_s: f64,
}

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
    pub points_in_range: usize,
    pub source_points: usize,
    pub icp_iterations: usize,
    pub inlier_fraction: f64,
    pub gate_m: f64,
    pub fallback: bool,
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
        let (min2, max2) = (self.min_range_m.powi(2), self.max_range_m.powi(2));
        let in_range = |p: &Point<3>| {
            let r2 = p.norm_squared();
            r2 > min2 && r2 < max2
        };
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
            points_in_range,
            source_points: self.scan_to_map.last_source_len(),
            icp_iterations: registered.icp.map_or(0, |r| r.iterations),
            inlier_fraction: registered.icp.map_or(f64::NAN, |r| r.inlier_fraction),
            gate_m,
            fallback: registered.fallback,
        }
    }

    /// The local map (world frame).
    pub fn local_map_points(&self) -> Vec<Point<3>> {
        self.scan_to_map.map_points()
    }
}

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
}

/// Ground truth and its scores.
#[derive(Clone, Debug)]
pub struct KittiEvaluation {
    /// Ground-truth `T_velo0_velo_i` of the selected frames (Velodyne frame).
    pub gt_velo: Vec<Rigid3>,
    pub frame_errors: Vec<FrameError>,
    pub run: RunErrors,
    /// The official metric, when the run is longer than one 100 m segment.
    pub official: Option<OdometryMetric>,
}

/// The result of a run.
#[derive(Clone, Debug)]
pub struct KittiRun {
    /// Frame numbers run, in order.
    pub frames: Vec<usize>,
    /// `T_world_velo` per frame, world = Velodyne frame of the first frame.
    pub poses_velo: Vec<Rigid3>,
    /// `Tr` = `T_cam0_velo`, when a calibration was found.
    pub tr: Option<Rigid3>,
    /// Times (s) per frame, from `times.txt`, else 0.1 s × frame number.
    pub times_s: Vec<f64>,
    pub stats: Vec<FrameStats>,
    pub non_finite_dropped: usize,
    /// Mean registration time per frame (s).
    pub seconds_per_frame: f64,
    /// Mean read + correction time per frame (s).
    pub load_seconds_per_frame: f64,
    /// Global map (world frame), when `build_map` was set.
    pub map_points: Vec<Point<3>>,
    pub evaluation: Option<KittiEvaluation>,
    /// Loop closing, when enabled (then `poses_velo` are the optimised poses).
    pub loop_closure: Option<LoopClosureReport>,
}

impl KittiRun {
    /// The poses written to `poses.txt`: cam0 poses when `tr` is known, else Velodyne poses.
    pub fn output_poses(&self) -> Vec<Rigid3> {
        match &self.tr {
            Some(tr) => kitti::cam_poses_from_lidar(&self.poses_velo, tr),
            None => self.poses_velo.clone(),
        }
    }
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
    let vertical_offset_rad = config.vertical_correction_deg.to_radians();
    for scan in &scans {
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
        if loop_config.enabled && poses_velo.len() % loop_config.keyframe_every.max(1) == 0 {
            keyframes.push(keyframe_of(poses_velo.len(), &points, config));
        }
        poses_velo.push(step.pose);
        stats.push(FrameStats {
            frame: scan.frame,
            points: points.len(),
            non_finite_dropped,
            points_in_range: step.points_in_range,
            source_points: step.source_points,
            icp_iterations: step.icp_iterations,
            inlier_fraction: step.inlier_fraction,
            gate_m: step.gate_m,
            fallback: step.fallback,
            register_s,
            load_s,
        });
    }
    let loop_closure = if loop_config.enabled {
        let (corrected, report) = close_loops(&poses_velo, &keyframes, loop_config)?;
        poses_velo = corrected;
        Some(report)
    } else {
        None
    };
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
    })
}

/// The scans of a loop-closure keyframe, downsampled as the odometry does (cropped, map-insert
/// voxels for the target, ICP-source voxels for the source).
fn keyframe_of(pose_index: usize, points: &[Point<3>], config: &KittiConfig) -> LoopKeyframe {
    let (min2, max2) = (config.min_range_m.powi(2), config.max_range_m.powi(2));
    let cropped: Vec<Point<3>> = points
        .iter()
        .filter(|p| (min2..max2).contains(&p.norm_squared()))
        .copied()
        .collect();
    let registration = &config.registration;
    let target_points = crate::matching::voxel_downsample(
        &cropped,
        registration.map_voxel_m * registration.insert_voxel_fraction,
    );
    let source_points =
        crate::matching::voxel_downsample(&target_points, registration.scan_voxel_m);
    LoopKeyframe {
        pose_index,
        target_points,
        source_points,
    }
}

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
            fallback_frames: self.stats.iter().filter(|s| s.fallback).count(),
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
        per_frame: &run.stats,
        config,
    };
    write_json(&dir.file("report.json"), &report)?;
    dir.commit()
}

/// `gridslam kitti SEQ_DIR [--gt POSES.txt] [--calib calib.txt] [--frames A..B] [--out DIR]
/// [--json]`.
#[derive(clap::Args, Debug)]
pub struct KittiArgs {
    /// Sequence folder holding velodyne/*.bin (and calib.txt, times.txt).
    pub seq_dir: PathBuf,
    /// Ground-truth cam0 poses (KITTI format, line i = frame i), e.g. poses/00.txt.
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Calibration with the Tr: line [default: SEQ_DIR/calib.txt when present].
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Frames to run, Rust range syntax: A..B (B excluded), A..=B (B included), A.., or A.
    #[arg(long)]
    pub frames: Option<FrameRange>,
    /// Output folder for poses.txt, trajectory.tum, map_bev.png, map.ply, report.json
    /// (nothing is written without it).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Turn off the 0.205° vertical-angle correction of the scans.
    #[arg(long)]
    pub no_vertical_correction: bool,
    /// Close loops: SE(3) pose graph over the odometry with verified proximity loop closures.
    #[arg(long)]
    pub loop_closure: bool,
    /// TOML file with a [KittiConfig] (unknown keys are errors).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write an interactive rerun recording (needs the `rerun` cargo feature).
    #[arg(long)]
    pub rerun: Option<PathBuf>,
}

/// Reads a TOML config layered over [`KittiConfig::default`]: keys left out of a table keep the
/// KITTI defaults (not the 2D defaults of the nested `registration` struct).
pub fn load_config(path: Option<&Path>) -> Result<KittiConfig> {
    let Some(path) = path else {
        return Ok(KittiConfig::default());
    };
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
    let overrides: toml::Table = toml::from_str(&text).map_err(|e| Error::file(path, e))?;
    let mut merged = toml::Table::try_from(KittiConfig::default())
        .map_err(|e| Error::msg(format!("KITTI default config: {e}")))?;
    merge_tables(&mut merged, overrides);
    toml::Value::Table(merged)
        .try_into()
        .map_err(|e| Error::file(path, e))
}

/// Recursively replaces the values of `base` with those of `overrides`.
fn merge_tables(base: &mut toml::Table, overrides: toml::Table) {
    for (key, value) in overrides {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

pub fn run_kitti(args: &KittiArgs) -> Result<()> {
    if args.rerun.is_some() && !cfg!(feature = "rerun") {
        return Err(Error::msg(
            "--rerun needs the rerun feature: build with `cargo build --release --features rerun`",
        ));
    }
    if let Some(out) = &args.out {
        let mut inputs = vec![args.seq_dir.as_path()];
        inputs.extend(args.gt.as_deref());
        inputs.extend(args.calib.as_deref());
        check_target(out, &inputs)?;
    }
    let mut config = load_config(args.config.as_deref())?;
    if args.no_vertical_correction {
        config.vertical_correction = false;
    }
    if args.loop_closure {
        config.loop_closure.enabled = true;
    }
    let options = KittiRunOptions {
        frames: args.frames,
        gt: args.gt.clone(),
        calib: args.calib.clone(),
        // The recording shows the global map too.
        build_map: args.out.is_some() || args.rerun.is_some(),
        config,
    };
    let run = run_sequence(&args.seq_dir, &options)?;
    let out = match &args.out {
        Some(out) => Some(write_outputs(&run, &args.seq_dir, &config, out)?),
        None => None,
    };
    #[cfg(feature = "rerun")]
    if let Some(path) = &args.rerun {
        crate::outputs::recording::record_kitti_run(&run, &args.seq_dir, &config, path)?;
        if !args.json {
            println!("recording in {}", path.display());
        }
    }
    let summary = run.summary(out);
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&summary).map_err(|e| Error::msg(format!("JSON: {e}")))?
        );
        return Ok(());
    }
    println!(
        "{} frames ({}..={}): {:.4} s/frame registration, {:.4} s/frame loading; {} non-finite \
         points dropped; {} fallback frames",
        summary.frames,
        summary.first_frame,
        summary.last_frame,
        summary.seconds_per_frame,
        summary.load_seconds_per_frame,
        summary.non_finite_points_dropped,
        summary.fallback_frames
    );
    if let Some(e) = &run.evaluation {
        println!(
            "per-frame error: translation {:.4} m ({:.3} %), rotation {:.4} deg; end drift {:.3} m \
             ({:.3} % of {:.1} m)",
            e.run.rpe_trans_mean_m,
            e.run.rpe_trans_mean_percent,
            e.run.rpe_rot_mean_deg,
            e.run.drift_m,
            e.run.drift_percent,
            e.run.gt_path_m
        );
        match &e.official {
            Some(m) => println!(
                "KITTI t_rel {:.4} %, r_rel {:.4} deg/100m over {} segments",
                m.t_rel_percent, m.r_rel_deg_per_100m, m.segments
            ),
            None => println!("KITTI t_rel / r_rel: run shorter than one 100 m segment"),
        }
    }
    if let Some(out) = &summary.out {
        println!("outputs in {}", out.display());
    }
    Ok(())
}
