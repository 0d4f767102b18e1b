//! Texture mapping: colours the floor cells of an occupancy grid from the Kinect's disparity and
//! RGB images.
//!
//! Per used disparity frame: disparity `d` → `dd = −0.00304·d + 3.31` → optical depth
//! `Z = 1.03/dd` → point in the depth camera's optical frame (pinhole, course intrinsics) →
//! body frame (course Kinect pose; optical (x, y, z) → body (z, −x, −y)) → keep floor points
//! (|z_body − floor_height_m| ≤ floor_tolerance_m) → colour from the RGB pixel
//! `rgb_i = (526.37·i + 19276 − 7877.07·dd)/585.051`, `rgb_j = (526.37·j + 16662)/585.051`
//! (rounded) → world via `T_world_robot` at the disparity time stamp → averaged per grid cell.
//!
//! Pairing rule: each disparity frame is paired with the RGB frame whose time stamp is nearest
//! (ties go to the earlier one); pairs further apart than `max_pair_dt_s` are skipped.
//!
//! The body frame here is x forward, y left, z up with z = 0 on the floor (the simulator's
//! convention); set `floor_height_m` for a body frame whose origin sits above the floor.
//!
//! Texture PNGs are RGBA, north up (image row 0 = the grid's top row); alpha 255 marks a
//! textured cell, alpha 0 an untextured or masked one.

use crate::error::{Error, Result};
use crate::geometry::Rigid2;
use crate::maps::occupancy::{CellState, OccupancyGrid};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::path::Path;

mod compare;
mod kinect;

pub use compare::{TextureComparison, compare_textures, texture_error};
pub use kinect::*;

/// Settings of the texture stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct TextureConfig {
    /// Height of the floor in the body frame (m).
    pub floor_height_m: f64,
    /// Points within this height of the floor count as floor (m).
    pub floor_tolerance_m: f64,
    /// Depths below this are ignored (m); above 0.311 m it also drops raw `d = 0`, which some
    /// recordings use for "no measurement".
    pub min_depth_m: f64,
    /// Depths beyond this are ignored (m): far points are noisy and smear colours.
    pub max_depth_m: f64,
    /// Use every n-th disparity frame (1 = all).
    pub frame_stride: usize,
    /// Use every n-th pixel column and row (1 = all).
    pub pixel_stride: usize,
    /// Largest time gap (s) between a disparity frame and its paired RGB frame.
    pub max_pair_dt_s: f64,
    /// The Kinect calibration (course values by default).
    pub calibration: KinectCalibration,
}

impl Default for TextureConfig {
    fn default() -> Self {
        Self {
            floor_height_m: 0.0,
            floor_tolerance_m: 0.08,
            min_depth_m: 0.35,
            max_depth_m: 5.0,
            frame_stride: 5,
            pixel_stride: 2,
            max_pair_dt_s: 0.05,
            calibration: KinectCalibration::default(),
        }
    }
}

/// Size and placement of a grid (the occupancy grid's geometry).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridGeometry {
    /// Cell size (m).
    pub resolution_m: f64,
    /// World coordinates (m) of the lower-left corner of cell (0, 0); row 0 = lowest y.
    pub origin_m: [f64; 2],
    pub width: usize,
    pub height: usize,
}

impl GridGeometry {
    pub fn of(grid: &OccupancyGrid) -> Self {
        Self {
            resolution_m: grid.resolution_m,
            origin_m: grid.origin_m,
            width: grid.width,
            height: grid.height,
        }
    }

    /// The cell containing world point (x, y), if inside.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let c = ((x - self.origin_m[0]) / self.resolution_m).floor();
        let r = ((y - self.origin_m[1]) / self.resolution_m).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then_some((c as usize, r as usize))
    }

    /// World coordinates of the centre of cell (col, row).
    pub fn cell_center(&self, col: usize, row: usize) -> [f64; 2] {
        [
            self.origin_m[0] + (col as f64 + 0.5) * self.resolution_m,
            self.origin_m[1] + (row as f64 + 0.5) * self.resolution_m,
        ]
    }
}

/// What the texture stage did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TextureStats {
    /// Disparity frames considered (after the frame stride).
    pub frames_considered: usize,
    /// Frames whose points were mapped.
    pub frames_used: usize,
    /// Frames skipped (missing or unreadable file, wrong size or bit depth, no RGB partner).
    pub frames_skipped: usize,
    /// The first few skip reasons, one line each.
    pub skip_reasons: Vec<String>,
    /// Floor points that landed in the grid.
    pub floor_points: usize,
}

