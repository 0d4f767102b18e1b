//! The Kinect sensor: image sizes, the course calibration (depth → RGB pixel, camera pose),
//! the image streams of a recording and their PNG files.

use crate::base::time_index::nearest_sorted_within;
use crate::dataset::ece276a::{Kinect, disparity_png_path, rgb_png_path};
use crate::error::{Error, Result};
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

    /// Index of the RGB frame nearest in time to `time_s` (ties → the earlier frame) if it is
    /// within `max_dt_s`.
    pub fn nearest_rgb(&self, time_s: f64, max_dt_s: f64) -> Option<usize> {
        nearest_sorted_within(&self.rgb, |f| f.time_s, time_s, max_dt_s)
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

pub(super) fn open_png(path: &Path) -> Result<image::DynamicImage> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, e))?;
    image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .map_err(|e| Error::file(path, format!("not a readable PNG: {e}")))
}

pub(super) fn check_size(path: &Path, img: &image::DynamicImage) -> Result<()> {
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
