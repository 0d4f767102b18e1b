//! Trajectory plots: tracks overlaid on metric axes (equal aspect, round-valued ticks with
//! labels, axis titles, legend), drawn with `image` and the built-in `font8x8` bitmap font so
//! no system font is needed. Same tracks ⇒ same PNG bytes.

use crate::base::atomic::write_file;
use crate::error::Result;
use crate::outputs::mapfiles::{draw_segment, encode_png, put_pixel_clipped};
use font8x8::UnicodeFonts;
use image::{Rgb, RgbImage};
use std::path::Path;

/// One trajectory to plot.
#[derive(Clone, Debug, PartialEq)]
pub struct Track {
    /// Legend text; tracks with an empty label are left out of the legend.
    pub label: String,
    /// Line colour (RGB).
    pub colour: [u8; 3],
    /// Positions `[x, y]` in world metres, in time order; non-finite points are skipped.
    pub points_xy_m: Vec<[f64; 2]>,
}

/// Largest side of the plot area (pixels); the other side follows the data's aspect ratio
/// but is at least [`PLOT_MIN_SIDE`].
const PLOT_MAX_SIDE: f64 = 700.0;
const PLOT_MIN_SIDE: f64 = 300.0;
/// Margins around the plot area (pixels): room for tick labels and axis titles.
const MARGIN_LEFT: f64 = 80.0;
const MARGIN_RIGHT: f64 = 20.0;
const MARGIN_TOP: f64 = 40.0;
const MARGIN_BOTTOM: f64 = 52.0;
/// Glyph size of font8x8 (pixels).
const GLYPH: i64 = 8;

const BLACK: [u8; 3] = [0, 0, 0];
const WHITE: [u8; 3] = [255, 255, 255];
const GRID_GREY: [u8; 3] = [225, 225, 225];

/// The metric → pixel mapping of the plot area (equal aspect: one scale for both axes).
struct Frame {
    /// Data range shown (m): [x_min, x_max], [y_min, y_max].
    x_range: [f64; 2],
    y_range: [f64; 2],
    /// Pixels per metre.
    scale: f64,
    /// Canvas size (pixels).
    width: u32,
    height: u32,
    /// Plot-area rectangle in pixels: left, top, right, bottom.
    left: f64,
    top: f64,
    right: f64,
    bottom: f64,
}

impl Frame {
    fn fit(tracks: &[Track]) -> Self {
        let finite = tracks
            .iter()
            .flat_map(|t| t.points_xy_m.iter())
            .filter(|p| p[0].is_finite() && p[1].is_finite());
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in finite {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if lo[0] > hi[0] {
            // No finite point at all: show the unit square around the origin.
            lo = [-1.0, -1.0];
            hi = [1.0, 1.0];
        }
        // At least 1 m shown, plus a 5% border so lines do not touch the frame.
        let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1.0);
        let pad = 0.05 * span;
        let width_m = (hi[0] - lo[0]).max(1e-9) + 2.0 * pad;
        let height_m = (hi[1] - lo[1]).max(1e-9) + 2.0 * pad;
        // The plot area takes the data's shape (within limits), so wide runs get wide plots.
        let aspect = height_m / width_m;
        let (plot_w, plot_h) = if aspect <= 1.0 {
            (PLOT_MAX_SIDE, (PLOT_MAX_SIDE * aspect).max(PLOT_MIN_SIDE))
        } else {
            ((PLOT_MAX_SIDE / aspect).max(PLOT_MIN_SIDE), PLOT_MAX_SIDE)
        };
        let (plot_w, plot_h) = (plot_w.round(), plot_h.round());
        let width = (MARGIN_LEFT + plot_w + MARGIN_RIGHT) as u32;
        let height = (MARGIN_TOP + plot_h + MARGIN_BOTTOM) as u32;
        let (left, top) = (MARGIN_LEFT, MARGIN_TOP);
        let (right, bottom) = (left + plot_w, top + plot_h);
        let scale = ((right - left) / width_m).min((bottom - top) / height_m);
        // Centre the data; the shown range is what the plot area covers at that scale.
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        let half_w = (right - left) / scale / 2.0;
        let half_h = (bottom - top) / scale / 2.0;
        Self {
            x_range: [centre[0] - half_w, centre[0] + half_w],
            y_range: [centre[1] - half_h, centre[1] + half_h],
            scale,
            width,
            height,
            left,
            top,
            right,
            bottom,
        }
    }

    fn to_pixel(&self, p: [f64; 2]) -> [f64; 2] {
        [
            self.left + (p[0] - self.x_range[0]) * self.scale,
            self.bottom - (p[1] - self.y_range[0]) * self.scale,
        ]
    }
}

/// A round tick step (1, 2 or 5 × 10^k m) giving about `target` ticks over `span_m`.
pub fn nice_step(span_m: f64, target: f64) -> f64 {
    let raw = (span_m / target).max(1e-12);
    let magnitude = 10f64.powf(raw.log10().floor());
    let fraction = raw / magnitude;
    let nice = if fraction <= 1.0 {
        1.0
    } else if fraction <= 2.0 {
        2.0
    } else if fraction <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * magnitude
}

