//! Kinect image rendering: the inverse of the course's disparity and RGB-pixel models.
//!
//! Walls are infinitely tall and the floor is the plane z = 0 of the body frame, so a pixel's
//! ray either meets the floor before the first wall in its azimuth or meets that wall. Each
//! camera precomputes, per pixel, its body-frame ray, the floor distance and an azimuth bin;
//! per frame only the wall distances of the azimuth bins are ray-cast (2D), which keeps a
//! 640×480 frame at a few milliseconds.
//!
//! The depth image stores `d = round((1.03/Z − 3.31)/−0.00304 + noise)` (16-bit), 2047 where
//! nothing is within range. The RGB image is rendered from the pinhole camera implied by the
//! course's RGB-pixel mapping ([`KinectCalibration::rgb_camera`]), so applying that mapping to
//! a depth pixel finds the colour of the same surface point.

use crate::geometry::Rigid2;
use crate::maps::texture::{INVALID_DISPARITY, KINECT_HEIGHT, KINECT_WIDTH, KinectCalibration};
use crate::sim::rng::Rng;
use crate::sim::world::{Face, Rgb, World, cast_ray};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Kinect stream settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KinectConfig {
    /// Write the Kinect time stamps and images at all.
    pub enabled: bool,
    /// Nominal frame rate of each stream (Hz).
    pub rate_hz: f64,
    /// Delay of the RGB stream behind the disparity stream (s).
    pub rgb_offset_s: f64,
    /// Probability that a frame is dropped (gaps in the stamps, as in the course data).
    pub drop_probability: f64,
    /// Standard deviation of the disparity noise (disparity units) before rounding.
    pub disparity_noise: f64,
    /// Depth beyond which the sensor returns nothing (m).
    pub max_depth_m: f64,
    /// Peak amplitude of the per-channel RGB noise (0–255 levels, triangular).
    pub rgb_noise_levels: u8,
}

impl Default for KinectConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 30.0,
            rgb_offset_s: 0.011,
            drop_probability: 0.02,
            disparity_noise: 0.0,
            max_depth_m: 8.0,
            rgb_noise_levels: 0,
        }
    }
}

/// Number of azimuth bins per camera.
const AZIMUTH_BINS: usize = 1024;

/// One camera's per-pixel constants.
pub struct CameraModel {
    /// Camera centre in the body frame (m).
    center_body: Vector3<f64>,
    /// Per pixel: azimuth bin, horizontal distance to the floor hit (∞ if the ray rises),
    /// and the factors turning a horizontal distance into the ray parameter t (= optical depth).
    pixels: Vec<PixelConst>,
    /// Azimuth (body frame, rad) of bin 0 and the bin width.
    azimuth_min: f64,
    azimuth_step: f64,
}

/// Kept small (20 bytes): a frame streams through 307 200 of them, so memory traffic
/// dominates rendering time.
#[derive(Clone, Copy)]
struct PixelConst {
    bin: u16,
    /// Disparity of the floor hit (noise-free, rounded); INVALID if beyond range.
    floor_disparity: u16,
    /// Horizontal distance to the floor hit (m), ∞ if the ray does not descend.
    floor_horizontal_m: f32,
    /// 1 / horizontal length of the ray direction (for Z = 1).
    inv_horizontal: f32,
    /// Floor hit relative to the camera centre, body axes (m).
    floor_dx_m: f32,
    floor_dy_m: f32,
}

impl CameraModel {
    /// The depth camera (`rgb = false`) or the RGB camera; `max_depth_m` bounds valid
    /// disparities.
    pub fn new(cal: &KinectCalibration, rgb: bool, max_depth_m: f64) -> Self {
        let r = cal.rotation_body_optical();
        let (fx, fy, cu, cv, baseline) = if rgb {
            let c = cal.rgb_camera();
            (c.fx_px, c.fy_px, c.cu_px, c.cv_px, c.baseline_m)
        } else {
            (cal.fx_px, cal.fy_px, cal.cu_px, cal.cv_px, 0.0)
        };
        let center_body = cal.position_body() + r * Vector3::new(baseline, 0.0, 0.0);
        let mut raw = Vec::with_capacity(KINECT_WIDTH * KINECT_HEIGHT);
        let (mut az_min, mut az_max) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in 0..KINECT_HEIGHT {
            for u in 0..KINECT_WIDTH {
                let d = r * Vector3::new((u as f64 - cu) / fx, (v as f64 - cv) / fy, 1.0);
                let az = d.y.atan2(d.x);
                az_min = az_min.min(az);
                az_max = az_max.max(az);
                raw.push((d, az));
            }
        }
        let azimuth_step = (az_max - az_min) / (AZIMUTH_BINS - 1) as f64;
        let pixels = raw
            .into_iter()
            .map(|(d, az)| {
                let horizontal = d.x.hypot(d.y);
                let floor_t = if d.z < -1e-9 {
                    center_body.z / -d.z
                } else {
                    f64::INFINITY
                };
                let floor_depth = floor_t;
                let floor_disparity = if floor_depth <= max_depth_m {
                    disparity_code(cal, floor_depth)
                } else {
                    INVALID_DISPARITY
                };
                let finite_t = if floor_t.is_finite() { floor_t } else { 0.0 };
                PixelConst {
                    floor_disparity,
                    bin: ((az - az_min) / azimuth_step).round() as u16,
                    inv_horizontal: (1.0 / horizontal) as f32,
                    floor_horizontal_m: (floor_t * horizontal) as f32,
                    floor_dx_m: (finite_t * d.x) as f32,
                    floor_dy_m: (finite_t * d.y) as f32,
                }
            })
            .collect();
        Self {
            center_body,
            pixels,
            azimuth_min: az_min,
            azimuth_step,
        }
    }

