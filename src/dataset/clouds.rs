//! Point clouds of the ECE 276A ICP warm-up: `.npy` (N, 3) float64 in metres and MATLAB 5
//! MAT-files holding a (3, M) matrix in millimetres (`model.mat`, variable `Mdata`).

use crate::error::{Error, Result, WithPath};
use crate::geometry::Point;
use std::path::Path;

/// Reads a cloud by extension: `.npy` (metres) or `.mat` (millimetres, converted to metres).
pub fn read_cloud(path: &Path) -> Result<Vec<Point<3>>> {
    let points = match path.extension().and_then(|e| e.to_str()) {
        Some("npy") => read_npy_cloud(path)?,
        Some("mat") => read_mat_cloud(path, "Mdata", 1e-3)?,
        _ => {
            return Err(Error::file(
                path,
                "unknown point cloud format (expected .npy or .mat)",
            ));
        }
    };
    if points.is_empty() {
        return Err(Error::file(path, "point cloud is empty"));
    }
    if points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::file(path, "point cloud has non-finite coordinates"));
    }
    Ok(points)
}

/// An (N, 3) float64 `.npy` array, C or Fortran order, in metres.
pub fn read_npy_cloud(path: &Path) -> Result<Vec<Point<3>>> {
    let bytes = std::fs::read(path).with_path(path)?;
    parse_npy_cloud(path, &bytes)
}

/// [`read_npy_cloud`] on the file's bytes already in memory (`path` only names the file in
/// errors).
pub fn parse_npy_cloud(path: &Path, bytes: &[u8]) -> Result<Vec<Point<3>>> {
    crate::dataset::npz::check_npy_header_len(bytes).with_path(path)?;
    let npy = npyz::NpyFile::new(bytes).with_path(path)?;
    let shape = npy.shape().to_vec();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(Error::file(
            path,
            format!("array has shape {shape:?}, expected (N, 3)"),
        ));
    }
    let fortran = npy.order() == npyz::Order::Fortran;
    let values: Vec<f64> = npy
        .into_vec()
        .map_err(|e| Error::file(path, format!("expected float64 data: {e}")))?;
    let n = shape[0] as usize;
    Ok((0..n)
        .map(|i| {
            if fortran {
                Point::<3>::new(values[i], values[n + i], values[2 * n + i])
            } else {
                Point::<3>::new(values[3 * i], values[3 * i + 1], values[3 * i + 2])
            }
        })
        .collect())
}

/// A (3, M) real matrix `variable` of a MAT-file, scaled by `scale` (e.g. 1e-3 for mm → m).
pub fn read_mat_cloud(path: &Path, variable: &str, scale: f64) -> Result<Vec<Point<3>>> {
    let file = std::fs::File::open(path).with_path(path)?;
    parse_mat_cloud(path, std::io::BufReader::new(file), variable, scale)
}

/// [`read_mat_cloud`] from any reader (`path` only names the file in errors).
pub fn parse_mat_cloud(
    path: &Path,
    mut reader: impl std::io::Read,
    variable: &str,
    scale: f64,
) -> Result<Vec<Point<3>>> {
    let mut bytes = Vec::new();
    reader.read_to_end(&mut bytes).with_path(path)?;
    let array = crate::dataset::mat::find_matrix(&bytes, variable)
        .map_err(|e| Error::file(path, format!("not a readable MAT-file: {e}")))?
        .ok_or_else(|| Error::file(path, format!("no variable \"{variable}\"")))?;
    let size = &array.dims;
    if size.len() != 2 || size[0] != 3 {
        return Err(Error::file(
            path,
            format!("variable \"{variable}\" has size {size:?}, expected (3, M)"),
        ));
    }
    if array.class != crate::dataset::mat::CLASS_DOUBLE {
        return Err(Error::file(
            path,
            format!("variable \"{variable}\" is not a double matrix"),
        ));
    }
    let real = &array.real;
    // MATLAB stores column-major: column j is point j.
    Ok(real
        .chunks_exact(3)
        .map(|c| Point::<3>::new(c[0] * scale, c[1] * scale, c[2] * scale))
        .collect())
}
