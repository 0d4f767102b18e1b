//! Log-odds occupancy grid.

use super::tiles::{TILE_CELLS, TILE_SIDE_CELLS, TiledCells, tile_range};

/// What a cell is believed to be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CellState {
    Free,
    Occupied,
    Unknown,
}

/// A 2D log-odds occupancy grid.
///
/// Cell (col, row) covers world x ∈ [origin_x + col·res, origin_x + (col+1)·res) and
/// y ∈ [origin_y + row·res, ...): row 0 is the *lowest* y (ROS map_server convention for the
/// origin; image writers flip rows so north is up). `width` × `height` is the whole map, what
/// the image writers draw; the cells are stored in tiles allocated where rays wrote
/// (`maps::tiles`), so memory follows the area seen, not that box.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyGrid {
    /// Cell size (m).
    pub resolution_m: f64,
    /// World coordinates (m) of the lower-left corner of cell (0, 0).
    pub origin_m: [f64; 2],
    pub width: usize,
    pub height: usize,
    /// |log-odds| below this counts as unknown.
    pub unknown_band: f32,
    /// Lattice coordinates of cell (0, 0): where it sits among the tiles, which growth keeps.
    origin_cell: [i64; 2],
    /// Log-odds (0 = unknown) and the count of beam endpoints that fell in each cell (what
    /// [`OccupancyGrid::suppress_spill`] compares).
    cells: TiledCells,
    /// Whether endpoint counts were kept: grids built from scans, not from an image.
    counts_hits: bool,
}

impl OccupancyGrid {
    /// A grid of `width` × `height` cells from row-major log-odds (`log_odds[row * width +
    /// col]`), without endpoint counts: ground truth, maps read back, tests.
    ///
    /// # Panics
    /// If `log_odds` does not hold `width` × `height` values.
    pub fn from_log_odds(
        resolution_m: f64,
        origin_m: [f64; 2],
        [width, height]: [usize; 2],
        log_odds: &[f32],
        unknown_band: f32,
    ) -> Self {
        assert_eq!(
            log_odds.len(),
            width * height,
            "log-odds for {width}x{height}"
        );
        let mut grid = Self {
            resolution_m,
            origin_m,
            width,
            height,
            unknown_band,
            origin_cell: [0, 0],
            cells: TiledCells::default(),
            counts_hits: false,
        };
        if width > 0 && height > 0 {
            let (first, last) = tile_range([0, 0], [width as i64 - 1, height as i64 - 1]);
            grid.cells.cover(first, last);
        }
        for (i, &l) in log_odds.iter().enumerate() {
            if l != 0.0 {
                grid.set_log_odds(i % width, i / width, l);
            }
        }
        grid
    }

    /// The lattice coordinates of cell (col, row).
    fn lattice(&self, col: i64, row: i64) -> [i64; 2] {
        [self.origin_cell[0] + col, self.origin_cell[1] + row]
    }

    /// Log-odds of a cell inside the grid (0 = unknown).
    pub fn log_odds(&self, col: usize, row: usize) -> f32 {
        self.cells.log_odds(self.lattice(col as i64, row as i64))
    }

    /// Beam endpoints that fell in a cell inside the grid (0 for a grid without counts).
    pub fn hits(&self, col: usize, row: usize) -> u32 {
        self.cells.hits(self.lattice(col as i64, row as i64))
    }

    /// Sets the log-odds of a cell inside the grid.
    ///
    /// # Panics
    /// If the cell is outside the grid.
    pub fn set_log_odds(&mut self, col: usize, row: usize, log_odds: f32) {
        assert!(
            col < self.width && row < self.height,
            "cell ({col}, {row}) outside the grid"
        );
        *self.cells.cell_mut(self.lattice(col as i64, row as i64)).0 = log_odds;
    }

    /// Cells held in memory: the allocated tiles' (each cell 8 bytes: log-odds and count).
    pub fn allocated_cells(&self) -> usize {
        self.cells.allocated_tiles() * TILE_CELLS
    }

    pub fn state(&self, col: usize, row: usize) -> CellState {
        let l = self.log_odds(col, row);
        if l > self.unknown_band {
            CellState::Occupied
        } else if l < -self.unknown_band {
            CellState::Free
        } else {
            CellState::Unknown
        }
    }

