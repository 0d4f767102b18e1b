//! The plain result data of a run, as the pipelines produce it and the outputs (files,
//! pictures, recordings) read it.

use crate::dataset::kitti;
use crate::eval::kitti::{FrameError, OdometryMetric, RunErrors};
use crate::geometry::{Point, Rigid2, Rigid3};
use crate::loop_closing::{ClosureAttempt, LoopClosing, LoopClosureReport};
use crate::maps::OccupancyGrid;
use crate::outputs::report::RunReport;
use serde::Serialize;

/// Colours of the trajectories in every picture.
pub const COLOUR_ODOMETRY: [u8; 3] = [230, 120, 20];
pub const COLOUR_ICP: [u8; 3] = [30, 110, 220];
pub const COLOUR_OPTIMIZED: [u8; 3] = [20, 160, 60];

/// Everything one run produced, as plain data (the demo and the tests read it).
pub struct SlamRun {
    pub dataset_name: String,
    /// Scan time stamps as logged (s): the stamps of every trajectory file.
    pub times_s: Vec<f64>,
    /// `T_world_robot` from odometry at every scan.
    pub odometry: Vec<Rigid2>,
    /// `T_world_robot` from scan matching at every scan.
    pub icp: Vec<Rigid2>,
    /// Valid scan endpoints in the robot frame (m).
    pub scans_robot: Vec<Vec<Point<2>>>,
    /// The LiDAR origin in the robot frame (m): where the maps' rays start.
    pub sensor_robot: Point<2>,
    /// The back-end's result (`None` when loop closing is off).
    pub loop_closing: Option<LoopClosing>,
    pub map_odometry: OccupancyGrid,
    pub map_icp: OccupancyGrid,
    pub map_optimized: Option<OccupancyGrid>,
    /// Kinect frames for the texture stage, when the dataset has images.
    pub kinect: Option<crate::maps::texture::KinectFrames>,
    /// The texture stage's map for the best trajectory ([`SlamRun::best`]), once
    /// [`process_dataset`] has run it (the recorder logs it instead of rebuilding it).
    pub best_texture: Option<crate::maps::texture::TextureMap>,
    pub report: RunReport,
}

impl SlamRun {
    /// The optimised trajectory, if the back-end ran.
    pub fn optimized(&self) -> Option<&[Rigid2]> {
        self.loop_closing.as_ref().map(|l| l.optimized.as_slice())
    }

    /// The best trajectory and map: optimised when available, else ICP.
    pub fn best(&self) -> (&'static str, &[Rigid2], &OccupancyGrid) {
        match (self.optimized(), &self.map_optimized) {
            (Some(poses), Some(map)) => ("optimized", poses, map),
            _ => ("icp", &self.icp, &self.map_icp),
        }
    }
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
    /// Every verified loop candidate (frame indices).
    pub loop_closure_attempts: Vec<ClosureAttempt>,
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

/// What registering one scan against the local map did (the KITTI odometry's step, and the
/// registration part of each frame's [`FrameStats`]).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct RegistrationStats {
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
}

/// What reading and registering one scan did.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct FrameStats {
    pub frame: usize,
    /// Points read from the file (finite ones).
    pub points: usize,
    /// Points dropped for a non-finite coordinate.
    pub non_finite_dropped: usize,
    /// Flattened: `report.json`'s `per_frame` keys stay one flat object per frame.
    #[serde(flatten)]
    pub registration: RegistrationStats,
    /// Registration time (s): crop, downsampling, ICP, map update.
    pub register_s: f64,
    /// Time to read the file and apply the vertical correction (s).
    pub load_s: f64,
}
