//! PLY point clouds: `binary_little_endian 1.0` with float32 x, y, z (m), readable by
//! CloudCompare, MeshLab, Open3D and PCL.

use crate::error::{Error, Result, WithPath};
use crate::geometry::Point;
use std::path::Path;

/// The PLY bytes of `points` (binary little-endian float32 x, y, z). `comment` (one line) goes
/// into the header, e.g. the frame the points are in.
pub fn ply_binary_bytes(points: &[Point<3>], comment: &str) -> Vec<u8> {
    let comment: String = comment
        .chars()
        .map(|c| if c == '\n' || c == '\r' { ' ' } else { c })
        .collect();
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment {comment}\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    );
    let mut bytes = Vec::with_capacity(header.len() + points.len() * 12);
    bytes.extend_from_slice(header.as_bytes());
    for p in points {
        for v in [p.x, p.y, p.z] {
            bytes.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    bytes
}

/// Writes `points` as a binary little-endian PLY, atomically.
pub fn write_ply_binary(path: &Path, points: &[Point<3>], comment: &str) -> Result<()> {
    crate::base::atomic::write_file(path, &ply_binary_bytes(points, comment))
}

/// Reads back a PLY written by [`write_ply_binary`] (binary little-endian, exactly float x, y,
/// z per vertex).
pub fn read_ply_binary(path: &Path) -> Result<Vec<Point<3>>> {
    let bytes = std::fs::read(path).with_path(path)?;
    let marker = b"end_header\n";
    let end = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .ok_or_else(|| Error::file(path, "no end_header line"))?
        + marker.len();
    let header =
        std::str::from_utf8(&bytes[..end]).map_err(|_| Error::file(path, "header is not text"))?;
    if !header.starts_with("ply\nformat binary_little_endian 1.0\n") {
        return Err(Error::file(path, "not a binary little-endian PLY"));
    }
    let properties: Vec<&str> = header
        .lines()
        .filter(|l| l.starts_with("property"))
        .collect();
    if properties != ["property float x", "property float y", "property float z"] {
        return Err(Error::file(
            path,
            "expected exactly float x, y, z vertex properties",
        ));
    }
    let count = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.trim().parse::<usize>().ok())
        .ok_or_else(|| Error::file(path, "no \"element vertex N\" line"))?;
    let body = &bytes[end..];
    if body.len() != count * 12 {
        return Err(Error::file(
            path,
            format!(
                "{count} vertices need {} bytes, found {}",
                count * 12,
                body.len()
            ),
        ));
    }
    Ok(body
        .chunks_exact(12)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]) as f64;
            Point::<3>::new(f(0), f(4), f(8))
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.ply");
        let points = vec![
            Point::<3>::new(1.5, -2.25, 0.125),
            Point::<3>::new(-80.0, 3.0, 1e-3),
        ];
        write_ply_binary(&path, &points, "test\nframe").unwrap();
        let back = read_ply_binary(&path).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[0], points[0]);
        assert!((back[1] - points[1]).norm() < 1e-6);
        let text = std::fs::read(&path).unwrap();
        assert!(text.starts_with(b"ply\nformat binary_little_endian 1.0\ncomment test frame\n"));
    }
}