    /// Occupancy probability of a cell, 1 / (1 + e^−l).
    pub fn probability(&self, col: usize, row: usize) -> f64 {
        1.0 / (1.0 + (-(self.log_odds(col, row) as f64)).exp())
    }

    /// The cell containing world point (x, y), if inside the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let c = ((x - self.origin_m[0]) / self.resolution_m).floor();
        let r = ((y - self.origin_m[1]) / self.resolution_m).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then_some((c as usize, r as usize))
    }
}

/// Log-odds occupancy mapping parameters.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    serde::Serialize,
    serde::Deserialize,
    documented::DocumentedFields,
)]
#[serde(default, deny_unknown_fields)]
pub struct MappingConfig {
    /// Cell size (m).
    pub resolution_m: f64,
    /// Log-odds added to the cell a beam ends in (occupied evidence); ln(0.7/0.3) ≈ 0.85.
    pub log_odds_hit: f64,
    /// Log-odds added to each cell a beam passes through (free evidence); ln(0.4/0.6) ≈ −0.4.
    pub log_odds_miss: f64,
    /// Lower clamp of a cell's log-odds, so old free evidence can be overturned.
    pub log_odds_min: f64,
    /// Upper clamp of a cell's log-odds.
    pub log_odds_max: f64,
    /// |log-odds| at or below this renders as unknown.
    pub unknown_band: f64,
    /// A scan is integrated only after the robot moved this far (m) since the last integrated
    /// scan (a motion filter, as in Cartographer), so a standing robot does not pile up
    /// evidence from one view ...
    pub min_translation_m: f64,
    /// ... or turned this much (rad).
    pub min_rotation_rad: f64,
    /// Empty border (m) added whenever the grid grows.
    pub growth_margin_m: f64,
    /// Readings longer than this (m) mark no wall and clear free space only up to this
    /// length (Cartographer's 2D default is 30 m too): the grid then grows with the area the
    /// robot saw closely, not with the bounding box of its longest rays (a 241-scan log with
    /// 80 m readings grew a 180 m × 210 m grid, 590 MB). 0 = no limit.
    pub max_range_m: f64,
    /// After mapping, an occupied cell with fewer beam endpoints than this fraction of its
    /// busiest 8-neighbour becomes unknown: range noise scatters a few endpoints behind a wall
    /// where no beam clears them (see `OccupancyGrid::suppress_spill`), and a pass whose pose
    /// is a couple of centimetres off draws a second row of wall behind the first; 0 keeps
    /// every cell. (Demo: 0.1 → 0.5 raised the occupied IoU by 0.03–0.04 at three ICP
    /// settings.)
    pub spill_min_hit_fraction: f64,
    /// Most cells a map may hold in memory, and the scan matcher's dense grid too: 2^27
    /// cells = 1 GiB of map (log-odds and hit count, 8 bytes a cell), 580 m × 580 m of seen
    /// ground at 5 cm. Both store cells in tiles allocated where scans reach (a map in 64 × 64
    /// cells, the matcher's grid in 8 × 8), so what counts is the tiles touched × their cells
    /// plus one cell per tile slot over the bounding box (a pointer or index, about a cell's
    /// size), not the bounding box: a drifting or long thin track costs what it saw. A scan
    /// that could bring the count beyond this (the tiles under the scan's box, or for the
    /// matcher a new tile per point) is refused with its index and pose (a corrupt pose or
    /// range would otherwise ask for terabytes).
    pub max_map_cells: usize,
}

impl Default for MappingConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.05,
            log_odds_hit: 0.85,
            log_odds_miss: -0.4,
            log_odds_min: -4.0,
            log_odds_max: 4.0,
            unknown_band: 0.05,
            min_translation_m: 0.1,
            min_rotation_rad: 0.05,
            growth_margin_m: 5.0,
            max_range_m: 30.0,
            spill_min_hit_fraction: 0.5,
            max_map_cells: 1 << 27,
        }
    }
}

