//! Exact nearest-neighbour search in a dense grid of cells, for maps that grow point by point:
//! inserting is O(1) (no kd-tree rebuilds), and a query looks at the cells ring by ring around
//! the query's cell until no closer point can exist or the search radius is passed.
//!
//! Generic over the dimension, but the grid is dense over the map's bounding box, so it suits
//! the 2D robot (Intel: 40 m × 40 m at 5 cm = 640 k cells, 2.5 MB), not a 3D city block.

use crate::geometry::Point;
use crate::matching::icp::NearestNeighbours;
use crate::matching::voxel::voxel_key;

/// No point / end of a cell's list.
const NONE: u32 = u32::MAX;

/// Cells added on every side whenever a point falls outside the grid, so growth is rare.
const GROWTH_MARGIN_CELLS: i64 = 64;

/// Cells per axis of a block, the unit of the occupancy counts that let a query far from
/// every point return at once: a scan's points on new ground would otherwise visit every
/// cell within the search radius (441 at 0.5 m over 5 cm cells), most of a scan's search time.
const BLOCK_CELLS: i64 = 8;

/// A grid over a box that would need more cells than the grid's bound allows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridTooLarge {
    /// Cells the grid over the box would need (a float: a corrupt box overflows any integer).
    pub cells: f64,
    pub cell_m: f64,
    pub max_cells: usize,
}

/// A point set in a dense grid of `cell_m` cells; queries return the exact nearest point within
/// [`DenseGrid::search_radius_m`] (nothing beyond it).
#[derive(Clone, Debug)]
pub struct DenseGrid<const D: usize> {
    cell_m: f64,
    /// Integer cell coordinates of the grid's first cell, and the number of cells per axis.
    origin: [i64; D],
    dims: [usize; D],
    /// First point of each cell (index into `points`), then `next` links within the cell.
    head: Vec<u32>,
    next: Vec<u32>,
    points: Vec<Point<D>>,
    /// Points per block of `BLOCK_CELLS`^D cells (row-major over `block_dims`).
    block_points: Vec<u32>,
    block_dims: [usize; D],
    /// Queries ignore points farther than this (m).
    pub search_radius_m: f64,
    /// Most cells [`DenseGrid::check_extent`] lets the grid plan for.
    max_cells: usize,
}

impl<const D: usize> DenseGrid<D> {
    pub fn new(cell_m: f64, search_radius_m: f64) -> Self {
        Self {
            cell_m,
            origin: [0; D],
            dims: [0; D],
            head: Vec::new(),
            next: Vec::new(),
            points: Vec::new(),
            block_points: Vec::new(),
            block_dims: [0; D],
            search_radius_m,
            max_cells: usize::MAX,
        }
    }

    /// Bounds the grid to `max_cells` cells (see [`DenseGrid::check_extent`]).
    pub fn set_max_cells(&mut self, max_cells: usize) {
        self.max_cells = max_cells;
    }

