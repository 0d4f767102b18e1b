//! The ECE 276A "LiDAR-Based SLAM" course layout (`../shared/docs/DATASETS.md` §1):
//! `data/Encoders{N}.npz`, `data/Hokuyo{N}.npz`, `data/Imu{N}.npz`, `data/Kinect{N}.npz`,
//! `dataRGBD/Disparity{N}/disparity{N}_{k}.png`, `dataRGBD/RGB{N}/rgb{N}_{k}.png` (k from 1).
//!
//! [`Ece276aRecording`] is the in-memory form of one dataset index, as plain data; the reader
//! and writer convert it to and from the exact course files. Readers check dtypes, shapes,
//! matching lengths, finite values and time stamps that never go backwards; every problem is a
//! one-line error naming the file.

use super::npz::{NpyArray, NpyData, NpzFile, NpzWriter};
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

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

/// `root/data/Encoders{n}.npz`.
pub fn encoders_path(root: &Path, n: u32) -> PathBuf {
    root.join("data").join(format!("Encoders{n}.npz"))
}

/// `root/data/Imu{n}.npz`.
pub fn imu_path(root: &Path, n: u32) -> PathBuf {
    root.join("data").join(format!("Imu{n}.npz"))
}

/// `root/data/Hokuyo{n}.npz`.
pub fn hokuyo_path(root: &Path, n: u32) -> PathBuf {
    root.join("data").join(format!("Hokuyo{n}.npz"))
}

/// `root/data/Kinect{n}.npz`.
pub fn kinect_path(root: &Path, n: u32) -> PathBuf {
    root.join("data").join(format!("Kinect{n}.npz"))
}

/// `root/dataRGBD/Disparity{n}/disparity{n}_{k}.png`, k counting from 1
/// (time: `Kinect::disparity_time_stamps[k - 1]`).
pub fn disparity_png_path(root: &Path, n: u32, k: usize) -> PathBuf {
    root.join("dataRGBD")
        .join(format!("Disparity{n}"))
        .join(format!("disparity{n}_{k}.png"))
}

/// `root/dataRGBD/RGB{n}/rgb{n}_{k}.png`, k counting from 1
/// (time: `Kinect::rgb_time_stamps[k - 1]`).
pub fn rgb_png_path(root: &Path, n: u32, k: usize) -> PathBuf {
    root.join("dataRGBD")
        .join(format!("RGB{n}"))
        .join(format!("rgb{n}_{k}.png"))
}

/// Every dataset number N with a `root/data/Encoders{N}.npz`, ascending.
pub fn find_indices(root: &Path) -> Result<Vec<u32>> {
    let data = root.join("data");
    let entries = std::fs::read_dir(&data).map_err(|e| Error::file(&data, e))?;
    let mut indices = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::file(&data, e))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        if let Some(n) = name
            .strip_prefix("Encoders")
            .and_then(|r| r.strip_suffix(".npz"))
            .filter(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
            .and_then(|d| d.parse::<u32>().ok())
        {
            indices.push(n);
        }
    }
    indices.sort_unstable();
    Ok(indices)
}

/// Time stamps must be finite and never go backwards.
fn check_time_stamps(npz: &NpzFile, name: &str, times: &[f64]) -> Result<()> {
    if times.is_empty() {
        return Err(Error::file(
            npz.path(),
            format!("array \"{name}\" is empty (no readings)"),
        ));
    }
    for (k, &t) in times.iter().enumerate() {
        if !t.is_finite() {
            return Err(Error::file(
                npz.path(),
                format!("array \"{name}\" has a non-finite time stamp {t} at index {k}"),
            ));
        }
        if k > 0 && t < times[k - 1] {
            return Err(Error::file(
                npz.path(),
                format!(
                    "array \"{name}\": time stamps go backwards at index {k} ({t} after {})",
                    times[k - 1]
                ),
            ));
        }
    }
    Ok(())
}

fn check_same_length(npz: &NpzFile, a: (&str, usize), b: (&str, usize)) -> Result<()> {
    if a.1 == b.1 {
        Ok(())
    } else {
        Err(Error::file(
            npz.path(),
            format!(
                "array \"{}\" has {} readings but \"{}\" has {}",
                a.0, a.1, b.0, b.1
            ),
        ))
    }
}

fn check_finite<const R: usize>(npz: &NpzFile, name: &str, values: &[[f64; R]]) -> Result<()> {
    match values.iter().position(|v| v.iter().any(|x| !x.is_finite())) {
        None => Ok(()),
        Some(k) => Err(Error::file(
            npz.path(),
            format!("array \"{name}\" has a non-finite value at reading {k}"),
        )),
    }
}

/// Reads `Encoders{N}.npz`.
pub fn read_encoders(path: &Path) -> Result<Encoders> {
    encoders_from_npz(NpzFile::open(path)?)
}

