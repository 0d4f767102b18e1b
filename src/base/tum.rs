//! TUM trajectory files: one pose per line, `t x y z qx qy qz qw` (s, m, unit quaternion),
//! as read by evo and the TUM RGB-D tools.

use crate::error::{Error, Result, WithPath};
use crate::geometry::{Rigid2, Rigid3};
use std::fmt::Write as _;
use std::path::Path;

/// A time-stamped 3D pose (2D poses are stored with z = 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StampedPose {
    pub time_s: f64,
    /// `T_world_robot`.
    pub pose: Rigid3,
}

/// Formats poses as TUM text (full f64 precision for times, 9 decimals for the rest).
pub fn format_tum(poses: &[StampedPose]) -> String {
    let mut s = String::with_capacity(poses.len() * 90);
    for p in poses {
        let t = p.pose.translation;
        let q = p.pose.quaternion_xyzw();
        writeln!(
            s,
            "{:.6} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}",
            p.time_s, t.x, t.y, t.z, q[0], q[1], q[2], q[3]
        )
        .expect("writing to a String cannot fail");
    }
    s
}

pub fn write_tum(path: &Path, poses: &[StampedPose]) -> Result<()> {
    crate::base::atomic::write_file(path, format_tum(poses).as_bytes())
}

/// Writes planar poses (`T_world_robot` in SE(2)) as TUM.
pub fn write_tum_2d(path: &Path, times_s: &[f64], poses: &[Rigid2]) -> Result<()> {
    let stamped: Vec<StampedPose> = times_s
        .iter()
        .zip(poses)
        .map(|(&time_s, p)| StampedPose {
            time_s,
            pose: p.to_rigid3(),
        })
        .collect();
    write_tum(path, &stamped)
}

/// Reads a TUM file. Lines starting with `#` and blank lines are skipped; anything else must
/// have 8 finite numbers.
pub fn read_tum(path: &Path) -> Result<Vec<StampedPose>> {
    let text = std::fs::read_to_string(path).with_path(path)?;
    parse_tum(path, &text)
}

/// [`read_tum`] on text already in memory (`path` only names the file in errors).
pub fn parse_tum(path: &Path, text: &str) -> Result<Vec<StampedPose>> {
    let mut poses = Vec::new();
    for (line_no, values) in
        crate::base::numeric::parse_rows::<8>(path, text, "t x y z qx qy qz qw")?
    {
        let qn = (values[4..8].iter().map(|v| v * v).sum::<f64>()).sqrt();
        if qn < 1e-9 {
            return Err(Error::file(
                path,
                format!("line {line_no}: zero quaternion"),
            ));
        }
        poses.push(StampedPose {
            time_s: values[0],
            pose: Rigid3::from_translation_quaternion(
                [values[1], values[2], values[3]],
                [values[4], values[5], values[6], values[7]],
            ),
        });
    }
    if poses.is_empty() {
        return Err(Error::file(path, "no poses"));
    }
    Ok(poses)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_2d() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.tum");
        let poses = [
            Rigid2::from_xy_yaw(1.0, 2.0, 0.5),
            Rigid2::from_xy_yaw(-1.0, 0.0, -3.0),
        ];
        write_tum_2d(&path, &[10.0, 10.5], &poses).unwrap();
        let back = read_tum(&path).unwrap();
        assert_eq!(back.len(), 2);
        let p = back[1].pose.to_rigid2();
        assert!((p.x() + 1.0).abs() < 1e-9 && (p.yaw() + 3.0).abs() < 1e-8);
    }

    #[test]
    fn rejects_short_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.tum");
        std::fs::write(&path, "1 2 3\n").unwrap();
        let e = read_tum(&path).unwrap_err().to_string();
        assert!(e.contains("bad.tum") && e.contains("line 1"), "{e}");
    }
}
