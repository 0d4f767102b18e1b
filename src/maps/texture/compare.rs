//! Texture comparison: a produced texture against a reference, cell by cell.

use super::*;
use crate::error::{Error, Result};
use serde::Serialize;
use std::path::Path;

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
