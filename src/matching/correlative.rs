//! A 2D correlative scan matcher (Olson 2009; Cartographer's real-time correlative matcher):
//! an exhaustive search over a window of poses around a prediction, each scored by how well
//! the scan's points land on a likelihood field of the local map. It does not need a good seed,
//! only one whose error lies inside the window, so it seeds ICP when the prediction is doubted.
//!
//! The field is built per search over the square the scan can reach (an exact Euclidean
//! distance transform of the map's cells, turned into a Gaussian likelihood), plus bound
//! levels: the first holds the maximum of every `coarse_cells`² block of fine cells, each
//! further one (`bound_levels`) blocks twice as wide. The search scores every angle at the
//! top level's step, then descends depth first, best bound first, into the blocks whose bound
//! can still beat the best score found (branch and bound: a block's score bounds every score
//! below it, as in Cartographer's fast correlative matcher), so the answer is the exact best
//! cell of the whole window.

use crate::geometry::{Point, Rigid};
use serde::{Deserialize, Serialize};

mod field;
pub use field::LikelihoodField;
#[cfg(test)]
use field::{block_max, doubled_max, squared_distance_transform};

/// Parameters of the correlative seed search (`[matching.correlative]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct CorrelativeParams {
    /// Seed ICP from a correlative search (2D only) when the fit from the prediction (after
    /// the yaw retries) is implausible (it would fall back to the prediction), poor, or the
    /// prediction moved far since the last registered scan; the ICP result from the search's
    /// pose replaces the first one when it fits the local map's likelihood field better by
    /// `min_score_gain`. On by default, for implausible fits only (the triggers below off):
    /// measured with scripts/bench_logs.sh, the rescue changes no log's ATE but MIT CSAIL's,
    /// where it rescues a fast turn after an odometry stall (scan 1584) whose fallback
    /// otherwise enters the map at the wrong pose. Without it, MIT's ATE flips between 0.44 and
    /// 3.1-3.3 m under perturbations of 0.2 % of an unrelated parameter; with it, 0.30-0.47 m.
    /// The triggers on poor fits and large motions (searching far more scans) worsened the
    /// table: ACES ATE 0.093 → 0.204 m, edmonton-s3 0.44 → 0.97 m, 3-4× the time per scan.
    pub enabled: bool,
    /// "Poor": the fit keeps fewer inliers than this fraction of the scan (0 = not a trigger;
    /// a fit below `[matching.plausibility] min_inlier_fraction` is implausible anyway).
    pub trigger_inlier_fraction: f64,
    /// "Moved far": at least this far (m) since the last registered scan (0 = not a
    /// trigger) ...
    pub trigger_translation_m: f64,
    /// ... or turned at least this much (rad; 0 = not a trigger). Odometry errors grow with
    /// the motion, and a seed outside ICP's basin converges to a wrong one.
    pub trigger_rotation_rad: f64,
    /// Least gain in mean likelihood (0..1) for the searched fit to replace the first one: the
    /// field is quantised to cells, so small differences are noise, not a better basin.
    pub min_score_gain: f64,
    /// Least mean likelihood (0..1) of the searched fit for it to be used at all: a fit that
    /// explains fewer of the scan's points is more likely a wrong basin than a recovery.
    pub min_score: f64,
    /// Half-width (m) of the translation window around the prediction, per axis.
    pub window_m: f64,
    /// Half-width (rad) of the rotation window around the prediction.
    pub window_rad: f64,
    /// Angle step (rad) of the search; ICP refines what lies between.
    pub angular_step_rad: f64,
    /// Cell size (m) of the likelihood field, the translation step of the search.
    pub cell_m: f64,
    /// Fine cells per coarse cell along each axis (the coarse translation step).
    pub coarse_cells: usize,
    /// Levels of the branch and bound above the fine cells: the first bounds blocks of
    /// `coarse_cells`² offsets, each further one blocks twice as wide (Cartographer's
    /// precomputation grids), so a wide window is pruned from a few large blocks down instead
    /// of scoring every coarse block. 1 = the coarse level alone.
    pub bound_levels: usize,
    /// Width σ (m) of the Gaussian likelihood around each map point.
    pub sigma_m: f64,
    /// Scan points farther than this (m) from the sensor are not scored (bounds the field).
    pub max_range_m: f64,
    /// Penalty on the distance from the prediction: a score is multiplied by
    /// 1 − penalty · ((d / window_m)² + (Δθ / window_rad)²) / 2, so among equal fits (a
    /// corridor) the one nearest the prediction wins.
    pub prior_penalty: f64,
}

