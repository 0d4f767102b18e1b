//! The ECE 276A "LiDAR-Based SLAM" course layout (`../shared/docs/DATASETS.md` §1):
//! `data/Encoders{N}.npz`, `data/Hokuyo{N}.npz`, `data/Imu{N}.npz`, `data/Kinect{N}.npz`,
//! `dataRGBD/Disparity{N}/disparity{N}_{k}.png`, `dataRGBD/RGB{N}/rgb{N}_{k}.png` (k from 1).
//!
//! [`Ece276aRecording`] is the in-memory form of one dataset index, as plain data; the reader
//! and writer convert it to and from the exact course files.

/// Wheel encoder readings, ~40 Hz: ticks since the previous reading (forward positive).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Encoders {
    /// Per reading: [FR, FL, RR, RL] ticks (file: `counts` int16 (4, N), Fortran order).
    pub counts: Vec<[i16; 4]>,
    /// Unix seconds (file: `time_stamps` float64 (N,)).
    pub time_stamps: Vec<f64>,
}

/// IMU readings, ~100 Hz.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Imu {
    /// rad/s, [x, y, z] per reading; z (row 2 in the file) is the yaw rate
    /// (file: `angular_velocity` float64 (3, N), Fortran order).
    pub angular_velocity: Vec<[f64; 3]>,
    /// In g (file: `linear_acceleration` float64 (3, N), Fortran order).
    pub linear_acceleration: Vec<[f64; 3]>,
    pub time_stamps: Vec<f64>,
}

/// Hokuyo UTM-30LX scans, 40 Hz, 1081 beams over 270°, beam 0 at `angle_min`, counter-clockwise.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Hokuyo {
    /// rad (file: 0-d float64, −2.35619449).
    pub angle_min: f64,
    /// rad (file: 0-d float64, +2.35619449).
    pub angle_max: f64,
    /// rad (file: float64 of shape (1, 1), 0.00436332).
    pub angle_increment: f64,
    /// m (file: 0-d float64, 0.1).
    pub range_min: f64,
    /// m (file: 0-d integer, 30).
    pub range_max: i64,
    /// Per scan: one range per beam, metres (file: `ranges` (1081, N), rows = beams).
    pub ranges: Vec<Vec<f32>>,
    pub time_stamps: Vec<f64>,
}

/// Kinect frame times (images live under `dataRGBD/`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Kinect {
    /// Time of `disparity{N}_{k}.png` is `disparity_time_stamps[k - 1]`.
    pub disparity_time_stamps: Vec<f64>,
    /// Time of `rgb{N}_{k}.png` is `rgb_time_stamps[k - 1]`.
    pub rgb_time_stamps: Vec<f64>,
}

/// One dataset index of the course layout.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Ece276aRecording {
    /// The dataset number N in the file names.
    pub index: u32,
    pub encoders: Encoders,
    pub imu: Imu,
    /// Absent in `../shared/datasets/ece276a` (only the simulator writes it there).
    pub hokuyo: Option<Hokuyo>,
    pub kinect: Option<Kinect>,
}