    /// Refuses a box (m, low and high corners) whose grid, with the growth margin on every
    /// side, would need more than the bound's cells. The grid is dense over its points'
    /// bounding box, so its owner checks the box its points may reach before inserting them:
    /// a corrupt range or pose would otherwise allocate without bound.
    pub fn check_extent(&self, lo: &[f64; D], hi: &[f64; D]) -> Result<(), GridTooLarge> {
        let side = |axis: usize| {
            (hi[axis] - lo[axis]) / self.cell_m + 2.0 * GROWTH_MARGIN_CELLS as f64 + 1.0
        };
        let cells: f64 = (0..D).map(side).product();
        if cells <= self.max_cells as f64 {
            return Ok(());
        }
        Err(GridTooLarge {
            cells,
            cell_m: self.cell_m,
            max_cells: self.max_cells,
        })
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Every point, in insertion order.
    pub fn points(&self) -> &[Point<D>] {
        &self.points
    }

    /// Removes every point (keeps the allocation and the bounds).
    pub fn clear(&mut self) {
        self.head.fill(NONE);
        self.block_points.fill(0);
        self.next.clear();
        self.points.clear();
    }

    pub fn insert(&mut self, p: &Point<D>) {
        let key = self.key_of(p);
        if !self.contains_key(&key) {
            self.grow_to(&key);
        }
        let cell = self.cell_index(&key);
        let index = u32::try_from(self.points.len()).expect("fewer than 4 billion points");
        self.points.push(*p);
        self.next.push(self.head[cell]);
        self.head[cell] = index;
        let block = self.block_index(&key);
        self.block_points[block] += 1;
    }

    pub fn extend(&mut self, points: &[Point<D>]) {
        for p in points {
            self.insert(p);
        }
    }

    /// The cell of `p`: the voxel key, so a grid of map-voxel cells files a point where the
    /// voxel map does.
    fn key_of(&self, p: &Point<D>) -> [i64; D] {
        voxel_key(p, self.cell_m)
    }

    fn contains_key(&self, key: &[i64; D]) -> bool {
        (0..D).all(|i| key[i] >= self.origin[i] && key[i] < self.origin[i] + self.dims[i] as i64)
    }

    /// Row-major index of a key inside the grid.
    fn cell_index(&self, key: &[i64; D]) -> usize {
        key.iter()
            .zip(&self.origin)
            .zip(&self.dims)
            .fold(0, |index, ((k, o), n)| index * n + (k - o) as usize)
    }

    /// Row-major index of the block holding a key inside the grid.
    fn block_index(&self, key: &[i64; D]) -> usize {
        key.iter()
            .zip(&self.origin)
            .zip(&self.block_dims)
            .fold(0, |index, ((k, o), n)| {
                index * n + ((k - o) / BLOCK_CELLS) as usize
            })
    }

    /// True when no point lies in the blocks covering the square of half-width
    /// `search_radius_m` around `query` (so none lies within the radius).
    fn nothing_near(&self, query: &Point<D>) -> bool {
        let r = self.search_radius_m;
        // The cells of the square's corners, filed as points are.
        let mut lo = self.key_of(&query.add_scalar(-r));
        let mut hi = self.key_of(&query.add_scalar(r));
        for i in 0..D {
            let last = self.dims[i] as i64 - 1;
            lo[i] = (lo[i] - self.origin[i]).max(0);
            hi[i] = (hi[i] - self.origin[i]).min(last);
            if lo[i] > hi[i] {
                return true;
            }
            (lo[i], hi[i]) = (lo[i] / BLOCK_CELLS, hi[i] / BLOCK_CELLS);
        }
        // Odometer over the block range.
        let mut block = lo;
        loop {
            let index = block
                .iter()
                .zip(&self.block_dims)
                .fold(0, |index, (b, n)| index * n + *b as usize);
            if self.block_points[index] > 0 {
                return false;
            }
            let mut axis = D;
            loop {
                if axis == 0 {
                    return true;
                }
                axis -= 1;
                if block[axis] < hi[axis] {
                    block[axis] += 1;
                    break;
                }
                block[axis] = lo[axis];
            }
        }
    }

    /// Enlarges the bounds to hold `key` (plus a margin) and re-files every point.
    fn grow_to(&mut self, key: &[i64; D]) {
        let empty = self.head.is_empty();
        let mut lo = [0i64; D];
        let mut hi = [0i64; D];
        for i in 0..D {
            let (old_lo, old_hi) = (self.origin[i], self.origin[i] + self.dims[i] as i64);
            lo[i] = if empty { key[i] } else { old_lo.min(key[i]) } - GROWTH_MARGIN_CELLS;
            hi[i] = if empty {
                key[i] + 1
            } else {
                old_hi.max(key[i] + 1)
            } + GROWTH_MARGIN_CELLS;
        }
        self.origin = lo;
        self.dims = std::array::from_fn(|i| (hi[i] - lo[i]) as usize);
        self.head = vec![NONE; self.dims.iter().product()];
        self.block_dims = self.dims.map(|n| n.div_ceil(BLOCK_CELLS as usize));
        self.block_points = vec![0; self.block_dims.iter().product()];
        let points = std::mem::take(&mut self.points);
        self.next.clear();
        for p in &points {
            self.insert(p);
        }
    }

    /// The nearest point, its squared distance and a lower bound on the squared distance of
    /// every other point (the exact second-nearest one when it is within the search radius), m².
    pub fn nearest_two(&self, query: &Point<D>) -> Option<(&Point<D>, f64, f64)> {
        self.search(query, true)
    }

    /// The ring search; without `want_second` it stops as soon as the nearest point is certain
    /// (the returned margin is then only a bound up to the nearest distance).
    fn search(&self, query: &Point<D>, want_second: bool) -> Option<(&Point<D>, f64, f64)> {
        if self.points.is_empty() || self.nothing_near(query) {
            return None;
        }
        let center = self.key_of(query);
        let radius2 = self.search_radius_m * self.search_radius_m;
        let (mut best, mut best_d2, mut second_d2) = (NONE, f64::INFINITY, f64::INFINITY);
        let mut ring = 0i64;
        loop {
            // Every cell of this ring lies outside the block of the rings before it, so no
            // point in it is closer than the query's distance to that block's border.
            let bound = self.distance_to_block_border(query, &center, ring - 1);
            let bound2 = bound * bound;
            let settled_d2 = if want_second { second_d2 } else { best_d2 };
            if bound2 > radius2 || bound2 >= settled_d2 {
                second_d2 = second_d2.min(bound2);
                break;
            }
            for_each_ring_cell::<D>(ring, |offset| {
                let key: [i64; D] = std::array::from_fn(|i| center[i] + offset[i]);
                if !self.contains_key(&key) {
                    return;
                }
                let mut i = self.head[self.cell_index(&key)];
                while i != NONE {
                    let d2 = (self.points[i as usize] - query).norm_squared();
                    if d2 < best_d2 {
                        (second_d2, best_d2, best) = (best_d2, d2, i);
                    } else if d2 < second_d2 {
                        second_d2 = d2;
                    }
                    i = self.next[i as usize];
                }
            });
            ring += 1;
        }
        (best != NONE && best_d2 <= radius2)
            .then(|| (&self.points[best as usize], best_d2, second_d2))
    }

    /// Distance (m) from `query` to the border of the block of cells within Chebyshev distance
    /// `ring` of `center` (0 for ring < 0: the block is empty).
    fn distance_to_block_border(&self, query: &Point<D>, center: &[i64; D], ring: i64) -> f64 {
        if ring < 0 {
            return 0.0;
        }
        (0..D)
            .map(|i| {
                let lo = (center[i] - ring) as f64 * self.cell_m;
                let hi = (center[i] + ring + 1) as f64 * self.cell_m;
                (query[i] - lo).min(hi - query[i])
            })
            .fold(f64::INFINITY, f64::min)
            .max(0.0)
    }
}

/// Calls `f` with every offset of Chebyshev norm exactly `ring` (just the origin for 0).
fn for_each_ring_cell<const D: usize>(ring: i64, mut f: impl FnMut(&[i64; D])) {
    if ring == 0 {
        f(&[0; D]);
        return;
    }
    // Odometer over axes 1..D in [−ring, ring]; axis 0 spans the whole range when another
    // axis is on the ring, else only its two ends.
    let mut offset = [-ring; D];
    loop {
        let on_ring = (1..D).any(|i| offset[i].abs() == ring);
        if on_ring {
            for o in -ring..=ring {
                offset[0] = o;
                f(&offset);
            }
        } else {
            for o in [-ring, ring] {
                offset[0] = o;
                f(&offset);
            }
        }
        let mut axis = 1;
        while axis < D {
            if offset[axis] < ring {
                offset[axis] += 1;
                break;
            }
            offset[axis] = -ring;
            axis += 1;
        }
        if axis == D {
            return;
        }
    }
}

impl<const D: usize> NearestNeighbours<D> for DenseGrid<D> {
    fn nearest(&self, query: &Point<D>) -> Option<(&Point<D>, f64)> {
        self.search(query, false).map(|(p, d2, _)| (p, d2))
    }

