//! Log-odds occupancy grid.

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
/// origin; image writers flip rows so north is up).
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyGrid {
    /// Cell size (m).
    pub resolution_m: f64,
    /// World coordinates (m) of the lower-left corner of cell (0, 0).
    pub origin_m: [f64; 2],
    pub width: usize,
    pub height: usize,
    /// Row-major log-odds, `log_odds[row * width + col]`; 0 = unknown.
    pub log_odds: Vec<f32>,
    /// Row-major count of beam endpoints that fell in each cell (what
    /// [`OccupancyGrid::suppress_spill`] compares); empty for grids not built from scans.
    pub hits: Vec<u32>,
    /// |log-odds| below this counts as unknown.
    pub unknown_band: f32,
}

impl OccupancyGrid {
    pub fn state(&self, col: usize, row: usize) -> CellState {
        let l = self.log_odds[row * self.width + col];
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
        1.0 / (1.0 + (-(self.log_odds[row * self.width + col] as f64)).exp())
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
    /// Largest grid (cells) a map may grow to, and the scan matcher's dense grid too: 2^27
    /// cells = 1 GiB of map (log-odds and hit count, 8 bytes a cell), 580 m × 580 m at 5 cm.
    /// A scan that would need more is refused with its index and pose (a corrupt pose or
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
            log_odds: Vec::new(),
            hits: Vec::new(),
            unknown_band: config.unknown_band as f32,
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
    /// A grid that would exceed `max_cells` (or a box that is not finite) is refused, the grid
    /// left as it was.
    pub fn ensure_contains(
        &mut self,
        min: [f64; 2],
        max: [f64; 2],
        margin_m: f64,
        max_cells: usize,
    ) -> Result<(), MapTooLarge> {
        let growth = self.plan_growth(min, max, margin_m);
        if self.width > 0 && growth.shift_cells == [0.0; 2] && growth.size_cells == self.size() {
            return Ok(());
        }
        let cells = growth.size_cells[0] * growth.size_cells[1];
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
        // At most `max_cells` cells: every count below is a small whole number.
        let [new_w, new_h] = growth.size_cells.map(|c| c as usize);
        let [shift_c, shift_r] = growth.shift_cells.map(|c| c as usize);
        let mut log_odds = vec![0.0f32; new_w * new_h];
        let mut hits = vec![0u32; new_w * new_h];
        for row in 0..self.height {
            let src = row * self.width..(row + 1) * self.width;
            let start = (row + shift_r) * new_w + shift_c;
            log_odds[start..start + self.width].copy_from_slice(&self.log_odds[src.clone()]);
            hits[start..start + self.width].copy_from_slice(&self.hits[src]);
        }
        self.origin_m = growth.origin_m;
        self.width = new_w;
        self.height = new_h;
        self.log_odds = log_odds;
        self.hits = hits;
        Ok(())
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
                size_cells: [0, 1].map(|a| last[a] - first[a] + 1.0),
                shift_cells: [0.0; 2],
            };
        }
        let size = self.size();
        let mut growth = Growth {
            origin_m: self.origin_m,
            size_cells: size,
            shift_cells: [0.0; 2],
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
            growth.size_cells[a] = size[a] + below + above;
            growth.shift_cells[a] = below;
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
        let width = self.width;
        let (hit, miss) = (config.log_odds_hit as f32, config.log_odds_miss as f32);
        let (lo, hi) = (config.log_odds_min as f32, config.log_odds_max as f32);
        for p in endpoints_world {
            let (p, is_hit) = clip(p);
            let (ec, er) = self.cell_index(p[0], p[1]);
            let cells = &mut self.log_odds;
            super::bresenham::for_each_cell(sc, sr, ec, er, |c, r| {
                let l = &mut cells[r as usize * width + c as usize];
                let delta = if is_hit && c == ec && r == er {
                    hit
                } else {
                    miss
                };
                *l = (*l + delta).clamp(lo, hi);
            });
            if is_hit {
                self.hits[er as usize * width + ec as usize] += 1;
            }
        }
        Ok(())
    }

