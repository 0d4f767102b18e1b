//! Map PNG, map_server PGM + YAML, occupancy PNG reader, trajectory plot and run report.

use gridslam::maps::occupancy::{CellState, OccupancyGrid};
use gridslam::outputs::mapfiles::{read_occupancy_png, write_map_png, write_map_server};
use gridslam::outputs::plot::{Track, render_trajectories, write_trajectories_png};
use gridslam::outputs::report::{RunReport, StageTimer, write_report};
use std::path::Path;

/// A 7×5 grid (0.1 m cells, origin (−1, 2)) with cells of known probability:
/// row 0 (lowest y) free, row 4 (highest y) occupied, cell (2, 2) p = 0.7, (3, 2) p = 0.2,
/// (4, 2) p = 0.3, (5, 2) p = 0.55 (above the unknown band), the rest unknown (0).
fn test_grid() -> OccupancyGrid {
    let (width, height) = (7, 5);
    let logit = |p: f64| (p / (1.0 - p)).ln() as f32;
    let mut log_odds = vec![0.0f32; width * height];
    for c in 0..width {
        log_odds[c] = -4.0;
        log_odds[4 * width + c] = 4.0;
    }
    log_odds[2 * width + 2] = logit(0.7);
    log_odds[2 * width + 3] = logit(0.2);
    log_odds[2 * width + 4] = logit(0.3);
    log_odds[2 * width + 5] = logit(0.55);
    OccupancyGrid::from_log_odds(0.1, [-1.0, 2.0], [width, height], &log_odds, 0.1)
}

#[test]
fn map_png_is_north_up_with_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.png");
    let grid = test_grid();
    // A green track along the middle row from cell 0 to cell 1 (world y = 2.25 → row 2).
    let track = [[-0.95, 2.25], [-0.85, 2.25]];
    write_map_png(&path, &grid, &[(&track, [0, 200, 0])]).unwrap();
    let img = image::open(&path).unwrap().into_rgb8();
    assert_eq!((img.width(), img.height()), (7, 5));
    // Top image row = grid row 4 = occupied; bottom = row 0 = free.
    assert_eq!(img.get_pixel(3, 0).0, [0, 0, 0]);
    assert_eq!(img.get_pixel(3, 4).0, [255, 255, 255]);
    assert_eq!(img.get_pixel(6, 2).0, [205, 205, 205]);
    assert_eq!(img.get_pixel(0, 2).0, [0, 200, 0]);
    assert_eq!(img.get_pixel(1, 2).0, [0, 200, 0]);
    assert_eq!(img.get_pixel(2, 2).0, [0, 0, 0]); // p = 0.7 > band: occupied
    assert_eq!(img.get_pixel(3, 2).0, [255, 255, 255]);
    assert!(!dir.path().join("map.png.tmp").exists());

    // Reading it back gives the grid's states in grid order, the track as unknown.
    let (w, h, cells) = read_occupancy_png(&path).unwrap();
    assert_eq!((w, h), (7, 5));
    for row in 0..5 {
        for col in 0..7 {
            let expected = if row == 2 && col < 2 {
                CellState::Unknown
            } else {
                grid.state(col, row)
            };
            assert_eq!(cells[row * 7 + col], expected, "cell ({col}, {row})");
        }
    }
}

#[test]
fn map_png_clips_far_points_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let grid = test_grid();
    let track = [[-1e9, -1e9], [1e9, 1e9], [f64::NAN, 0.0], [-0.95, 2.05]];
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    write_map_png(&a, &grid, &[(&track, [255, 0, 0])]).unwrap();
    write_map_png(&b, &grid, &[(&track, [255, 0, 0])]).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let img = image::open(&a).unwrap().into_rgb8();
    assert_eq!(img.get_pixel(0, 4).0, [255, 0, 0]); // the last, lone point
}

/// A minimal P5 reader: (comment, width, height, maxval, pixels).
fn parse_pgm(bytes: &[u8]) -> (String, usize, usize, usize, Vec<u8>) {
    let mut fields = Vec::new();
    let mut comment = String::new();
    let mut i = 0;
    while fields.len() < 4 {
        if bytes[i] == b'#' {
            let end = i + bytes[i..].iter().position(|&b| b == b'\n').unwrap();
            comment = String::from_utf8(bytes[i..end].to_vec()).unwrap();
            i = end + 1;
        } else if bytes[i].is_ascii_whitespace() {
            i += 1;
        } else {
            let end = i + bytes[i..]
                .iter()
                .position(|b| b.is_ascii_whitespace())
                .unwrap();
            fields.push(String::from_utf8(bytes[i..end].to_vec()).unwrap());
            i = end;
        }
    }
    i += 1; // the single whitespace after maxval
    assert_eq!(fields[0], "P5");
    (
        comment,
        fields[1].parse().unwrap(),
        fields[2].parse().unwrap(),
        fields[3].parse().unwrap(),
        bytes[i..].to_vec(),
    )
}