    fn nearest_with_margin(&self, query: &Point<D>) -> Option<(&Point<D>, f64, f64)> {
        self.nearest_two(query)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::matching::icp::KdTarget;
    use nalgebra::{Vector2, Vector3};

    /// A deterministic scatter of points (a linear congruential sequence).
    fn scatter(n: usize, span_m: f64) -> Vec<[f64; 3]> {
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * span_m - span_m / 2.0
        };
        (0..n).map(|_| [next(), next(), next()]).collect()
    }

    #[test]
    fn ring_cells_are_the_shell() {
        let mut cells = Vec::new();
        for_each_ring_cell::<2>(2, |o| cells.push(*o));
        assert_eq!(cells.len(), 16);
        assert!(cells.iter().all(|o| o[0].abs().max(o[1].abs()) == 2));
        let mut n3 = 0;
        for_each_ring_cell::<3>(1, |o| {
            assert_eq!(o.iter().map(|v| v.abs()).max(), Some(1));
            n3 += 1;
        });
        assert_eq!(n3, 26);
    }

    /// Same nearest distances as the kd-tree for every query within the radius, the exact
    /// second-nearest distance when it is within the radius, and nothing beyond it; in 2D
    /// and 3D, with the grid growing as points arrive.
    #[test]
    fn agrees_with_the_kd_tree() {
        let radius_m = 0.4;
        let data = scatter(3000, 20.0);
        let queries = scatter(2000, 22.0);
        let points2: Vec<Point<2>> = data.iter().map(|p| Vector2::new(p[0], p[1])).collect();
        let mut grid2 = DenseGrid::<2>::new(0.05, radius_m);
        grid2.extend(&points2);
        let tree2 = KdTarget::new(points2);
        for q in &queries {
            let q = Vector2::new(q[0], q[1]);
            let (_, d1, d2) = tree2.nearest_two(&q).unwrap();
            match grid2.nearest_two(&q) {
                Some((_, g1, g2)) => {
                    assert_eq!(g1, d1);
                    if d2 <= radius_m * radius_m {
                        assert_eq!(g2, d2);
                    } else {
                        assert!(g2 <= d2 && g2 > radius_m * radius_m);
                    }
                }
                None => assert!(d1 > radius_m * radius_m),
            }
        }
        let points3: Vec<Point<3>> = data
            .iter()
            .map(|p| Vector3::new(p[0], p[1], p[2] / 20.0))
            .collect();
        let mut grid3 = DenseGrid::<3>::new(0.25, 1.0);
        grid3.extend(&points3);
        let tree3 = KdTarget::new(points3);
        for q in &queries {
            let q = Vector3::new(q[0], q[1], q[2] / 20.0);
            let (_, d1, _) = tree3.nearest_two(&q).unwrap();
            match grid3.nearest(&q) {
                Some((_, g1)) => assert_eq!(g1, d1),
                None => assert!(d1 > 1.0),
            }
        }
    }

