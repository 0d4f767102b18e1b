//! The simulator: a differential-drive robot driving a loop through a 2D world, recorded as a
//! complete ECE 276A dataset (`../shared/docs/DATASETS.md` §1) plus ground truth.
//!
//! `gridslam simulate --out DIR [--seed N] [--duration SECONDS] [--world NAME]` writes
//! `DIR/data/{Encoders,Hokuyo,Imu,Kinect}{N}.npz` (through `dataset::ece276a::write_recording`),
//! `DIR/dataRGBD/Disparity{N}/disparity{N}_{k}.png` (16-bit), `DIR/dataRGBD/RGB{N}/rgb{N}_{k}.png`
//! (8-bit RGB) and `DIR/groundtruth/` (see [`groundtruth`]). Same configuration and seed ⇒ the
//! same bytes: all noise comes from [`rng::Rng`] streams keyed by (seed, sensor, frame), and
//! each image is rendered from its own stream, independent of thread scheduling.
//!
//! - World ([`world`]): built-in `office` (default; 13 m × 9 m, ring corridor around two rooms
//!   with doors, cabinets, pillars, an open outside door, a different two-colour tile checker
//!   per corridor side and room) or `hall`. Walls are vertical segments, boxes solid.
//! - Motion ([`motion::MotionConfig`]): still for 1 s, then turn-in-place + drive through the
//!   waypoints at ≤ 0.6 m/s, ≤ 0.8 rad/s; the default 75 s closes the 32 m loop at ≈ 68 s
//!   and drives 4 m past the start.
//! - Encoders ([`sensors::EncoderConfig`]): 40 Hz, integer ticks (0.0022166 m/tick) with the
//!   fraction carried over, skid-steer effective track 0.45 m, 2 % per-reading slip noise and
//!   rare slip events (+50 %).
//! - IMU ([`sensors::ImuConfig`]): 100 Hz, yaw-rate bias +0.002 rad/s with a slow random walk,
//!   0.01 rad/s noise; accelerations in g.
//! - Hokuyo ([`sensors::HokuyoConfig`]): 40 Hz, 1081 beams over 270° from 0.133 m ahead of the
//!   centre, σ = 0.01 m (0.017 m beyond 10 m), 0.5 % dropouts (0 m), 65.533 m where nothing is
//!   within 30 m (through the open door).
//! - Kinect ([`KinectConfig`]): disparity and RGB streams at 30 Hz (RGB 11 ms behind), 2 %
//!   dropped frames, 640×480, rendered through the inverse of the course models
//!   ([`kinect`]); disparity noise and RGB noise are off by default (they make the PNGs 10–40×
//!   larger and slower) and configurable.
//! - Time: each stream samples the true motion at its own jittered times (±1–2 ms); stamps are
//!   unix seconds `start_unix_s + t`.

pub mod from_log;
pub mod groundtruth;
pub mod kinect;
pub mod motion;
pub mod rng;
pub mod sensors;
pub mod world;

use crate::base::out_dir::OutputDir;
use crate::dataset::ece276a::{Ece276aRecording, Kinect};
use crate::dataset::ece276a::{disparity_png_path, rgb_png_path};
use crate::error::{Error, Result, WithPath};
use crate::maps::texture::{KINECT_HEIGHT, KINECT_WIDTH, KinectCalibration};
use motion::{MotionConfig, Trajectory};
use rng::Rng;
use sensors::{EncoderConfig, HokuyoConfig, ImuConfig};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use world::World;

pub use kinect::KinectConfig;

/// Random stream ids, one per sensor.
const STREAM_ENCODER: u64 = 1;
const STREAM_IMU: u64 = 2;
const STREAM_HOKUYO: u64 = 3;
const STREAM_DISPARITY: u64 = 4;
const STREAM_RGB: u64 = 5;
const STREAM_TIMES: u64 = 6;