/// Tick values: the multiples of `step` inside `range`.
fn ticks(range: [f64; 2], step: f64) -> Vec<f64> {
    let first = (range[0] / step).ceil() as i64;
    let last = (range[1] / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A tick label with as many decimals as the step needs (no "-0").
fn tick_label(value: f64, step: f64) -> String {
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let value = if value.abs() < step * 1e-6 {
        0.0
    } else {
        value
    };
    format!("{value:.decimals$}")
}

/// Writes a PNG of the tracks over metric axes: equal aspect, ticks at round metre values with
/// numeric labels, axis titles "x [m]" / "y [m]", the title on top and a legend box with each
/// track's label and colour. The plot area (at most 700 px a side) follows the data's aspect
/// ratio. Atomic; deterministic bytes.
pub fn write_trajectories_png(path: &Path, tracks: &[Track], title: &str) -> Result<()> {
    let image = render_trajectories(tracks, title);
    write_file(path, &encode_png(path, &image)?)
}

/// Renders the plot (see [`write_trajectories_png`]).
pub fn render_trajectories(tracks: &[Track], title: &str) -> RgbImage {
    let frame = Frame::fit(tracks);
    let mut image = RgbImage::from_pixel(frame.width, frame.height, Rgb(WHITE));
    draw_axes(&mut image, &frame);
    for track in tracks {
        draw_track(&mut image, &frame, track);
    }
    draw_frame_box(&mut image, &frame);
    draw_legend(&mut image, &frame, tracks);
    let title_x = (frame.width as i64 - text_width(title, 2)) / 2;
    draw_text(&mut image, [title_x.max(0), 12], title, 2, BLACK);
    image
}

fn draw_axes(image: &mut RgbImage, frame: &Frame) {
    // One step for both axes keeps the grid square (equal aspect).
    let span = (frame.x_range[1] - frame.x_range[0]).max(frame.y_range[1] - frame.y_range[0]);
    let step = nice_step(span, 8.0);
    for x in ticks(frame.x_range, step) {
        let px = frame.to_pixel([x, 0.0])[0];
        draw_segment(image, [px, frame.top], [px, frame.bottom], GRID_GREY);
        draw_segment(image, [px, frame.bottom], [px, frame.bottom + 5.0], BLACK);
        let label = tick_label(x, step);
        let lx = px as i64 - text_width(&label, 1) / 2;
        draw_text(image, [lx, frame.bottom as i64 + 9], &label, 1, BLACK);
    }
    for y in ticks(frame.y_range, step) {
        let py = frame.to_pixel([0.0, y])[1];
        draw_segment(image, [frame.left, py], [frame.right, py], GRID_GREY);
        draw_segment(image, [frame.left - 5.0, py], [frame.left, py], BLACK);
        let label = tick_label(y, step);
        let lx = frame.left as i64 - 8 - text_width(&label, 1);
        draw_text(image, [lx, py as i64 - GLYPH / 2], &label, 1, BLACK);
    }
    let centre_x = ((frame.left + frame.right) / 2.0) as i64;
    let x_title = "x [m]";
    draw_text(
        image,
        [
            centre_x - text_width(x_title, 1) / 2,
            frame.bottom as i64 + 28,
        ],
        x_title,
        1,
        BLACK,
    );
    let centre_y = ((frame.top + frame.bottom) / 2.0) as i64;
    let y_title = "y [m]";
    draw_text_vertical(
        image,
        [16, centre_y + text_width(y_title, 1) / 2],
        y_title,
        BLACK,
    );
}

fn draw_frame_box(image: &mut RgbImage, frame: &Frame) {
    let (l, t, r, b) = (frame.left, frame.top, frame.right, frame.bottom);
    for (a, c) in [
        ([l, t], [r, t]),
        ([r, t], [r, b]),
        ([r, b], [l, b]),
        ([l, b], [l, t]),
    ] {
        draw_segment(image, a, c, BLACK);
    }
}

/// Draws a track 2 pixels wide (four offset copies of each segment).
fn draw_track(image: &mut RgbImage, frame: &Frame, track: &Track) {
    let pixels: Vec<[f64; 2]> = track
        .points_xy_m
        .iter()
        .filter(|p| p[0].is_finite() && p[1].is_finite())
        .map(|p| frame.to_pixel(*p))
        .collect();
    let thick = |image: &mut RgbImage, a: [f64; 2], b: [f64; 2]| {
        for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            draw_segment(
                image,
                [a[0] - 0.5 + dx, a[1] - 0.5 + dy],
                [b[0] - 0.5 + dx, b[1] - 0.5 + dy],
                track.colour,
            );
        }
    };
    match pixels.as_slice() {
        [single] => thick(image, *single, *single),
        _ => {
            for pair in pixels.windows(2) {
                thick(image, pair[0], pair[1]);
            }
        }
    }
}

fn draw_legend(image: &mut RgbImage, frame: &Frame, tracks: &[Track]) {
    let tracks: Vec<&Track> = tracks.iter().filter(|t| !t.label.is_empty()).collect();
    if tracks.is_empty() {
        return;
    }
    let swatch = 24;
    let line_height = 14;
    let label_width = tracks
        .iter()
        .map(|t| text_width(&t.label, 1))
        .max()
        .unwrap_or(0);
    let box_w = 8 + swatch + 8 + label_width + 8;
    let box_h = 6 + line_height * tracks.len() as i64;
    let [left, top] = legend_corner(image, frame, box_w, box_h);
    let right = left + box_w;
    for y in top..=top + box_h {
        for x in left..=right {
            let border = y == top || y == top + box_h || x == left || x == right;
            put_pixel_clipped(image, [x, y], if border { BLACK } else { WHITE });
        }
    }
    for (i, track) in tracks.iter().enumerate() {
        let y = top + 4 + line_height * i as i64;
        for dy in 3..5 {
            for x in left + 8..left + 8 + swatch {
                put_pixel_clipped(image, [x, y + dy], track.colour);
            }
        }
        draw_text(image, [left + 16 + swatch, y], &track.label, 1, BLACK);
    }
}

/// The top-left corner for a `box_w`×`box_h` legend: the plot-area corner (top right, top
/// left, bottom right, bottom left, in that order of preference) covering the fewest track
/// pixels already drawn.
fn legend_corner(image: &RgbImage, frame: &Frame, box_w: i64, box_h: i64) -> [i64; 2] {
    let inset = 8;
    let (l, t) = (frame.left as i64 + inset, frame.top as i64 + inset);
    let (r, b) = (
        frame.right as i64 - inset - box_w,
        frame.bottom as i64 - inset - box_h,
    );
    let covered = |[x0, y0]: [i64; 2]| {
        let mut n = 0usize;
        for y in y0.max(0)..=(y0 + box_h).min(image.height() as i64 - 1) {
            for x in x0.max(0)..=(x0 + box_w).min(image.width() as i64 - 1) {
                let p = image.get_pixel(x as u32, y as u32).0;
                n += (p != WHITE && p != GRID_GREY) as usize;
            }
        }
        n
    };
    let corners = [[r, t], [l, t], [r, b], [l, b]];
    let mut best = corners[0];
    let mut best_covered = covered(best);
    for c in &corners[1..] {
        let n = covered(*c);
        if n < best_covered {
            best = *c;
            best_covered = n;
        }
    }
    best
}

/// Width in pixels of `text` at `scale`.
fn text_width(text: &str, scale: i64) -> i64 {
    text.chars().count() as i64 * GLYPH * scale
}

/// The 8×8 glyph of `c` (row bytes, bit k = column k from the left); unknown chars as '?'.
fn glyph(c: char) -> [u8; 8] {
    font8x8::BASIC_FONTS
        .get(c)
        .or_else(|| font8x8::BASIC_FONTS.get('?'))
        .unwrap_or([0; 8])
}

/// Draws `text` with its top-left corner at `at`, each font pixel a `scale`×`scale` block.
fn draw_text(image: &mut RgbImage, at: [i64; 2], text: &str, scale: i64, colour: [u8; 3]) {
    for (i, c) in text.chars().enumerate() {
        let rows = glyph(c);
        let x0 = at[0] + i as i64 * GLYPH * scale;
        for (gy, bits) in rows.iter().enumerate() {
            for gx in 0..GLYPH {
                if bits >> gx & 1 == 1 {
                    for sy in 0..scale {
                        for sx in 0..scale {
                            let p = [x0 + gx * scale + sx, at[1] + gy as i64 * scale + sy];
                            put_pixel_clipped(image, p, colour);
                        }
                    }
                }
            }
        }
    }
}

/// Draws `text` rotated 90° counter-clockwise (reading bottom to top), starting at the
/// bottom-left corner `at`.
fn draw_text_vertical(image: &mut RgbImage, at: [i64; 2], text: &str, colour: [u8; 3]) {
    for (i, c) in text.chars().enumerate() {
        let rows = glyph(c);
        let along = i as i64 * GLYPH;
        for (gy, bits) in rows.iter().enumerate() {
            for gx in 0..GLYPH {
                if bits >> gx & 1 == 1 {
                    // Glyph column → upwards, glyph row → rightwards.
                    put_pixel_clipped(image, [at[0] + gy as i64, at[1] - along - gx], colour);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps_are_round() {
        assert_eq!(nice_step(40.0, 8.0), 5.0);
        assert_eq!(nice_step(100.0, 8.0), 20.0);
        assert!((nice_step(1.0, 8.0) - 0.2).abs() < 1e-12);
        assert_eq!(nice_step(8.0, 8.0), 1.0);
    }

    #[test]
    fn labels_have_needed_decimals() {
        assert_eq!(tick_label(-10.0, 5.0), "-10");
        assert_eq!(tick_label(0.4, 0.2), "0.4");
        assert_eq!(tick_label(-1e-17, 0.2), "0.0");
    }

    #[test]
    fn ticks_cover_range() {
        assert_eq!(ticks([-3.2, 7.9], 2.0), vec![-2.0, 0.0, 2.0, 4.0, 6.0]);
    }
}
