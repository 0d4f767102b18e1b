//! Exact nearest-neighbour search in a grid of cells, for maps that grow point by point:
//! inserting is O(1) (no kd-tree rebuilds), and a query looks at the cells ring by ring around
//! the query's cell until no closer point can exist or the search radius is passed.
//!
//! Cells are stored in tiles of `TILE_CELLS`^D cells, allocated when a point first falls in
//! them: memory follows the tiles the local map occupies, not the bounding box of every point
//! ever inserted (acapulco-s1's 80 m readings spread the box over 65 M cells, 260 MB dense).
//! Only a slot per tile (4 bytes, the size of one dense cell) spans the box. Generic over the
//! dimension; it suits the 2D robot, not a 3D city block.

use crate::geometry::Point;
use crate::matching::icp::NearestNeighbours;
use crate::matching::voxel::voxel_key;
use std::ops::ControlFlow;

/// No point / end of a cell's list / no tile in a slot.
const NONE: u32 = u32::MAX;

/// Cells per axis of a tile. A tile is also the unit of the test that lets a query far from
/// every point return at once (a tile is allocated only by a point falling in it): a scan's points on new ground would otherwise visit every
/// cell within the search radius (441 at 0.5 m over 5 cm cells), most of a scan's search time.
const TILE_CELLS: i64 = 1 << TILE_SHIFT;

/// log2 of `TILE_CELLS`: the per-cell lookups of the search are shifts and masks.
const TILE_SHIFT: u32 = 3;

/// Occupancy bits of a tile fit one `u64` when its cells do (D ≤ 2): the search then tests a
/// ring's cells within a tile with one AND instead of visiting them one by one (most cells a
/// search visits are empty: acapulco-s1's queries visited 114 cells for 3 points on average).
const MASK_BITS: usize = u64::BITS as usize;

/// Tiles added on every side of the slot box whenever a point falls outside it (64 cells), so
/// growth is rare.
const GROWTH_MARGIN_TILES: i64 = 8;

/// A grid whose planned allocation would exceed the grid's bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridTooLarge {
    /// Cells the grid would need (a float: a corrupt box overflows any integer).
    pub cells: f64,
    pub cell_m: f64,
    pub max_cells: usize,
}

/// A point set in a tiled grid of `cell_m` cells; queries return the exact nearest point
/// within [`DenseGrid::search_radius_m`] (nothing beyond it).
#[derive(Clone, Debug)]
pub struct DenseGrid<const D: usize> {
    cell_m: f64,
    /// Integer cell coordinates of the slot box's first cell (a multiple of `TILE_CELLS`), and
    /// the number of tiles per axis of the box.
    origin: [i64; D],
    tile_dims: [usize; D],
    /// Row-major over the box: the index of the tile allocated there, or `NONE`.
    slots: Vec<u32>,
    /// `TILE_CELLS`^D cells per allocated tile, row-major within the tile: the first point of
    /// each cell (index into `points`), then `next` links within the cell.
    heads: Vec<u32>,
    next: Vec<u32>,
    /// Per allocated tile, the bits of its cells holding a point (bit = cell index); kept only
    /// when [`DenseGrid::masked`].
    occupied: Vec<u64>,
    /// `range_masks[(axis * TILE_CELLS + lo) * TILE_CELLS + hi]`: the bits of the cells of a
    /// tile whose coordinate along `axis` lies in `lo..=hi` (empty unless masked).
    range_masks: Vec<u64>,
    points: Vec<Point<D>>,
    /// Queries ignore points farther than this (m).
    pub search_radius_m: f64,
    /// Most cells [`DenseGrid::check_extent`] lets the grid plan for.
    max_cells: usize,
}

/// Cells of one tile.
const fn cells_per_tile<const D: usize>() -> usize {
    (TILE_CELLS as usize).pow(D as u32)
}

/// The bits of a tile's cells whose coordinate along `axis` lies in `lo..=hi` (cells
/// row-major within the tile, so the last axis is the fastest).
fn range_mask<const D: usize>(axis: usize, lo: i64, hi: i64) -> u64 {
    let stride = 1usize << (TILE_SHIFT as usize * (D - 1 - axis));
    let period = stride << TILE_SHIFT;
    let len = (hi - lo + 1) as usize * stride;
    let run = if len >= MASK_BITS {
        u64::MAX
    } else {
        (1u64 << len) - 1
    } << (lo as usize * stride);
    (0..cells_per_tile::<D>())
        .step_by(period)
        .fold(0, |mask, shift| mask | run << shift)
}