/// Everything the simulator does, configurable.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Seed of every random stream.
    pub seed: u64,
    /// Recorded robot time (s).
    pub duration_s: f64,
    /// Built-in world name (see [`world::BUILTIN_WORLDS`]).
    pub world: String,
    /// Dataset index N in the file names.
    pub index: u32,
    /// Unix time of the recording's start (s).
    pub start_unix_s: f64,
    /// Robot motion.
    pub motion: MotionConfig,
    /// Wheel encoders.
    pub encoders: EncoderConfig,
    /// IMU.
    pub imu: ImuConfig,
    /// Hokuyo LiDAR.
    pub hokuyo: HokuyoConfig,
    /// Kinect streams.
    pub kinect: KinectConfig,
    /// `--from-log` only: how the odometry of the real scans is corrupted.
    pub odometry_corruption: from_log::OdometryCorruption,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            duration_s: 75.0,
            world: "office".into(),
            index: 20,
            start_unix_s: 1_544_000_000.0,
            motion: MotionConfig::default(),
            encoders: EncoderConfig::default(),
            imu: ImuConfig::default(),
            hokuyo: HokuyoConfig::default(),
            kinect: KinectConfig::default(),
            odometry_corruption: from_log::OdometryCorruption::default(),
        }
    }
}

impl SimConfig {
    /// The defaults, overridden by the TOML file at `path` when given (any subset of the
    /// settings; unknown keys are errors naming the file).
    pub fn load(path: Option<&Path>) -> Result<SimConfig> {
        match path {
            Some(path) => {
                let text = std::fs::read_to_string(path).with_path(path)?;
                toml::from_str::<SimConfig>(&text).map_err(|e| Error::file(path, e.message()))
            }
            None => Ok(SimConfig::default()),
        }
    }
}

/// A simulated recording in memory (everything but the images, which are rendered while
/// writing).
pub struct Simulation {
    pub config: SimConfig,
    pub world: World,
    pub trajectory: Trajectory,
    /// The course-format data (unix time stamps).
    pub recording: Ece276aRecording,
    /// Recording-relative times (s) of the disparity and RGB frames.
    pub disparity_times_s: Vec<f64>,
    pub rgb_times_s: Vec<f64>,
}

impl Simulation {
    /// True `T_world_robot` at unix time `t`.
    pub fn pose_at_unix(&self, t_unix_s: f64) -> crate::geometry::Rigid2 {
        self.trajectory.pose_at(t_unix_s - self.config.start_unix_s)
    }
}

fn validate(config: &SimConfig) -> Result<World> {
    let world = World::builtin(&config.world).ok_or_else(|| {
        Error::msg(format!(
            "unknown world `{}` (built-in worlds: {})",
            config.world,
            world::BUILTIN_WORLDS.join(", ")
        ))
    })?;
    if !(config.duration_s > 0.0 && config.duration_s <= 3600.0) {
        return Err(Error::msg(format!(
            "duration must be in (0, 3600] s, got {}",
            config.duration_s
        )));
    }
    let rates = [
        config.encoders.rate_hz,
        config.imu.rate_hz,
        config.hokuyo.rate_hz,
        config.kinect.rate_hz,
    ];
    if rates.iter().any(|r| !(*r > 0.0 && *r <= 1000.0)) {
        return Err(Error::msg("sensor rates must be in (0, 1000] Hz"));
    }
    if !(config.motion.step_s > 0.0 && config.motion.step_s <= 0.01) {
        return Err(Error::msg("motion.step_s must be in (0, 0.01] s"));
    }
    Ok(world)
}