impl OccupancyGrid {
    /// An empty grid (no cells yet); it grows as scans are integrated.
    pub fn new(config: &MappingConfig) -> Self {
        Self {
            resolution_m: config.resolution_m,
            origin_m: [0.0, 0.0],
            width: 0,
            height: 0,
            unknown_band: config.unknown_band as f32,
            origin_cell: [0, 0],
            cells: TiledCells::default(),
            counts_hits: true,
        }
    }

    /// World coordinates (m) → (possibly out-of-grid) integer cell.
    fn cell_index(&self, x: f64, y: f64) -> (i64, i64) {
        (
            ((x - self.origin_m[0]) / self.resolution_m).floor() as i64,
            ((y - self.origin_m[1]) / self.resolution_m).floor() as i64,
        )
    }

    /// Grows the grid (keeping every cell's value) so the box [min, max] (m) fits with
    /// `margin_m` to spare. Growth snaps to whole cells so existing cells keep their position.
    /// A scan whose box would bring the cells allocated to more than `max_cells` (see
    /// [`OccupancyGrid::cells_needed`]), or a box that is not finite, is refused, the grid
    /// left as it was.
    pub fn ensure_contains(
        &mut self,
        min: [f64; 2],
        max: [f64; 2],
        margin_m: f64,
        max_cells: usize,
    ) -> Result<(), MapTooLarge> {
        let growth = self.plan_growth(min, max, margin_m);
        let cells = self.cells_needed(&growth, min, max, max_cells);
        // False for NaN too: a box that is not finite is refused.
        let fits = cells <= max_cells as f64;
        if !fits {
            return Err(MapTooLarge {
                cells,
                size_m: growth.size_cells.map(|c| c * self.resolution_m),
                resolution_m: self.resolution_m,
                max_cells,
            });
        }
        let origin_cell = self.origin_cell.map(|c| c as f64);
        if self.width > 0 && growth.origin_cells == origin_cell && growth.size_cells == self.size()
        {
            return Ok(());
        }
        // Within the bound: every count below is a small whole number.
        self.origin_cell = growth.origin_cells.map(|c| c as i64);
        self.origin_m = growth.origin_m;
        [self.width, self.height] = growth.size_cells.map(|c| c as usize);
        let last = [self.width, self.height].map(|n| n as i64 - 1);
        let (first_tile, last_tile) = tile_range(self.origin_cell, self.lattice(last[0], last[1]));
        self.cells.cover(first_tile, last_tile);
        Ok(())
    }

    /// The cells the grid would hold after `growth` and the rays of a scan within [min, max]
    /// (m): one per tile slot over the grown grid (a pointer, the size of a cell), plus the
    /// cells of the tiles allocated and of those under the scan's box not allocated yet (rays
    /// write only there). Floating point, so a corrupt box gives a huge or NaN count.
    fn cells_needed(&self, growth: &Growth, min: [f64; 2], max: [f64; 2], max_cells: usize) -> f64 {
        let side = TILE_SIDE_CELLS as f64;
        let tile_of = |cell: f64| (cell / side).floor();
        let tiles_between = |a: [f64; 2], b: [f64; 2]| {
            (tile_of(b[0]) - tile_of(a[0]) + 1.0) * (tile_of(b[1]) - tile_of(a[1]) + 1.0)
        };
        let first = growth.origin_cells;
        let last = [0, 1].map(|a| first[a] + growth.size_cells[a] - 1.0);
        let slots = tiles_between(first, last);
        // The scan's corner cells as `cell_index` will find them after the growth.
        let lattice_of = |p: [f64; 2]| {
            [0, 1].map(|a| ((p[a] - growth.origin_m[a]) / self.resolution_m).floor() + first[a])
        };
        let (scan_first, scan_last) = (lattice_of(min), lattice_of(max));
        let allocated = self.cells.allocated_tiles() as f64;
        let scan_tiles = tiles_between(scan_first, scan_last);
        // Lattice coordinates beyond 2^40 cells (5e10 m at 5 cm) are corrupt, and would
        // overflow the integer cell arithmetic.
        let sane = [first, last, scan_first, scan_last]
            .iter()
            .flatten()
            .all(|c| c.abs() < (1u64 << 40) as f64);
        if !sane {
            return f64::INFINITY;
        }
        // Counting exactly walks the scan's tiles: only when they could fit.
        let affordable = allocated + (max_cells / TILE_CELLS) as f64 + 1.0;
        let new_tiles = match scan_tiles <= affordable {
            true => self.cells.unallocated_in(
                scan_first.map(|c| tile_of(c) as i64),
                scan_last.map(|c| tile_of(c) as i64),
            ) as f64,
            false => scan_tiles,
        };
        slots + (allocated + new_tiles) * TILE_CELLS as f64
    }

