//! KITTI odometry sequences: Velodyne scans (`velodyne/NNNNNN.bin`), the calibration `Tr`
//! (Velodyne → cam0), timestamps, and ground-truth / estimated poses in the 3×4 text format.
//!
//! Frames: `T_velo_i` is the pose of the Velodyne at frame i in the Velodyne frame of the first
//! frame of a run; KITTI pose files hold cam0 poses `P_i`, related by
//! `T_velo_i = Tr⁻¹ · P_i · Tr` (and `P_i = Tr · T_velo_i · Tr⁻¹`).

use crate::error::{Error, Result, WithPath};
use crate::geometry::{Point, Rigid3};
use std::fmt::Write as _;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// KISS-ICP's KITTI vertical-angle correction (degrees): the HDL-64E scans of the odometry
/// benchmark are tilted down by about this much; each point is raised by it in elevation.
pub const KITTI_VERTICAL_ANGLE_OFFSET_DEG: f64 = 0.205;

/// One scan file of a sequence.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScanFile {
    /// The frame number (the file stem, e.g. 12 for `000012.bin`).
    pub frame: usize,
    pub path: PathBuf,
}

/// Lists `SEQ_DIR/velodyne/*.bin`, sorted by frame number. Errors when the folder is missing,
/// holds no `.bin` file, or a `.bin` name is not a frame number.
pub fn list_scans(seq_dir: &Path) -> Result<Vec<ScanFile>> {
    let velodyne = seq_dir.join("velodyne");
    let entries = std::fs::read_dir(&velodyne).with_path(&velodyne)?;
    let mut scans = Vec::new();
    for entry in entries {
        let path = entry.with_path(&velodyne)?.path();
        if path.extension().and_then(|e| e.to_str()) != Some("bin") {
            continue;
        }
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
        let frame = stem
            .parse::<usize>()
            .map_err(|_| Error::file(&path, "scan file name is not a frame number (NNNNNN.bin)"))?;
        scans.push(ScanFile { frame, path });
    }
    if scans.is_empty() {
        return Err(Error::file(&velodyne, "no .bin scans in the folder"));
    }
    scans.sort_by_key(|s| s.frame);
    if let Some(w) = scans.windows(2).find(|w| w[0].frame == w[1].frame) {
        return Err(Error::file(
            &w[1].path,
            format!("frame {} appears twice", w[1].frame),
        ));
    }
    Ok(scans)
}

/// Which frames to run: Rust range syntax, `A..B` (B excluded), `A..=B` (B included), `A..`
/// (to the last scan), `..B`, `..=B`, or a single frame `A`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameRange {
    pub start: usize,
    /// One past the last frame; `None` = up to the last scan present.
    pub end: Option<usize>,
}

impl std::str::FromStr for FrameRange {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        let bad = || Error::msg(format!("--frames {s:?}: expected A..B, A..=B, A.. or A"));
        let number = |t: &str| t.trim().parse::<usize>().map_err(|_| bad());
        let range = if let Some((a, b)) = s.split_once("..=") {
            let start = if a.trim().is_empty() { 0 } else { number(a)? };
            FrameRange {
                start,
                end: Some(number(b)? + 1),
            }
        } else if let Some((a, b)) = s.split_once("..") {
            let start = if a.trim().is_empty() { 0 } else { number(a)? };
            let end = if b.trim().is_empty() {
                None
            } else {
                Some(number(b)?)
            };
            FrameRange { start, end }
        } else {
            let frame = number(s)?;
            FrameRange {
                start: frame,
                end: Some(frame + 1),
            }
        };
        if range.end.is_some_and(|end| end <= range.start) {
            return Err(Error::msg(format!("--frames {s:?}: the range is empty")));
        }
        Ok(range)
    }
}

