//! Map quality: intersection over union of occupied cells and of free cells between a
//! ground-truth occupancy map and an estimated one, after aligning the grids.
//!
//! Assumptions and definitions:
//! - Both maps share the cell size (no resolution is read or rescaled) and the orientation;
//!   only an integer cell offset is searched (no rotation). The estimate's grid may be of any
//!   size and origin (it grows to fit the data).
//! - Alignment: the offset (dx, dy) mapping estimate cell (c, r) onto ground-truth cell
//!   (c + dx, r + dy) that maximises the number of cells occupied in both. Found
//!   coarse-to-fine: occupancy pyramids by 2×2 max-pooling, an exhaustive search over every
//!   overlapping offset at the coarsest level (≤ 64 cells a side), then the best
//!   [`COARSE_CANDIDATES`] offsets refined by ±2 cells per level down to full resolution.
//!   For a fixed pair of maps |A| + |B| is constant, so the offset that maximises the
//!   occupied overlap also maximises the occupied IoU.
//! - IoU (plain, no distance tolerance): over the union of both aligned grids (a cell
//!   outside a grid is unknown there), IoU_occ = |occ_gt ∩ occ_est| / |occ_gt ∪ occ_est|,
//!   likewise for free cells. NaN (JSON `null`) when the union is empty.
//! - Also reported, `iou_occupied_tol1`: the same with a 1-cell tolerance. A ground-truth
//!   occupied cell counts as matched when an estimated occupied cell lies within 1 cell
//!   (8-neighbourhood), and vice versa; with D = (matched_gt + matched_est) / (|gt| + |est|)
//!   (a tolerant Dice score) the tolerant IoU is D / (2 − D), which equals the plain IoU when
//!   the tolerance is 0 (then matched_gt = matched_est = |gt ∩ est|).

use crate::error::Result;
use crate::maps::occupancy::{CellState, OccupancyGrid};
use crate::outputs::mapfiles::{read_occupancy_pgm, read_occupancy_png};
use std::path::Path;

/// How many coarse-level offsets are refined to full resolution.
pub const COARSE_CANDIDATES: usize = 16;
/// The exhaustive search runs on the pyramid level whose grids are at most this many cells
/// a side.
const COARSE_MAX_SIDE: usize = 64;

/// A classified cell map, `cells[row * width + col]`, row 0 = lowest y.
#[derive(Clone, Debug, PartialEq)]
pub struct CellMap {
    pub width: usize,
    pub height: usize,
    pub cells: Vec<CellState>,
}

impl CellMap {
    /// Reads an occupancy PNG ([`read_occupancy_png`] colour convention).
    pub fn read_png(path: &Path) -> Result<Self> {
        let (width, height, cells) = read_occupancy_png(path)?;
        Ok(Self {
            width,
            height,
            cells,
        })
    }

    /// Reads a map file by its extension: an occupancy PNG, a map_server PGM, or the YAML of
    /// a map_server pair (its `image:` PGM or PNG, relative to the YAML's folder).
    pub fn read(path: &Path) -> Result<Self> {
        let extension = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        let (width, height, cells) = match extension.as_str() {
            "pgm" => read_occupancy_pgm(path)?,
            "yaml" | "yml" => return Self::read(&yaml_image(path)?),
            _ => read_occupancy_png(path)?,
        };
        Ok(Self {
            width,
            height,
            cells,
        })
    }

    /// The grid's cell states ([`OccupancyGrid::state`]).
    pub fn from_grid(grid: &OccupancyGrid) -> Self {
        let cells = (0..grid.height)
            .flat_map(|row| (0..grid.width).map(move |col| grid.state(col, row)))
            .collect();
        Self {
            width: grid.width,
            height: grid.height,
            cells,
        }
    }

    /// The state at (col, row), `Unknown` outside the grid.
    pub fn get(&self, col: i64, row: i64) -> CellState {
        if col < 0 || row < 0 || col >= self.width as i64 || row >= self.height as i64 {
            CellState::Unknown
        } else {
            self.cells[row as usize * self.width + col as usize]
        }
    }
}

/// The image a map_server YAML names (`image: FILE`, relative to the YAML's folder).
fn yaml_image(yaml: &Path) -> Result<std::path::PathBuf> {
    let text = std::fs::read_to_string(yaml).map_err(|e| crate::Error::file(yaml, e))?;
    let image = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("image:"))
        .map(|v| v.trim().trim_matches(|c| c == '"' || c == '\''))
        .filter(|v| !v.is_empty())
        .ok_or_else(|| crate::Error::file(yaml, "no `image:` line (not a map_server YAML)"))?;
    Ok(yaml.parent().unwrap_or(Path::new("")).join(image))
}