/// Simulates the motion and all sensors (the Kinect only as time stamps).
pub fn simulate(config: &SimConfig) -> Result<Simulation> {
    let world = validate(config)?;
    let seed = config.seed;
    let trajectory = Trajectory::drive(&world.waypoints, &config.motion, config.duration_s);
    let end = trajectory.end_s();
    let faces = world.faces();
    let mut time_rng = Rng::stream(seed, STREAM_TIMES, 0);
    let unix =
        |times: &[f64]| -> Vec<f64> { times.iter().map(|t| config.start_unix_s + t).collect() };

    let enc_times = sensors::sample_times(
        0.0,
        end,
        config.encoders.rate_hz,
        config.encoders.jitter_s,
        &mut time_rng,
    );
    let counts = sensors::simulate_encoders(
        &trajectory,
        &enc_times,
        &config.encoders,
        &mut Rng::stream(seed, STREAM_ENCODER, 0),
    );
    let imu_times = sensors::sample_times(
        0.003,
        end,
        config.imu.rate_hz,
        config.imu.jitter_s,
        &mut time_rng,
    );
    let (gyro, accel) = sensors::simulate_imu(
        &trajectory,
        &imu_times,
        &config.imu,
        &mut Rng::stream(seed, STREAM_IMU, 0),
    );
    let lidar_times = sensors::sample_times(
        0.010,
        end,
        config.hokuyo.rate_hz,
        config.hokuyo.jitter_s,
        &mut time_rng,
    );
    let mut hokuyo = sensors::simulate_hokuyo(
        &trajectory,
        &faces,
        &lidar_times,
        &config.hokuyo,
        &mut Rng::stream(seed, STREAM_HOKUYO, 0),
    );
    hokuyo.time_stamps = unix(&lidar_times);

    let (disparity_times_s, rgb_times_s) = if config.kinect.enabled {
        let mut frame_times = |offset: f64| {
            let mut times =
                sensors::sample_times(offset, end, config.kinect.rate_hz, 0.002, &mut time_rng);
            let keep: Vec<bool> = times
                .iter()
                .map(|_| !time_rng.chance(config.kinect.drop_probability))
                .collect();
            let mut k = 0;
            times.retain(|_| {
                k += 1;
                keep[k - 1]
            });
            times
        };
        let d = frame_times(0.020);
        let r = frame_times(0.020 + config.kinect.rgb_offset_s);
        (d, r)
    } else {
        (Vec::new(), Vec::new())
    };
    let recording = Ece276aRecording {
        index: config.index,
        encoders: sensors::encoders(counts, unix(&enc_times)),
        imu: sensors::imu(gyro, accel, unix(&imu_times)),
        hokuyo: Some(hokuyo),
        kinect: config.kinect.enabled.then(|| Kinect {
            disparity_time_stamps: unix(&disparity_times_s),
            rgb_time_stamps: unix(&rgb_times_s),
        }),
    };
    Ok(Simulation {
        config: config.clone(),
        world,
        trajectory,
        recording,
        disparity_times_s,
        rgb_times_s,
    })
}

/// What [`write_simulation`] wrote.
#[derive(Clone, Debug, Serialize)]
pub struct SimSummary {
    pub out_dir: PathBuf,
    pub encoder_readings: usize,
    pub imu_readings: usize,
    pub hokuyo_scans: usize,
    pub disparity_frames: usize,
    pub rgb_frames: usize,
    /// True path length (m).
    pub path_length_m: f64,
    /// Total size of the written files (bytes).
    pub bytes: u64,
}

/// Writes the dataset and ground truth into `out_dir` (built under a temporary name and moved
/// into place when complete). An existing `out_dir` is replaced only if it is an earlier
/// gridslam output (see [`crate::base::out_dir`]).
pub fn write_simulation(out_dir: &Path, sim: &Simulation) -> Result<SimSummary> {
    let out = OutputDir::create(out_dir, &[])?;
    let root = out.path();
    for sub in ["data", "groundtruth"] {
        std::fs::create_dir_all(root.join(sub)).with_path(root.join(sub))?;
    }
    crate::dataset::ece276a::write_recording(root, &sim.recording)?;
    if sim.config.kinect.enabled {
        write_kinect_images(root, sim)?;
    }
    let gt = root.join("groundtruth");
    let hokuyo_unix = &sim
        .recording
        .hokuyo
        .as_ref()
        .map(|h| h.time_stamps.clone())
        .unwrap_or_default();
    let poses: Vec<_> = hokuyo_unix.iter().map(|&t| sim.pose_at_unix(t)).collect();
    crate::base::tum::write_tum_2d(&gt.join("trajectory.tum"), hokuyo_unix, &poses)?;
    groundtruth::write_maps(&gt, &sim.world, &sim.world.faces())?;
    let bytes = dir_size(root)?;
    let out_dir = out.commit()?;
    Ok(SimSummary {
        out_dir,
        encoder_readings: sim.recording.encoders.time_stamps.len(),
        imu_readings: sim.recording.imu.time_stamps.len(),
        hokuyo_scans: hokuyo_unix.len(),
        disparity_frames: sim.disparity_times_s.len(),
        rgb_frames: sim.rgb_times_s.len(),
        path_length_m: sim.trajectory.states.last().map_or(0.0, |s| s.distance_m),
        bytes,
    })
}

