//! Dataset readers: the ECE 276A course layout, CARMEN logs, KITTI sequences, and the one
//! plain-data 2D input ([`Dataset2d`]) the pipeline consumes whatever the source format.
//!
//! Frames: `T_a_b` maps frame-b coordinates into frame a (see `geometry`). Scans are in the
//! LiDAR frame (x forward, y left, angles counter-clockwise from x); `t_robot_lidar` places the
//! LiDAR on the robot.

pub mod carmen;
pub mod clouds;
pub mod ece276a;
pub mod kitti;
pub mod mat;
pub mod npz;
pub mod rosbag;

use crate::base::stats::percentile;
use crate::error::{Error, Result};
use crate::geometry::{Point, Rigid2};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Where the shared real datasets live: `$GRIDSLAM_DATA`, else `../shared/datasets` beside
/// the crate root.
pub fn data_root() -> PathBuf {
    match std::env::var_os("GRIDSLAM_DATA") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/datasets"),
    }
}

/// ECE 276A LiDAR position: 0.29833 m ahead of the rear axle, robot centre 0.1651 m ahead of
/// it (RobotConfiguration.pdf), so 0.13323 m ahead of the centre, on the axis.
pub const ECE276A_LIDAR_FORWARD_M: f64 = 0.29833 - 0.1651;

/// One 2D laser scan. Beam k points at `angle_min_rad + k * angle_increment_rad` in the LiDAR
/// frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Scan2d {
    /// Monotone time (s) used to synchronise with odometry (CARMEN: the repaired ipc time).
    pub time_s: f64,
    /// The time stamp exactly as the source file has it (ECE: the Hokuyo time stamp; CARMEN:
    /// the logged `ipc_timestamp`, which benchmark relations and output files refer to).
    pub logged_time_s: f64,
    pub angle_min_rad: f64,
    pub angle_increment_rad: f64,
    /// Readings below this (or ≤ 0, or NaN/inf) are invalid.
    pub range_min_m: f64,
    /// Readings at or beyond this are "no return" (max range); may be +inf when the source
    /// has no such value.
    pub range_max_m: f64,
    /// Metres, one per beam.
    pub ranges_m: Vec<f32>,
}

/// A scan's usable returns, in the robot frame, and what was dropped.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScanPoints {
    /// Valid returns (range_min ≤ r < range_max), robot frame, metres.
    pub points_robot: Vec<Point<2>>,
    /// Beam index of each point.
    pub beams: Vec<u32>,
    /// NaN/inf, non-positive or below range_min.
    pub n_invalid: usize,
    /// At or beyond range_max ("no return").
    pub n_max_range: usize,
}

impl Scan2d {
    /// Angle of beam `k` in the LiDAR frame (rad).
    pub fn beam_angle_rad(&self, k: usize) -> f64 {
        self.angle_min_rad + k as f64 * self.angle_increment_rad
    }

    /// The valid returns as points in the robot frame (`t_robot_lidar` = LiDAR pose on the
    /// robot), with invalid and max-range readings dropped and counted separately.
    pub fn points_robot(&self, t_robot_lidar: &Rigid2) -> ScanPoints {
        let mut out = ScanPoints {
            points_robot: Vec::with_capacity(self.ranges_m.len()),
            beams: Vec::with_capacity(self.ranges_m.len()),
            ..ScanPoints::default()
        };
        for (k, &r) in self.ranges_m.iter().enumerate() {
            let r = f64::from(r);
            if !r.is_finite() || r <= 0.0 || r < self.range_min_m {
                // +inf is what some drivers report for "no return"; count it there.
                if r == f64::INFINITY {
                    out.n_max_range += 1;
                } else {
                    out.n_invalid += 1;
                }
                continue;
            }
            if r >= self.range_max_m {
                out.n_max_range += 1;
                continue;
            }
            let (s, c) = self.beam_angle_rad(k).sin_cos();
            out.points_robot
                .push(t_robot_lidar.transform_point(&Point::<2>::new(r * c, r * s)));
            out.beams.push(k as u32);
        }
        out
    }
}

