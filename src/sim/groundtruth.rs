//! Ground truth written beside a simulated dataset, and readers for the evaluation:
//! `groundtruth/trajectory.tum` (true `T_world_robot` of the robot centre at every Hokuyo
//! time stamp), `groundtruth/occupancy.png` (8-bit gray, north up: 0 occupied, 254 free,
//! 205 unknown, as ROS map_saver writes), `groundtruth/texture.png` (RGBA, north up, floor
//! colour of every free cell, each cell the mean of 4×4 samples; alpha 0 elsewhere) and
//! `groundtruth/occupancy.yaml` (ROS map_server metadata: resolution and origin of both PNGs).
//!
//! The world frame is the frame of the robot's first pose (the robot starts at the origin
//! facing +x), so a SLAM map anchored at the first pose needs no alignment.

use crate::error::{Error, Result, WithPath};
use crate::maps::occupancy::OccupancyGrid;
use crate::maps::texture::{self, GridGeometry};
use crate::sim::world::{Face, World, point_segment_distance};
use std::path::Path;

/// Ground-truth grid cell size (m).
pub const GROUNDTRUTH_RESOLUTION_M: f64 = 0.05;
/// Margin around the building's inside (m).
const MARGIN_M: f64 = 1.0;

/// Grey levels of `occupancy.png`: map_saver's (free 254, as in the PGM maps), which
/// `eval map` reads like the run's PNG maps (free 255).
pub use crate::outputs::mapfiles::{PGM_FREE as PNG_FREE, PNG_OCCUPIED, PNG_UNKNOWN};

/// The ground-truth grid geometry of `world`.
pub fn groundtruth_geometry(world: &World) -> GridGeometry {
    let res = GROUNDTRUTH_RESOLUTION_M;
    let [x0, y0, x1, y1] = world.interior;
    let ox = ((x0 - MARGIN_M) / res).floor() * res;
    let oy = ((y0 - MARGIN_M) / res).floor() * res;
    GridGeometry {
        resolution_m: res,
        origin_m: [ox, oy],
        width: ((x1 + MARGIN_M - ox) / res).ceil() as usize,
        height: ((y1 + MARGIN_M - oy) / res).ceil() as usize,
    }
}

/// Per cell (row-major, row 0 = lowest y): the gray level of `occupancy.png`.
pub fn rasterize_occupancy(world: &World, faces: &[Face], g: &GridGeometry) -> Vec<u8> {
    let mut cells = vec![PNG_UNKNOWN; g.width * g.height];
    for row in 0..g.height {
        for col in 0..g.width {
            let [x, y] = g.cell_center(col, row);
            // A face through the cell's square (centre within half a cell of it) marks it.
            let on_face = faces
                .iter()
                .any(|f| point_segment_distance([x, y], f.a, f.b) <= 0.5 * g.resolution_m);
            cells[row * g.width + col] = if on_face {
                PNG_OCCUPIED
            } else if world.inside_building(x, y) && !world.inside_box(x, y) {
                PNG_FREE
            } else {
                PNG_UNKNOWN
            };
        }
    }
    cells
}

/// Per cell: RGBA floor colour of the free cells (mean of 4×4 samples), transparent elsewhere.
pub fn rasterize_texture(world: &World, occupancy: &[u8], g: &GridGeometry) -> Vec<[u8; 4]> {
    const SUB: usize = 4;
    let mut cells = vec![[0u8; 4]; g.width * g.height];
    for row in 0..g.height {
        for col in 0..g.width {
            if occupancy[row * g.width + col] != PNG_FREE {
                continue;
            }
            let mut sum = [0u32; 3];
            for sy in 0..SUB {
                for sx in 0..SUB {
                    let x = g.origin_m[0]
                        + (col as f64 + (sx as f64 + 0.5) / SUB as f64) * g.resolution_m;
                    let y = g.origin_m[1]
                        + (row as f64 + (sy as f64 + 0.5) / SUB as f64) * g.resolution_m;
                    let c = world.floor_color(x, y);
                    for k in 0..3 {
                        sum[k] += c[k] as u32;
                    }
                }
            }
            let n = (SUB * SUB) as u32;
            cells[row * g.width + col] = [
                ((sum[0] + n / 2) / n) as u8,
                ((sum[1] + n / 2) / n) as u8,
                ((sum[2] + n / 2) / n) as u8,
                255,
            ];
        }
    }
    cells
}

