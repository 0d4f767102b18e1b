//! The cells of an occupancy grid in square tiles, allocated when a ray first writes into them:
//! memory follows the area the scans covered, not the map's bounding box (a drifting odometry
//! track, or a long thin corridor, leaves most of its box untouched). Only a pointer per tile
//! (8 bytes, the size of one cell) spans the box.
//!
//! Cells are addressed by global integer cell coordinates, and tiles sit on a fixed lattice of
//! those (tile (i, j) holds cells [i·T, (i+1)·T) × [j·T, (j+1)·T)), so a grid that grows keeps
//! every cell in its tile: growth moves pointers, never cells.

/// Cells per side of a tile: 3.2 m at 5 cm, a few tiles per metre-scale room, and 32 KiB each.
pub const TILE_SIDE_CELLS: i64 = 64;

/// Cells of one tile.
pub const TILE_CELLS: usize = (TILE_SIDE_CELLS * TILE_SIDE_CELLS) as usize;

/// One tile's cells, row-major.
#[derive(Clone, Debug, PartialEq)]
struct Tile {
    log_odds: [f32; TILE_CELLS],
    hits: [u32; TILE_CELLS],
}

impl Tile {
    fn new() -> Box<Self> {
        Box::new(Self {
            log_odds: [0.0; TILE_CELLS],
            hits: [0; TILE_CELLS],
        })
    }
}

/// Log-odds and endpoint counts over a box of tiles, each allocated on first write; a cell of
/// a tile never written reads as 0 (unknown, no endpoint).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TiledCells {
    /// Tile coordinates of slot (0, 0), and the box's size in tiles.
    first_tile: [i64; 2],
    size_tiles: [usize; 2],
    /// Row-major over the box.
    slots: Vec<Option<Box<Tile>>>,
    /// Tiles allocated.
    allocated: usize,
}

/// The tile holding a global cell coordinate, and the cell's offset within it.
fn split(cell: i64) -> (i64, usize) {
    (
        cell.div_euclid(TILE_SIDE_CELLS),
        cell.rem_euclid(TILE_SIDE_CELLS) as usize,
    )
}

impl TiledCells {
    /// Tiles allocated so far.
    pub fn allocated_tiles(&self) -> usize {
        self.allocated
    }

    /// Pointer slots of the tile box.
    pub fn slots(&self) -> usize {
        self.slots.len()
    }

    /// Grows the tile box to hold tiles `first`..=`last` (tile coordinates); tiles keep
    /// their cells.
    pub fn cover(&mut self, first: [i64; 2], last: [i64; 2]) {
        let (lo, hi) = match self.slots.is_empty() {
            true => (first, last),
            false => (
                [0, 1].map(|a| first[a].min(self.first_tile[a])),
                [0, 1].map(|a| last[a].max(self.first_tile[a] + self.size_tiles[a] as i64 - 1)),
            ),
        };
        let size = [0, 1].map(|a| (hi[a] - lo[a] + 1) as usize);
        if lo == self.first_tile && size == self.size_tiles {
            return;
        }
        let mut slots: Vec<Option<Box<Tile>>> = Vec::new();
        slots.resize_with(size[0] * size[1], || None);
        for (i, tile) in std::mem::take(&mut self.slots).into_iter().enumerate() {
            if tile.is_some() {
                let tx = self.first_tile[0] + (i % self.size_tiles[0]) as i64;
                let ty = self.first_tile[1] + (i / self.size_tiles[0]) as i64;
                slots[(ty - lo[1]) as usize * size[0] + (tx - lo[0]) as usize] = tile;
            }
        }
        self.first_tile = lo;
        self.size_tiles = size;
        self.slots = slots;
    }

    /// The slot of tile (tx, ty), if inside the box.
    fn slot(&self, tx: i64, ty: i64) -> Option<usize> {
        let (x, y) = (tx - self.first_tile[0], ty - self.first_tile[1]);
        (x >= 0 && y >= 0 && (x as usize) < self.size_tiles[0] && (y as usize) < self.size_tiles[1])
            .then(|| y as usize * self.size_tiles[0] + x as usize)
    }

    /// Tiles among `first`..=`last` not allocated yet (all of those outside the box).
    pub fn unallocated_in(&self, first: [i64; 2], last: [i64; 2]) -> usize {
        let mut count = 0;
        for ty in first[1]..=last[1] {
            for tx in first[0]..=last[0] {
                let allocated = self.slot(tx, ty).is_some_and(|s| self.slots[s].is_some());
                count += usize::from(!allocated);
            }
        }
        count
    }

    /// The tile of a global cell and the cell's index in it, if the tile is allocated.
    fn find(&self, cell: [i64; 2]) -> Option<(&Tile, usize)> {
        let ((tx, ox), (ty, oy)) = (split(cell[0]), split(cell[1]));
        let tile = self.slots[self.slot(tx, ty)?].as_deref()?;
        Some((tile, oy * TILE_SIDE_CELLS as usize + ox))
    }

    /// Log-odds of a global cell (0 where nothing was written).
    pub fn log_odds(&self, cell: [i64; 2]) -> f32 {
        self.find(cell).map_or(0.0, |(t, i)| t.log_odds[i])
    }

    /// Endpoint count of a global cell (0 where nothing was written).
    pub fn hits(&self, cell: [i64; 2]) -> u32 {
        self.find(cell).map_or(0, |(t, i)| t.hits[i])
    }