/// A colour per grid cell: the mean of the floor points that fell into it.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureMap {
    pub geometry: GridGeometry,
    /// Row-major (`row * width + col`, row 0 = lowest y) sums of R, G, B.
    pub sum_rgb: Vec<[u64; 3]>,
    /// Points per cell; 0 = untextured.
    pub count: Vec<u32>,
    pub stats: TextureStats,
}

impl TextureMap {
    pub fn new(geometry: GridGeometry) -> Self {
        let n = geometry.width * geometry.height;
        Self {
            geometry,
            sum_rgb: vec![[0; 3]; n],
            count: vec![0; n],
            stats: TextureStats::default(),
        }
    }

    /// Mean colour of cell (col, row), `None` if untextured.
    pub fn color(&self, col: usize, row: usize) -> Option<[u8; 3]> {
        let i = row * self.geometry.width + col;
        let n = self.count[i] as u64;
        (n > 0).then(|| {
            let s = self.sum_rgb[i];
            [
                ((s[0] + n / 2) / n) as u8,
                ((s[1] + n / 2) / n) as u8,
                ((s[2] + n / 2) / n) as u8,
            ]
        })
    }

    /// Adds one coloured point at world (x, y); returns false if outside the grid.
    pub fn add(&mut self, x: f64, y: f64, rgb: [u8; 3]) -> bool {
        match self.geometry.cell_of(x, y) {
            Some((c, r)) => {
                let i = r * self.geometry.width + c;
                for (sum, v) in self.sum_rgb[i].iter_mut().zip(rgb) {
                    *sum += v as u64;
                }
                self.count[i] += 1;
                true
            }
            None => false,
        }
    }

    /// Number of textured cells.
    pub fn textured_cells(&self) -> usize {
        self.count.iter().filter(|&&n| n > 0).count()
    }
}

/// Per-pixel ray directions of the depth camera in the body frame, for `Z = 1`.
struct PixelRays {
    stride: usize,
    /// (i, j, direction_body) for each used pixel.
    rays: Vec<(usize, usize, Vector3<f64>)>,
}

impl PixelRays {
    fn new(cal: &KinectCalibration, stride: usize) -> Self {
        let r = cal.rotation_body_optical();
        let mut rays = Vec::new();
        for j in (0..KINECT_HEIGHT).step_by(stride) {
            for i in (0..KINECT_WIDTH).step_by(stride) {
                let optical = Vector3::new(
                    (i as f64 - cal.cu_px) / cal.fx_px,
                    (j as f64 - cal.cv_px) / cal.fy_px,
                    1.0,
                );
                rays.push((i, j, r * optical));
            }
        }
        Self { stride, rays }
    }
}

/// Builds the floor texture on `grid`'s geometry. `poses_at(t)` gives `T_world_robot` at unix
/// time `t` (the disparity frame's stamp). Unusable frames are counted skips
/// ([`TextureStats`]); it is an error only when no frame at all could be used.
pub fn build_texture(
    frames: &KinectFrames,
    poses_at: impl Fn(f64) -> Rigid2,
    grid: &OccupancyGrid,
    config: &TextureConfig,
) -> Result<TextureMap> {
    build_texture_on(frames, poses_at, GridGeometry::of(grid), config)
}

/// [`build_texture`] on an explicit geometry.
pub fn build_texture_on(
    frames: &KinectFrames,
    poses_at: impl Fn(f64) -> Rigid2,
    geometry: GridGeometry,
    config: &TextureConfig,
) -> Result<TextureMap> {
    validate_config(config)?;
    if frames.disparity.is_empty() {
        return Err(Error::msg("texture mapping: no disparity frames"));
    }
    let cal = &config.calibration;
    let rays = PixelRays::new(cal, config.pixel_stride);
    let mut map = TextureMap::new(geometry);
    let mut stats = TextureStats::default();
    for frame in frames.disparity.iter().step_by(config.frame_stride) {
        stats.frames_considered += 1;
        match map_frame(frame, frames, &poses_at, &rays, config, &mut map) {
            Ok(points) => {
                stats.frames_used += 1;
                stats.floor_points += points;
            }
            Err(reason) => {
                stats.frames_skipped += 1;
                if stats.skip_reasons.len() < 5 {
                    stats.skip_reasons.push(reason.to_string());
                }
            }
        }
    }
    if stats.frames_used == 0 {
        return Err(Error::msg(format!(
            "texture mapping: none of {} Kinect frames was usable; first problem: {}",
            stats.frames_considered,
            stats.skip_reasons.first().map_or("", String::as_str)
        )));
    }
    map.stats = stats;
    Ok(map)
}

