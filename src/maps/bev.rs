//! Bird's-eye view of a 3D point map: each pixel shows the highest point above it, coloured by
//! height (turbo colour map, low = blue, high = red), with the trajectory drawn on top.
//!
//! Image axes: world +x to the right, world +y up (row 0 is the largest y), so the view is the
//! map seen from above with z towards the viewer.

use crate::base::stats::percentile;
use crate::error::Result;
use crate::geometry::Point;
use crate::maps::bresenham::for_each_cell;
use image::{Rgb, RgbImage};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How the bird's-eye view is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct BevParams {
    /// Pixel size (m); grows when the map would exceed `max_side_px`.
    pub metres_per_pixel: f64,
    /// Longest image side (pixels).
    pub max_side_px: usize,
    /// Empty border around the points and the trajectory (m).
    pub margin_m: f64,
    /// Heights at or below this percentile of the per-pixel heights get the lowest colour ...
    pub low_percentile: f64,
    /// ... and at or above this one the highest.
    pub high_percentile: f64,
}

impl Default for BevParams {
    fn default() -> Self {
        Self {
            metres_per_pixel: 0.2,
            max_side_px: 4000,
            margin_m: 5.0,
            low_percentile: 2.0,
            high_percentile: 98.0,
        }
    }
}

/// A rendered bird's-eye view and the mapping from world to pixels.
#[derive(Clone, Debug)]
pub struct BevImage {
    pub image: RgbImage,
    /// Pixel size actually used (m).
    pub metres_per_pixel: f64,
    /// World x (m) of the left edge of column 0.
    pub min_x_m: f64,
    /// World y (m) of the top edge of row 0.
    pub max_y_m: f64,
    /// Heights (m) mapped to the two ends of the colour map.
    pub height_range_m: [f64; 2],
}

impl BevImage {
    /// The pixel (col, row) containing world (x, y), if inside the image.
    pub fn pixel_of(&self, x: f64, y: f64) -> Option<(u32, u32)> {
        let col = ((x - self.min_x_m) / self.metres_per_pixel).floor();
        let row = ((self.max_y_m - y) / self.metres_per_pixel).floor();
        (col >= 0.0
            && row >= 0.0
            && col < self.image.width() as f64
            && row < self.image.height() as f64)
            .then_some((col as u32, row as u32))
    }

    /// Writes the image as PNG, atomically.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        crate::base::atomic::write_with(path, |tmp| {
            self.image
                .save_with_format(tmp, image::ImageFormat::Png)
                .map_err(|e| crate::Error::file(path, e))
        })
    }
}

/// Colour of the trajectory line.
pub const TRAJECTORY_COLOUR: Rgb<u8> = Rgb([255, 255, 255]);
/// Colour of the first-pose marker (the last one is red).
pub const START_COLOUR: Rgb<u8> = Rgb([0, 255, 0]);
pub const END_COLOUR: Rgb<u8> = Rgb([255, 0, 255]);

/// Renders `points_world` seen from above with `trajectory_world` (sensor positions) on top.
pub fn render_bev(
    points_world: &[Point<3>],
    trajectory_world: &[Point<3>],
    params: &BevParams,
) -> BevImage {
    let (min, max) = xy_bounds(points_world.iter().chain(trajectory_world), params.margin_m);
    let extent = (max[0] - min[0]).max(max[1] - min[1]);
    let metres_per_pixel = params
        .metres_per_pixel
        .max(extent / params.max_side_px.max(1) as f64);
    // The 1e-9 keeps a side that is an exact multiple of the pixel size from gaining a pixel
    // to rounding.
    let side_px = |metres: f64| ((metres / metres_per_pixel - 1e-9).ceil() as u32).max(1);
    let (width, height) = (side_px(max[0] - min[0]), side_px(max[1] - min[1]));
    let mut bev = BevImage {
        image: RgbImage::new(width, height),
        metres_per_pixel,
        min_x_m: min[0],
        max_y_m: max[1],
        height_range_m: [0.0, 0.0],
    };
    // Highest point per pixel.
    let mut top = vec![f64::NEG_INFINITY; width as usize * height as usize];
    for p in points_world {
        if let Some((c, r)) = bev.pixel_of(p.x, p.y) {
            let cell = &mut top[r as usize * width as usize + c as usize];
            *cell = cell.max(p.z);
        }
    }
    let mut heights: Vec<f64> = top.iter().copied().filter(|z| z.is_finite()).collect();
    let low = percentile(&mut heights, params.low_percentile);
    let high = percentile(&mut heights, params.high_percentile);
    bev.height_range_m = [low, high];
    for (i, z) in top.iter().enumerate() {
        if z.is_finite() {
            let s = if high > low {
                ((z - low) / (high - low)).clamp(0.0, 1.0)
            } else {
                0.5
            };
            let (c, r) = (i % width as usize, i / width as usize);
            bev.image.put_pixel(c as u32, r as u32, turbo(s));
        }
    }
    draw_trajectory(&mut bev, trajectory_world);
    bev
}