/// The scans of `range` (all of them for `None`). The selection must be contiguous: every frame
/// number in it must have a file, so the constant-velocity prediction and the per-frame errors
/// always see consecutive frames.
pub fn select_scans(scans: &[ScanFile], range: Option<FrameRange>) -> Result<Vec<ScanFile>> {
    let Some(first) = scans.first() else {
        return Err(Error::msg("no scans"));
    };
    let last_frame = scans[scans.len() - 1].frame;
    let wanted: Range<usize> = match range {
        None => first.frame..last_frame + 1,
        Some(r) => r.start..r.end.unwrap_or(last_frame + 1),
    };
    let selected: Vec<ScanFile> = scans
        .iter()
        .filter(|s| wanted.contains(&s.frame))
        .cloned()
        .collect();
    let velodyne = first.path.parent().unwrap_or(Path::new("."));
    let missing = wanted
        .clone()
        .zip(0..)
        .find(|&(frame, i)| selected.get(i).map(|s| s.frame) != Some(frame));
    if let Some((frame, _)) = missing {
        return Err(Error::file(
            velodyne.join(format!("{frame:06}.bin")),
            format!(
                "frame {frame} of the selection {}..{} is missing (scans present: {}..={})",
                wanted.start, wanted.end, first.frame, last_frame
            ),
        ));
    }
    Ok(selected)
}

/// Reads one scan into `points` (x, y, z in metres, Velodyne frame; reflectance dropped),
/// reusing `bytes` and `points`. Returns how many points were dropped for a non-finite
/// coordinate. Errors when the size is not a multiple of 16 bytes (4 × float32 per point).
pub fn read_velodyne_bin_into(
    path: &Path,
    bytes: &mut Vec<u8>,
    points: &mut Vec<Point<3>>,
) -> Result<usize> {
    use std::io::Read;
    bytes.clear();
    let file = std::fs::File::open(path).with_path(path)?;
    // At most one byte past the limit is read, whatever the file is (a special file such as
    // /dev/zero has no size to check first).
    file.take(MAX_SCAN_BYTES + 1)
        .read_to_end(bytes)
        .with_path(path)?;
    parse_velodyne_bin(path, bytes, points)
}

/// The largest `.bin` scan read: 64 MiB (4 Mi points; a Velodyne HDL-64E scan of KITTI has
/// about 120 000 points, 2 MB). A larger file is refused before it is parsed.
pub const MAX_SCAN_BYTES: u64 = 64 << 20;

/// [`read_velodyne_bin_into`] on the file's bytes already in memory (`path` only names the
/// file in errors).
pub fn parse_velodyne_bin(path: &Path, bytes: &[u8], points: &mut Vec<Point<3>>) -> Result<usize> {
    if bytes.len() as u64 > MAX_SCAN_BYTES {
        return Err(Error::file(
            path,
            format!(
                "more than {}, the limit for one scan (4 Mi points; a KITTI scan is about 2 MB): \
                 not a Velodyne scan",
                crate::base::limits::describe_bytes(MAX_SCAN_BYTES)
            ),
        ));
    }
    if !bytes.len().is_multiple_of(16) {
        return Err(Error::file(
            path,
            format!(
                "size {} bytes is not a multiple of 16 (x, y, z, reflectance as float32)",
                bytes.len()
            ),
        ));
    }
    points.clear();
    points.reserve(bytes.len() / 16);
    let mut dropped = 0;
    for record in bytes.chunks_exact(16) {
        let value = |i: usize| {
            f32::from_le_bytes([
                record[4 * i],
                record[4 * i + 1],
                record[4 * i + 2],
                record[4 * i + 3],
            ])
        };
        let (x, y, z) = (value(0), value(1), value(2));
        if x.is_finite() && y.is_finite() && z.is_finite() {
            points.push(Point::<3>::new(x as f64, y as f64, z as f64));
        } else {
            dropped += 1;
        }
    }
    Ok(dropped)
}

/// [`read_velodyne_bin_into`] with fresh buffers: the points and the non-finite count.
pub fn read_velodyne_bin(path: &Path) -> Result<(Vec<Point<3>>, usize)> {
    let mut points = Vec::new();
    let dropped = read_velodyne_bin_into(path, &mut Vec::new(), &mut points)?;
    Ok((points, dropped))
}

