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

use crate::dataset::ece276a::{Kinect, disparity_png_path, rgb_png_path};
use crate::error::{Error, Result};
use crate::geometry::Rigid2;
use crate::maps::occupancy::{CellState, OccupancyGrid};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Image width of both Kinect streams (pixels).
pub const KINECT_WIDTH: usize = 640;
/// Image height of both Kinect streams (pixels).
pub const KINECT_HEIGHT: usize = 480;
/// The disparity value the simulator writes for "no measurement" (the Kinect's 2047 code); it
/// maps to a negative `dd` and so to no point.
pub const INVALID_DISPARITY: u16 = 2047;

/// The course's Kinect calibration (DATASETS.md §1). `Default` holds the course values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct KinectCalibration {
    /// Depth camera position in the body frame (m).
    pub position_body_m: [f64; 3],
    /// Camera roll about body x (rad).
    pub roll_rad: f64,
    /// Camera pitch about body y (rad); positive looks down.
    pub pitch_rad: f64,
    /// Camera yaw about body z (rad).
    pub yaw_rad: f64,
    /// Depth camera focal length along columns (pixels).
    pub fx_px: f64,
    /// Depth camera focal length along rows (pixels).
    pub fy_px: f64,
    /// Depth camera principal point, column (pixels).
    pub cu_px: f64,
    /// Depth camera principal point, row (pixels).
    pub cv_px: f64,
    /// `dd = disparity_scale·d + disparity_offset`: the scale.
    pub disparity_scale: f64,
    /// ... and the offset.
    pub disparity_offset: f64,
    /// `depth = depth_numerator_m / dd` (m).
    pub depth_numerator_m: f64,
    /// RGB mapping `rgb_i = (a·i + b_i − c·dd)/s`, `rgb_j = (a·j + b_j)/s`: coefficient a.
    pub rgb_a: f64,
    /// Coefficient b_i.
    pub rgb_b_i: f64,
    /// Coefficient c.
    pub rgb_c: f64,
    /// Coefficient b_j.
    pub rgb_b_j: f64,
    /// Divisor s.
    pub rgb_s: f64,
}

impl Default for KinectCalibration {
    fn default() -> Self {
        Self {
            position_body_m: [0.18, 0.005, 0.36],
            roll_rad: 0.0,
            pitch_rad: 0.36,
            yaw_rad: 0.021,
            fx_px: 585.05108211,
            fy_px: 585.05108211,
            cu_px: 315.83800193,
            cv_px: 242.94140713,
            disparity_scale: -0.00304,
            disparity_offset: 3.31,
            depth_numerator_m: 1.03,
            rgb_a: 526.37,
            rgb_b_i: 19276.0,
            rgb_c: 7877.07,
            rgb_b_j: 16662.0,
            rgb_s: 585.051,
        }
    }
}

/// The RGB camera implied by the course's RGB-pixel mapping: a pinhole with the depth camera's
/// orientation, displaced by `baseline_m` along the depth camera's optical x axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RgbCamera {
    pub fx_px: f64,
    pub fy_px: f64,
    pub cu_px: f64,
    pub cv_px: f64,
    /// Offset along the depth camera's optical x axis (m).
    pub baseline_m: f64,
}

impl KinectCalibration {
    /// `R_body_optical`: rotates depth-camera optical coordinates into the body frame
    /// (`Rz(yaw)·Ry(pitch)·Rx(roll)` after the optical → body axes swap).
    pub fn rotation_body_optical(&self) -> Matrix3<f64> {
        let (sr, cr) = self.roll_rad.sin_cos();
        let (sp, cp) = self.pitch_rad.sin_cos();
        let (sy, cy) = self.yaw_rad.sin_cos();
        let rz = Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
        let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
        let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
        // Optical (x right, y down, z forward) → body axes (x forward, y left, z up).
        let axes = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        rz * ry * rx * axes
    }

    pub fn position_body(&self) -> Vector3<f64> {
        Vector3::from(self.position_body_m)
    }

