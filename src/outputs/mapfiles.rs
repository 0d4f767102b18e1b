//! Map files: a viewable PNG of the occupancy grid (with trajectories drawn on), the ROS
//! map_server PGM + YAML pair, and a reader for occupancy PNGs (used by `gridslam eval map`).
//!
//! All images are north up: the first image row is the highest y, whereas
//! [`OccupancyGrid`] row 0 is the lowest y.

use crate::base::atomic::write_file;
use crate::error::{Error, Result};
use crate::maps::occupancy::{CellState, OccupancyGrid};
use image::{ImageFormat, Rgb, RgbImage};
use std::fmt::Write as _;
use std::path::Path;

/// PNG grey levels: free white, occupied black, unknown the ROS grey.
pub const PNG_FREE: u8 = 255;
pub const PNG_OCCUPIED: u8 = 0;
pub const PNG_UNKNOWN: u8 = 205;

/// PGM values exactly as ROS map_saver writes them.
pub const PGM_FREE: u8 = 254;
pub const PGM_OCCUPIED: u8 = 0;
pub const PGM_UNKNOWN: u8 = 205;

/// map_saver's default thresholds on the occupancy probability (its `--occ 65 --free 25`
/// arguments, in percent): p ≥ 0.65 is written occupied, p ≤ 0.25 free, the rest unknown.
pub const SAVER_OCCUPIED_MIN_P: f64 = 0.65;
pub const SAVER_FREE_MAX_P: f64 = 0.25;

/// The thresholds written into the YAML (map_server's reading rule: p = (255 − v) / 255,
/// occupied if p > 0.65, free if p < 0.196, so 254 → free, 0 → occupied, 205 → unknown).
pub const YAML_OCCUPIED_THRESH: f64 = 0.65;
pub const YAML_FREE_THRESH: f64 = 0.196;

/// Encodes an RGB image as PNG bytes (deterministic for the same pixels).
pub(crate) fn encode_png(path: &Path, image: &RgbImage) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut bytes), ImageFormat::Png)
        .map_err(|e| Error::file(path, format!("PNG encoding failed: {e}")))?;
    Ok(bytes)
}

/// Writes the grid as an RGB PNG (one pixel per cell; free white, occupied black, unknown
/// grey 205; cell states from [`OccupancyGrid::state`]) and draws each trajectory
/// (`[x, y]` world metres, consecutive points joined) in its colour. Atomic.
pub fn write_map_png(
    path: &Path,
    grid: &OccupancyGrid,
    trajectories: &[(&[[f64; 2]], [u8; 3])],
) -> Result<()> {
    check_grid(path, grid)?;
    let (width, height) = (grid.width as u32, grid.height as u32);
    let mut image = RgbImage::from_fn(width, height, |x, y| {
        let row = grid.height - 1 - y as usize;
        let v = match grid.state(x as usize, row) {
            CellState::Free => PNG_FREE,
            CellState::Occupied => PNG_OCCUPIED,
            CellState::Unknown => PNG_UNKNOWN,
        };
        Rgb([v, v, v])
    });
    for (points, colour) in trajectories {
        let pixels: Vec<Option<[f64; 2]>> =
            points.iter().map(|p| world_to_pixel(grid, *p)).collect();
        for (i, p) in pixels.iter().enumerate() {
            match (p, pixels.get(i + 1).copied().flatten()) {
                (Some(a), Some(b)) => draw_segment(&mut image, *a, b, *colour),
                (Some(a), None) => draw_segment(&mut image, *a, *a, *colour),
                _ => {}
            }
        }
    }
    write_file(path, &encode_png(path, &image)?)
}

/// The continuous (column, image row) pixel coordinates of a world point (the centre of
/// pixel (c, r) is at (c + 0.5, r + 0.5)); `None` for non-finite points.
fn world_to_pixel(grid: &OccupancyGrid, p: [f64; 2]) -> Option<[f64; 2]> {
    let c = (p[0] - grid.origin_m[0]) / grid.resolution_m;
    let r = (p[1] - grid.origin_m[1]) / grid.resolution_m;
    (c.is_finite() && r.is_finite()).then_some([c, grid.height as f64 - r])
}