/// JSON keys: `iou_occupied`, `iou_free`, `iou_occupied_tol1` (see the module docs).
#[derive(Clone, Debug, serde::Serialize)]
pub struct MapReport {
    pub iou_occupied: f64,
    pub iou_free: f64,
    /// Occupied IoU with a 1-cell tolerance.
    pub iou_occupied_tol1: f64,
    /// The alignment: estimate cell (c, r) lies on ground-truth cell (c + dx, r + dy).
    #[serde(skip)]
    pub offset_cells: [i64; 2],
    /// Cells occupied in both after alignment.
    #[serde(skip)]
    pub occupied_both: usize,
    /// Occupied cells of the ground truth and of the estimate.
    #[serde(skip)]
    pub occupied_gt: usize,
    #[serde(skip)]
    pub occupied_est: usize,
}

/// Aligns `est` onto `gt` (see the module docs) and computes both IoUs.
pub fn evaluate(gt: &CellMap, est: &CellMap) -> MapReport {
    let offset = align(gt, est);
    iou_at(gt, est, offset)
}

/// Reads two occupancy maps (PNG, PGM or map_server YAML, see [`CellMap::read`]) and
/// [`evaluate`]s them.
pub fn evaluate_files(gt_png: &Path, est_png: &Path) -> Result<MapReport> {
    Ok(evaluate(&CellMap::read(gt_png)?, &CellMap::read(est_png)?))
}

/// The IoUs with `est` placed at a given `offset` (estimate cell (c, r) on gt (c+dx, r+dy)).
pub fn iou_at(gt: &CellMap, est: &CellMap, offset: [i64; 2]) -> MapReport {
    let [dx, dy] = offset;
    let (x0, x1) = (dx.min(0), (gt.width as i64).max(dx + est.width as i64));
    let (y0, y1) = (dy.min(0), (gt.height as i64).max(dy + est.height as i64));
    let (mut occ_both, mut occ_any, mut free_both, mut free_any) = (0usize, 0usize, 0, 0);
    let (mut occupied_gt, mut occupied_est) = (0, 0);
    let (mut matched_gt, mut matched_est) = (0usize, 0usize);
    let near = |map: &CellMap, x: i64, y: i64| {
        (-1..=1).any(|j| (-1..=1).any(|i| map.get(x + i, y + j) == CellState::Occupied))
    };
    for y in y0..y1 {
        for x in x0..x1 {
            let g = gt.get(x, y);
            let e = est.get(x - dx, y - dy);
            if g == CellState::Occupied && near(est, x - dx, y - dy) {
                matched_gt += 1;
            }
            if e == CellState::Occupied && near(gt, x, y) {
                matched_est += 1;
            }
            let (go, eo) = (g == CellState::Occupied, e == CellState::Occupied);
            let (gf, ef) = (g == CellState::Free, e == CellState::Free);
            occ_both += (go && eo) as usize;
            occ_any += (go || eo) as usize;
            free_both += (gf && ef) as usize;
            free_any += (gf || ef) as usize;
            occupied_gt += go as usize;
            occupied_est += eo as usize;
        }
    }
    let ratio = |a: usize, b: usize| {
        if b == 0 {
            f64::NAN
        } else {
            a as f64 / b as f64
        }
    };
    let dice_tol1 = ratio(matched_gt + matched_est, occupied_gt + occupied_est);
    MapReport {
        iou_occupied: ratio(occ_both, occ_any),
        iou_free: ratio(free_both, free_any),
        iou_occupied_tol1: dice_tol1 / (2.0 - dice_tol1),
        offset_cells: offset,
        occupied_both: occ_both,
        occupied_gt,
        occupied_est,
    }
}

/// An occupancy bitmap at one pyramid level.
struct Level {
    width: usize,
    height: usize,
    occupied: Vec<bool>,
}

impl Level {
    fn from_map(map: &CellMap) -> Self {
        Self {
            width: map.width,
            height: map.height,
            occupied: map
                .cells
                .iter()
                .map(|&c| c == CellState::Occupied)
                .collect(),
        }
    }

    /// 2×2 max-pooling (a coarse cell is occupied if any of its fine cells is).
    fn halved(&self) -> Self {
        let (width, height) = (self.width.div_ceil(2), self.height.div_ceil(2));
        let mut occupied = vec![false; width * height];
        for r in 0..self.height {
            for c in 0..self.width {
                if self.occupied[r * self.width + c] {
                    occupied[(r / 2) * width + c / 2] = true;
                }
            }
        }
        Self {
            width,
            height,
            occupied,
        }
    }

    fn occupied_cells(&self) -> Vec<[i64; 2]> {
        let mut cells = Vec::new();
        for r in 0..self.height {
            for c in 0..self.width {
                if self.occupied[r * self.width + c] {
                    cells.push([c as i64, r as i64]);
                }
            }
        }
        cells
    }