    /// Turns occupied cells back to unknown whose endpoint count is below `min_fraction` of
    /// the largest count among their 8 neighbours: range noise puts a few of the thousands of
    /// endpoints on a wall cell into the cell behind it, which no beam ever crosses to clear
    /// (the far side of an outer wall), so without this walls grow a ragged second row. Cells
    /// with free evidence keep it; a grid without hit counts is left as it is.
    pub fn suppress_spill(&mut self, min_fraction: f64) {
        if min_fraction <= 0.0 || self.hits.len() != self.log_odds.len() {
            return;
        }
        let (w, h) = (self.width, self.height);
        let mut suppressed = Vec::new();
        for row in 0..h {
            for col in 0..w {
                let i = row * w + col;
                if self.log_odds[i] <= self.unknown_band {
                    continue;
                }
                let mut strongest = 0u32;
                for r in row.saturating_sub(1)..(row + 2).min(h) {
                    for c in col.saturating_sub(1)..(col + 2).min(w) {
                        strongest = strongest.max(self.hits[r * w + c]);
                    }
                }
                if (self.hits[i] as f64) < min_fraction * strongest as f64 {
                    suppressed.push(i);
                }
            }
        }
        for i in suppressed {
            self.log_odds[i] = 0.0;
        }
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
    /// Where the old cell (0, 0) lands in it (cells).
    shift_cells: [f64; 2],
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
mod tests {
    use super::*;
    use crate::geometry::{Point, Rigid2};

    #[test]
    fn wall_scan_marks_free_and_occupied() {
        let config = MappingConfig::default();
        // A robot at the origin facing +x sees a wall at x = 2 m from y = −1 to 1 m.
        let scan: Vec<Point<2>> = (0..=40)
            .map(|i| Point::<2>::new(2.0, -1.0 + i as f64 * 0.05))
            .collect();
        let grid = build_map(&[scan], &[Rigid2::identity()], Point::<2>::zeros(), &config).unwrap();
        let (c, r) = grid.cell_of(2.01, 0.01).unwrap();
        assert_eq!(grid.state(c, r), CellState::Occupied);
        let (c, r) = grid.cell_of(1.0, 0.01).unwrap();
        assert_eq!(grid.state(c, r), CellState::Free);
        let (c, r) = grid.cell_of(3.0, 0.01).unwrap();
        assert_eq!(grid.state(c, r), CellState::Unknown);
        let (c, r) = grid.cell_of(-1.0, 0.0).unwrap();
        assert_eq!(grid.state(c, r), CellState::Unknown);
    }

    #[test]
    fn spill_behind_a_wall_is_suppressed() {
        // A wall at x = 2.025 m (the middle of a 5 cm cell) seen 200 times from the origin;
        // one endpoint in 100 lands 5 cm behind it, where no beam ever passes.
        let config = MappingConfig::default();
        let mut grid = OccupancyGrid::new(&config);
        for k in 0..200 {
            let x = if k % 100 == 7 { 2.075 } else { 2.025 };
            let endpoints: Vec<[f64; 2]> = (0..20).map(|i| [x, -0.5 + i as f64 * 0.05]).collect();
            grid.integrate_scan([0.0, 0.0], &endpoints, &config)
                .unwrap();
        }
        let behind = grid.cell_of(2.075, 0.01).unwrap();
        assert_eq!(grid.state(behind.0, behind.1), CellState::Occupied);
        grid.suppress_spill(config.spill_min_hit_fraction);
        let wall = grid.cell_of(2.025, 0.01).unwrap();
        assert_eq!(grid.state(wall.0, wall.1), CellState::Occupied);
        assert_eq!(grid.state(behind.0, behind.1), CellState::Unknown);
        // The wall's end cells (fewer hits than their neighbours along the wall, but not
        // below the fraction) stay.
        let end = grid.cell_of(2.025, 0.46).unwrap();
        assert_eq!(grid.state(end.0, end.1), CellState::Occupied);
    }

    #[test]
    fn a_reading_beyond_the_range_limit_clears_free_space_only_up_to_it() {
        let config = MappingConfig {
            growth_margin_m: 0.5,
            max_range_m: 10.0,
            ..MappingConfig::default()
        };
        let mut grid = OccupancyGrid::new(&config);
        grid.integrate_scan([0.0, 0.0], &[[80.0, 0.0], [2.0, 1.0]], &config)
            .unwrap();
        // The grid covers 10 m of the long ray plus the margin, not 80 m.
        let extent_m = grid.width as f64 * config.resolution_m;
        assert!(extent_m < 11.5, "{extent_m} m");
        let state_at = |x: f64, y: f64| {
            let (c, r) = grid.cell_of(x, y).unwrap();
            grid.state(c, r)
        };
        assert_eq!(state_at(5.0, 0.0), CellState::Free);
        assert_eq!(state_at(9.9, 0.0), CellState::Free);
        assert_eq!(state_at(2.0, 1.0), CellState::Occupied);
        assert_eq!(grid.hits.iter().sum::<u32>(), 1);
    }

    #[test]
    fn growing_keeps_cells_in_place() {
        let config = MappingConfig {
            growth_margin_m: 0.5,
            ..MappingConfig::default()
        };
        let mut grid = OccupancyGrid::new(&config);
        grid.integrate_scan([0.0, 0.0], &[[1.0, 0.0]], &config)
            .unwrap();
        let (c, r) = grid.cell_of(1.0, 0.0).unwrap();
        let before = grid.log_odds[r * grid.width + c];
        grid.integrate_scan([0.0, 0.0], &[[-20.0, 15.0]], &config)
            .unwrap();
        let (c, r) = grid.cell_of(1.0, 0.0).unwrap();
        assert_eq!(grid.log_odds[r * grid.width + c], before);
        assert!(grid.cell_of(-20.0, 15.0).is_some());
    }

    #[test]
    fn last_snapshot_is_the_built_map() {
        let config = MappingConfig::default();
        // A wall at x = 2 m seen from three poses, the middle one too close to be integrated.
        let scan: Vec<Point<2>> = (0..=40)
            .map(|i| Point::<2>::new(2.0, -1.0 + i as f64 * 0.05))
            .collect();
        let scans = vec![scan.clone(), scan.clone(), scan];
        let poses = [
            Rigid2::identity(),
            Rigid2::from_xy_yaw(0.01, 0.0, 0.0),
            Rigid2::from_xy_yaw(0.5, 0.2, 0.1),
        ];
        let mut builder = MapBuilder::new(Point::<2>::zeros(), &config);
        let integrated: Vec<bool> = scans
            .iter()
            .zip(&poses)
            .map(|(s, p)| builder.add_scan(s, p).unwrap())
            .collect();
        assert_eq!(integrated, [true, false, true]);
        let built = build_map(&scans, &poses, Point::<2>::zeros(), &config).unwrap();
        assert_eq!(builder.snapshot(), built);
        assert_eq!(builder.into_grid(), built);
    }

    #[test]
    fn a_map_beyond_the_cell_limit_is_refused_and_left_unchanged() {
        let config = MappingConfig::default();
        let mut grid = OccupancyGrid::new(&config);
        grid.integrate_scan([0.0, 0.0], &[[2.0, 0.0]], &config)
            .unwrap();
        let before = grid.clone();
        // One corrupt pose 1e9 m away would need ~4e13 cells (a reading that long from a
        // sane pose is cut at max_range_m instead).
        let e = grid
            .integrate_scan([1e9, 0.0], &[[1e9 + 2.0, 0.0]], &config)
            .unwrap_err();
        assert!(e.cells > config.max_map_cells as f64);
        assert_eq!(grid, before);
        let pose = Rigid2::from_xy_yaw(1e9, 0.0, 0.0);
        let e_nan = grid
            .integrate_scan([0.0, 0.0], &[[f64::NAN, 0.0]], &config)
            .unwrap_err();
        assert!(
            e_nan
                .at_scan(3, &pose)
                .to_string()
                .contains("not a finite number")
        );
        assert_eq!(grid, before);
        let message = e.at_scan(7, &pose).to_string();
        assert!(
            message.starts_with("scan 7 at pose x = 1000000000 m")
                && message.contains("mapping.max_map_cells = 134217728"),
            "{message}"
        );
    }
}