fn dir_size(dir: &Path) -> Result<u64> {
    let mut total = 0;
    for entry in std::fs::read_dir(dir).with_path(dir)? {
        let entry = entry.with_path(dir)?;
        let meta = entry.metadata().with_path(entry.path())?;
        total += if meta.is_dir() {
            dir_size(&entry.path())?
        } else {
            meta.len()
        };
    }
    Ok(total)
}

/// One image job: disparity (`false`) or RGB (`true`) frame k (from 1) at recording time t.
#[derive(Clone, Copy)]
struct ImageJob {
    rgb: bool,
    k: usize,
    t_s: f64,
}

/// Renders and writes every Kinect frame, on up to two threads. Each frame's noise comes from
/// its own stream, so the bytes do not depend on scheduling.
fn write_kinect_images(root: &Path, sim: &Simulation) -> Result<()> {
    let index = sim.config.index;
    for dir in [format!("Disparity{index}"), format!("RGB{index}")] {
        let path = root.join("dataRGBD").join(dir);
        std::fs::create_dir_all(&path).with_path(&path)?;
    }
    let mut jobs: Vec<ImageJob> = Vec::new();
    for (k, &t_s) in sim.disparity_times_s.iter().enumerate() {
        jobs.push(ImageJob {
            rgb: false,
            k: k + 1,
            t_s,
        });
    }
    for (k, &t_s) in sim.rgb_times_s.iter().enumerate() {
        jobs.push(ImageJob {
            rgb: true,
            k: k + 1,
            t_s,
        });
    }
    let cal = KinectCalibration::default();
    let max_depth = sim.config.kinect.max_depth_m;
    let depth_camera = kinect::CameraModel::new(&cal, false, max_depth);
    let rgb_camera = kinect::CameraModel::new(&cal, true, max_depth);
    let faces = sim.world.faces();
    let floor = kinect::FloorRaster::new(&sim.world);
    let threads = crate::base::cores::available_cores().min(2);
    let results: Vec<Result<()>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|worker| {
                let jobs = &jobs;
                let (depth_camera, rgb_camera, faces, cal, floor) =
                    (&depth_camera, &rgb_camera, &faces, &cal, &floor);
                scope.spawn(move || -> Result<()> {
                    for job in jobs.iter().skip(worker).step_by(threads) {
                        let pose = sim.trajectory.pose_at(job.t_s);
                        let kc = &sim.config.kinect;
                        if job.rgb {
                            let mut rng = Rng::stream(sim.config.seed, STREAM_RGB, job.k as u64);
                            let pixels =
                                kinect::render_rgb(rgb_camera, floor, faces, &pose, kc, &mut rng);
                            let path = rgb_png_path(root, index, job.k);
                            write_png(&path, &pixels_rgb(pixels, &path)?)?;
                        } else {
                            let mut rng =
                                Rng::stream(sim.config.seed, STREAM_DISPARITY, job.k as u64);
                            let d = kinect::render_disparity(
                                depth_camera,
                                cal,
                                faces,
                                &pose,
                                kc,
                                &mut rng,
                            );
                            let path = disparity_png_path(root, index, job.k);
                            write_png(&path, &pixels_disparity(d, &path)?)?;
                        }
                    }
                    Ok(())
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(Error::msg("image writer thread panicked")))
            })
            .collect()
    });
    results.into_iter().collect()
}

fn pixels_rgb(pixels: Vec<u8>, path: &Path) -> Result<image::DynamicImage> {
    image::RgbImage::from_raw(KINECT_WIDTH as u32, KINECT_HEIGHT as u32, pixels)
        .map(image::DynamicImage::ImageRgb8)
        .ok_or_else(|| Error::file(path, "RGB buffer size mismatch"))
}

fn pixels_disparity(pixels: Vec<u16>, path: &Path) -> Result<image::DynamicImage> {
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
        KINECT_WIDTH as u32,
        KINECT_HEIGHT as u32,
        pixels,
    )
    .map(image::DynamicImage::ImageLuma16)
    .ok_or_else(|| Error::file(path, "disparity buffer size mismatch"))
}

fn write_png(path: &Path, image: &image::DynamicImage) -> Result<()> {
    let mut bytes = Vec::new();
    image
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .with_path(path)?;
    std::fs::write(path, bytes).with_path(path)
}