    fn is_occupied(&self, c: i64, r: i64) -> bool {
        c >= 0
            && r >= 0
            && (c as usize) < self.width
            && (r as usize) < self.height
            && self.occupied[r as usize * self.width + c as usize]
    }
}

/// Cells occupied in both at `offset`.
fn overlap(gt: &Level, est_cells: &[[i64; 2]], offset: [i64; 2]) -> usize {
    est_cells
        .iter()
        .filter(|p| gt.is_occupied(p[0] + offset[0], p[1] + offset[1]))
        .count()
}

/// The integer cell offset maximising the occupied overlap (see the module docs). Ties go to
/// the smallest |dx| + |dy|, then the smallest (dx, dy), so the result is deterministic.
/// (0, 0) when either map has no occupied cell.
pub fn align(gt: &CellMap, est: &CellMap) -> [i64; 2] {
    let mut gt_levels = vec![Level::from_map(gt)];
    let mut est_levels = vec![Level::from_map(est)];
    if !gt_levels[0].occupied.contains(&true) || !est_levels[0].occupied.contains(&true) {
        return [0, 0];
    }
    let side = |l: &Level| l.width.max(l.height);
    while side(&gt_levels[gt_levels.len() - 1]).max(side(&est_levels[est_levels.len() - 1]))
        > COARSE_MAX_SIDE
    {
        let g = gt_levels[gt_levels.len() - 1].halved();
        let e = est_levels[est_levels.len() - 1].halved();
        gt_levels.push(g);
        est_levels.push(e);
    }
    let est_cells: Vec<Vec<[i64; 2]>> = est_levels.iter().map(Level::occupied_cells).collect();
    let coarsest = gt_levels.len() - 1;

    // Exhaustive search over every offset where the coarse grids overlap.
    let (g, e) = (&gt_levels[coarsest], &est_levels[coarsest]);
    let mut scored = Vec::new();
    for dy in -(e.height as i64 - 1)..g.height as i64 {
        for dx in -(e.width as i64 - 1)..g.width as i64 {
            let score = overlap(g, &est_cells[coarsest], [dx, dy]);
            if score > 0 {
                scored.push((score, [dx, dy]));
            }
        }
    }
    scored.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| tie_order(a.1, b.1)));
    scored.truncate(COARSE_CANDIDATES);

    let mut best: Option<(usize, [i64; 2])> = None;
    for &(_, coarse) in &scored {
        let refined = refine(&gt_levels, &est_cells, coarsest, coarse);
        let candidate = (overlap(&gt_levels[0], &est_cells[0], refined), refined);
        best = match best {
            Some(b) if better(b, candidate) => Some(b),
            _ => Some(candidate),
        };
    }
    best.map_or([0, 0], |b| b.1)
}

/// Refines an offset found at pyramid `level` down to level 0, searching ±2 cells around
/// twice the previous offset at each finer level.
fn refine(
    gt_levels: &[Level],
    est_cells: &[Vec<[i64; 2]>],
    level: usize,
    offset: [i64; 2],
) -> [i64; 2] {
    let mut offset = offset;
    for l in (0..level).rev() {
        let centre = [offset[0] * 2, offset[1] * 2];
        let mut best = (0usize, centre);
        let mut first = true;
        for ddy in -2..=2 {
            for ddx in -2..=2 {
                let o = [centre[0] + ddx, centre[1] + ddy];
                let candidate = (overlap(&gt_levels[l], &est_cells[l], o), o);
                if first || !better(best, candidate) {
                    best = candidate;
                    first = false;
                }
            }
        }
        offset = best.1;
    }
    offset
}

/// Whether `a` beats (or ties and precedes) `b`: higher score, then [`tie_order`].
fn better(a: (usize, [i64; 2]), b: (usize, [i64; 2])) -> bool {
    a.0 > b.0 || (a.0 == b.0 && tie_order(a.1, b.1) != std::cmp::Ordering::Greater)
}

fn tie_order(a: [i64; 2], b: [i64; 2]) -> std::cmp::Ordering {
    let size = |o: [i64; 2]| o[0].abs() + o[1].abs();
    size(a).cmp(&size(b)).then(a.cmp(&b))
}

/// The human-readable summary printed by `gridslam eval map` without `--json`.
pub fn format_table(report: &MapReport) -> String {
    format!(
        "alignment offset: dx = {} cells, dy = {} cells (estimate onto ground truth)\n\
         occupied cells:   {} ground truth, {} estimate, {} both\n\
         IoU occupied:     {:.4} (within 1 cell: {:.4})\n\
         IoU free:         {:.4}\n",
        report.offset_cells[0],
        report.offset_cells[1],
        report.occupied_gt,
        report.occupied_est,
        report.occupied_both,
        report.iou_occupied,
        report.iou_occupied_tol1,
        report.iou_free
    )
}