impl Default for CorrelativeParams {
    fn default() -> Self {
        Self {
            enabled: true,
            trigger_inlier_fraction: 0.0,
            trigger_translation_m: 0.0,
            trigger_rotation_rad: 0.0,
            min_score_gain: 0.05,
            min_score: 0.5,
            window_m: 1.0,
            window_rad: 0.35,
            angular_step_rad: 0.01,
            cell_m: 0.05,
            coarse_cells: 4,
            bound_levels: 1,
            sigma_m: 0.1,
            max_range_m: 15.0,
            prior_penalty: 0.1,
        }
    }
}

/// A planar pose: world point = R(yaw) · p + (x, y).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

/// The outcome of a search: the best pose and its (penalised) mean likelihood in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CorrelativeMatch {
    pub pose: Pose2,
    pub score: f64,
}

/// The field a search around `predicted` needs: the square reached by every scan point within
/// `max_range_m` at every pose of the window.
pub fn field_for_search(
    map_points: impl Iterator<Item = [f64; 2]>,
    points_sensor: &[[f64; 2]],
    predicted: &Pose2,
    params: &CorrelativeParams,
) -> LikelihoodField {
    let reach = points_sensor
        .iter()
        .map(|p| p[0].hypot(p[1]))
        .filter(|r| *r <= params.max_range_m)
        .fold(0.0, f64::max);
    let margin = (params.coarse_cells.max(1) + 2) as f64 * params.cell_m;
    LikelihoodField::new(
        map_points,
        [predicted.x, predicted.y],
        reach + params.window_m + margin,
        params,
    )
}

/// The best pose in the window around `predicted` (None without scan points in range).
pub fn search(
    field: &LikelihoodField,
    points_sensor: &[[f64; 2]],
    predicted: &Pose2,
    params: &CorrelativeParams,
) -> Option<CorrelativeMatch> {
    search_above(field, points_sensor, predicted, params, f64::NEG_INFINITY)
}

/// [`search`] for a best pose scoring at least `min_score` (None when there is none): blocks
/// bounded below it are pruned unexplored, so a window without such a pose costs little.
pub fn search_above(
    field: &LikelihoodField,
    points_sensor: &[[f64; 2]],
    predicted: &Pose2,
    params: &CorrelativeParams,
    min_score: f64,
) -> Option<CorrelativeMatch> {
    let floor = Floor {
        min_score,
        stop_at_first: false,
    };
    search_outside(field, points_sensor, predicted, params, None, floor)
}

/// Whether some pose of the window whose translation lies outside the disc `excluded`
/// (centre, radius m) scores `min_score` or more: the runner-up test that tells a unique
/// match from an aliased one. Stops at the first such pose; prunes every block whose bound is
/// below `min_score`.
pub fn scores_elsewhere(
    field: &LikelihoodField,
    points_sensor: &[[f64; 2]],
    predicted: &Pose2,
    params: &CorrelativeParams,
    excluded: ([f64; 2], f64),
    min_score: f64,
) -> bool {
    let floor = Floor {
        min_score,
        stop_at_first: true,
    };
    search_outside(
        field,
        points_sensor,
        predicted,
        params,
        Some(excluded),
        floor,
    )
    .is_some()
}

/// What a search may return: only scores of at least `min_score`, and with `stop_at_first`
/// the first such pose rather than the best.
#[derive(Clone, Copy)]
struct Floor {
    min_score: f64,
    stop_at_first: bool,
}