#[test]
fn map_server_pair_parses_like_map_server() {
    let dir = tempfile::tempdir().unwrap();
    let (pgm, yaml) = (dir.path().join("map.pgm"), dir.path().join("map.yaml"));
    let grid = test_grid();
    write_map_server(&pgm, &yaml, &grid).unwrap();
    let (comment, w, h, maxval, pixels) = parse_pgm(&std::fs::read(&pgm).unwrap());
    assert!(comment.contains("0.100 m/pix"), "{comment}");
    assert_eq!((w, h, maxval, pixels.len()), (7, 5, 255, 35));
    let at = |col: usize, row: usize| pixels[(4 - row) * 7 + col]; // first image row = top
    assert!((0..7).all(|c| at(c, 4) == 0 && at(c, 0) == 254));
    assert_eq!(
        [at(2, 2), at(3, 2), at(4, 2), at(5, 2), at(6, 2)],
        [0, 254, 205, 205, 205]
    );
    assert!(pixels.iter().all(|v| [0, 205, 254].contains(v)));

    let text = std::fs::read_to_string(&yaml).unwrap();
    let value = |key: &str| -> String {
        text.lines()
            .find_map(|l| l.strip_prefix(&format!("{key}: ")))
            .unwrap_or_else(|| panic!("no {key} in {text}"))
            .to_string()
    };
    assert_eq!(value("image"), "map.pgm");
    assert_eq!(value("resolution").parse::<f64>().unwrap(), 0.1);
    let origin: Vec<f64> = value("origin")
        .trim_matches(['[', ']'])
        .split(',')
        .map(|v| v.trim().parse().unwrap())
        .collect();
    assert_eq!(origin, [-1.0, 2.0, 0.0]);
    assert_eq!(value("negate"), "0");
    assert_eq!(value("mode"), "trinary");
    let occ: f64 = value("occupied_thresh").parse().unwrap();
    let free: f64 = value("free_thresh").parse().unwrap();
    assert_eq!((occ, free), (0.65, 0.196));
    // map_server's trinary reading, p = (255 − v) / 255: the three values come back as meant.
    let read = |v: u8| {
        let p = (255.0 - v as f64) / 255.0;
        if p > occ {
            100
        } else if p < free {
            0
        } else {
            -1
        }
    };
    assert_eq!((read(0), read(254), read(205)), (100, 0, -1));
}

