//! ECE 276A recordings without LiDAR scans (no `Hokuyo{N}.npz`, like the shared course data):
//! the wheel + IMU odometry alone, the first thing a student of the course computes and plots.
//! Writes `trajectory_odometry.tum` (at the encoder stamps), `trajectories.png`, `report.json`,
//! and `texture_odometry.png` when the Kinect images are there.

use crate::base::tum;
use crate::config::Config;
use crate::dataset::ece276a;
use crate::error::Result;
use crate::geometry::Rigid2;
use crate::maps::texture::{self, GridGeometry, KinectFrames};
use crate::outputs::plot;
use crate::outputs::report::{RunReport, StageTimer, write_report};
use crate::outputs::results::COLOUR_ODOMETRY;
use std::path::Path;

/// The warning `run` prints for such an index.
pub fn warning(root: &Path, index: u32) -> String {
    format!(
        "{}: missing: odometry only (trajectory_odometry.tum, trajectories.png, report.json)",
        ece276a::hokuyo_path(root, index).display()
    )
}

/// Kinect depth reaches a few metres: the texture grid spans the track plus this margin (m).
const TEXTURE_MARGIN_M: f64 = 6.0;

/// Runs odometry on ECE 276A dataset `index` under `root` and writes the files into `dir`.
pub fn run_odometry_only(root: &Path, index: u32, config: &Config, dir: &Path) -> Result<()> {
    let mut timer = StageTimer::new();
    let recording = timer.time("load", || ece276a::read_recording(root, index))?;
    let trajectory = timer.time("odometry", || {
        crate::odometry::wheel_imu_trajectory(&recording.encoders, &recording.imu, &config.odometry)
    })?;
    let (times_s, poses) = (&trajectory.time_s, &trajectory.poses);
    let frames = KinectFrames::discover(root, index, recording.kinect.as_ref());
    let texture_frames = timer.time("texture", || -> Result<usize> {
        let Some(frames) = &frames else {
            return Ok(0);
        };
        let pose_at = |t: f64| crate::odometry::interpolate_pose(times_s, poses, t);
        let geometry = track_geometry(poses, config.mapping.resolution_m);
        let map = texture::build_texture_on(frames, pose_at, geometry, &config.texture)?;
        texture::write_texture_png(&dir.join("texture_odometry.png"), &map, None)?;
        Ok(frames.disparity.len())
    })?;
    timer.start("outputs");
    tum::write_tum_2d(&dir.join("trajectory_odometry.tum"), times_s, poses)?;
    let track = plot::Track {
        label: "odometry".into(),
        colour: COLOUR_ODOMETRY,
        points_xy_m: poses.iter().map(|p| [p.x(), p.y()]).collect(),
    };
    plot::write_trajectories_png(
        &dir.join("trajectories.png"),
        &[track],
        &format!("ece276a-{index} (odometry only)"),
    )?;
    let (stages, total_seconds) = timer.finish();
    let mut report = RunReport {
        input: root.display().to_string(),
        format: "ece276a".into(),
        scans: 0,
        stages,
        total_seconds,
        ..RunReport::default()
    };
    report.extra.insert("odometry_only".into(), true.into());
    report
        .extra
        .insert("encoder_readings".into(), times_s.len().into());
    report.extra.insert(
        "imu_readings".into(),
        recording.imu.time_stamps.len().into(),
    );
    report
        .extra
        .insert("texture_frames".into(), texture_frames.into());
    write_report(&dir.join("report.json"), &report)
}

/// A grid over the track's bounding box plus [`TEXTURE_MARGIN_M`].
fn track_geometry(poses: &[Rigid2], resolution_m: f64) -> GridGeometry {
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in poses {
        for (k, v) in [p.x(), p.y()].into_iter().enumerate() {
            lo[k] = lo[k].min(v);
            hi[k] = hi[k].max(v);
        }
    }
    let origin_m = [lo[0] - TEXTURE_MARGIN_M, lo[1] - TEXTURE_MARGIN_M];
    let cells =
        |k: usize| ((hi[k] - lo[k] + 2.0 * TEXTURE_MARGIN_M) / resolution_m).ceil() as usize;
    GridGeometry {
        resolution_m,
        origin_m,
        width: cells(0).max(1),
        height: cells(1).max(1),
    }
}