/// Where odometry comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum OdometrySource {
    /// ECE 276A: wheel encoder ticks and the IMU yaw rate, integrated by `odometry`.
    WheelImu {
        encoders: ece276a::Encoders,
        imu: ece276a::Imu,
    },
    /// Logged robot poses in the odometry frame (CARMEN), interpolated to scan times;
    /// `time_s` non-decreasing.
    Poses {
        time_s: Vec<f64>,
        poses: Vec<Rigid2>,
    },
}

/// The 2D input formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DatasetFormat {
    Ece276a,
    Carmen,
    /// ROS 1 `.bag` or ROS 2 bag (see [`rosbag`]).
    Rosbag,
}

/// ECE 276A Kinect images, for the texture stage: image k (from 1) of dataset `index` is at
/// `ece276a::disparity_png_path(root, index, k)` / `rgb_png_path`, taken at
/// `stamps.disparity_time_stamps[k - 1]` / `stamps.rgb_time_stamps[k - 1]`.
#[derive(Clone, Debug, PartialEq)]
pub struct KinectImages {
    pub root: PathBuf,
    pub index: u32,
    pub stamps: ece276a::Kinect,
}

/// Everything the 2D pipeline needs, as plain data.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset2d {
    /// A short label: `ece276a-20`, or the log's file stem (`intel`, `aces`).
    pub name: String,
    pub format: DatasetFormat,
    /// The folder or file it was read from.
    pub path: PathBuf,
    /// Scans in time order (`time_s` non-decreasing).
    pub scans: Vec<Scan2d>,
    pub odometry: OdometrySource,
    /// LiDAR pose in the robot frame.
    pub t_robot_lidar: Rigid2,
    /// ECE 276A only, when `Kinect{N}.npz` exists.
    pub kinect: Option<KinectImages>,
    /// What the loader decided or repaired, one line each, for logs and run reports (e.g.
    /// `3702 time stamps repaired`, `no-return range 81.825 m (plateau of the log)`).
    pub notes: Vec<String>,
}

/// Which CARMEN messages give the scans.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CarmenScanSource {
    /// FLASER when the log has any (benchmark relations refer to FLASER), else ROBOTLASER1.
    #[default]
    Auto,
    Flaser,
    Robotlaser1,
}

/// Which CARMEN poses give the odometry.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CarmenOdometry {
    /// The robot odometry pose each laser message carries (logged at the scan time, so no
    /// interpolation error; in "corrected" logs this is the corrected pose).
    #[default]
    Laser,
    /// The `ODOM` messages, interpolated to the scan times.
    Odom,
}

/// How datasets are read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct DatasetConfig {
    /// CARMEN FLASER beam spacing: "auto" (π/n for 180 or 360 beams, else π/(n−1)),
    /// "pi_over_n" or "pi_over_n_minus_1".
    pub carmen_flaser_angle_step: carmen::FlaserAngleStep,
    /// CARMEN "no return" range (m): readings at or beyond it are max-range. Unset: PARAM
    /// `robot_front_laser_max` / `laser_front_laser_max` / `laser_front_laser_max_range` if
    /// present, else the log's largest reading when it is a plateau (≥ 0.1% of all
    /// readings within 5 mm of it, e.g. 81.83 m in Intel, 50 m in ACES), else none.
    pub carmen_max_range_m: Option<f64>,
    /// Repair CARMEN time-stamp glitches (see `carmen::repair_time_stamps`); when off, any
    /// time stamp going backwards is an error.
    pub carmen_repair_time_stamps: bool,
    /// CARMEN scan messages: "auto", "flaser" or "robotlaser1".
    pub carmen_scan_source: CarmenScanSource,
    /// CARMEN odometry: "laser" (the pose in each laser message) or "odom" (ODOM messages,
    /// interpolated).
    pub carmen_odometry: CarmenOdometry,
    /// ECE 276A LiDAR offset ahead of the robot centre, m (0.13323 from the robot drawing).
    pub ece276a_lidar_forward_m: f64,
    /// Odometry steps longer than this speed times the time between the scans (at least 1 s,
    /// so time-stamp jitter never counts) are corrupt poses, not motion: the step is ignored
    /// (the robot is taken to stand still) and counted as `odometry_jumps` in `report.json`.
    /// The longest step in Intel, ACES and MIT CSAIL is 0.95 m.
    pub max_speed_m_per_s: f64,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        Self {
            carmen_flaser_angle_step: carmen::FlaserAngleStep::Auto,
            carmen_max_range_m: None,
            carmen_repair_time_stamps: true,
            carmen_scan_source: CarmenScanSource::Auto,
            carmen_odometry: CarmenOdometry::Laser,
            ece276a_lidar_forward_m: ECE276A_LIDAR_FORWARD_M,
            max_speed_m_per_s: 10.0,
        }
    }
}