    /// `dd` of a raw disparity value.
    pub fn dd(&self, disparity: u16) -> f64 {
        self.disparity_scale * disparity as f64 + self.disparity_offset
    }

    /// Optical depth (m) of a raw disparity value; `None` when `dd ≤ 0` (no measurement).
    pub fn depth_m(&self, disparity: u16) -> Option<f64> {
        let dd = self.dd(disparity);
        (dd > 0.0).then(|| self.depth_numerator_m / dd)
    }

    /// The (real-valued) disparity that yields optical depth `depth_m`: the inverse of
    /// [`KinectCalibration::depth_m`].
    pub fn disparity_of_depth(&self, depth_m: f64) -> f64 {
        (self.depth_numerator_m / depth_m - self.disparity_offset) / self.disparity_scale
    }

    /// The RGB pixel (column, row), unrounded, of depth pixel (i = column, j = row) with `dd`.
    pub fn rgb_pixel(&self, i: f64, j: f64, dd: f64) -> (f64, f64) {
        (
            (self.rgb_a * i + self.rgb_b_i - self.rgb_c * dd) / self.rgb_s,
            (self.rgb_a * j + self.rgb_b_j) / self.rgb_s,
        )
    }

    /// The pinhole RGB camera equivalent to [`KinectCalibration::rgb_pixel`]:
    /// substituting `i = fx·X/Z + cu` and `dd = k/Z` gives
    /// `rgb_i = (a/s)·fx·(X − b)/Z + (a·cu + b_i)/s` with `b = c·k/(a·fx)`.
    pub fn rgb_camera(&self) -> RgbCamera {
        let scale = self.rgb_a / self.rgb_s;
        RgbCamera {
            fx_px: scale * self.fx_px,
            fy_px: scale * self.fy_px,
            cu_px: (self.rgb_a * self.cu_px + self.rgb_b_i) / self.rgb_s,
            cv_px: (self.rgb_a * self.cv_px + self.rgb_b_j) / self.rgb_s,
            baseline_m: self.rgb_c * self.depth_numerator_m / (self.rgb_a * self.fx_px),
        }
    }
}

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

/// One image file and its time stamp.
#[derive(Clone, Debug, PartialEq)]
pub struct KinectFrame {
    /// Unix seconds.
    pub time_s: f64,
    pub path: PathBuf,
}

/// The Kinect image streams of one recording.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct KinectFrames {
    /// Disparity PNGs in time order.
    pub disparity: Vec<KinectFrame>,
    /// RGB PNGs in time order.
    pub rgb: Vec<KinectFrame>,
}

impl KinectFrames {
    /// The frames of the course layout: frame k (from 1) of each stream has time stamp
    /// `k − 1` of `Kinect{N}.npz`. Files are not opened here.
    pub fn course_layout(root: &Path, index: u32, kinect: &Kinect) -> KinectFrames {
        let frames = |times: &[f64], path: &dyn Fn(usize) -> PathBuf| {
            times
                .iter()
                .enumerate()
                .map(|(k, &time_s)| KinectFrame {
                    time_s,
                    path: path(k + 1),
                })
                .collect()
        };
        KinectFrames {
            disparity: frames(&kinect.disparity_time_stamps, &|k| {
                disparity_png_path(root, index, k)
            }),
            rgb: frames(&kinect.rgb_time_stamps, &|k| rgb_png_path(root, index, k)),
        }
    }

    /// The frames of a loaded 2D dataset's Kinect streams (`crate::dataset::KinectFrames`,
    /// the course layout).
    pub fn from_dataset(frames: &crate::dataset::KinectFrames) -> KinectFrames {
        let kinect = Kinect {
            disparity_time_stamps: frames.disparity_time_stamps.clone(),
            rgb_time_stamps: frames.rgb_time_stamps.clone(),
        };
        Self::course_layout(&frames.root, frames.index, &kinect)
    }