/// [`read_encoders`] from an archive already opened (e.g. [`NpzFile::from_bytes`]).
pub fn encoders_from_npz(mut npz: NpzFile) -> Result<Encoders> {
    let counts = npz.columns_i16::<4>("counts")?;
    let time_stamps = npz.vector_f64("time_stamps")?;
    check_time_stamps(&npz, "time_stamps", &time_stamps)?;
    check_same_length(
        &npz,
        ("counts", counts.len()),
        ("time_stamps", time_stamps.len()),
    )?;
    Ok(Encoders {
        counts,
        time_stamps,
    })
}

/// Reads `Imu{N}.npz`.
pub fn read_imu(path: &Path) -> Result<Imu> {
    imu_from_npz(NpzFile::open(path)?)
}

/// [`read_imu`] from an archive already opened.
pub fn imu_from_npz(mut npz: NpzFile) -> Result<Imu> {
    let angular_velocity = npz.columns_f64::<3>("angular_velocity")?;
    let linear_acceleration = npz.columns_f64::<3>("linear_acceleration")?;
    let time_stamps = npz.vector_f64("time_stamps")?;
    check_time_stamps(&npz, "time_stamps", &time_stamps)?;
    check_finite(&npz, "angular_velocity", &angular_velocity)?;
    check_finite(&npz, "linear_acceleration", &linear_acceleration)?;
    let n = ("time_stamps", time_stamps.len());
    check_same_length(&npz, ("angular_velocity", angular_velocity.len()), n)?;
    check_same_length(&npz, ("linear_acceleration", linear_acceleration.len()), n)?;
    Ok(Imu {
        angular_velocity,
        linear_acceleration,
        time_stamps,
    })
}

/// Reads `Hokuyo{N}.npz`. Ranges may hold NaN/inf or out-of-range values (invalid readings,
/// dropped later); the geometry scalars must be finite and sensible.
pub fn read_hokuyo(path: &Path) -> Result<Hokuyo> {
    hokuyo_from_npz(NpzFile::open(path)?)
}

/// [`read_hokuyo`] from an archive already opened.
pub fn hokuyo_from_npz(mut npz: NpzFile) -> Result<Hokuyo> {
    let hokuyo = Hokuyo {
        angle_min: npz.scalar_f64("angle_min")?,
        angle_max: npz.scalar_f64("angle_max")?,
        angle_increment: npz.scalar_f64("angle_increment")?,
        range_min: npz.scalar_f64("range_min")?,
        range_max: npz.scalar_i64("range_max")?,
        ranges: npz.matrix_columns_f32("ranges")?,
        time_stamps: npz.vector_f64("time_stamps")?,
    };
    check_time_stamps(&npz, "time_stamps", &hokuyo.time_stamps)?;
    check_same_length(
        &npz,
        ("ranges", hokuyo.ranges.len()),
        ("time_stamps", hokuyo.time_stamps.len()),
    )?;
    let bad = |msg: String| Err(Error::file(npz.path(), msg));
    for (name, v) in [
        ("angle_min", hokuyo.angle_min),
        ("angle_max", hokuyo.angle_max),
        ("angle_increment", hokuyo.angle_increment),
        ("range_min", hokuyo.range_min),
    ] {
        if !v.is_finite() {
            return bad(format!("array \"{name}\" is not finite ({v})"));
        }
    }
    if hokuyo.angle_increment <= 0.0 {
        return bad(format!(
            "array \"angle_increment\" must be positive, got {}",
            hokuyo.angle_increment
        ));
    }
    if hokuyo.range_min < 0.0 || (hokuyo.range_max as f64) <= hokuyo.range_min {
        return bad(format!(
            "bad range limits: range_min {} m, range_max {} m",
            hokuyo.range_min, hokuyo.range_max
        ));
    }
    Ok(hokuyo)
}

/// Reads `Kinect{N}.npz` (the frame times; the images are PNG files).
pub fn read_kinect(path: &Path) -> Result<Kinect> {
    kinect_from_npz(NpzFile::open(path)?)
}

/// [`read_kinect`] from an archive already opened.
pub fn kinect_from_npz(mut npz: NpzFile) -> Result<Kinect> {
    let kinect = Kinect {
        disparity_time_stamps: npz.vector_f64("disparity_time_stamps")?,
        rgb_time_stamps: npz.vector_f64("rgb_time_stamps")?,
    };
    check_time_stamps(&npz, "disparity_time_stamps", &kinect.disparity_time_stamps)?;
    check_time_stamps(&npz, "rgb_time_stamps", &kinect.rgb_time_stamps)?;
    Ok(kinect)
}

/// Reads dataset `index` under `root` (`root/data/...`). Encoders and IMU are required;
/// Hokuyo and Kinect are `None` when their files are absent (a present but broken file is an
/// error).
pub fn read_recording(root: &Path, index: u32) -> Result<Ece276aRecording> {
    let optional = |path: PathBuf| path.exists().then_some(path);
    Ok(Ece276aRecording {
        index,
        encoders: read_encoders(&encoders_path(root, index))?,
        imu: read_imu(&imu_path(root, index))?,
        hokuyo: optional(hokuyo_path(root, index))
            .map(|p| read_hokuyo(&p))
            .transpose()?,
        kinect: optional(kinect_path(root, index))
            .map(|p| read_kinect(&p))
            .transpose()?,
    })
}