/// Is `path` a CARMEN log by name: `.clf` / `.log`, optionally followed by `.bz2` / `.gz`?
fn is_carmen_name(path: &Path) -> bool {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let base = name
        .strip_suffix(".bz2")
        .or_else(|| name.strip_suffix(".gz"))
        .unwrap_or(&name);
    base.ends_with(".clf") || base.ends_with(".log")
}

/// The ECE 276A root for `path`: `path` itself when it has `data/Encoders*.npz`, or its parent
/// when `path` is that `data` folder.
fn ece276a_root(path: &Path) -> Option<PathBuf> {
    let has_encoders = |dir: &Path| {
        std::fs::read_dir(dir).ok().is_some_and(|entries| {
            entries.flatten().any(|e| {
                e.file_name()
                    .to_str()
                    .is_some_and(|n| n.starts_with("Encoders") && n.ends_with(".npz"))
            })
        })
    };
    if has_encoders(&path.join("data")) {
        Some(path.to_path_buf())
    } else if has_encoders(path) {
        path.parent().map(Path::to_path_buf)
    } else {
        None
    }
}

/// The format of a dataset path: a folder with `data/Encoders{N}.npz` → ECE 276A; a file
/// named `*.clf` / `*.log` (optionally `.bz2` / `.gz`) → CARMEN.
pub fn detect_format(path: &Path) -> Result<DatasetFormat> {
    if !path.exists() {
        return Err(Error::file(path, "no such file or folder"));
    }
    if rosbag::is_rosbag(path) {
        return Ok(DatasetFormat::Rosbag);
    }
    if path.is_dir() {
        if ece276a_root(path).is_some() {
            return Ok(DatasetFormat::Ece276a);
        }
        if is_kitti_sequence(path) {
            return Err(Error::file(
                path,
                "a KITTI sequence (velodyne/ folder): `gridslam run` reads 2D datasets; use \
                 `gridslam kitti` for it",
            ));
        }
        return Err(Error::file(
            path,
            "not a dataset: this folder has no data/Encoders{N}.npz (ECE 276A layout)",
        ));
    }
    if is_carmen_name(path) {
        return Ok(DatasetFormat::Carmen);
    }
    if looks_like_carmen(path) {
        return Err(Error::file(
            path,
            "not a dataset by its name (CARMEN logs are *.clf or *.log), but its lines are \
             CARMEN messages: pass --format carmen",
        ));
    }
    Err(Error::file(
        path,
        "not a dataset: expected a folder with data/Encoders{N}.npz (ECE 276A) or a CARMEN \
         log named *.clf or *.log (optionally .bz2 or .gz)",
    ))
}

/// Is `dir` a KITTI odometry sequence (a `velodyne` folder of scans)?
fn is_kitti_sequence(dir: &Path) -> bool {
    dir.join("velodyne").is_dir()
}