/// Raises every point's elevation by `offset_rad`, rotating it about the horizontal axis
/// `p × ẑ` (KISS-ICP's `CorrectKITTIScan`). Points on the z axis are left alone.
pub fn correct_vertical_angle(points: &mut [Point<3>], offset_rad: f64) {
    let (sin, cos) = offset_rad.sin_cos();
    for p in points.iter_mut() {
        let horizontal = (p.x * p.x + p.y * p.y).sqrt();
        if horizontal <= 0.0 {
            continue;
        }
        // Rodrigues with the unit axis a = (p × ẑ)/|p × ẑ| ⊥ p: p' = p cos θ + (a × p) sin θ,
        // and a × p = (ẑ |p|² − p (p·ẑ)) / horizontal.
        let norm2 = p.norm_squared();
        let up = Point::<3>::new(-p.x * p.z, -p.y * p.z, norm2 - p.z * p.z) / horizontal;
        *p = *p * cos + up * sin;
    }
}

/// Parses the 12 numbers of a row-major 3×4 matrix, or says what is wrong.
fn parse_3x4(values: &[&str]) -> std::result::Result<Rigid3, String> {
    if values.len() != 12 {
        return Err(format!(
            "expected 12 values (row-major 3x4), found {}",
            values.len()
        ));
    }
    let mut m = [0.0; 12];
    for (slot, v) in m.iter_mut().zip(values) {
        *slot = v
            .parse::<f64>()
            .map_err(|_| format!("{v:?} is not a number"))?;
        if !slot.is_finite() {
            return Err(format!("non-finite value {v:?}"));
        }
    }
    Ok(Rigid3::from_row_major_3x4(&m))
}

/// Reads a KITTI pose file: one row-major 3×4 pose per non-empty line (line i = frame i).
pub fn read_poses(path: &Path) -> Result<Vec<Rigid3>> {
    let text = std::fs::read_to_string(path).with_path(path)?;
    parse_poses(path, &text)
}

/// [`read_poses`] on text already in memory (`path` only names the file in errors).
pub fn parse_poses(path: &Path, text: &str) -> Result<Vec<Rigid3>> {
    let mut poses = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let values: Vec<&str> = line.split_whitespace().collect();
        let pose = parse_3x4(&values)
            .map_err(|msg| Error::file(path, format!("line {}: {msg}", i + 1)))?;
        poses.push(pose);
    }
    if poses.is_empty() {
        return Err(Error::file(path, "no poses"));
    }
    Ok(poses)
}

/// Formats poses as KITTI text: 12 row-major values per line, in `%e`-like scientific notation
/// with 9 decimals (the devkit reads it with `%lf`).
pub fn format_poses(poses: &[Rigid3]) -> String {
    let mut s = String::with_capacity(poses.len() * 12 * 17);
    for pose in poses {
        let m = pose.to_row_major_3x4();
        for (i, v) in m.iter().enumerate() {
            let sep = if i == 0 { "" } else { " " };
            // +0.0 for -0.0 so the output does not depend on the sign of a zero.
            write!(s, "{sep}{:.9e}", v + 0.0).expect("writing to a String cannot fail");
        }
        s.push('\n');
    }
    s
}

/// Writes poses in KITTI format, atomically.
pub fn write_poses(path: &Path, poses: &[Rigid3]) -> Result<()> {
    crate::base::atomic::write_file(path, format_poses(poses).as_bytes())
}

/// Reads `Tr` (Velodyne → cam0, i.e. `T_cam0_velo`) from a KITTI `calib.txt`. The rotation is
/// projected onto SO(3) (the file's 10-digit values are orthonormal only to ~1e-9), so that
/// `Tr · Tr⁻¹` is the identity to machine precision.
pub fn read_calib_tr(path: &Path) -> Result<Rigid3> {
    let text = std::fs::read_to_string(path).with_path(path)?;
    parse_calib_tr(path, &text)
}

/// [`read_calib_tr`] on text already in memory (`path` only names the file in errors).
pub fn parse_calib_tr(path: &Path, text: &str) -> Result<Rigid3> {
    for (i, line) in text.lines().enumerate() {
        let mut tokens = line.split_whitespace();
        if tokens.next() == Some("Tr:") {
            let values: Vec<&str> = tokens.collect();
            return parse_3x4(&values)
                .map(|tr| tr.renormalized())
                .map_err(|msg| Error::file(path, format!("line {} (Tr:): {msg}", i + 1)));
        }
    }
    Err(Error::file(
        path,
        "no \"Tr:\" line (the Velodyne-to-cam0 calibration)",
    ))
}