/// Min and max of x, y over the points, widened by `margin_m` (a 1 m square for no points).
fn xy_bounds<'a>(
    points: impl Iterator<Item = &'a Point<3>>,
    margin_m: f64,
) -> ([f64; 2], [f64; 2]) {
    let mut min = [f64::INFINITY; 2];
    let mut max = [f64::NEG_INFINITY; 2];
    for p in points {
        for k in 0..2 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
        }
    }
    if !min[0].is_finite() {
        return ([-0.5, -0.5], [0.5, 0.5]);
    }
    (
        [min[0] - margin_m, min[1] - margin_m],
        [max[0] + margin_m, max[1] + margin_m],
    )
}

/// Draws the trajectory as a 3-pixel-wide line, with start and end markers.
fn draw_trajectory(bev: &mut BevImage, trajectory_world: &[Point<3>]) {
    let to_pixel = |p: &Point<3>| {
        (
            ((p.x - bev.min_x_m) / bev.metres_per_pixel).floor() as i64,
            ((bev.max_y_m - p.y) / bev.metres_per_pixel).floor() as i64,
        )
    };
    let pixels: Vec<(i64, i64)> = trajectory_world.iter().map(to_pixel).collect();
    let (w, h) = (bev.image.width() as i64, bev.image.height() as i64);
    let mut put = |c: i64, r: i64, radius: i64, colour: Rgb<u8>| {
        for dr in -radius..=radius {
            for dc in -radius..=radius {
                let (cc, rr) = (c + dc, r + dr);
                if (0..w).contains(&cc) && (0..h).contains(&rr) {
                    bev.image.put_pixel(cc as u32, rr as u32, colour);
                }
            }
        }
    };
    for pair in pixels.windows(2) {
        let ((c0, r0), (c1, r1)) = (pair[0], pair[1]);
        for_each_cell(c0, r0, c1, r1, |c, r| put(c, r, 1, TRAJECTORY_COLOUR));
    }
    if let (Some(&(c, r)), Some(&(ce, re))) = (pixels.first(), pixels.last()) {
        put(ce, re, 3, END_COLOUR);
        put(c, r, 3, START_COLOUR);
    }
}

/// Google's turbo colour map (polynomial fit by Ruofei Du), s ∈ [0, 1].
pub fn turbo(s: f64) -> Rgb<u8> {
    let s = s.clamp(0.0, 1.0);
    let poly = |c: [f64; 6]| c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))));
    let r = poly([
        0.13572138,
        4.61539260,
        -42.66032258,
        132.13108234,
        -152.94239396,
        59.28637943,
    ]);
    let g = poly([
        0.09140261,
        2.19418839,
        4.84296658,
        -14.18503333,
        4.27729857,
        2.82956604,
    ]);
    let b = poly([
        0.10667330,
        12.64194608,
        -60.58204836,
        110.36276771,
        -89.90310912,
        27.34824973,
    ]);
    let to_u8 = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    Rgb([to_u8(r), to_u8(g), to_u8(b)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixels_follow_world_axes_and_height_colours() {
        // A low point at x = 0 and a high one at x = 10, both at y = 0.
        let points = [
            Point::<3>::new(0.0, 0.0, -2.0),
            Point::<3>::new(10.0, 0.0, 3.0),
        ];
        let params = BevParams {
            metres_per_pixel: 0.5,
            margin_m: 1.0,
            low_percentile: 0.0,
            high_percentile: 100.0,
            ..BevParams::default()
        };
        let bev = render_bev(&points, &[], &params);
        assert_eq!(bev.height_range_m, [-2.0, 3.0]);
        assert_eq!((bev.image.width(), bev.image.height()), (24, 4));
        let (c0, r0) = bev.pixel_of(0.0, 0.0).unwrap();
        let (c1, r1) = bev.pixel_of(10.0, 0.0).unwrap();
        assert_eq!((r0, c1 - c0), (r1, 20));
        assert_eq!(*bev.image.get_pixel(c0, r0), turbo(0.0));
        assert_eq!(*bev.image.get_pixel(c1, r1), turbo(1.0));
        // Turbo runs from blue (low) to red (high).
        assert!(turbo(0.2).0[2] > 2 * turbo(0.2).0[0] && turbo(0.9).0[0] > 2 * turbo(0.9).0[2]);
    }

    #[test]
    fn trajectory_is_drawn_and_large_maps_are_capped() {
        let trajectory: Vec<Point<3>> = (0..=100)
            .map(|i| Point::<3>::new(i as f64 * 10.0, 0.0, 0.0))
            .collect();
        let params = BevParams {
            max_side_px: 500,
            ..BevParams::default()
        };
        let bev = render_bev(&[], &trajectory, &params);
        assert!(bev.image.width() <= 500 && bev.metres_per_pixel > 2.0);
        let (c, r) = bev.pixel_of(500.0, 0.0).unwrap();
        assert_eq!(*bev.image.get_pixel(c, r), TRAJECTORY_COLOUR);
        let (c, r) = bev.pixel_of(0.0, 0.0).unwrap();
        assert_eq!(*bev.image.get_pixel(c, r), START_COLOUR);
    }
}