fn validate_config(config: &TextureConfig) -> Result<()> {
    if config.frame_stride == 0 || config.pixel_stride == 0 {
        return Err(Error::msg(
            "texture config: frame_stride and pixel_stride must be ≥ 1",
        ));
    }
    if config.min_depth_m.partial_cmp(&config.max_depth_m) != Some(std::cmp::Ordering::Less)
        || config.max_pair_dt_s.is_nan()
        || config.max_pair_dt_s < 0.0
    {
        return Err(Error::msg(
            "texture config: need min_depth_m < max_depth_m and max_pair_dt_s ≥ 0",
        ));
    }
    Ok(())
}

/// Maps one disparity frame; returns the number of floor points added.
fn map_frame(
    frame: &KinectFrame,
    frames: &KinectFrames,
    poses_at: &impl Fn(f64) -> Rigid2,
    rays: &PixelRays,
    config: &TextureConfig,
    map: &mut TextureMap,
) -> Result<usize> {
    let cal = &config.calibration;
    let rgb_index = frames
        .nearest_rgb(frame.time_s, config.max_pair_dt_s)
        .ok_or_else(|| {
            Error::file(
                &frame.path,
                format!("no RGB frame within {} s", config.max_pair_dt_s),
            )
        })?;
    let disparity = read_disparity_png(&frame.path)?;
    let rgb = read_rgb_png(&frames.rgb[rgb_index].path)?;
    let t_world_robot = poses_at(frame.time_s);
    let camera_body = cal.position_body();
    let mut points = 0;
    debug_assert!(rays.stride >= 1);
    for &(i, j, dir_body) in &rays.rays {
        let d = disparity[j * KINECT_WIDTH + i];
        let dd = cal.dd(d);
        if dd <= 0.0 {
            continue;
        }
        let depth = cal.depth_numerator_m / dd;
        if depth < config.min_depth_m || depth > config.max_depth_m {
            continue;
        }
        let p_body = camera_body + dir_body * depth;
        if (p_body.z - config.floor_height_m).abs() > config.floor_tolerance_m {
            continue;
        }
        let (u, v) = cal.rgb_pixel(i as f64, j as f64, dd);
        let (u, v) = (u.round(), v.round());
        if u < 0.0 || v < 0.0 || u >= KINECT_WIDTH as f64 || v >= KINECT_HEIGHT as f64 {
            continue;
        }
        let k = 3 * (v as usize * KINECT_WIDTH + u as usize);
        let color = [rgb[k], rgb[k + 1], rgb[k + 2]];
        let p_world =
            t_world_robot.transform_point(&crate::geometry::Point::<2>::new(p_body.x, p_body.y));
        if map.add(p_world.x, p_world.y, color) {
            points += 1;
        }
    }
    Ok(points)
}

/// The RGBA pixels of `texture`, north up (first row = the grid's top row); alpha 255 marks a
/// textured cell, 0 an untextured one. With `free_mask` (same geometry as the texture), only
/// cells the occupancy grid calls free keep their colour.
pub fn texture_rgba_north_up(texture: &TextureMap, free_mask: Option<&OccupancyGrid>) -> Vec<u8> {
    let g = texture.geometry;
    let mut pixels = vec![0u8; g.width * g.height * 4];
    for row in 0..g.height {
        let image_row = g.height - 1 - row;
        for col in 0..g.width {
            let keep = free_mask.is_none_or(|m| m.state(col, row) == CellState::Free);
            if let (true, Some(c)) = (keep, texture.color(col, row)) {
                let k = 4 * (image_row * g.width + col);
                pixels[k..k + 4].copy_from_slice(&[c[0], c[1], c[2], 255]);
            }
        }
    }
    pixels
}