    /// The frames if the recording has images: `None` when there are no Kinect time stamps or
    /// the `dataRGBD/Disparity{N}` or `dataRGBD/RGB{N}` folder is absent (the caller prints a
    /// notice and skips texture mapping).
    pub fn discover(root: &Path, index: u32, kinect: Option<&Kinect>) -> Option<KinectFrames> {
        let kinect = kinect?;
        let has_dirs = root.join(format!("dataRGBD/Disparity{index}")).is_dir()
            && root.join(format!("dataRGBD/RGB{index}")).is_dir();
        (has_dirs && !kinect.disparity_time_stamps.is_empty() && !kinect.rgb_time_stamps.is_empty())
            .then(|| Self::course_layout(root, index, kinect))
    }

    /// Index of the RGB frame nearest in time to `time_s` (ties → the earlier frame).
    pub fn nearest_rgb(&self, time_s: f64) -> Option<usize> {
        if self.rgb.is_empty() {
            return None;
        }
        let after = self.rgb.partition_point(|f| f.time_s < time_s);
        let candidates = [
            after.checked_sub(1),
            (after < self.rgb.len()).then_some(after),
        ];
        candidates.into_iter().flatten().min_by(|&a, &b| {
            let da = (self.rgb[a].time_s - time_s).abs();
            let db = (self.rgb[b].time_s - time_s).abs();
            da.total_cmp(&db).then(a.cmp(&b))
        })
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

/// Reads a disparity PNG: 640×480, 16-bit grayscale; row-major values.
pub fn read_disparity_png(path: &Path) -> Result<Vec<u16>> {
    let img = open_png(path)?;
    check_size(path, &img)?;
    match img {
        image::DynamicImage::ImageLuma16(buf) => Ok(buf.into_raw()),
        other => Err(Error::file(
            path,
            format!(
                "disparity image must be 16-bit grayscale, found {:?}",
                other.color()
            ),
        )),
    }
}

/// Reads an RGB PNG: 640×480, 8-bit RGB (an alpha channel is dropped); row-major RGB bytes.
pub fn read_rgb_png(path: &Path) -> Result<Vec<u8>> {
    let img = open_png(path)?;
    check_size(path, &img)?;
    match img {
        image::DynamicImage::ImageRgb8(buf) => Ok(buf.into_raw()),
        image::DynamicImage::ImageRgba8(buf) => {
            Ok(image::DynamicImage::ImageRgba8(buf).to_rgb8().into_raw())
        }
        other => Err(Error::file(
            path,
            format!("RGB image must be 8-bit RGB, found {:?}", other.color()),
        )),
    }
}

fn open_png(path: &Path) -> Result<image::DynamicImage> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, e))?;
    image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .map_err(|e| Error::file(path, format!("not a readable PNG: {e}")))
}

fn check_size(path: &Path, img: &image::DynamicImage) -> Result<()> {
    if img.width() as usize != KINECT_WIDTH || img.height() as usize != KINECT_HEIGHT {
        return Err(Error::file(
            path,
            format!(
                "expected a {KINECT_WIDTH}×{KINECT_HEIGHT} image, found {}×{}",
                img.width(),
                img.height()
            ),
        ));
    }
    Ok(())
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
        .nearest_rgb(frame.time_s)
        .filter(|&k| (frames.rgb[k].time_s - frame.time_s).abs() <= config.max_pair_dt_s)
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

/// The result of comparing a texture with a reference.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TextureComparison {
    /// Mean over compared cells and the three channels of |produced − reference| (0–255).
    pub mean_abs_rgb_error: f64,
    /// Cells textured in both (the produced cell's centre looked up in the reference).
    pub cells_compared: usize,
    /// Textured cells of the produced map.
    pub produced_cells: usize,
}

