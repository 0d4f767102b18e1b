//! The likelihood field a correlative search scores poses on: a Gaussian of the exact
//! Euclidean distance to the map's nearest cell, stored over the map's bounding box only, with
//! one grid of block maxima per bound level of the branch and bound.

use super::{CorrelativeParams, Pose2};

/// The likelihood field of a map over a square region, fine and coarse.
pub struct LikelihoodField {
    pub(super) cell_m: f64,
    /// World coordinates (m) of the corner of cell (0, 0) of the whole square.
    origin: [f64; 2],
    /// The square's cell that is the first stored one (the stored box's corner).
    first: (i64, i64),
    /// Stored cells per row and rows (the map's box within the square).
    pub(super) width: usize,
    pub(super) height: usize,
    /// Mean likelihood per fine cell, row-major (y · width + x).
    pub(super) fine: Vec<f32>,
    /// bounds[h][x, y] = max of fine over [x, x + s) × [y, y + s), s = `coarse_cells` · 2^h
    /// (clipped at the edges): one grid per level of the branch and bound.
    pub(super) bounds: Vec<Vec<f32>>,
    coarse_cells: usize,
}

impl LikelihoodField {
    /// The field of `map_points` (world, m) over the square of half-width `half_m` (m)
    /// around `centre`.
    pub fn new(
        map_points: impl Iterator<Item = [f64; 2]>,
        centre: [f64; 2],
        half_m: f64,
        params: &CorrelativeParams,
    ) -> Self {
        let cell_m = params.cell_m;
        let n = (2.0 * half_m / cell_m).ceil() as usize + 1;
        let coarse_cells = params.coarse_cells.max(1);
        let origin = [centre[0] - half_m, centre[1] - half_m];
        let in_square = |c: i64| c >= 0 && (c as usize) < n;
        let occupied_cells: Vec<(i64, i64)> = map_points
            .map(|p| cell_coords(origin, cell_m, p))
            .filter(|&(cx, cy)| in_square(cx) && in_square(cy))
            .collect();
        // Cells farther than 3σ from every map point are 0, and so is every bound of a block
        // made of them alone: the field only stores the map points' bounding box, padded by
        // 3σ and, below, by the largest block (a block starting left of or below the box may
        // still reach into it). Outside, every lookup reads 0, as the stored cells would.
        let top_block = (coarse_cells << (params.bound_levels.max(1) - 1)) as i64;
        let reach = (3.0 * params.sigma_m / cell_m).ceil() as i64 + 1;
        let (x_cells, y_cells) = (
            padded_span(occupied_cells.iter().map(|c| c.0), reach, top_block, n),
            padded_span(occupied_cells.iter().map(|c| c.1), reach, top_block, n),
        );
        let (w, h) = (x_cells.len(), y_cells.len());
        let mut occupied = vec![false; w * h];
        for (cx, cy) in occupied_cells {
            let (x, y) = (cx - x_cells.start as i64, cy - y_cells.start as i64);
            occupied[y as usize * w + x as usize] = true;
        }
        let d2 = squared_distance_transform(&occupied, w, h);
        let fine = likelihood_of(&d2, cell_m, params.sigma_m);
        let mut bounds = vec![block_max(&fine, w, h, coarse_cells)];
        for level in 1..params.bound_levels.max(1) {
            let half = coarse_cells << (level - 1);
            bounds.push(doubled_max(&bounds[level - 1], w, h, half));
        }
        Self {
            cell_m,
            origin,
            // Cells keep the square's numbering (from its corner, as the map points were
            // binned): a point's cell does not depend on how much of the square is stored.
            first: (x_cells.start as i64, y_cells.start as i64),
            width: w,
            height: h,
            fine,
            bounds,
            coarse_cells,
        }
    }

    /// Fine cells per side of a block at bound level `h`.
    pub(super) fn block_cells(&self, h: usize) -> i64 {
        (self.coarse_cells << h) as i64
    }

    /// Index of the fine cell holding world point `p`, if inside.
    fn cell_of(&self, p: [f64; 2]) -> Option<usize> {
        let (cx, cy) = self.cell_coords(p);
        self.index(cx, cy)
    }

    pub(super) fn cell_coords(&self, p: [f64; 2]) -> (i64, i64) {
        cell_coords(self.origin, self.cell_m, p)
    }

    /// The stored index of the square's cell (cx, cy), if stored.
    pub(super) fn index(&self, cx: i64, cy: i64) -> Option<usize> {
        let (cx, cy) = (cx - self.first.0, cy - self.first.1);
        (cx >= 0 && cy >= 0 && (cx as usize) < self.width && (cy as usize) < self.height)
            .then(|| cy as usize * self.width + cx as usize)
    }

    /// Mean fine likelihood of `points_sensor` placed at `pose` (points outside count 0).
    pub fn score(&self, points_sensor: &[[f64; 2]], pose: &Pose2) -> f64 {
        if points_sensor.is_empty() {
            return 0.0;
        }
        let (s, c) = pose.yaw.sin_cos();
        let sum: f64 = points_sensor
            .iter()
            .map(|p| {
                let w = [c * p[0] - s * p[1] + pose.x, s * p[0] + c * p[1] + pose.y];
                self.cell_of(w).map_or(0.0, |i| self.fine[i] as f64)
            })
            .sum();
        sum / points_sensor.len() as f64
    }
}