    /// (width, height) in cells, as floating point like [`Growth`].
    fn size(&self) -> [f64; 2] {
        [self.width as f64, self.height as f64]
    }

    /// The grid grown to hold [min, max] (m): each side that does not hold it grows by what
    /// is missing plus `margin_m`, in whole cells. Cell counts are floating point so that a
    /// corrupt coordinate (1e9 m, 1e300 m, NaN) gives a huge or NaN size to refuse, never an
    /// integer overflow.
    fn plan_growth(&self, min: [f64; 2], max: [f64; 2], margin_m: f64) -> Growth {
        let res = self.resolution_m;
        let margin_cells = (margin_m / res).ceil();
        if self.width == 0 {
            let first = [0, 1].map(|a| (min[a] / res).floor() - margin_cells);
            let last = [0, 1].map(|a| (max[a] / res).floor() + margin_cells);
            return Growth {
                origin_m: first.map(|c| c * res),
                origin_cells: first,
                size_cells: [0, 1].map(|a| last[a] - first[a] + 1.0),
            };
        }
        let size = self.size();
        let mut growth = Growth {
            origin_m: self.origin_m,
            origin_cells: self.origin_cell.map(|c| c as f64),
            size_cells: size,
        };
        for a in 0..2 {
            let first = ((min[a] - self.origin_m[a]) / res).floor();
            let last = ((max[a] - self.origin_m[a]) / res).floor();
            let below = if first < 0.0 {
                -first + margin_cells
            } else {
                0.0
            };
            let above = if last >= size[a] {
                last - size[a] + 1.0 + margin_cells
            } else {
                0.0
            };
            growth.origin_m[a] = self.origin_m[a] - below * res;
            growth.origin_cells[a] -= below;
            growth.size_cells[a] = size[a] + below + above;
        }
        growth
    }

    /// Integrates one scan: a Bresenham ray from `sensor_world` to each endpoint, free evidence
    /// on the cells it crosses, occupied evidence on the endpoint cell.
    pub fn integrate_scan(
        &mut self,
        sensor_world: [f64; 2],
        endpoints_world: &[[f64; 2]],
        config: &MappingConfig,
    ) -> Result<(), MapTooLarge> {
        if endpoints_world.is_empty() {
            return Ok(());
        }
        // f64::min would skip a NaN coordinate and leave it to the cell arithmetic.
        let finite = |p: &[f64; 2]| p.iter().all(|v| v.is_finite());
        if !finite(&sensor_world) || !endpoints_world.iter().all(finite) {
            return Err(MapTooLarge {
                cells: f64::NAN,
                size_m: [f64::NAN; 2],
                resolution_m: self.resolution_m,
                max_cells: config.max_map_cells,
            });
        }
        // A reading beyond the range limit becomes a free ray of the limit's length.
        let limit_m = config.max_range_m;
        let clip = |p: &[f64; 2]| -> ([f64; 2], bool) {
            let (dx, dy) = (p[0] - sensor_world[0], p[1] - sensor_world[1]);
            let range_m = dx.hypot(dy);
            if limit_m > 0.0 && range_m > limit_m {
                let k = limit_m / range_m;
                ([sensor_world[0] + k * dx, sensor_world[1] + k * dy], false)
            } else {
                (*p, true)
            }
        };
        let mut min = sensor_world;
        let mut max = sensor_world;
        for p in endpoints_world {
            let (p, _) = clip(p);
            min = [min[0].min(p[0]), min[1].min(p[1])];
            max = [max[0].max(p[0]), max[1].max(p[1])];
        }
        self.ensure_contains(min, max, config.growth_margin_m, config.max_map_cells)?;
        let (sc, sr) = self.cell_index(sensor_world[0], sensor_world[1]);
        let [col0, row0] = self.origin_cell;
        let (hit, miss) = (config.log_odds_hit as f32, config.log_odds_miss as f32);
        let (lo, hi) = (config.log_odds_min as f32, config.log_odds_max as f32);
        for p in endpoints_world {
            let (p, is_hit) = clip(p);
            let (ec, er) = self.cell_index(p[0], p[1]);
            let (from, to) = ([col0 + sc, row0 + sr], [col0 + ec, row0 + er]);
            self.cells.for_each_on_line(from, to, |is_last, l, hits| {
                let delta = if is_hit && is_last { hit } else { miss };
                *l = (*l + delta).clamp(lo, hi);
                *hits += u32::from(is_hit && is_last);
            });
        }
        Ok(())
    }