/// Do the first lines of the (plain-text) file at `path` carry CARMEN message tags? Reads at
/// most 64 KiB: enough for a log's PARAM header, never a whole large file.
fn looks_like_carmen(path: &Path) -> bool {
    use std::io::Read;
    const TAGS: &[&str] = &["FLASER", "RLASER", "ROBOTLASER1", "ODOM", "PARAM", "SYNC"];
    let mut head = Vec::new();
    let read = std::fs::File::open(path).and_then(|f| f.take(64 * 1024).read_to_end(&mut head));
    if read.is_err() {
        return false;
    }
    let text = String::from_utf8_lossy(&head);
    let mut tagged = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| l.split_whitespace().next().unwrap_or(""));
    tagged.next().is_some_and(|tag| TAGS.contains(&tag))
}

/// Loads any supported dataset. `index` picks the ECE 276A dataset number; without it the
/// only index that has a Hokuyo file is used (an error when there are several or none).
pub fn load_dataset(path: &Path, index: Option<u32>, config: &DatasetConfig) -> Result<Dataset2d> {
    match detect_format(path)? {
        DatasetFormat::Carmen => load_carmen_with(path, config),
        DatasetFormat::Rosbag => rosbag::load_rosbag(path, &Default::default(), config),
        DatasetFormat::Ece276a => {
            let root = ece276a_root(path).unwrap_or_else(|| path.to_path_buf());
            let index = match index {
                Some(i) => i,
                None => {
                    let with_lidar: Vec<u32> = ece276a::find_indices(&root)?
                        .into_iter()
                        .filter(|&n| ece276a::hokuyo_path(&root, n).exists())
                        .collect();
                    match with_lidar[..] {
                        [n] => n,
                        [] => {
                            return Err(Error::file(
                                root.join("data"),
                                "no Hokuyo{N}.npz (LiDAR scans) for any Encoders{N}.npz",
                            ));
                        }
                        _ => {
                            return Err(Error::file(
                                &root,
                                format!(
                                    "several datasets ({with_lidar:?}): choose one with an index"
                                ),
                            ));
                        }
                    }
                }
            };
            load_ece276a_with(&root, index, config)
        }
    }
}

/// Loads ECE 276A dataset `index` under `root` with default settings.
pub fn load_ece276a(root: &Path, index: u32) -> Result<Dataset2d> {
    load_ece276a_with(root, index, &DatasetConfig::default())
}

/// Loads ECE 276A dataset `index` under `root`; `Hokuyo{N}.npz` is required.
pub fn load_ece276a_with(root: &Path, index: u32, config: &DatasetConfig) -> Result<Dataset2d> {
    let hokuyo_path = ece276a::hokuyo_path(root, index);
    if !hokuyo_path.exists() {
        return Err(Error::file(
            &hokuyo_path,
            "missing: the 2D pipeline needs the LiDAR scans (Hokuyo{N}.npz)",
        ));
    }
    let recording = ece276a::read_recording(root, index)?;
    let Some(hokuyo) = recording.hokuyo else {
        return Err(Error::file(&hokuyo_path, "missing"));
    };
    if !config.ece276a_lidar_forward_m.is_finite() {
        return Err(Error::msg(
            "dataset config: ece276a_lidar_forward_m must be finite",
        ));
    }
    let scans = hokuyo
        .ranges
        .into_iter()
        .zip(&hokuyo.time_stamps)
        .map(|(ranges_m, &t)| Scan2d {
            time_s: t,
            logged_time_s: t,
            angle_min_rad: hokuyo.angle_min,
            angle_increment_rad: hokuyo.angle_increment,
            range_min_m: hokuyo.range_min,
            range_max_m: hokuyo.range_max as f64,
            ranges_m,
        })
        .collect();
    let mut notes = vec![format!(
        "{} scans, {} encoder and {} IMU readings; LiDAR {:.5} m ahead of the robot centre",
        hokuyo.time_stamps.len(),
        recording.encoders.time_stamps.len(),
        recording.imu.time_stamps.len(),
        config.ece276a_lidar_forward_m
    )];
    notes.push(match &recording.kinect {
        Some(k) => format!(
            "Kinect: {} disparity and {} RGB frame times",
            k.disparity_time_stamps.len(),
            k.rgb_time_stamps.len()
        ),
        None => "no Kinect file".to_string(),
    });
    let kinect = recording.kinect.map(|stamps| KinectImages {
        root: root.to_path_buf(),
        index,
        stamps,
    });
    Ok(Dataset2d {
        name: format!("ece276a-{index}"),
        format: DatasetFormat::Ece276a,
        path: root.to_path_buf(),
        scans,
        odometry: OdometrySource::WheelImu {
            encoders: recording.encoders,
            imu: recording.imu,
        },
        t_robot_lidar: Rigid2::from_xy_yaw(config.ece276a_lidar_forward_m, 0.0, 0.0),
        kinect,
        notes,
    })
}