/// Compares `produced` with `reference` (both grids in the same world frame): every textured
/// produced cell against the reference resampled onto it, i.e. the area-weighted mean of the
/// reference cells its square overlaps (so a sub-cell offset between the grids does not count
/// as error). Cells whose square touches an untextured or outside reference cell are left out.
pub fn compare_textures(produced: &TextureMap, reference: &TextureMap) -> TextureComparison {
    let g = produced.geometry;
    let (mut sum, mut compared, mut produced_cells) = (0.0f64, 0usize, 0usize);
    for row in 0..g.height {
        for col in 0..g.width {
            let Some(c) = produced.color(col, row) else {
                continue;
            };
            produced_cells += 1;
            let x0 = g.origin_m[0] + col as f64 * g.resolution_m;
            let y0 = g.origin_m[1] + row as f64 * g.resolution_m;
            if let Some(r) = reference.box_mean(x0, y0, x0 + g.resolution_m, y0 + g.resolution_m) {
                sum += (0..3).map(|k| (c[k] as f64 - r[k]).abs()).sum::<f64>();
                compared += 1;
            }
        }
    }
    TextureComparison {
        mean_abs_rgb_error: if compared > 0 {
            sum / (3 * compared) as f64
        } else {
            f64::NAN
        },
        cells_compared: compared,
        produced_cells,
    }
}

impl TextureMap {
    /// Area-weighted mean colour over the world box [x0, x1) × [y0, y1); `None` if any cell it
    /// overlaps is untextured or outside the grid.
    pub fn box_mean(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> Option<[f64; 3]> {
        let g = self.geometry;
        let to_cells = |a: f64, origin: f64| (a - origin) / g.resolution_m;
        let (u0, u1) = (to_cells(x0, g.origin_m[0]), to_cells(x1, g.origin_m[0]));
        let (v0, v1) = (to_cells(y0, g.origin_m[1]), to_cells(y1, g.origin_m[1]));
        if u0 < 0.0 || v0 < 0.0 || u1 > g.width as f64 || v1 > g.height as f64 {
            return None;
        }
        let mut acc = [0.0f64; 3];
        let mut area = 0.0;
        let (c_first, c_last) = (u0.floor() as usize, (u1.ceil() as usize).min(g.width));
        let (r_first, r_last) = (v0.floor() as usize, (v1.ceil() as usize).min(g.height));
        for r in r_first..r_last {
            let wy = (v1.min(r as f64 + 1.0) - v0.max(r as f64)).max(0.0);
            for c in c_first..c_last {
                let wx = (u1.min(c as f64 + 1.0) - u0.max(c as f64)).max(0.0);
                let w = wx * wy;
                if w <= 1e-9 {
                    continue;
                }
                let color = self.color(c, r)?;
                for k in 0..3 {
                    acc[k] += w * color[k] as f64;
                }
                area += w;
            }
        }
        (area > 0.0).then(|| acc.map(|a| a / area))
    }
}

/// Texture colour error (mean absolute RGB error, 0–255, see [`compare_textures`]) of the
/// texture PNG at `produced_png` on `produced_geometry` against a reference texture PNG on
/// `reference_geometry`. An error when no cell is textured in both.
pub fn texture_error(
    produced_png: &Path,
    produced_geometry: GridGeometry,
    reference_png: &Path,
    reference_geometry: GridGeometry,
) -> Result<f64> {
    let produced = read_texture_png(produced_png, produced_geometry)?;
    let reference = read_texture_png(reference_png, reference_geometry)?;
    let cmp = compare_textures(&produced, &reference);
    if cmp.cells_compared == 0 {
        return Err(Error::file(
            produced_png,
            "no cell is textured in both this texture and the reference",
        ));
    }
    Ok(cmp.mean_abs_rgb_error)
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
            path: PathBuf::new(),
        };
        let frames = KinectFrames {
            disparity: vec![],
            rgb: vec![frame(1.0), frame(2.0), frame(3.0)],
        };
        assert_eq!(frames.nearest_rgb(0.0), Some(0));
        assert_eq!(frames.nearest_rgb(1.6), Some(1));
        assert_eq!(frames.nearest_rgb(2.5), Some(1));
        assert_eq!(frames.nearest_rgb(9.0), Some(2));
    }
}