    #[test]
    fn extents_beyond_the_cell_bound_are_refused() {
        let mut grid = DenseGrid::<2>::new(0.5, 1.0);
        // 10 m at 0.5 m = 20 cells, plus the margin on both sides and one: 149 per axis.
        let (lo, hi) = ([0.0, 0.0], [10.0, 10.0]);
        assert_eq!(grid.check_extent(&lo, &hi), Ok(()));
        grid.set_max_cells(149 * 149);
        assert_eq!(grid.check_extent(&lo, &hi), Ok(()));
        grid.set_max_cells(149 * 149 - 1);
        let e = grid.check_extent(&lo, &hi).unwrap_err();
        assert_eq!(
            (e.cells, e.cell_m, e.max_cells),
            (149.0 * 149.0, 0.5, 149 * 149 - 1)
        );
    }

    #[test]
    fn empty_and_cleared_grids_find_nothing() {
        let mut grid = DenseGrid::<2>::new(0.05, 1.0);
        assert!(grid.nearest(&Vector2::new(0.0, 0.0)).is_none());
        grid.insert(&Vector2::new(0.3, -0.2));
        let (p, d2) = grid.nearest(&Vector2::new(0.0, 0.0)).unwrap();
        assert_eq!(*p, Vector2::new(0.3, -0.2));
        assert!((d2 - 0.13).abs() < 1e-12);
        // A single point: no second one, so the margin is the searched radius.
        let (_, _, margin2) = grid.nearest_two(&Vector2::new(0.0, 0.0)).unwrap();
        assert!(margin2 > 1.0);
        grid.clear();
        assert!(grid.is_empty() && grid.nearest(&Vector2::new(0.3, -0.2)).is_none());
    }
}