    /// Turns occupied cells back to unknown whose endpoint count is below `min_fraction` of
    /// the largest count among their 8 neighbours: range noise puts a few of the thousands of
    /// endpoints on a wall cell into the cell behind it, which no beam ever crosses to clear
    /// (the far side of an outer wall), so without this walls grow a ragged second row. Cells
    /// with free evidence keep it; a grid without hit counts is left as it is.
    pub fn suppress_spill(&mut self, min_fraction: f64) {
        if min_fraction <= 0.0 || !self.counts_hits {
            return;
        }
        let origins: Vec<[i64; 2]> = self.cells.allocated_origins().collect();
        let mut suppressed = Vec::new();
        // Cells of tiles never written are unknown: only the allocated tiles can hold spill.
        for origin in origins {
            for dy in 0..TILE_SIDE_CELLS {
                for dx in 0..TILE_SIDE_CELLS {
                    let cell = [origin[0] + dx, origin[1] + dy];
                    if self.is_spill(cell, min_fraction) {
                        suppressed.push(cell);
                    }
                }
            }
        }
        for cell in suppressed {
            *self.cells.cell_mut(cell).0 = 0.0;
        }
    }

    /// Whether the cell at lattice coordinates `cell` is occupied, inside the grid, with
    /// fewer endpoints than `min_fraction` of the most among itself and its 8 neighbours in
    /// the grid.
    fn is_spill(&self, cell: [i64; 2], min_fraction: f64) -> bool {
        let [col, row] = [0, 1].map(|a| cell[a] - self.origin_cell[a]);
        let (w, h) = (self.width as i64, self.height as i64);
        if col < 0 || row < 0 || col >= w || row >= h {
            return false;
        }
        if self.cells.log_odds(cell) <= self.unknown_band {
            return false;
        }
        let mut strongest = 0u32;
        for r in (row - 1).max(0)..(row + 2).min(h) {
            for c in (col - 1).max(0)..(col + 2).min(w) {
                strongest = strongest.max(self.cells.hits(self.lattice(c, r)));
            }
        }
        (self.cells.hits(cell) as f64) < min_fraction * strongest as f64
    }
}

/// Builds a map scan by scan with the motion filter: [`build_map`] over all scans at once, and
/// the rerun recorder replaying the map's growth over time, share this one code path.
pub struct MapBuilder<'c> {
    grid: OccupancyGrid,
    /// The pose of the last integrated scan (the motion filter's reference).
    last: Option<crate::geometry::Rigid2>,
    /// Scratch buffer: the current scan's endpoints in the world frame (m).
    endpoints_world: Vec<[f64; 2]>,
    /// The LiDAR origin in the robot frame (m).
    sensor_robot: crate::geometry::Point<2>,
    config: &'c MappingConfig,
}

impl<'c> MapBuilder<'c> {
    /// An empty map; `sensor_robot` is the LiDAR origin in the robot frame (m).
    pub fn new(sensor_robot: crate::geometry::Point<2>, config: &'c MappingConfig) -> Self {
        Self {
            grid: OccupancyGrid::new(config),
            last: None,
            endpoints_world: Vec::new(),
            sensor_robot,
            config,
        }
    }