/// Draws the segment a–b (continuous pixel coordinates) clipped to the image: the segment is
/// first clipped to the image rectangle (Liang–Barsky) so far-off points cost nothing, then
/// rasterised with Bresenham.
pub(crate) fn draw_segment(image: &mut RgbImage, a: [f64; 2], b: [f64; 2], colour: [u8; 3]) {
    let (w, h) = (image.width() as f64, image.height() as f64);
    let Some((a, b)) = clip_segment(a, b, [0.0, 0.0], [w, h]) else {
        return;
    };
    let to_pixel = |p: [f64; 2]| [p[0].floor() as i64, p[1].floor() as i64];
    draw_line(image, to_pixel(a), to_pixel(b), colour);
}

/// Liang–Barsky: the part of segment a–b inside [lo, hi] (closed), if any.
fn clip_segment(
    a: [f64; 2],
    b: [f64; 2],
    lo: [f64; 2],
    hi: [f64; 2],
) -> Option<([f64; 2], [f64; 2])> {
    let d = [b[0] - a[0], b[1] - a[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for axis in 0..2 {
        for (p, q) in [
            (-d[axis], a[axis] - lo[axis]),
            (d[axis], hi[axis] - a[axis]),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
    }
    (t0 <= t1).then(|| {
        let at = |t: f64| [a[0] + t * d[0], a[1] + t * d[1]];
        (at(t0), at(t1))
    })
}

pub(crate) fn put_pixel_clipped(image: &mut RgbImage, p: [i64; 2], colour: [u8; 3]) {
    if p[0] >= 0 && p[1] >= 0 && (p[0] as u32) < image.width() && (p[1] as u32) < image.height() {
        image.put_pixel(p[0] as u32, p[1] as u32, Rgb(colour));
    }
}

/// Bresenham line from pixel `a` to pixel `b` (both ends included), clipped per pixel.
pub(crate) fn draw_line(image: &mut RgbImage, a: [i64; 2], b: [i64; 2], colour: [u8; 3]) {
    crate::maps::bresenham::for_each_cell(a[0], a[1], b[0], b[1], |x, y| {
        put_pixel_clipped(image, [x, y], colour)
    });
}

fn check_grid(path: &Path, grid: &OccupancyGrid) -> Result<()> {
    if grid.width == 0 || grid.height == 0 {
        return Err(Error::file(path, "cannot write an empty map (0 cells)"));
    }
    if !(grid.resolution_m.is_finite() && grid.resolution_m > 0.0) {
        return Err(Error::file(
            path,
            format!("map resolution {} m is not positive", grid.resolution_m),
        ));
    }
    Ok(())
}

/// The PGM value of one cell, as ROS map_saver writes it: a cell the grid considers unknown
/// (|log-odds| ≤ `unknown_band`) is 205; otherwise p ≥ 0.65 → 0, p ≤ 0.25 → 254, else 205.
pub fn map_saver_value(grid: &OccupancyGrid, col: usize, row: usize) -> u8 {
    if grid.state(col, row) == CellState::Unknown {
        return PGM_UNKNOWN;
    }
    let p = grid.probability(col, row);
    if p >= SAVER_OCCUPIED_MIN_P {
        PGM_OCCUPIED
    } else if p <= SAVER_FREE_MAX_P {
        PGM_FREE
    } else {
        PGM_UNKNOWN
    }
}

/// Writes the ROS map_server pair: a binary P5 PGM (first image row = highest y) and its YAML
/// (`image`, `resolution`, `origin` = lower-left corner, `negate: 0`, `occupied_thresh: 0.65`,
/// `free_thresh: 0.196`, `mode: trinary`). The YAML names the PGM by file name when both are
/// in the same folder, else by its absolute path. Both files are written atomically.
pub fn write_map_server(pgm_path: &Path, yaml_path: &Path, grid: &OccupancyGrid) -> Result<()> {
    check_grid(pgm_path, grid)?;
    let mut pgm = format!(
        "P5\n# CREATOR: gridslam (map_saver format) {:.3} m/pix\n{} {}\n255\n",
        grid.resolution_m, grid.width, grid.height
    )
    .into_bytes();
    pgm.reserve(grid.width * grid.height);
    for image_row in 0..grid.height {
        let row = grid.height - 1 - image_row;
        pgm.extend((0..grid.width).map(|col| map_saver_value(grid, col, row)));
    }
    write_file(pgm_path, &pgm)?;

    // map_server resolves `image` relative to the YAML's folder: the bare file name when
    // both share a folder, else the PGM's absolute path.
    let same_folder = pgm_path.parent() == yaml_path.parent();
    let image_name = match pgm_path.file_name() {
        Some(name) if same_folder => name.to_string_lossy().into_owned(),
        _ => std::fs::canonicalize(pgm_path)
            .unwrap_or_else(|_| pgm_path.to_path_buf())
            .display()
            .to_string(),
    };
    let mut yaml = String::new();
    writeln!(yaml, "image: {image_name}").ok();
    writeln!(yaml, "resolution: {}", yaml_float(grid.resolution_m)).ok();
    writeln!(
        yaml,
        "origin: [{}, {}, 0.0]",
        yaml_float(grid.origin_m[0]),
        yaml_float(grid.origin_m[1])
    )
    .ok();
    writeln!(yaml, "negate: 0").ok();
    writeln!(yaml, "occupied_thresh: {YAML_OCCUPIED_THRESH}").ok();
    writeln!(yaml, "free_thresh: {YAML_FREE_THRESH}").ok();
    writeln!(yaml, "mode: trinary").ok();
    write_file(yaml_path, yaml.as_bytes())
}

/// A float that YAML reads back exactly: Rust's shortest round-trip decimal (never an
/// exponent), with a `.0` added to integers so YAML sees a float.
fn yaml_float(v: f64) -> String {
    let s = format!("{v}");
    if s.contains('.') || !v.is_finite() {
        s
    } else {
        format!("{s}.0")
    }
}

/// Reads an occupancy PNG: returns (width, height, cells) with `cells[row * width + col]`
/// in grid order (row 0 = the *bottom* image row = lowest y), like [`OccupancyGrid`].
///
/// Colour convention (map_server's trinary rule on the channel mean v of a grey pixel,
/// p = (255 − v) / 255): v ≤ 89 (p > 0.65) occupied, v ≥ 206 (p < 0.196) free, else unknown.
/// Coloured pixels (max − min channel > 48, e.g. a trajectory drawn on the map) and fully
/// transparent pixels are unknown: they say nothing about the cell.
pub fn read_occupancy_png(path: &Path) -> Result<(usize, usize, Vec<CellState>)> {
    let reader = image::ImageReader::open(path).map_err(|e| Error::file(path, e))?;
    let reader = reader
        .with_guessed_format()
        .map_err(|e| Error::file(path, e))?;
    if reader.format() != Some(ImageFormat::Png) {
        return Err(Error::file(path, "not a PNG image"));
    }
    let image = reader
        .decode()
        .map_err(|e| Error::file(path, format!("cannot decode PNG: {e}")))?
        .into_rgba8();
    let (width, height) = (image.width() as usize, image.height() as usize);
    if width == 0 || height == 0 {
        return Err(Error::file(path, "empty image"));
    }
    let mut cells = Vec::with_capacity(width * height);
    for row in 0..height {
        let image_row = (height - 1 - row) as u32;
        for col in 0..width as u32 {
            cells.push(classify_pixel(image.get_pixel(col, image_row).0));
        }
    }
    Ok((width, height, cells))
}

/// Reads a binary (P5) PGM occupancy map as ROS map_server does in trinary mode with
/// `negate: 0`: the same grey-level thresholds as [`read_occupancy_png`], so the 254 / 0 / 205
/// values `write_map_server` writes read back as free / occupied / unknown. Same cell order.
pub fn read_occupancy_pgm(path: &Path) -> Result<(usize, usize, Vec<CellState>)> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, e))?;
    let (width, height, pixels) = parse_pgm(&bytes).map_err(|m| Error::file(path, m))?;
    let mut cells = Vec::with_capacity(width * height);
    for row in 0..height {
        let image_row = height - 1 - row;
        let line = &pixels[image_row * width..(image_row + 1) * width];
        cells.extend(line.iter().map(|&v| classify_pixel([v, v, v, 255])));
    }
    Ok((width, height, cells))
}