    /// The log-odds and endpoint count of a global cell inside the box, allocating its tile.
    ///
    /// # Panics
    /// If the cell's tile is outside the box ([`TiledCells::cover`] it first).
    pub fn cell_mut(&mut self, cell: [i64; 2]) -> (&mut f32, &mut u32) {
        let ((tx, ox), (ty, oy)) = (split(cell[0]), split(cell[1]));
        let slot = self.slot(tx, ty).expect("a cell inside the tile box");
        let tile = match &mut self.slots[slot] {
            Some(tile) => tile,
            empty => {
                self.allocated += 1;
                empty.insert(Tile::new())
            }
        };
        let i = oy * TILE_SIDE_CELLS as usize + ox;
        (&mut tile.log_odds[i], &mut tile.hits[i])
    }

    /// The tile (tx, ty) inside the box, allocated if it was not.
    ///
    /// # Panics
    /// If the tile is outside the box ([`TiledCells::cover`] it first).
    fn tile_mut(&mut self, tx: i64, ty: i64) -> &mut Tile {
        let slot = self.slot(tx, ty).expect("a cell inside the tile box");
        match &mut self.slots[slot] {
            Some(tile) => tile,
            empty => {
                self.allocated += 1;
                empty.insert(Tile::new())
            }
        }
    }

    /// Calls `visit(is_last, log_odds, hits)` for every cell of the line from global cell
    /// `from` to `to`, the cells [`bresenham::for_each_cell`] visits, in its order, allocating
    /// tiles as [`TiledCells::cell_mut`] does. The same steps as that walk, with the tile looked
    /// up only when the line enters one: a ray crosses tens of cells per tile, and the per-cell
    /// lookup was most of a map build.
    ///
    /// [`bresenham::for_each_cell`]: super::bresenham::for_each_cell
    pub fn for_each_on_line(
        &mut self,
        from: [i64; 2],
        to: [i64; 2],
        mut visit: impl FnMut(bool, &mut f32, &mut u32),
    ) {
        let mut line = super::bresenham::Line::new(from, to);
        let inside = |offset: i64| (0..TILE_SIDE_CELLS).contains(&offset);
        loop {
            let [c, r] = line.cell();
            let ((tx, ox), (ty, oy)) = (split(c), split(r));
            let tile = self.tile_mut(tx, ty);
            let [mut ox, mut oy] = [ox as i64, oy as i64];
            loop {
                let i = (oy * TILE_SIDE_CELLS + ox) as usize;
                let is_last = line.is_last();
                visit(is_last, &mut tile.log_odds[i], &mut tile.hits[i]);
                if is_last {
                    return;
                }
                let [dc, dr] = line.advance();
                (ox, oy) = (ox + dc, oy + dr);
                if !(inside(ox) && inside(oy)) {
                    break;
                }
            }
        }
    }

    /// The global coordinates of the first cell of every allocated tile.
    pub fn allocated_origins(&self) -> impl Iterator<Item = [i64; 2]> + '_ {
        self.slots.iter().enumerate().filter_map(|(i, t)| {
            t.as_ref()?;
            let tx = self.first_tile[0] + (i % self.size_tiles[0]) as i64;
            let ty = self.first_tile[1] + (i / self.size_tiles[0]) as i64;
            Some([tx * TILE_SIDE_CELLS, ty * TILE_SIDE_CELLS])
        })
    }
}

/// The tiles (first and last tile coordinates) holding global cells `first`..=`last`.
pub fn tile_range(first: [i64; 2], last: [i64; 2]) -> ([i64; 2], [i64; 2]) {
    (first.map(|c| split(c).0), last.map(|c| split(c).0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_stay_in_place_as_the_box_grows() {
        let mut cells = TiledCells::default();
        cells.cover([0, 0], [0, 0]);
        *cells.cell_mut([5, 7]).0 = 1.5;
        *cells.cell_mut([63, 63]).1 = 3;
        cells.cover([-3, -3], [4, 1]);
        assert_eq!(cells.log_odds([5, 7]), 1.5);
        assert_eq!(cells.hits([63, 63]), 3);
        assert_eq!(cells.log_odds([-100, -100]), 0.0);
        // Negative cells are filed on the lattice too: cell −1 is in tile −1.
        *cells.cell_mut([-1, -129]).0 = -0.4;
        assert_eq!(cells.log_odds([-1, -129]), -0.4);
        assert_eq!(cells.allocated_tiles(), 2);
        assert_eq!(cells.slots(), 8 * 5);
        assert_eq!(
            cells.allocated_origins().collect::<Vec<_>>(),
            [[-64, -192], [0, 0]]
        );
        assert_eq!(cells.unallocated_in([-1, -3], [0, 0]), 8 - 2);
    }

    #[test]
    fn a_line_visits_the_bresenham_cells_across_tiles() {
        // Lines in all eight octants, crossing tile edges (and the negative lattice), short
        // and long, against the cell-by-cell walk.
        let ends = [
            ([0, 0], [200, 37]),
            ([5, -70], [-130, 20]),
            ([63, 63], [64, 64]),
            ([-1, 10], [-1, -150]),
            ([100, 3], [-20, 3]),
            ([7, 7], [7, 7]),
            ([-65, 129], [40, -3]),
            ([10, 200], [12, -60]),
        ];
        for (from, to) in ends {
            let (mut walked, mut reference) = (TiledCells::default(), TiledCells::default());
            for cells in [&mut walked, &mut reference] {
                cells.cover([-4, -4], [4, 4]);
            }
            let mut k = 0.0;
            walked.for_each_on_line(from, to, |is_last, l, h| {
                k += 1.0;
                *l += k;
                *h += u32::from(is_last);
            });
            let mut visits = Vec::new();
            crate::maps::bresenham::for_each_cell(from[0], from[1], to[0], to[1], |c, r| {
                visits.push([c, r])
            });
            for (n, cell) in visits.iter().enumerate() {
                *reference.cell_mut(*cell).0 += (n + 1) as f32;
            }
            *reference.cell_mut(to).1 += 1;
            assert_eq!(walked, reference, "{from:?} to {to:?}");
        }
    }
}