/// [`search`] over the poses whose translation lies outside the disc `excluded` (centre,
/// radius m), if any, scoring at least the floor.
fn search_outside(
    field: &LikelihoodField,
    points_sensor: &[[f64; 2]],
    predicted: &Pose2,
    params: &CorrelativeParams,
    excluded: Option<([f64; 2], f64)>,
    floor: Floor,
) -> Option<CorrelativeMatch> {
    let outside = |dx: i64, dy: i64| {
        excluded.is_none_or(|(c, r)| {
            let x = predicted.x + dx as f64 * field.cell_m - c[0];
            let y = predicted.y + dy as f64 * field.cell_m - c[1];
            x * x + y * y >= r * r
        })
    };
    let points: Vec<[f64; 2]> = points_sensor
        .iter()
        .filter(|p| p[0].hypot(p[1]) <= params.max_range_m)
        .copied()
        .collect();
    if points.is_empty() || params.angular_step_rad <= 0.0 {
        return None;
    }
    let window = Window::new(params, field.cell_m);
    // Cells of the points at every angle, translated by the prediction.
    let angles: Vec<ScanCells> = (-window.angles..=window.angles)
        .map(|a| {
            let yaw = predicted.yaw + a as f64 * params.angular_step_rad;
            rotated_cells(field, &points, predicted, yaw)
        })
        .collect();
    let mut bound = BranchAndBound {
        field,
        angles: &angles,
        window: &window,
        outside: &outside,
        floor,
        best: None,
    };
    let top = field.bounds.len() - 1;
    let starts = window.block_starts(-window.cells, window.cells + 1, field.block_cells(top));
    let roots: Vec<Block> = (-window.angles..=window.angles)
        .flat_map(|angle| {
            let starts = &starts;
            starts
                .iter()
                .flat_map(move |&y0| starts.iter().map(move |&x0| (angle, x0, y0)))
        })
        .map(|(angle, x0, y0)| bound.block(top, angle, x0, y0))
        .collect();
    bound.expand(roots);
    let (score, a, dx, dy) = bound.best?;
    Some(CorrelativeMatch {
        pose: Pose2 {
            x: predicted.x + dx as f64 * field.cell_m,
            y: predicted.y + dy as f64 * field.cell_m,
            yaw: predicted.yaw + a as f64 * params.angular_step_rad,
        },
        score,
    })
}

/// A block of offsets at one angle: translations [x0, x0 + s) × [y0, y0 + s) (clipped to the
/// window), s the block size of its level, and an upper bound on their scores.
struct Block {
    bound: f64,
    level: usize,
    angle: i64,
    x0: i64,
    y0: i64,
}

/// The depth-first branch and bound of one search: blocks best bound first at every level,
/// pruned once their bound cannot beat the best score found (or reach the floor).
struct BranchAndBound<'a, F: Fn(i64, i64) -> bool> {
    field: &'a LikelihoodField,
    angles: &'a [ScanCells],
    window: &'a Window,
    /// Whether an offset lies outside the excluded disc.
    outside: &'a F,
    floor: Floor,
    /// (score, angle, dx, dy) of the best offset so far.
    best: Option<(f64, i64, i64, i64)>,
}