#[test]
fn map_server_rejects_empty_grid_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut grid = test_grid();
    grid.width = 0;
    let (pgm, yaml) = (dir.path().join("m.pgm"), dir.path().join("m.yaml"));
    let e = write_map_server(&pgm, &yaml, &grid)
        .unwrap_err()
        .to_string();
    assert!(e.contains("m.pgm") && e.contains("empty"), "{e}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// Bounding box of the pixels of `colour` in image rows ≥ `min_row`.
fn coloured_bbox(img: &image::RgbImage, colour: [u8; 3], min_row: u32) -> Option<[u32; 4]> {
    let mut bbox: Option<[u32; 4]> = None;
    for (x, y, p) in img.enumerate_pixels() {
        if p.0 == colour && y >= min_row {
            let b = bbox.get_or_insert([x, y, x, y]);
            *b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        }
    }
    bbox
}

fn rectangle(label: &str, colour: [u8; 3], x: [f64; 2], y: [f64; 2]) -> Track {
    Track {
        label: label.into(),
        colour,
        points_xy_m: vec![
            [x[0], y[0]],
            [x[1], y[0]],
            [x[1], y[1]],
            [x[0], y[1]],
            [x[0], y[0]],
        ],
    }
}

#[test]
fn plot_has_equal_aspect() {
    // Unlabelled tracks (no legend swatches): a 10 m square and a 40 m × 10 m rectangle must
    // come out with the same height and a 4:1 width ratio.
    let tracks = vec![
        rectangle("", [200, 0, 0], [0.0, 10.0], [0.0, 10.0]),
        rectangle("", [0, 0, 200], [-20.0, 20.0], [-2.0, 8.0]),
    ];
    let img = render_trajectories(&tracks, "equal aspect");
    let red = coloured_bbox(&img, [200, 0, 0], 0).unwrap();
    let blue = coloured_bbox(&img, [0, 0, 200], 0).unwrap();
    let (rw, rh) = ((red[2] - red[0]) as f64, (red[3] - red[1]) as f64);
    let (bw, bh) = ((blue[2] - blue[0]) as f64, (blue[3] - blue[1]) as f64);
    assert!((rw - rh).abs() <= 1.0, "square {rw} × {rh}");
    assert!((bw / bh - 4.0).abs() < 0.05, "rectangle {bw} × {bh}");
    assert!((rh - bh).abs() <= 1.0, "heights {rh} {bh}");
    // A wide run gets a wide plot.
    assert!(img.width() > img.height());
}

#[test]
fn plot_legend_and_deterministic_bytes() {
    let tracks = vec![
        rectangle("ground truth", [200, 0, 0], [0.0, 10.0], [0.0, 10.0]),
        rectangle("estimate", [0, 0, 200], [1.0, 9.0], [1.0, 9.0]),
    ];
    let img = render_trajectories(&tracks, "legend");
    // The legend is the only difference to the same plot without labels: one small box (in
    // the plot corner with the fewest track pixels).
    let unlabelled: Vec<Track> = tracks
        .iter()
        .map(|t| Track {
            label: String::new(),
            ..t.clone()
        })
        .collect();
    let plain = render_trajectories(&unlabelled, "legend");
    let diff: Vec<(u32, u32)> = img
        .enumerate_pixels()
        .filter(|(x, y, p)| plain.get_pixel(*x, *y) != *p)
        .map(|(x, y, _)| (x, y))
        .collect();
    assert!(diff.len() > 500, "{}", diff.len());
    let (x0, x1) = (
        diff.iter().map(|d| d.0).min().unwrap(),
        diff.iter().map(|d| d.0).max().unwrap(),
    );
    let (y0, y1) = (
        diff.iter().map(|d| d.1).min().unwrap(),
        diff.iter().map(|d| d.1).max().unwrap(),
    );
    // 2 lines of at most 12 characters: 8 + 24 + 8 + 96 + 8 = 144 px wide, 6 + 28 px high.
    assert!(
        x1 - x0 <= 144 && y1 - y0 <= 34,
        "legend box {x0}..{x1} × {y0}..{y1}"
    );
    let swatch = |colour: [u8; 3]| {
        diff.iter()
            .filter(|&&(x, y)| img.get_pixel(x, y).0 == colour)
            .count()
    };
    assert!(swatch([200, 0, 0]) >= 40 && swatch([0, 0, 200]) >= 40);
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    write_trajectories_png(&a, &tracks, "legend").unwrap();
    write_trajectories_png(&b, &tracks, "legend").unwrap();
    let bytes = std::fs::read(&a).unwrap();
    assert_eq!(bytes, std::fs::read(&b).unwrap());
    assert_eq!(image::load_from_memory(&bytes).unwrap().into_rgb8(), img);
}

#[test]
fn plot_survives_degenerate_tracks() {
    let tracks = vec![
        Track {
            label: "empty".into(),
            colour: [1, 2, 3],
            points_xy_m: vec![],
        },
        Track {
            label: "one".into(),
            colour: [0, 150, 0],
            points_xy_m: vec![[5.0, 5.0]],
        },
        Track {
            label: "nan".into(),
            colour: [9, 9, 9],
            points_xy_m: vec![[f64::NAN, 1.0]],
        },
    ];
    let img = render_trajectories(&tracks, "degenerate");
    assert!(coloured_bbox(&img, [0, 150, 0], 0).is_some());
    let img = render_trajectories(&[], "");
    assert_eq!((img.width(), img.height()), (800, 792)); // 2 m × 2 m default view: square
}

#[test]
fn report_json_keys_and_stage_order() {
    let dir = tempfile::tempdir().unwrap();
    let mut timer = StageTimer::new();
    let n = timer.time("read", || (0..1000).sum::<u64>());
    timer.start("match");
    timer.start("map");
    timer.stop();
    timer.record("graph", 0.5);
    let (stages, total_seconds) = timer.finish();
    let report = RunReport {
        input: "in.clf".into(),
        format: "carmen".into(),
        scans: n as usize,
        invalid_readings: 7,
        icp_fallbacks: 2,
        stages,
        total_seconds,
        extra: Default::default(),
    };
    let path = dir.path().join("report.json");
    write_report(&path, &report).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["scans"], 499500);
    assert_eq!(v["invalid_readings"], 7);
    assert_eq!(v["icp_fallbacks"], 2);
    assert_eq!(v["stages"]["graph"], 0.5);
    assert!(v["total_seconds"].as_f64().unwrap() >= 0.0);
    // Stage keys in run order, not sorted.
    let pos = |k: &str| text.find(&format!("\"{k}\":")).unwrap();
    assert!(pos("read") < pos("match") && pos("match") < pos("map") && pos("map") < pos("graph"));
    assert!(pos("input") < pos("format") && pos("stages") < pos("total_seconds"));
    assert!(!Path::new(&format!("{}.tmp", path.display())).exists());
}