/// Reads `times.txt`: one timestamp (s) per line.
pub fn read_times(path: &Path) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path).with_path(path)?;
    parse_times(path, &text)
}

/// [`read_times`] on text already in memory (`path` only names the file in errors).
pub fn parse_times(path: &Path, text: &str) -> Result<Vec<f64>> {
    let mut times = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let t = line
            .parse::<f64>()
            .ok()
            .filter(|t| t.is_finite())
            .ok_or_else(|| {
                Error::file(path, format!("line {}: {line:?} is not a time (s)", i + 1))
            })?;
        times.push(t);
    }
    Ok(times)
}

/// Cam0 poses `P_i` → Velodyne poses `T_velo_i = Tr⁻¹ · P_i · Tr`.
pub fn lidar_poses_from_cam(cam_poses: &[Rigid3], tr: &Rigid3) -> Vec<Rigid3> {
    let tr_inv = tr.inverse();
    cam_poses.iter().map(|p| tr_inv * *p * *tr).collect()
}

/// Velodyne poses → cam0 poses `P_i = Tr · T_velo_i · Tr⁻¹`.
pub fn cam_poses_from_lidar(lidar_poses: &[Rigid3], tr: &Rigid3) -> Vec<Rigid3> {
    let tr_inv = tr.inverse();
    lidar_poses.iter().map(|p| *tr * *p * tr_inv).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ranges_follow_rust_syntax() {
        let r: FrameRange = "10..16".parse().unwrap();
        assert_eq!((r.start, r.end), (10, Some(16)));
        let r: FrameRange = "10..=15".parse().unwrap();
        assert_eq!((r.start, r.end), (10, Some(16)));
        let r: FrameRange = "3..".parse().unwrap();
        assert_eq!((r.start, r.end), (3, None));
        let r: FrameRange = "7".parse().unwrap();
        assert_eq!((r.start, r.end), (7, Some(8)));
        assert!("5..5".parse::<FrameRange>().is_err());
        assert!("a..3".parse::<FrameRange>().is_err());
    }

    #[test]
    fn vertical_correction_raises_elevation_and_keeps_range() {
        let mut pts = vec![
            Point::<3>::new(20.0, -5.0, -1.7),
            Point::<3>::new(0.0, 0.0, 2.0),
        ];
        let before = pts.clone();
        let offset = KITTI_VERTICAL_ANGLE_OFFSET_DEG.to_radians();
        correct_vertical_angle(&mut pts, offset);
        let elevation = |p: &Point<3>| p.z.atan2((p.x * p.x + p.y * p.y).sqrt());
        assert!((elevation(&pts[0]) - elevation(&before[0]) - offset).abs() < 1e-12);
        assert!((pts[0].norm() - before[0].norm()).abs() < 1e-12);
        // Azimuth unchanged.
        assert!((pts[0].y.atan2(pts[0].x) - before[0].y.atan2(before[0].x)).abs() < 1e-12);
        assert_eq!(pts[1], before[1]);
    }

    #[test]
    fn pose_text_round_trip() {
        let pose = Rigid3::from_translation_quaternion([1.5, -2.0, 30.25], [0.1, 0.2, -0.3, 0.9]);
        let text = format_poses(&[pose, Rigid3::identity()]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.txt");
        std::fs::write(&path, &text).unwrap();
        let back = read_poses(&path).unwrap();
        assert_eq!(back.len(), 2);
        assert!((back[0].translation - pose.translation).norm() < 1e-8);
        assert!((back[0].rotation - pose.rotation).norm() < 1e-8);
        assert_eq!(back[1], Rigid3::identity());
    }

    #[test]
    fn lidar_cam_conversion_round_trips() {
        let tr = Rigid3::from_translation_quaternion([0.0, -0.05, -0.3], [0.5, -0.5, 0.5, -0.5]);
        let cam = vec![Rigid3::from_translation_quaternion(
            [3.0, 0.1, 9.0],
            [0.0, 0.1, 0.0, 1.0],
        )];
        let back = cam_poses_from_lidar(&lidar_poses_from_cam(&cam, &tr), &tr);
        assert!((back[0].translation - cam[0].translation).norm() < 1e-12);
    }
}