    /// Camera centre in the world and, per azimuth bin, the horizontal wall distance (∞ if no
    /// wall within `max_range_m`) and the face hit.
    fn wall_table(
        &self,
        faces: &[Face],
        t_world_robot: &Rigid2,
        max_range_m: f64,
    ) -> ([f64; 2], Vec<(f64, usize)>) {
        let c = t_world_robot.transform_point(&crate::geometry::Point::<2>::new(
            self.center_body.x,
            self.center_body.y,
        ));
        let origin = [c.x, c.y];
        let yaw = t_world_robot.yaw();
        let table = (0..AZIMUTH_BINS)
            .map(|b| {
                let az = yaw + self.azimuth_min + b as f64 * self.azimuth_step;
                let (s, co) = az.sin_cos();
                match cast_ray(faces, origin, co, s) {
                    Some((t, f)) if t <= max_range_m => (t, f),
                    _ => (f64::INFINITY, usize::MAX),
                }
            })
            .collect();
        (origin, table)
    }
}

/// The floor colours rasterised at 1 cm as palette indices (one byte per cell keeps the
/// raster cache-friendly), so a pixel's colour is one array read.
pub struct FloorRaster {
    origin_m: [f64; 2],
    width: usize,
    height: usize,
    indices: Vec<u8>,
    /// Palette; the last entry is the outside colour.
    palette: Vec<Rgb>,
}

impl FloorRaster {
    const CELL_M: f64 = 0.01;
    /// Covers the building and `MARGIN_M` around it; beyond, the outside colour.
    const MARGIN_M: f64 = 3.0;

    pub fn new(world: &World) -> Self {
        let [x0, y0, x1, y1] = world.interior;
        let origin_m = [x0 - Self::MARGIN_M, y0 - Self::MARGIN_M];
        let width = ((x1 - x0 + 2.0 * Self::MARGIN_M) / Self::CELL_M).ceil() as usize;
        let height = ((y1 - y0 + 2.0 * Self::MARGIN_M) / Self::CELL_M).ceil() as usize;
        let mut palette: Vec<Rgb> = world.floor.iter().flat_map(|r| r.colors).collect();
        palette.push(world.outside_color);
        let index_of = |c: Rgb| palette.iter().position(|&p| p == c).unwrap_or(0) as u8;
        let mut indices = Vec::with_capacity(width * height);
        for r in 0..height {
            for c in 0..width {
                indices.push(index_of(world.floor_color(
                    origin_m[0] + (c as f64 + 0.5) * Self::CELL_M,
                    origin_m[1] + (r as f64 + 0.5) * Self::CELL_M,
                )));
            }
        }
        Self {
            origin_m,
            width,
            height,
            indices,
            palette,
        }
    }

    #[inline]
    pub fn color(&self, x: f64, y: f64) -> Rgb {
        // Multiplying by the reciprocal avoids two divisions per pixel.
        let u = (x - self.origin_m[0]) * (1.0 / Self::CELL_M);
        let v = (y - self.origin_m[1]) * (1.0 / Self::CELL_M);
        // `as usize` truncates toward zero and saturates negatives to 0: test the sign first.
        if u >= 0.0 && v >= 0.0 && (u as usize) < self.width && (v as usize) < self.height {
            self.palette[self.indices[v as usize * self.width + u as usize] as usize]
        } else {
            self.palette[self.palette.len() - 1]
        }
    }
}