/// Writes `Encoders{N}.npz` in the course format: `counts` int16 (4, N) Fortran order,
/// `time_stamps` float64 (N,).
pub fn write_encoders(path: &Path, encoders: &Encoders) -> Result<()> {
    let mut npz = NpzWriter::new(path);
    let flat = encoders.counts.iter().flatten().copied().collect();
    npz.add("counts", &fortran(path, 4, NpyData::I16(flat))?)?;
    npz.add("time_stamps", &vector(&encoders.time_stamps))?;
    npz.finish()
}

/// Writes `Imu{N}.npz`: `angular_velocity`, `linear_acceleration` float64 (3, N) Fortran
/// order, `time_stamps` float64 (N,).
pub fn write_imu(path: &Path, imu: &Imu) -> Result<()> {
    let mut npz = NpzWriter::new(path);
    let columns = |v: &[[f64; 3]]| NpyData::F64(v.iter().flatten().copied().collect());
    npz.add(
        "angular_velocity",
        &fortran(path, 3, columns(&imu.angular_velocity))?,
    )?;
    npz.add(
        "linear_acceleration",
        &fortran(path, 3, columns(&imu.linear_acceleration))?,
    )?;
    npz.add("time_stamps", &vector(&imu.time_stamps))?;
    npz.finish()
}

/// Writes `Hokuyo{N}.npz`: 0-d float64 `angle_min`, `angle_max`, `range_min`; (1, 1) float64
/// `angle_increment`; 0-d int64 `range_max`; `ranges` float64 (beams, N) Fortran order (each
/// scan contiguous, like the course's other (k, N) arrays; the values are the f32 ranges
/// widened exactly); `time_stamps` float64 (N,).
pub fn write_hokuyo(path: &Path, hokuyo: &Hokuyo) -> Result<()> {
    let beams = hokuyo.ranges.first().map_or(0, Vec::len);
    if beams == 0 {
        return Err(Error::file(
            path,
            "cannot write a Hokuyo file without scans",
        ));
    }
    if let Some(k) = hokuyo.ranges.iter().position(|r| r.len() != beams) {
        return Err(Error::file(
            path,
            format!(
                "scan {k} has {} beams, scan 0 has {beams}",
                hokuyo.ranges[k].len()
            ),
        ));
    }
    let mut npz = NpzWriter::new(path);
    let scalar = |x: f64| NpyArray::scalar(NpyData::F64(vec![x]));
    npz.add("angle_min", &scalar(hokuyo.angle_min))?;
    npz.add("angle_max", &scalar(hokuyo.angle_max))?;
    npz.add(
        "angle_increment",
        &NpyArray::new(
            vec![1, 1],
            false,
            NpyData::F64(vec![hokuyo.angle_increment]),
        )?,
    )?;
    npz.add("range_min", &scalar(hokuyo.range_min))?;
    npz.add(
        "range_max",
        &NpyArray::scalar(NpyData::I64(vec![hokuyo.range_max])),
    )?;
    let flat = hokuyo
        .ranges
        .iter()
        .flatten()
        .map(|&r| f64::from(r))
        .collect();
    npz.add("ranges", &fortran(path, beams, NpyData::F64(flat))?)?;
    npz.add("time_stamps", &vector(&hokuyo.time_stamps))?;
    npz.finish()
}

/// Writes `Kinect{N}.npz`: `disparity_time_stamps`, `rgb_time_stamps` float64 (N,).
pub fn write_kinect(path: &Path, kinect: &Kinect) -> Result<()> {
    let mut npz = NpzWriter::new(path);
    npz.add(
        "disparity_time_stamps",
        &vector(&kinect.disparity_time_stamps),
    )?;
    npz.add("rgb_time_stamps", &vector(&kinect.rgb_time_stamps))?;
    npz.finish()
}

/// Writes `root/data/{Encoders,Imu,Hokuyo,Kinect}{N}.npz` (the last two when present),
/// creating `root/data`. The Kinect images are written by others at [`disparity_png_path`]
/// and [`rgb_png_path`].
pub fn write_recording(root: &Path, recording: &Ece276aRecording) -> Result<()> {
    let data = root.join("data");
    std::fs::create_dir_all(&data).map_err(|e| Error::file(&data, e))?;
    let n = recording.index;
    write_encoders(&encoders_path(root, n), &recording.encoders)?;
    write_imu(&imu_path(root, n), &recording.imu)?;
    if let Some(hokuyo) = &recording.hokuyo {
        write_hokuyo(&hokuyo_path(root, n), hokuyo)?;
    }
    if let Some(kinect) = &recording.kinect {
        write_kinect(&kinect_path(root, n), kinect)?;
    }
    Ok(())
}

fn fortran(path: &Path, rows: usize, data: NpyData) -> Result<NpyArray> {
    NpyArray::fortran_columns(rows, data).map_err(|e| Error::file(path, e))
}

fn vector(values: &[f64]) -> NpyArray {
    NpyArray::vector(NpyData::F64(values.to_vec()))
}
