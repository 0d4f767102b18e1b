//! Map IoU: alignment of shifted maps, partial maps, PNG round trips, the CLI, bad input.

use gridslam::eval::map::{self, CellMap};
use gridslam::maps::occupancy::{CellState, OccupancyGrid};
use gridslam::outputs::mapfiles::write_map_png;
use std::path::Path;
use std::process::Command;

/// A floor plan of `w`×`h` cells: outer walls, an asymmetric set of inner walls and pillars,
/// free inside, unknown in a 3-cell border outside the walls.
fn floor_plan(w: usize, h: usize) -> CellMap {
    let mut cells = vec![CellState::Unknown; w * h];
    let (x0, y0, x1, y1) = (3, 3, w - 4, h - 4);
    for r in y0..=y1 {
        for c in x0..=x1 {
            let wall = c == x0
                || c == x1
                || r == y0
                || r == y1
                || (c == w / 3 && r < h * 2 / 3)
                || (r == h / 2 && c > w / 2 && c < w - w / 5)
                || (c % 17 == 5 && r % 23 == 7);
            cells[r * w + c] = if wall {
                CellState::Occupied
            } else {
                CellState::Free
            };
        }
    }
    CellMap {
        width: w,
        height: h,
        cells,
    }
}

/// `map` placed at (ox, oy) in a larger unknown canvas of `w`×`h` (estimate cell (c, r) =
/// map cell (c − ox, r − oy)).
fn embed(map: &CellMap, w: usize, h: usize, ox: usize, oy: usize) -> CellMap {
    let mut cells = vec![CellState::Unknown; w * h];
    for r in 0..map.height {
        for c in 0..map.width {
            cells[(r + oy) * w + c + ox] = map.cells[r * map.width + c];
        }
    }
    CellMap {
        width: w,
        height: h,
        cells,
    }
}

#[test]
fn shifted_map_aligns_to_iou_one() {
    let gt = floor_plan(120, 90);
    let est = embed(&gt, 200, 150, 37, 12);
    let report = map::evaluate(&gt, &est);
    // Estimate cell (c, r) holds gt cell (c − 37, r − 12).
    assert_eq!(report.offset_cells, [-37, -12]);
    assert_eq!(report.iou_occupied, 1.0);
    assert_eq!(report.iou_free, 1.0);
    // And the other way round.
    let report = map::evaluate(&est, &gt);
    assert_eq!(report.offset_cells, [37, 12]);
    assert_eq!(report.iou_occupied, 1.0);
}

#[test]
fn large_maps_align_exactly() {
    // 1000×1000 cells, shifted by an odd, non-power-of-two offset in both axes.
    let gt = floor_plan(900, 800);
    let est = embed(&gt, 1000, 1000, 61, 173);
    let report = map::evaluate(&gt, &est);
    assert_eq!(report.offset_cells, [-61, -173]);
    assert_eq!((report.iou_occupied, report.iou_free), (1.0, 1.0));
}

#[test]
fn partial_map_gives_hand_computed_iou() {
    // The estimate has only the lower half of the map (rows below 45): IoU = cells in the
    // lower half / cells in all, for occupied and free separately.
    let gt = floor_plan(120, 90);
    let mut part = gt.clone();
    for r in 45..90 {
        for c in 0..120 {
            part.cells[r * 120 + c] = CellState::Unknown;
        }
    }
    let est = embed(&part, 140, 100, 5, 4);
    let count = |m: &CellMap, s: CellState| m.cells.iter().filter(|&&c| c == s).count() as f64;
    let report = map::evaluate(&gt, &est);
    assert_eq!(report.offset_cells, [-5, -4]);
    let expect_occ = count(&part, CellState::Occupied) / count(&gt, CellState::Occupied);
    let expect_free = count(&part, CellState::Free) / count(&gt, CellState::Free);
    assert!((report.iou_occupied - expect_occ).abs() < 1e-12);
    assert!((report.iou_free - expect_free).abs() < 1e-12);
    assert!(report.iou_occupied < 0.7 && report.iou_free < 0.6);
}

#[test]
fn wrong_cells_lower_iou_as_computed() {
    // Same alignment, but 10 extra occupied cells in free space and one wall cell missing:
    // IoU_occ = (n − 1) / (n + 10).
    let gt = floor_plan(100, 80);
    let mut est = gt.clone();
    let n = gt
        .cells
        .iter()
        .filter(|&&c| c == CellState::Occupied)
        .count();
    let mut added = 0;
    for (i, c) in est.cells.iter_mut().enumerate() {
        if *c == CellState::Free && i % 97 == 0 && added < 10 {
            *c = CellState::Occupied;
            added += 1;
        }
    }
    assert_eq!(added, 10);
    let first_wall = est
        .cells
        .iter()
        .position(|&c| c == CellState::Occupied)
        .unwrap();
    est.cells[first_wall] = CellState::Free;
    let report = map::evaluate(&gt, &est);
    assert_eq!(report.offset_cells, [0, 0]);
    assert!((report.iou_occupied - (n - 1) as f64 / (n + 10) as f64).abs() < 1e-12);
}