/// Writes occupancy.png, texture.png and occupancy.yaml into `dir`.
pub fn write_maps(dir: &Path, world: &World, faces: &[Face]) -> Result<()> {
    let g = groundtruth_geometry(world);
    let occupancy = rasterize_occupancy(world, faces, &g);
    let texture = rasterize_texture(world, &occupancy, &g);
    let flip = |row: usize| g.height - 1 - row;
    let mut gray = vec![0u8; g.width * g.height];
    let mut rgba = vec![0u8; g.width * g.height * 4];
    for row in 0..g.height {
        for col in 0..g.width {
            let src = row * g.width + col;
            let dst = flip(row) * g.width + col;
            gray[dst] = occupancy[src];
            rgba[4 * dst..4 * dst + 4].copy_from_slice(&texture[src]);
        }
    }
    let occupancy_path = dir.join("occupancy.png");
    let texture_path = dir.join("texture.png");
    let (w, h) = (g.width as u32, g.height as u32);
    image::save_buffer_with_format(
        &occupancy_path,
        &gray,
        w,
        h,
        image::ExtendedColorType::L8,
        image::ImageFormat::Png,
    )
    .with_path(&occupancy_path)?;
    image::save_buffer_with_format(
        &texture_path,
        &rgba,
        w,
        h,
        image::ExtendedColorType::Rgba8,
        image::ImageFormat::Png,
    )
    .with_path(&texture_path)?;
    let yaml = format!(
        "image: occupancy.png\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        g.resolution_m, g.origin_m[0], g.origin_m[1]
    );
    let yaml_path = dir.join("occupancy.yaml");
    std::fs::write(&yaml_path, yaml).with_path(&yaml_path)
}

/// Reads the grid geometry of `groundtruth/occupancy.png` from `occupancy.yaml` (+ the PNG's
/// size). `groundtruth_dir` is the dataset's `groundtruth` folder.
pub fn read_groundtruth_geometry(groundtruth_dir: &Path) -> Result<GridGeometry> {
    let yaml_path = groundtruth_dir.join("occupancy.yaml");
    let text = std::fs::read_to_string(&yaml_path).with_path(&yaml_path)?;
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name)?.trim_start().strip_prefix(':'))
            .map(str::trim)
            .ok_or_else(|| Error::file(&yaml_path, format!("missing `{name}`")))
    };
    let resolution_m: f64 = field("resolution")?
        .parse()
        .map_err(|e| Error::file(&yaml_path, format!("resolution: {e}")))?;
    let origin: Vec<f64> = field("origin")?
        .trim_start_matches('[')
        .trim_end_matches(']')
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| Error::file(&yaml_path, format!("origin: {e}")))?;
    if origin.len() < 2 || resolution_m.is_nan() || resolution_m <= 0.0 {
        return Err(Error::file(&yaml_path, "bad origin or resolution"));
    }
    let png = groundtruth_dir.join("occupancy.png");
    let (width, height) = image::image_dimensions(&png).with_path(&png)?;
    Ok(GridGeometry {
        resolution_m,
        origin_m: [origin[0], origin[1]],
        width: width as usize,
        height: height as usize,
    })
}

/// Reads `groundtruth/occupancy.png` as an occupancy grid: occupied cells get log-odds +10,
/// free −10, unknown 0 (`unknown_band` 1).
pub fn read_groundtruth_occupancy(groundtruth_dir: &Path) -> Result<OccupancyGrid> {
    let g = read_groundtruth_geometry(groundtruth_dir)?;
    let png = groundtruth_dir.join("occupancy.png");
    let img = image::open(&png).with_path(&png)?.to_luma8();
    let mut log_odds = vec![0.0f32; g.width * g.height];
    for (x, y, p) in img.enumerate_pixels() {
        let row = g.height - 1 - y as usize;
        log_odds[row * g.width + x as usize] = match p[0] {
            v if v < 50 => 10.0,
            v if v > 250 => -10.0,
            _ => 0.0,
        };
    }
    Ok(OccupancyGrid::from_log_odds(
        g.resolution_m,
        g.origin_m,
        [g.width, g.height],
        &log_odds,
        1.0,
    ))
}

/// Texture colour error (mean absolute RGB error, 0–255) of a produced texture PNG on
/// `produced_geometry` against `groundtruth/texture.png`, over the cells textured in both.
pub fn groundtruth_texture_error(
    produced_png: &Path,
    produced_geometry: GridGeometry,
    groundtruth_dir: &Path,
) -> Result<f64> {
    let reference_geometry = read_groundtruth_geometry(groundtruth_dir)?;
    texture::texture_error(
        produced_png,
        produced_geometry,
        &groundtruth_dir.join("texture.png"),
        reference_geometry,
    )
}