/// Loads a CARMEN log with default settings.
pub fn load_carmen(path: &Path) -> Result<Dataset2d> {
    load_carmen_with(path, &DatasetConfig::default())
}

/// Loads a CARMEN log (`.clf` / `.log`, plain, `.bz2` or `.gz`).
pub fn load_carmen_with(path: &Path, config: &DatasetConfig) -> Result<Dataset2d> {
    let log = carmen::read_log(path, config.carmen_repair_time_stamps)?;
    let kind = match config.carmen_scan_source {
        CarmenScanSource::Flaser => carmen::LaserKind::Flaser,
        CarmenScanSource::Robotlaser1 => carmen::LaserKind::RobotLaser1,
        CarmenScanSource::Auto if !log.flaser.is_empty() => carmen::LaserKind::Flaser,
        CarmenScanSource::Auto => carmen::LaserKind::RobotLaser1,
    };
    let lasers = match kind {
        carmen::LaserKind::Flaser => &log.flaser,
        carmen::LaserKind::RobotLaser1 => &log.robotlaser,
    };
    if lasers.is_empty() {
        return Err(Error::file(
            path,
            format!(
                "no laser scans (FLASER: {}, ROBOTLASER1: {}, ODOM: {})",
                log.flaser.len(),
                log.robotlaser.len(),
                log.odom.len()
            ),
        ));
    }
    log.check_laser_time_order(path, kind)?;
    let (no_return_m, no_return_why) = carmen_no_return_range(path, &log, lasers, config)?;
    let (t_robot_lidar, offset_why) = carmen_laser_offset(path, &log, lasers)?;
    let notes = vec![
        format!(
            "{} scans ({:?}), {} ODOM, {} lines with unused tags, {} with unknown tags",
            lasers.len(),
            kind,
            log.odom.len(),
            log.skipped_lines,
            log.unknown_lines
        ),
        format!("{} time stamps repaired", log.repaired_time_stamps),
        format!("no-return range {no_return_m} m ({no_return_why})"),
        format!(
            "laser at {:?} (x m, y m, yaw rad) on the robot ({offset_why})",
            t_robot_lidar.to_xy_yaw()
        ),
    ];
    let scans = lasers
        .iter()
        .map(|m| {
            let n = m.ranges.len();
            Scan2d {
                time_s: m.time_s,
                logged_time_s: m.ipc_timestamp,
                angle_min_rad: m.start_angle_rad.unwrap_or(-std::f64::consts::FRAC_PI_2),
                angle_increment_rad: m
                    .angular_resolution_rad
                    .unwrap_or_else(|| config.carmen_flaser_angle_step.step_rad(n)),
                range_min_m: 0.0,
                range_max_m: m
                    .max_range_m
                    .filter(|r| r.is_finite() && *r > 0.0)
                    .map_or(no_return_m, |r| r.min(no_return_m)),
                ranges_m: m.ranges.clone(),
            }
        })
        .collect();
    let odometry = match config.carmen_odometry {
        CarmenOdometry::Laser => OdometrySource::Poses {
            time_s: lasers.iter().map(|m| m.time_s).collect(),
            poses: lasers.iter().map(|m| xy_yaw(m.robot_pose)).collect(),
        },
        CarmenOdometry::Odom => {
            if log.odom.is_empty() {
                return Err(Error::file(
                    path,
                    "no ODOM messages (carmen_odometry = \"odom\")",
                ));
            }
            log.check_odom_time_order(path)?;
            OdometrySource::Poses {
                time_s: log.odom.iter().map(|m| m.time_s).collect(),
                poses: log.odom.iter().map(|m| xy_yaw(m.pose)).collect(),
            }
        }
    };
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .map(|n| n.split('.').next().unwrap_or(n).to_string())
        .unwrap_or_else(|| "carmen".to_string());
    Ok(Dataset2d {
        name,
        format: DatasetFormat::Carmen,
        path: path.to_path_buf(),
        scans,
        odometry,
        t_robot_lidar,
        kinect: None,
        notes,
    })
}