impl<const D: usize> DenseGrid<D> {
    pub fn new(cell_m: f64, search_radius_m: f64) -> Self {
        let mut range_masks = Vec::new();
        if Self::masked() {
            for axis in 0..D {
                for lo in 0..TILE_CELLS {
                    for hi in 0..TILE_CELLS {
                        range_masks.push(if lo <= hi {
                            range_mask::<D>(axis, lo, hi)
                        } else {
                            0
                        });
                    }
                }
            }
        }
        Self {
            cell_m,
            origin: [0; D],
            tile_dims: [0; D],
            slots: Vec::new(),
            heads: Vec::new(),
            next: Vec::new(),
            occupied: Vec::new(),
            range_masks,
            points: Vec::new(),
            search_radius_m,
            max_cells: usize::MAX,
        }
    }

    /// True when a tile's occupancy fits one mask (D ≤ 2).
    const fn masked() -> bool {
        cells_per_tile::<D>() <= MASK_BITS
    }

    /// Bounds the grid to `max_cells` cells (see [`DenseGrid::check_extent`]).
    pub fn set_max_cells(&mut self, max_cells: usize) {
        self.max_cells = max_cells;
    }

    /// Refuses to insert `new_points` more points within the box (m, low and high corners) when
    /// the grid could then need more than its bound's cells: one per tile slot of the box (with
    /// the growth margin on every side), plus the cells of the tiles allocated so far and of one
    /// new tile per new point (the most they can touch). Its owner checks the box its points
    /// may reach before inserting them: a corrupt range or pose would otherwise allocate
    /// without bound.
    pub fn check_extent(
        &self,
        lo: &[f64; D],
        hi: &[f64; D],
        new_points: usize,
    ) -> Result<(), GridTooLarge> {
        let tiles_along = |axis: usize| {
            (hi[axis] - lo[axis]) / (self.cell_m * TILE_CELLS as f64)
                + 2.0 * GROWTH_MARGIN_TILES as f64
                + 2.0
        };
        let slots: f64 = (0..D).map(tiles_along).product();
        let tiles = (self.allocated_tiles() + new_points) as f64;
        let cells = slots + tiles * cells_per_tile::<D>() as f64;
        if cells <= self.max_cells as f64 {
            return Ok(());
        }
        Err(GridTooLarge {
            cells,
            cell_m: self.cell_m,
            max_cells: self.max_cells,
        })
    }

    /// Cells of the tiles allocated now (what the points cost beyond the slots).
    pub fn allocated_cells(&self) -> usize {
        self.heads.len()
    }