#[test]
fn one_cell_misalignment_is_tolerated_by_tol1_only() {
    // Thin walls placed one cell off: the plain occupied IoU collapses, the tolerant one
    // stays 1 (every occupied cell has an occupied neighbour in the other map).
    let gt = floor_plan(120, 90);
    let exact = map::iou_at(&gt, &gt, [0, 0]);
    assert_eq!((exact.iou_occupied, exact.iou_occupied_tol1), (1.0, 1.0));
    let off = map::iou_at(&gt, &gt, [1, 1]);
    assert!(off.iou_occupied < 0.1, "{}", off.iou_occupied);
    assert_eq!(off.iou_occupied_tol1, 1.0);
    // Two cells off, the tolerance no longer covers parallel walls: the value must match a
    // direct count of the definition (matched cells of both maps, Dice → IoU).
    let far = map::iou_at(&gt, &gt, [2, 0]);
    let occ = |m: &CellMap, c: i64, r: i64| m.get(c, r) == CellState::Occupied;
    let near =
        |m: &CellMap, c: i64, r: i64| (-1..=1).any(|j| (-1..=1).any(|i| occ(m, c + i, r + j)));
    let (mut matched, mut total) = (0usize, 0usize);
    for r in -5..100i64 {
        for c in -5..130i64 {
            // gt cell (c, r); the estimate (a copy of gt) at offset (2, 0) holds gt (c − 2, r).
            if occ(&gt, c, r) {
                total += 1;
                matched += near(&gt, c - 2, r) as usize;
            }
            if occ(&gt, c - 2, r) {
                total += 1;
                matched += near(&gt, c, r) as usize;
            }
        }
    }
    let dice = matched as f64 / total as f64;
    assert!((far.iou_occupied_tol1 - dice / (2.0 - dice)).abs() < 1e-12);
    assert!(far.iou_occupied_tol1 < 0.9);
}

fn to_grid(map: &CellMap, origin_m: [f64; 2]) -> OccupancyGrid {
    let log_odds: Vec<f32> = map
        .cells
        .iter()
        .map(|c| match c {
            CellState::Occupied => 3.0,
            CellState::Free => -3.0,
            CellState::Unknown => 0.0,
        })
        .collect();
    OccupancyGrid::from_log_odds(0.05, origin_m, [map.width, map.height], &log_odds, 0.5)
}

fn gridslam(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn cli_map_from_pngs_with_trajectory_drawn_on() {
    let dir = tempfile::tempdir().unwrap();
    let gt = floor_plan(150, 110);
    let est = embed(&gt, 180, 160, 20, 33);
    let gt_png = dir.path().join("gt.png");
    let est_png = dir.path().join("map.png");
    write_map_png(&gt_png, &to_grid(&gt, [0.0, 0.0]), &[]).unwrap();
    // A red trajectory across free space of the estimate: coloured pixels read as unknown,
    // so free IoU drops by exactly those cells and occupied IoU stays 1 if the track stays
    // off the walls: keep it on one row inside a room.
    let track: Vec<[f64; 2]> = vec![
        [-9.0 + 0.05 * 25.0, -3.0 + 0.05 * 60.5],
        [-9.0 + 0.05 * 40.0, -3.0 + 0.05 * 60.5],
    ];
    write_map_png(
        &est_png,
        &to_grid(&est, [-9.0, -3.0]),
        &[(&track, [255, 0, 0])],
    )
    .unwrap();
    let (ok, stdout, stderr) = gridslam(&[
        "eval",
        "map",
        &gt_png.display().to_string(),
        &est_png.display().to_string(),
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v.as_object().unwrap().len(), 3);
    assert_eq!(v["iou_occupied"], 1.0);
    assert_eq!(v["iou_occupied_tol1"], 1.0);
    let free = gt.cells.iter().filter(|&&c| c == CellState::Free).count() as f64;
    let painted = 16.0; // columns 25..=40 of row 60 (all free there)
    assert!(
        (v["iou_free"].as_f64().unwrap() - (free - painted) / free).abs() < 1e-12,
        "{v}"
    );
    assert!(
        stderr.contains("dx = -20") && stderr.contains("dy = -33"),
        "{stderr}"
    );
    let (ok, table, _) = gridslam(&[
        "eval",
        "map",
        &gt_png.display().to_string(),
        &est_png.display().to_string(),
    ]);
    assert!(ok && table.contains("IoU occupied"), "{table}");
}

#[test]
fn bad_map_inputs_give_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let gt_png = dir.path().join("gt.png");
    write_map_png(&gt_png, &to_grid(&floor_plan(20, 20), [0.0, 0.0]), &[]).unwrap();
    let gt = gt_png.display().to_string();
    let not_png = dir.path().join("text.png");
    std::fs::write(&not_png, "hello").unwrap();
    let empty = dir.path().join("empty.png");
    std::fs::write(&empty, "").unwrap();
    for (bad, what) in [
        (dir.path().join("missing.png"), "missing.png"),
        (not_png, "text.png"),
        (empty, "empty.png"),
    ] {
        let (ok, _, err) = gridslam(&["eval", "map", &gt, &bad.display().to_string()]);
        assert!(!ok);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.starts_with("error: ") && err.contains(what), "{err}");
        assert!(CellMap::read_png(Path::new(&bad)).is_err());
    }
}