fn xy_yaw(p: [f64; 3]) -> Rigid2 {
    Rigid2::from_xy_yaw(p[0], p[1], p[2])
}

/// The "no return" range for a CARMEN log (see [`DatasetConfig::carmen_max_range_m`]).
fn carmen_no_return_range(
    path: &Path,
    log: &carmen::CarmenLog,
    lasers: &[carmen::LaserMessage],
    config: &DatasetConfig,
) -> Result<(f64, &'static str)> {
    if let Some(r) = config.carmen_max_range_m {
        if !(r.is_finite() && r > 0.0) {
            return Err(Error::msg(format!(
                "dataset config: carmen_max_range_m must be a positive number, got {r}"
            )));
        }
        return Ok((r, "carmen_max_range_m"));
    }
    for name in [
        "robot_front_laser_max",
        "laser_front_laser_max",
        "laser_front_laser_max_range",
    ] {
        if let Some(r) = log.param_f64(path, name)?.filter(|r| *r > 0.0) {
            return Ok((r, "PARAM"));
        }
    }
    let finite = || {
        lasers
            .iter()
            .flat_map(|m| m.ranges.iter())
            .filter(|r| r.is_finite())
    };
    let max = finite().fold(f32::NEG_INFINITY, |a, &b| a.max(b));
    if max <= 0.0 {
        return Ok((f64::INFINITY, "no readings"));
    }
    let total = finite().count();
    let plateau = f64::from(max) - 0.005;
    let at_max = finite().filter(|&&r| f64::from(r) >= plateau).count();
    Ok(if at_max * 1000 >= total && at_max >= 10 {
        (plateau, "plateau of the log's largest reading")
    } else {
        (f64::INFINITY, "none: the largest reading is no plateau")
    })
}

/// T_robot_lidar for a CARMEN log: PARAM `robot_frontlaser_offset` (forward, m; with
/// `robot_frontlaser_side_offset` and `robot_frontlaser_angular_offset` when present), else
/// the median offset of the laser pose from the robot pose over all laser messages.
fn carmen_laser_offset(
    path: &Path,
    log: &carmen::CarmenLog,
    lasers: &[carmen::LaserMessage],
) -> Result<(Rigid2, &'static str)> {
    if let Some(forward) = log.param_f64(path, "robot_frontlaser_offset")? {
        let side = log
            .param_f64(path, "robot_frontlaser_side_offset")?
            .unwrap_or(0.0);
        let yaw = log
            .param_f64(path, "robot_frontlaser_angular_offset")?
            .unwrap_or(0.0);
        return Ok((Rigid2::from_xy_yaw(forward, side, yaw), "PARAM"));
    }
    let mut parts: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for m in lasers {
        let offset = xy_yaw(m.robot_pose).between(&xy_yaw(m.laser_pose));
        for (v, x) in parts.iter_mut().zip(offset.to_xy_yaw()) {
            v.push(x);
        }
    }
    let median = |v: &mut Vec<f64>| percentile(v, 50.0);
    let [mut x, mut y, mut yaw] = parts;
    Ok((
        Rigid2::from_xy_yaw(median(&mut x), median(&mut y), median(&mut yaw)),
        "median laser pose relative to the robot pose",
    ))
}