/// Writes `texture` as an RGBA PNG, north up, atomically. With `free_mask`, only cells the
/// occupancy grid calls free keep their colour (the grid must have the texture's geometry).
pub fn write_texture_png(
    path: &Path,
    texture: &TextureMap,
    free_mask: Option<&OccupancyGrid>,
) -> Result<()> {
    let g = texture.geometry;
    if let Some(mask) = free_mask
        && GridGeometry::of(mask) != g
    {
        return Err(Error::file(
            path,
            "texture and occupancy grid have different geometry",
        ));
    }
    let pixels = texture_rgba_north_up(texture, free_mask);
    let image = image::RgbaImage::from_raw(g.width as u32, g.height as u32, pixels)
        .ok_or_else(|| Error::file(path, "texture size overflow"))?;
    crate::base::atomic::write_with(path, |tmp| {
        image
            .save_with_format(tmp, image::ImageFormat::Png)
            .map_err(|e| Error::file(path, e))
    })
}

/// Reads a texture PNG written by [`write_texture_png`] (or the simulator's
/// `groundtruth/texture.png`) onto `geometry`: alpha > 0 marks a textured cell.
pub fn read_texture_png(path: &Path, geometry: GridGeometry) -> Result<TextureMap> {
    let img = open_png(path)?.to_rgba8();
    if img.width() as usize != geometry.width || img.height() as usize != geometry.height {
        return Err(Error::file(
            path,
            format!(
                "texture image is {}×{}, its grid is {}×{}",
                img.width(),
                img.height(),
                geometry.width,
                geometry.height
            ),
        ));
    }
    let mut map = TextureMap::new(geometry);
    for (x, y, p) in img.enumerate_pixels() {
        if p[3] > 0 {
            let row = geometry.height - 1 - y as usize;
            let i = row * geometry.width + x as usize;
            map.sum_rgb[i] = [p[0] as u64, p[1] as u64, p[2] as u64];
            map.count[i] = 1;
        }
    }
    Ok(map)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disparity_depth_round_trip() {
        let cal = KinectCalibration::default();
        for depth in [0.5, 1.0, 2.5, 4.0] {
            let d = cal.disparity_of_depth(depth);
            let dd = cal.disparity_scale * d + cal.disparity_offset;
            assert!((cal.depth_numerator_m / dd - depth).abs() < 1e-12);
        }
        assert!(cal.depth_m(INVALID_DISPARITY).is_none());
    }

    #[test]
    fn rgb_camera_reproduces_the_course_mapping() {
        // Project a body point into both cameras; the course formula applied to the depth
        // pixel must land on the RGB camera's pixel.
        let cal = KinectCalibration::default();
        let rgb = cal.rgb_camera();
        for p_opt in [
            Vector3::new(0.3, 0.2, 1.5),
            Vector3::new(-0.8, 0.4, 2.2),
            Vector3::new(0.0, -0.1, 3.7),
        ] {
            let i = cal.fx_px * p_opt.x / p_opt.z + cal.cu_px;
            let j = cal.fy_px * p_opt.y / p_opt.z + cal.cv_px;
            let dd = cal.depth_numerator_m / p_opt.z;
            let (u, v) = cal.rgb_pixel(i, j, dd);
            let u_cam = rgb.fx_px * (p_opt.x - rgb.baseline_m) / p_opt.z + rgb.cu_px;
            let v_cam = rgb.fy_px * p_opt.y / p_opt.z + rgb.cv_px;
            assert!((u - u_cam).abs() < 1e-9 && (v - v_cam).abs() < 1e-9);
        }
        assert!(
            (rgb.baseline_m - 0.02635).abs() < 1e-4,
            "{}",
            rgb.baseline_m
        );
    }

    #[test]
    fn camera_looks_forward_and_down() {
        let r = KinectCalibration::default().rotation_body_optical();
        let axis = r * Vector3::new(0.0, 0.0, 1.0);
        assert!(axis.x > 0.9 && axis.z < -0.3, "{axis:?}");
        // Image right (optical +x) is body −y.
        let right = r * Vector3::new(1.0, 0.0, 0.0);
        assert!(right.y < -0.99, "{right:?}");
    }

    #[test]
    fn nearest_rgb_pairing() {
        let frame = |t: f64| KinectFrame {
            time_s: t,
            path: std::path::PathBuf::new(),
        };
        let frames = KinectFrames {
            disparity: vec![],
            rgb: vec![frame(1.0), frame(2.0), frame(3.0)],
        };
        let any = f64::INFINITY;
        assert_eq!(frames.nearest_rgb(0.0, any), Some(0));
        assert_eq!(frames.nearest_rgb(1.6, any), Some(1));
        assert_eq!(frames.nearest_rgb(2.5, any), Some(1));
        assert_eq!(frames.nearest_rgb(9.0, any), Some(2));
        assert_eq!(frames.nearest_rgb(2.5, 0.4), None);
    }
}
