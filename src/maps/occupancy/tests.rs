//! Unit tests of the occupancy grid, its growth and tiles, and the map builder.

use super::*;
use crate::geometry::{Point, Rigid2};

/// The state of the cell holding world point (x, y), which must lie in the grid.
fn state_at(grid: &OccupancyGrid, x: f64, y: f64) -> CellState {
    let (c, r) = grid.cell_of(x, y).unwrap();
    grid.state(c, r)
}

/// A wall at x = 2 m from y = −1 to 1 m, a point every 5 cm (robot frame).
fn wall_at_x_2_m() -> Vec<Point<2>> {
    (0..=40)
        .map(|i| Point::<2>::new(2.0, -1.0 + i as f64 * 0.05))
        .collect()
}

#[test]
fn wall_scan_marks_free_and_occupied() {
    let config = MappingConfig::default();
    // A robot at the origin facing +x sees a wall at x = 2 m from y = −1 to 1 m.
    let scan = wall_at_x_2_m();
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
    let state_at = |x: f64, y: f64| state_at(&grid, x, y);
    assert_eq!(state_at(5.0, 0.0), CellState::Free);
    assert_eq!(state_at(9.9, 0.0), CellState::Free);
    assert_eq!(state_at(2.0, 1.0), CellState::Occupied);
    let hits: u32 = (0..grid.height)
        .flat_map(|r| (0..grid.width).map(move |c| (c, r)))
        .map(|(c, r)| grid.hits(c, r))
        .sum();
    assert_eq!(hits, 1);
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
    let before = grid.log_odds(c, r);
    grid.integrate_scan([0.0, 0.0], &[[-20.0, 15.0]], &config)
        .unwrap();
    let (c, r) = grid.cell_of(1.0, 0.0).unwrap();
    assert_eq!(grid.log_odds(c, r), before);
    assert!(grid.cell_of(-20.0, 15.0).is_some());
}

/// Two scans 500 m apart allocate the tiles near each, not the 10^8 cells of the box
/// between them, which is still the whole map the writers draw.
#[test]
fn far_apart_scans_allocate_only_the_tiles_near_each() {
    let config = MappingConfig {
        growth_margin_m: 0.5,
        ..MappingConfig::default()
    };
    let mut grid = OccupancyGrid::new(&config);
    grid.integrate_scan([0.0, 0.0], &[[2.0, 0.0], [0.0, 2.0]], &config)
        .unwrap();
    grid.integrate_scan([500.0, 300.0], &[[502.0, 300.0]], &config)
        .unwrap();
    let box_cells = grid.width * grid.height;
    assert!(box_cells > 10_000 * 6_000, "{box_cells}");
    // Each scan's rays fit in a 2 × 2 block of 64-cell tiles at most.
    assert!(
        grid.allocated_cells() <= 8 * TILE_CELLS,
        "{}",
        grid.allocated_cells()
    );
    let state_at = |x: f64, y: f64| state_at(&grid, x, y);
    assert_eq!(state_at(2.0, 0.0), CellState::Occupied);
    assert_eq!(state_at(501.0, 300.0), CellState::Free);
    assert_eq!(state_at(250.0, 150.0), CellState::Unknown);
    // The bound counts the allocated cells and a cell per tile slot, not the box.
    let tight = MappingConfig {
        max_map_cells: grid.allocated_cells() + grid.cells.slots() + 2 * TILE_CELLS,
        ..config
    };
    grid.integrate_scan([500.0, 300.0], &[[500.0, 302.0]], &tight)
        .unwrap();
    assert!(tight.max_map_cells < box_cells / 100);
}

/// The tiled grid's cells equal those of a plain dense log-odds array updated along the
/// same Bresenham rays, over a grid that grew in every direction across tile borders.
#[test]
fn tiled_cells_equal_a_dense_reference() {
    let config = MappingConfig {
        growth_margin_m: 0.3,
        ..MappingConfig::default()
    };
    let scans: Vec<([f64; 2], Vec<[f64; 2]>)> = (0..12)
        .map(|k| {
            let sensor = [k as f64 * 0.7 - 3.0, (k as f64 * 1.3).sin() * 4.0];
            let rays = (0..90)
                .map(|i| {
                    let a = i as f64 * 0.07 + k as f64;
                    let r = 2.0 + (i % 7) as f64 * 0.9;
                    [sensor[0] + r * a.cos(), sensor[1] + r * a.sin()]
                })
                .collect();
            (sensor, rays)
        })
        .collect();
    let mut grid = OccupancyGrid::new(&config);
    for (sensor, rays) in &scans {
        grid.integrate_scan(*sensor, rays, &config).unwrap();
    }
    // The reference, over the final grid's box.
    let (w, h) = (grid.width, grid.height);
    let (mut log_odds, mut hits) = (vec![0.0f32; w * h], vec![0u32; w * h]);
    for (sensor, rays) in &scans {
        let (sc, sr) = grid.cell_index(sensor[0], sensor[1]);
        for p in rays {
            let (ec, er) = grid.cell_index(p[0], p[1]);
            crate::maps::bresenham::for_each_cell(sc, sr, ec, er, |c, r| {
                let l = &mut log_odds[r as usize * w + c as usize];
                let delta = if (c, r) == (ec, er) { 0.85 } else { -0.4 };
                *l = (*l + delta).clamp(-4.0, 4.0);
            });
            hits[er as usize * w + ec as usize] += 1;
        }
    }
    for row in 0..h {
        for col in 0..w {
            assert_eq!(grid.log_odds(col, row), log_odds[row * w + col]);
            assert_eq!(grid.hits(col, row), hits[row * w + col]);
        }
    }
    assert!(grid.cells.allocated_tiles() > 4);
}

#[test]
fn last_snapshot_is_the_built_map() {
    let config = MappingConfig::default();
    // A wall at x = 2 m seen from three poses, the middle one too close to be integrated.
    let scan = wall_at_x_2_m();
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