impl<'a, F: Fn(i64, i64) -> bool> BranchAndBound<'a, F> {
    /// The points' cells at `angle` (borrowed from the search, not from `self`).
    fn cells(&self, angle: i64) -> &'a ScanCells {
        &self.angles[(angle + self.window.angles) as usize]
    }

    fn block(&self, level: usize, angle: i64, x0: i64, y0: i64) -> Block {
        let size = self.field.block_cells(level);
        let (xs, ys) = (self.window.span(x0, size), self.window.span(y0, size));
        let values = &self.field.bounds[level];
        let bound = mean_over(self.field, values, self.cells(angle), x0, y0)
            * self.window.span_prior(angle, xs, ys);
        Block {
            bound,
            level,
            angle,
            x0,
            y0,
        }
    }

    /// Searches `blocks` (one level) best bound first (equal bounds in the given order);
    /// true once the floor's first pose is found and the search is to stop.
    fn expand(&mut self, mut blocks: Vec<Block>) -> bool {
        blocks.sort_by(|a, b| b.bound.total_cmp(&a.bound));
        for block in blocks {
            // Sorted by bound: no later block can beat the best or reach the floor either.
            if self.best.is_some_and(|b| block.bound <= b.0) || block.bound < self.floor.min_score {
                break;
            }
            let stop = match block.level {
                0 => self.score_offsets(&block),
                level => {
                    let size = self.field.block_cells(level);
                    let child = self.field.block_cells(level - 1);
                    let xs = self.window.block_starts(block.x0, block.x0 + size, child);
                    let ys = self.window.block_starts(block.y0, block.y0 + size, child);
                    let children: Vec<Block> = ys
                        .iter()
                        .flat_map(|&y0| xs.iter().map(move |&x0| (x0, y0)))
                        .map(|(x0, y0)| self.block(level - 1, block.angle, x0, y0))
                        .collect();
                    self.expand(children)
                }
            };
            if stop {
                return true;
            }
        }
        false
    }

    /// Scores every offset of a lowest-level block; true as [`Self::expand`].
    fn score_offsets(&mut self, block: &Block) -> bool {
        let size = self.field.block_cells(0);
        let cells = self.cells(block.angle);
        for dy in self.window.span(block.y0, size) {
            for dx in self.window.span(block.x0, size) {
                if !(self.outside)(dx, dy) {
                    continue;
                }
                let s =
                    fine_score(self.field, cells, dx, dy) * self.window.prior(block.angle, dx, dy);
                if s < self.floor.min_score {
                    continue;
                }
                if self.best.is_none_or(|b| s > b.0) {
                    self.best = Some((s, block.angle, dx, dy));
                    if self.floor.stop_at_first {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// The search window in steps: angles −angles..=angles, cells −cells..=cells per axis.
struct Window {
    angles: i64,
    cells: i64,
    penalty: f64,
}

impl Window {
    fn new(params: &CorrelativeParams, cell_m: f64) -> Self {
        Self {
            angles: (params.window_rad / params.angular_step_rad).round() as i64,
            cells: (params.window_m / cell_m).round() as i64,
            penalty: params.prior_penalty,
        }
    }

    /// The offsets [start, start + size) inside the window.
    fn span(&self, start: i64, size: i64) -> std::ops::Range<i64> {
        start..(start + size).min(self.cells + 1)
    }

    /// Starts of the blocks of `size` offsets that tile [from, to) within the window.
    fn block_starts(&self, from: i64, to: i64, size: i64) -> Vec<i64> {
        (from..to.min(self.cells + 1))
            .step_by(size as usize)
            .collect()
    }

    /// The prior factor of an offset (angle steps, cells).
    fn prior(&self, a: i64, dx: i64, dy: i64) -> f64 {
        let t = match self.cells {
            0 => 0.0,
            n => (dx * dx + dy * dy) as f64 / (n * n) as f64,
        };
        let r = match self.angles {
            0 => 0.0,
            n => (a * a) as f64 / (n * n) as f64,
        };
        1.0 - self.penalty * (t + r) / 2.0
    }

    /// The largest prior factor over offsets `xs` × `ys`: the one nearest the centre.
    fn span_prior(&self, a: i64, xs: std::ops::Range<i64>, ys: std::ops::Range<i64>) -> f64 {
        let nearest = |r: std::ops::Range<i64>| {
            if r.start <= 0 && r.end > 0 {
                0
            } else if r.start > 0 {
                r.start
            } else {
                r.end - 1
            }
        };
        self.prior(a, nearest(xs), nearest(ys))
    }
}

/// The fine cells a scan's points fall in at one angle, each once with the number of points
/// in it: points a cell apart or less share cells (a wall sampled every 5 cm on a 10 cm
/// field), and every score looks each cell up once.
struct ScanCells {
    /// (cell x, cell y, points in the cell).
    cells: Vec<(i64, i64, f64)>,
    points: usize,
}

/// Fine cells of `points` rotated to `yaw` about the sensor and moved to the prediction.
fn rotated_cells(
    field: &LikelihoodField,
    points: &[[f64; 2]],
    predicted: &Pose2,
    yaw: f64,
) -> ScanCells {
    let (s, c) = yaw.sin_cos();
    let mut cells: Vec<(i64, i64)> = points
        .iter()
        .map(|p| {
            field.cell_coords([
                c * p[0] - s * p[1] + predicted.x,
                s * p[0] + c * p[1] + predicted.y,
            ])
        })
        .collect();
    cells.sort_unstable();
    let mut counted: Vec<(i64, i64, f64)> = Vec::with_capacity(cells.len());
    for (cx, cy) in cells {
        match counted.last_mut() {
            Some(last) if (last.0, last.1) == (cx, cy) => last.2 += 1.0,
            _ => counted.push((cx, cy, 1.0)),
        }
    }
    ScanCells {
        cells: counted,
        points: points.len(),
    }
}

fn fine_score(field: &LikelihoodField, cells: &ScanCells, dx: i64, dy: i64) -> f64 {
    mean_over(field, &field.fine, cells, dx, dy)
}

/// The mean of `values` over the scan's points shifted by (dx, dy) cells (0 outside the
/// field). Summed in f64: every value is an f32 in [e^(−4.5), 1] or 0 (`likelihood_of`), so
/// the sum is exact and does not depend on the order of the cells.
fn mean_over(field: &LikelihoodField, values: &[f32], cells: &ScanCells, dx: i64, dy: i64) -> f64 {
    let sum: f64 = cells
        .cells
        .iter()
        .map(|&(cx, cy, n)| {
            field
                .index(cx + dx, cy + dy)
                .map_or(0.0, |i| n * values[i] as f64)
        })
        .sum();
    sum / cells.points as f64
}

/// The planar coordinates (the first two axes) of points.
pub fn planar_points<const D: usize>(points: &[Point<D>]) -> Vec<[f64; 2]> {
    points.iter().map(|p| [p[0], p[1]]).collect()
}

/// One search of `points_sensor` (planar, sensor frame) around `prior` on the field of
/// `map_points`: the field (to score other poses on) and the best match scoring at least
/// `min_score` (None without one, or without scan points in range). The scan matcher's rescue
/// and the wide loop-closure verification both start here.
pub fn search_around<const D: usize>(
    map_points: &[Point<D>],
    points_sensor: &[[f64; 2]],
    prior: &Rigid<D>,
    params: &CorrelativeParams,
    min_score: f64,
) -> (LikelihoodField, Option<CorrelativeMatch>) {
    let centre = pose2_of(prior);
    let map = map_points.iter().map(|p| [p[0], p[1]]);
    let field = field_for_search(map, points_sensor, &centre, params);
    let found = search_above(&field, points_sensor, &centre, params, min_score);
    (field, found)
}

/// The planar part of a pose (x, y and the yaw in the plane of the first two axes).
pub fn pose2_of<const D: usize>(t: &Rigid<D>) -> Pose2 {
    Pose2 {
        x: t.translation[0],
        y: t.translation[1],
        yaw: t.rotation[(1, 0)].atan2(t.rotation[(0, 0)]),
    }
}

/// A planar pose as a transform (only meaningful for D = 2).
pub fn rigid_of<const D: usize>(p: &Pose2) -> Rigid<D> {
    let mut t = yaw_rotation::<D>(p.yaw);
    t.translation[0] = p.x;
    t.translation[1] = p.y;
    t
}

/// A rotation by `yaw` (rad) in the plane of the first two axes (about z in 3D).
pub fn yaw_rotation<const D: usize>(yaw: f64) -> Rigid<D> {
    let mut t = Rigid::<D>::identity();
    let (s, c) = yaw.sin_cos();
    t.rotation[(0, 0)] = c;
    t.rotation[(0, 1)] = -s;
    t.rotation[(1, 0)] = s;
    t.rotation[(1, 1)] = c;
    t
}

#[cfg(test)]
mod tests;