/// The cell (of the square whose corner is `origin`, cells of `cell_m` m) holding `p`.
fn cell_coords(origin: [f64; 2], cell_m: f64, p: [f64; 2]) -> (i64, i64) {
    (
        ((p[0] - origin[0]) / cell_m).floor() as i64,
        ((p[1] - origin[1]) / cell_m).floor() as i64,
    )
}

/// Squared distance (cells²) from every cell to the nearest occupied one: Felzenszwalb and
/// Huttenlocher's exact separable transform, columns then rows. Cells with no occupied cell
/// at all get a huge value.
pub(super) fn squared_distance_transform(
    occupied: &[bool],
    width: usize,
    height: usize,
) -> Vec<f64> {
    const FAR: f64 = 1e12;
    let mut grid: Vec<f64> = occupied
        .iter()
        .map(|&o| if o { 0.0 } else { FAR })
        .collect();
    let n = width.max(height);
    let (mut line, mut out) = (vec![0.0; n], vec![0.0; n]);
    let (mut v, mut z) = (vec![0usize; n], vec![0.0; n + 1]);
    for x in 0..width {
        for y in 0..height {
            line[y] = grid[y * width + x];
        }
        distance_1d(&line[..height], &mut out[..height], &mut v, &mut z);
        for y in 0..height {
            grid[y * width + x] = out[y];
        }
    }
    for y in 0..height {
        let row = &mut grid[y * width..(y + 1) * width];
        line[..width].copy_from_slice(row);
        distance_1d(&line[..width], &mut out[..width], &mut v, &mut z);
        row.copy_from_slice(&out[..width]);
    }
    grid
}

/// The 1D squared distance transform of `f` (lower envelope of parabolas) into `d`.
fn distance_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let qf = q as f64;
        // z[0] = −∞ ends the loop: every s is finite, as f is.
        let mut s;
        loop {
            let p = v[k] as f64;
            s = ((f[q] + qf * qf) - (f[v[k]] + p * p)) / (2.0 * qf - 2.0 * p);
            if s > z[k] {
                break;
            }
            k -= 1;
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k] as f64;
        *dq = (q as f64 - p) * (q as f64 - p) + f[v[k]];
    }
}

/// The cells `[min − below − reach, max + reach]` of `cells` (all in 0..n), clipped to 0..n;
/// empty without cells.
fn padded_span(
    cells: impl Iterator<Item = i64>,
    reach: i64,
    below: i64,
    n: usize,
) -> std::ops::Range<usize> {
    let (lo, hi) = cells.fold((i64::MAX, i64::MIN), |(lo, hi), c| (lo.min(c), hi.max(c)));
    if lo > hi {
        return 0..0;
    }
    let start = (lo - below - reach).max(0) as usize;
    let end = ((hi + reach + 1) as usize).min(n);
    start..end
}

/// exp(−d² / 2σ²) per cell, 0 beyond 3σ.
fn likelihood_of(d2_cells: &[f64], cell_m: f64, sigma_m: f64) -> Vec<f32> {
    let cutoff = (3.0 * sigma_m / cell_m).powi(2);
    let scale = cell_m * cell_m / (2.0 * sigma_m * sigma_m);
    // d² is an integer number of cells² up to the cutoff: one exp per value.
    let table: Vec<f32> = (0..=cutoff.floor() as usize)
        .map(|i| (-(i as f64) * scale).exp() as f32)
        .collect();
    d2_cells
        .iter()
        .map(|&d2| if d2 > cutoff { 0.0 } else { table[d2 as usize] })
        .collect()
}

/// out[x, y] = max of `values` over [x, x + k) × [y, y + k) (clipped at the edges).
pub(super) fn block_max(values: &[f32], width: usize, height: usize, k: usize) -> Vec<f32> {
    let mut rows = vec![0.0f32; values.len()];
    for y in 0..height {
        let row = &values[y * width..(y + 1) * width];
        for x in 0..width {
            rows[y * width + x] = row[x..(x + k).min(width)]
                .iter()
                .fold(0.0, |m, &v| m.max(v));
        }
    }
    let mut out = vec![0.0f32; values.len()];
    for y in 0..height {
        for x in 0..width {
            out[y * width + x] = (y..(y + k).min(height))
                .map(|yy| rows[yy * width + x])
                .fold(0.0, f32::max);
        }
    }
    out
}

/// out[x, y] = max of `values` at (x, y), (x + s, y), (x, y + s) and (x + s, y + s), those
/// inside: where values[x, y] is the max over [x, x + s)², out is the max over [x, x + 2s)².
pub(super) fn doubled_max(values: &[f32], width: usize, height: usize, s: usize) -> Vec<f32> {
    let mut out = values.to_vec();
    for y in 0..height {
        for x in 0..width {
            let mut m = values[y * width + x];
            if x + s < width {
                m = m.max(values[y * width + x + s]);
            }
            if y + s < height {
                m = m.max(values[(y + s) * width + x]);
                if x + s < width {
                    m = m.max(values[(y + s) * width + x + s]);
                }
            }
            out[y * width + x] = m;
        }
    }
    out
}