    /// Tiles allocated now (each holds at least one point).
    fn allocated_tiles(&self) -> usize {
        self.heads.len() / cells_per_tile::<D>()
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

    /// Removes every point and frees every tile (a re-fill allocates only the tiles of the
    /// points that remain); keeps the slot box.
    pub fn clear(&mut self) {
        self.slots.fill(NONE);
        self.heads.clear();
        self.next.clear();
        self.occupied.clear();
        self.points.clear();
    }

    pub fn insert(&mut self, p: &Point<D>) {
        let key = self.key_of(p);
        let (slot, cell) = match self.locate(&key) {
            Some(found) => found,
            None => {
                self.grow_to(&key);
                self.locate(&key).expect("a key inside the grown box")
            }
        };
        let tile = match self.slots[slot] {
            NONE => self.allocate_tile(slot),
            tile => tile as usize,
        };
        let index = u32::try_from(self.points.len()).expect("fewer than 4 billion points");
        let head = &mut self.heads[tile * cells_per_tile::<D>() + cell];
        self.points.push(*p);
        self.next.push(*head);
        *head = index;
        if Self::masked() {
            self.occupied[tile] |= 1 << cell;
        }
    }

    pub fn extend(&mut self, points: &[Point<D>]) {
        for p in points {
            self.insert(p);
        }
    }

    /// An empty tile for `slot`; returns its index.
    fn allocate_tile(&mut self, slot: usize) -> usize {
        let tile = self.allocated_tiles();
        self.slots[slot] = u32::try_from(tile).expect("fewer than 4 billion tiles");
        self.heads
            .resize(self.heads.len() + cells_per_tile::<D>(), NONE);
        if Self::masked() {
            self.occupied.push(0);
        }
        tile
    }

    /// The cell of `p`: the voxel key, so a grid of map-voxel cells files a point where the
    /// voxel map does.
    fn key_of(&self, p: &Point<D>) -> [i64; D] {
        voxel_key(p, self.cell_m)
    }

    /// The slot (row-major over the box) of the tile holding a key, and the key's cell
    /// (row-major) within that tile; `None` outside the box. One pass of shifts, as the search
    /// runs it for every cell it visits.
    #[inline]
    fn locate(&self, key: &[i64; D]) -> Option<(usize, usize)> {
        let (mut slot, mut cell) = (0, 0);
        for ((k, origin), tiles) in key.iter().zip(&self.origin).zip(&self.tile_dims) {
            // Below the origin wraps to a huge offset, so one comparison bounds both sides.
            let offset = k.wrapping_sub(*origin) as u64;
            if offset >= (*tiles as u64) << TILE_SHIFT {
                return None;
            }
            slot = slot * tiles + (offset >> TILE_SHIFT) as usize;
            cell = (cell << TILE_SHIFT) | (offset as usize & (TILE_CELLS as usize - 1));
        }
        Some((slot, cell))
    }

    /// True when no point lies in the tiles covering the square of half-width
    /// `search_radius_m` around `query` (so none lies within the radius).
    fn nothing_near(&self, query: &Point<D>) -> bool {
        let r = self.search_radius_m;
        // The cells of the square's corners, filed as points are.
        let lo = self.key_of(&query.add_scalar(-r));
        let hi = self.key_of(&query.add_scalar(r));
        let Some((lo, hi)) = self.clip_to_box(&lo, &hi) else {
            return true;
        };
        let found = self.for_each_tile(&lo, &hi, |_, tile| match tile {
            NONE => ControlFlow::Continue(()),
            _ => ControlFlow::Break(()),
        });
        found.is_continue()
    }

    /// The cells `lo..=hi` (cell keys) that lie in the slot box, in box coordinates; None
    /// when none does.
    fn clip_to_box(&self, lo: &[i64; D], hi: &[i64; D]) -> Option<([i64; D], [i64; D])> {
        let (mut box_lo, mut box_hi) = ([0i64; D], [0i64; D]);
        for i in 0..D {
            let last = self.tile_dims[i] as i64 * TILE_CELLS - 1;
            box_lo[i] = (lo[i] - self.origin[i]).max(0);
            box_hi[i] = (hi[i] - self.origin[i]).min(last);
            if box_lo[i] > box_hi[i] {
                return None;
            }
        }
        Some((box_lo, box_hi))
    }

    /// Calls `f` with the tile coordinates and the tile (or `NONE`) of every slot whose tile
    /// holds some of the cells `lo..=hi` (box coordinates, inside the box), last axis fastest,
    /// until `f` breaks.
    fn for_each_tile(
        &self,
        lo: &[i64; D],
        hi: &[i64; D],
        mut f: impl FnMut(&[i64; D], u32) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        let (tile_lo, tile_hi) = (lo.map(|v| v >> TILE_SHIFT), hi.map(|v| v >> TILE_SHIFT));
        // Odometer over the tile range.
        let mut t = tile_lo;
        loop {
            let slot = t
                .iter()
                .zip(&self.tile_dims)
                .fold(0, |index, (t, n)| index * n + *t as usize);
            f(&t, self.slots[slot])?;
            let mut axis = D;
            loop {
                if axis == 0 {
                    return ControlFlow::Continue(());
                }
                axis -= 1;
                if t[axis] < tile_hi[axis] {
                    t[axis] += 1;
                    break;
                }
                t[axis] = tile_lo[axis];
            }
        }
    }

    /// Enlarges the slot box to hold `key` (plus a margin of tiles); tiles keep their cells.
    fn grow_to(&mut self, key: &[i64; D]) {
        let empty = self.slots.is_empty();
        let key_tile = key.map(|k| k.div_euclid(TILE_CELLS));
        let old_lo = self.origin.map(|o| o / TILE_CELLS);
        let (mut lo, mut hi) = ([0i64; D], [0i64; D]);
        for i in 0..D {
            let old_hi = old_lo[i] + self.tile_dims[i] as i64;
            let (l, h) = match empty {
                true => (key_tile[i], key_tile[i] + 1),
                false => (old_lo[i].min(key_tile[i]), old_hi.max(key_tile[i] + 1)),
            };
            (lo[i], hi[i]) = (l - GROWTH_MARGIN_TILES, h + GROWTH_MARGIN_TILES);
        }
        let dims: [usize; D] = std::array::from_fn(|i| (hi[i] - lo[i]) as usize);
        let mut slots = vec![NONE; dims.iter().product()];
        for (old_slot, &tile) in self.slots.iter().enumerate() {
            if tile == NONE {
                continue;
            }
            // The old slot's tile coordinates, last axis fastest, re-indexed in the new box.
            let (mut rest, mut new_slot, mut stride) = (old_slot, 0, 1);
            for i in (0..D).rev() {
                let t = (rest % self.tile_dims[i]) as i64 + old_lo[i];
                rest /= self.tile_dims[i];
                new_slot += (t - lo[i]) as usize * stride;
                stride *= dims[i];
            }
            slots[new_slot] = tile;
        }
        self.origin = lo.map(|t| t * TILE_CELLS);
        self.tile_dims = dims;
        self.slots = slots;
    }

    /// The nearest point, its squared distance and a lower bound on the squared distance of
    /// every other point (the exact second-nearest one when it is within the search radius), m².
    pub fn nearest_two(&self, query: &Point<D>) -> Option<(&Point<D>, f64, f64)> {
        self.search(query, true)
    }

    /// The ring search; without `want_second` it stops as soon as the nearest point is certain
    /// (the returned margin is then only a bound up to the nearest distance).
    fn search(&self, query: &Point<D>, want_second: bool) -> Option<(&Point<D>, f64, f64)> {
        if self.points.is_empty() {
            return None;
        }
        let center = self.key_of(query);
        // A query inside an allocated tile has a point near it (most queries: a scan's
        // points fall on the walls they matched before); only the others test the tiles
        // around it.
        let own_tile_allocated = self
            .locate(&center)
            .is_some_and(|(slot, _)| self.slots[slot] != NONE);
        if !own_tile_allocated && self.nothing_near(query) {
            return None;
        }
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
            self.for_each_ring_head(&center, ring, |head| {
                let mut i = head;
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

    /// Calls `f` with the list head of every non-empty cell at Chebyshev distance `ring` from
    /// the cell `center` (in no particular order: the search settles a ring as a whole).
    #[inline]
    fn for_each_ring_head(&self, center: &[i64; D], ring: i64, mut f: impl FnMut(u32)) {
        if Self::masked() {
            return self.for_each_ring_head_masked(center, ring, f);
        }
        for_each_ring_cell::<D>(ring, |offset| {
            let key: [i64; D] = std::array::from_fn(|i| center[i] + offset[i]);
            if let Some((slot, cell)) = self.locate(&key)
                && self.slots[slot] != NONE
            {
                f(self.heads[self.slots[slot] as usize * cells_per_tile::<D>() + cell]);
            }
        });
    }

    /// [`DenseGrid::for_each_ring_head`] tile by tile: the ring's cells in a tile are the
    /// tile's cells in the ring's outer block and not in its inner one, as masks; ANDed with
    /// the tile's occupancy they leave only the cells holding points.
    fn for_each_ring_head_masked(&self, center: &[i64; D], ring: i64, mut f: impl FnMut(u32)) {
        // The outer block clipped to the slot box, and the inner block, in box coordinates.
        let outer_lo = center.map(|c| c - ring);
        let outer_hi = center.map(|c| c + ring);
        let Some((lo, hi)) = self.clip_to_box(&outer_lo, &outer_hi) else {
            return;
        };
        let inner: [(i64, i64); D] = std::array::from_fn(|i| {
            let c = center[i] - self.origin[i];
            (c - ring + 1, c + ring - 1)
        });
        let mask_of = |axis: usize, a: i64, b: i64| {
            self.range_masks[((axis as i64 * TILE_CELLS + a) * TILE_CELLS + b) as usize]
        };
        let _ = self.for_each_tile(&lo, &hi, |t, tile| {
            if tile == NONE {
                return ControlFlow::Continue(());
            }
            let (mut outer_mask, mut inner_mask) = (u64::MAX, u64::MAX);
            for i in 0..D {
                let first = t[i] << TILE_SHIFT;
                let last = first + TILE_CELLS - 1;
                outer_mask &= mask_of(i, lo[i].max(first) - first, hi[i].min(last) - first);
                let (a, b) = (inner[i].0.max(first), inner[i].1.min(last));
                inner_mask &= match a <= b {
                    true => mask_of(i, a - first, b - first),
                    false => 0,
                };
            }
            let mut bits = self.occupied[tile as usize] & outer_mask & !inner_mask;
            let heads = &self.heads[tile as usize * cells_per_tile::<D>()..];
            while bits != 0 {
                f(heads[bits.trailing_zeros() as usize]);
                bits &= bits - 1;
            }
            ControlFlow::Continue(())
        });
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

    #[test]
    fn range_masks_select_a_coordinate_range() {
        // 2D: bit = 8 × row (axis 0) + column (axis 1).
        assert_eq!(
            range_mask::<2>(1, 2, 4),
            0b0001_1100 * 0x0101_0101_0101_0101
        );
        assert_eq!(range_mask::<2>(0, 1, 2), 0xFFFF << 8);
        assert_eq!(range_mask::<2>(0, 0, 7), u64::MAX);
        assert_eq!(range_mask::<1>(0, 3, 3), 1 << 3);
    }

    /// The masked ring walk reports exactly the non-empty cells of the ring, as the walk cell
    /// by cell does, for rings inside, across and beyond the slot box.
    #[test]
    fn masked_rings_are_the_occupied_shell_cells() {
        let mut grid = DenseGrid::<2>::new(0.05, 1.0);
        let points: Vec<Point<2>> = scatter(400, 3.0)
            .iter()
            .map(|p| Vector2::new(p[0], p[1]))
            .collect();
        grid.extend(&points);
        assert!(DenseGrid::<2>::masked());
        let mut seen = 0;
        for query in [[0.0, 0.0], [1.43, -1.2], [-4.0, 0.7], [40.0, 40.0]] {
            let center = grid.key_of(&Vector2::new(query[0], query[1]));
            for ring in 0..120 {
                let mut masked = Vec::new();
                grid.for_each_ring_head_masked(&center, ring, |head| masked.push(head));
                let mut walked = Vec::new();
                for_each_ring_cell::<2>(ring, |offset| {
                    let key = [center[0] + offset[0], center[1] + offset[1]];
                    if let Some((slot, cell)) = grid.locate(&key)
                        && grid.slots[slot] != NONE
                    {
                        let head = grid.heads[grid.slots[slot] as usize * 64 + cell];
                        if head != NONE {
                            walked.push(head);
                        }
                    }
                });
                masked.sort();
                walked.sort();
                assert_eq!(masked, walked, "query {query:?} ring {ring}");
                seen += masked.len();
            }
        }
        // Every occupied cell lies within 120 rings of the first three queries.
        let occupied = grid.heads.iter().filter(|&&head| head != NONE).count();
        assert!(occupied > 300);
        assert_eq!(seen, 3 * occupied);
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
        // 16 m at 0.5 m = 4 tiles of 8 cells, plus 8 margin tiles on both sides and two for
        // the alignment: 22 slots per axis; one new point may need one 64-cell tile.
        let (lo, hi) = ([0.0, 0.0], [16.0, 16.0]);
        let needed = 22 * 22 + 64;
        assert_eq!(grid.check_extent(&lo, &hi, 1), Ok(()));
        grid.set_max_cells(needed);
        assert_eq!(grid.check_extent(&lo, &hi, 1), Ok(()));
        grid.set_max_cells(needed - 1);
        let e = grid.check_extent(&lo, &hi, 1).unwrap_err();
        assert_eq!(
            (e.cells, e.cell_m, e.max_cells),
            (needed as f64, 0.5, needed - 1)
        );
        // Tiles allocated count too.
        grid.set_max_cells(needed);
        grid.insert(&Vector2::new(1.0, 1.0));
        assert_eq!(grid.allocated_cells(), 64);
        assert!(grid.check_extent(&lo, &hi, 1).is_err());
        assert!(grid.check_extent(&lo, &hi, 0).is_ok());
    }

    /// Two clusters 500 m apart allocate a tile each, not the 10^8 cells between them; the
    /// slot box over them costs one slot per 64 cells, and both answer queries.
    #[test]
    fn far_apart_points_allocate_only_their_tiles() {
        let mut grid = DenseGrid::<2>::new(0.05, 0.5);
        let (a, b) = (Vector2::new(0.01, 0.01), Vector2::new(500.01, 300.01));
        grid.extend(&[a, a.add_scalar(0.1), b, b.add_scalar(0.1)]);
        assert_eq!(grid.allocated_cells(), 2 * 64);
        // 10000 × 6000 cells in the box, 1250 × 750 tiles plus the margins.
        let box_cells = 10_000.0 * 6_000.0;
        assert!(
            (grid.slots.len() as f64) < box_cells / 50.0,
            "{}",
            grid.slots.len()
        );
        assert_eq!(grid.nearest(&b.add_scalar(0.02)).unwrap().0, &b);
        assert_eq!(grid.nearest(&a.add_scalar(-0.02)).unwrap().0, &a);
        assert!(grid.nearest(&Vector2::new(250.0, 150.0)).is_none());
        // A refill after a clear allocates only the tiles of what is re-inserted.
        grid.clear();
        grid.insert(&b);
        assert_eq!(grid.allocated_cells(), 64);
        assert_eq!(grid.nearest(&b).unwrap().0, &b);
        assert!(grid.nearest(&a).is_none());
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