/// The header fields and pixels of an 8-bit binary PGM.
fn parse_pgm(bytes: &[u8]) -> std::result::Result<(usize, usize, &[u8]), String> {
    let mut pos = 0;
    let mut fields = Vec::new();
    // Magic, width, height, maxval: whitespace-separated, `#` comments to the end of a line.
    while fields.len() < 4 {
        while pos < bytes.len() && (bytes[pos].is_ascii_whitespace() || bytes[pos] == b'#') {
            if bytes[pos] == b'#' {
                while pos < bytes.len() && bytes[pos] != b'\n' {
                    pos += 1;
                }
            } else {
                pos += 1;
            }
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err("not a PGM image: the header ends early".into());
        }
        fields.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    if fields[0] != "P5" {
        return Err(format!(
            "not a binary PGM image (magic {:?}, expected P5)",
            fields[0]
        ));
    }
    let number = |i: usize| {
        fields[i]
            .parse::<usize>()
            .map_err(|_| format!("PGM header: bad number {:?}", fields[i]))
    };
    let (width, height, maxval) = (number(1)?, number(2)?, number(3)?);
    if maxval != 255 {
        return Err(format!(
            "PGM maxval {maxval}: only 8-bit maps (255) are read"
        ));
    }
    // One whitespace byte separates the header from the pixels.
    let pixels = bytes.get(pos + 1..).unwrap_or(&[]);
    let expected = width.checked_mul(height).filter(|&n| n > 0);
    match expected {
        Some(n) if pixels.len() >= n => Ok((width, height, &pixels[..n])),
        _ => Err(format!(
            "PGM of {width}x{height} pixels holds {} bytes of pixels",
            pixels.len()
        )),
    }
}

fn classify_pixel([r, g, b, a]: [u8; 4]) -> CellState {
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    if a == 0 || max - min > 48 {
        return CellState::Unknown;
    }
    let mean = (r as u32 + g as u32 + b as u32) / 3;
    if mean <= 89 {
        CellState::Occupied
    } else if mean >= 206 {
        CellState::Free
    } else {
        CellState::Unknown
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classify_matches_map_server_thresholds() {
        assert_eq!(classify_pixel([0, 0, 0, 255]), CellState::Occupied);
        assert_eq!(classify_pixel([89, 89, 89, 255]), CellState::Occupied);
        assert_eq!(classify_pixel([90, 90, 90, 255]), CellState::Unknown);
        assert_eq!(classify_pixel([205, 205, 205, 255]), CellState::Unknown);
        assert_eq!(classify_pixel([206, 206, 206, 255]), CellState::Free);
        assert_eq!(classify_pixel([254, 254, 254, 255]), CellState::Free);
        assert_eq!(classify_pixel([255, 0, 0, 255]), CellState::Unknown);
        assert_eq!(classify_pixel([0, 0, 0, 0]), CellState::Unknown);
    }

    #[test]
    fn written_pgm_reads_back_as_its_cells() {
        let mut grid = OccupancyGrid::from_log_odds(
            0.05,
            [0.0, 0.0],
            [3, 2],
            &[4.0, -4.0, 0.0, -4.0, 4.0, 4.0],
            0.05,
        );
        let dir = tempfile::tempdir().unwrap();
        let (pgm, yaml) = (dir.path().join("m.pgm"), dir.path().join("m.yaml"));
        write_map_server(&pgm, &yaml, &grid).unwrap();
        let (w, h, cells) = read_occupancy_pgm(&pgm).unwrap();
        assert_eq!((w, h), (3, 2));
        let expected: Vec<CellState> = (0..2)
            .flat_map(|r| (0..3).map(move |c| (c, r)))
            .map(|(c, r)| grid.state(c, r))
            .collect();
        assert_eq!(cells, expected);
        grid.set_log_odds(0, 0, 0.3);
        write_map_server(&pgm, &yaml, &grid).unwrap();
        // Between the band and map_saver's thresholds: unknown in the PGM.
        assert_eq!(read_occupancy_pgm(&pgm).unwrap().2[0], CellState::Unknown);
        std::fs::write(&pgm, b"P2\n1 1\n255\n0\n").unwrap();
        assert!(read_occupancy_pgm(&pgm).is_err());
    }

    #[test]
    fn yaml_floats_are_floats() {
        assert_eq!(yaml_float(-10.0), "-10.0");
        assert_eq!(yaml_float(0.05), "0.05");
        assert_eq!(yaml_float(1e-7), "0.0000001");
    }
}