    /// Integrates one scan (valid endpoints in the robot frame) taken at `t_world_robot`,
    /// unless the robot has not moved enough since the last integrated scan. Returns whether
    /// the scan was integrated; a scan that would grow the map beyond
    /// `mapping.max_map_cells` is refused.
    pub fn add_scan(
        &mut self,
        scan_robot: &[crate::geometry::Point<2>],
        t_world_robot: &crate::geometry::Rigid2,
    ) -> Result<bool, MapTooLarge> {
        if let Some(prev) = self.last {
            let moved = prev.between(t_world_robot);
            if moved.translation.norm() < self.config.min_translation_m
                && moved.rotation_angle() < self.config.min_rotation_rad
            {
                return Ok(false);
            }
        }
        self.endpoints_world.clear();
        self.endpoints_world.extend(scan_robot.iter().map(|p| {
            let w = t_world_robot.transform_point(p);
            [w.x, w.y]
        }));
        let s = t_world_robot.transform_point(&self.sensor_robot);
        self.grid
            .integrate_scan([s.x, s.y], &self.endpoints_world, self.config)?;
        self.last = Some(*t_world_robot);
        Ok(true)
    }

    /// The map so far (before [`OccupancyGrid::suppress_spill`], which needs the final
    /// endpoint counts).
    pub fn grid(&self) -> &OccupancyGrid {
        &self.grid
    }

    /// The map so far as [`MapBuilder::into_grid`] would finish it now (a spill-suppressed
    /// copy): the recorder's snapshots, the last of which is the run's map.
    pub fn snapshot(&self) -> OccupancyGrid {
        let mut grid = self.grid.clone();
        grid.suppress_spill(self.config.spill_min_hit_fraction);
        grid
    }

    /// The finished map, spill suppressed.
    pub fn into_grid(mut self) -> OccupancyGrid {
        self.grid.suppress_spill(self.config.spill_min_hit_fraction);
        self.grid
    }
}

/// Builds a map from scans and the poses they were taken at, with the motion filter.
///
/// `scans_robot[i]` are the valid endpoints of scan i in the robot frame, `t_world_robot[i]`
/// its pose, and `sensor_robot` the LiDAR origin in the robot frame (m).
pub fn build_map(
    scans_robot: &[Vec<crate::geometry::Point<2>>],
    t_world_robot: &[crate::geometry::Rigid2],
    sensor_robot: crate::geometry::Point<2>,
    config: &MappingConfig,
) -> crate::Result<OccupancyGrid> {
    let mut builder = MapBuilder::new(sensor_robot, config);
    for (i, (scan, pose)) in scans_robot.iter().zip(t_world_robot).enumerate() {
        builder
            .add_scan(scan, pose)
            .map_err(|e| e.at_scan(i, pose))?;
    }
    Ok(builder.into_grid())
}

/// A planned growth of an [`OccupancyGrid`] (see `OccupancyGrid::plan_growth`).
struct Growth {
    /// The grown grid's origin (m).
    origin_m: [f64; 2],
    /// Its (width, height) in cells.
    size_cells: [f64; 2],
    /// Lattice coordinates of its cell (0, 0).
    origin_cells: [f64; 2],
}

/// A grid growth refused by `mapping.max_map_cells`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapTooLarge {
    /// Cells the grown grid would have.
    pub cells: f64,
    /// Its size (m).
    pub size_m: [f64; 2],
    pub resolution_m: f64,
    pub max_cells: usize,
}

impl MapTooLarge {
    /// The one-line error naming the scan (index in the input) and its pose.
    pub fn at_scan(&self, scan: usize, pose: &crate::geometry::Rigid2) -> crate::Error {
        let [x, y, yaw] = pose.to_xy_yaw();
        if self.cells.is_nan() {
            return crate::Error::msg(format!(
                "scan {scan} at pose x = {x} m, y = {y} m, yaw = {yaw:.3} rad: a point or the \
                 pose is not a finite number, it cannot be mapped"
            ));
        }
        crate::Error::msg(format!(
            "scan {scan} at pose x = {x} m, y = {y} m, yaw = {yaw:.3} rad: the map would need \
             {:.3e} cells ({:.3e} m × {:.3e} m at {} m), more than mapping.max_map_cells = {} \
             (check that scan's pose and ranges, or raise the limit)",
            self.cells, self.size_m[0], self.size_m[1], self.resolution_m, self.max_cells
        ))
    }
}

#[cfg(test)]
mod tests;