/// Renders a disparity image (row-major u16) at `t_world_robot`.
pub fn render_disparity(
    camera: &CameraModel,
    cal: &KinectCalibration,
    faces: &[Face],
    t_world_robot: &Rigid2,
    config: &KinectConfig,
    rng: &mut Rng,
) -> Vec<u16> {
    let (_, table) = camera.wall_table(faces, t_world_robot, config.max_depth_m * 2.0);
    let noise_scale = config.disparity_noise / 0.408_248; // σ of the unit triangular draw
    let max_d = (INVALID_DISPARITY - 1) as f64;
    camera
        .pixels
        .iter()
        .map(|p| {
            let wall_h = table[p.bin as usize].0;
            let floor_h = p.floor_horizontal_m as f64;
            let on_floor = floor_h < wall_h;
            if on_floor && noise_scale == 0.0 {
                return p.floor_disparity;
            }
            let depth = floor_h.min(wall_h) * p.inv_horizontal as f64;
            if depth.is_nan() || depth > config.max_depth_m {
                return INVALID_DISPARITY;
            }
            if noise_scale == 0.0 {
                return disparity_code(cal, depth);
            }
            let bits = rng.next_u64();
            let tri = ((bits & 0xFFFF) as f64 + ((bits >> 16) & 0xFFFF) as f64) / 65535.0 - 1.0;
            let d = cal.disparity_of_depth(depth) + noise_scale * tri;
            // d ≥ 0 here, so + 0.5 and truncation round to nearest.
            (d.clamp(0.0, max_d) + 0.5) as u16
        })
        .collect()
}

/// The rounded 16-bit disparity of optical depth `depth_m`.
fn disparity_code(cal: &KinectCalibration, depth_m: f64) -> u16 {
    (cal.disparity_of_depth(depth_m)
        .clamp(0.0, (INVALID_DISPARITY - 1) as f64)
        + 0.5) as u16
}

/// Renders an RGB image (row-major RGB bytes) at `t_world_robot`.
pub fn render_rgb(
    camera: &CameraModel,
    floor: &FloorRaster,
    faces: &[Face],
    t_world_robot: &Rigid2,
    config: &KinectConfig,
    rng: &mut Rng,
) -> Vec<u8> {
    let (origin, table) = camera.wall_table(faces, t_world_robot, f64::INFINITY);
    let (s, c) = t_world_robot.yaw().sin_cos();
    let mut out = vec![0u8; camera.pixels.len() * 3];
    let amp = config.rgb_noise_levels as u64;
    for (p, px) in camera.pixels.iter().zip(out.chunks_exact_mut(3)) {
        let (wall_h, face) = table[p.bin as usize];
        let color: Rgb = if (p.floor_horizontal_m as f64) < wall_h {
            let (dx, dy) = (p.floor_dx_m as f64, p.floor_dy_m as f64);
            floor.color(origin[0] + c * dx - s * dy, origin[1] + s * dx + c * dy)
        } else if face != usize::MAX {
            faces[face].color
        } else {
            [0, 0, 0]
        };
        if amp == 0 {
            px.copy_from_slice(&color);
            continue;
        }
        let bits = rng.next_u64();
        for (k, (&v, out_v)) in color.iter().zip(px.iter_mut()).enumerate() {
            let a = (bits >> (16 * k)) & 0xFF;
            let b = (bits >> (16 * k + 8)) & 0xFF;
            let noise = (a % (amp + 1)) as i32 + (b % (amp + 1)) as i32 - amp as i32;
            *out_v = (v as i32 + noise).clamp(0, 255) as u8;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maps::texture::KinectCalibration;

    #[test]
    fn floor_depth_matches_geometry() {
        // Camera optical axis meets the floor at 0.36/tan(0.36) m ahead, depth = that / cos.
        let cal = KinectCalibration::default();
        let cam = CameraModel::new(&cal, false, 8.0);
        let world = World::office();
        let faces = world.faces();
        let config = KinectConfig {
            disparity_noise: 0.0,
            ..KinectConfig::default()
        };
        let d = render_disparity(
            &cam,
            &cal,
            &faces,
            &Rigid2::identity(),
            &config,
            &mut Rng::new(1),
        );
        // The principal point pixel.
        let (i, j) = (cal.cu_px.round() as usize, cal.cv_px.round() as usize);
        let depth = cal.depth_m(d[j * KINECT_WIDTH + i]).unwrap();
        let expected = 0.36 / 0.36f64.sin();
        // Quantisation of d: ≈ 0.003 m at 1 m, plus the half-pixel offset.
        assert!((depth - expected).abs() < 0.01, "{depth} vs {expected}");
    }
}
