use super::*;

/// An L-shaped room corner plus a pillar: walls along x = 0 and y = 0 (2 cm spacing) and a
/// short wall at x = 3, so every offset is observable.
fn room() -> Vec<[f64; 2]> {
    let mut pts = Vec::new();
    for i in 0..250 {
        let t = i as f64 * 0.02;
        pts.push([t, 0.0]);
        pts.push([0.0, t]);
        if t < 1.5 {
            pts.push([3.0, 1.0 + t]);
        }
    }
    pts
}

/// The room as seen from `pose`: the map points in that sensor frame.
fn scan_from(pose: &Pose2, map: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let (s, c) = pose.yaw.sin_cos();
    map.iter()
        .step_by(3)
        .map(|p| {
            let (dx, dy) = (p[0] - pose.x, p[1] - pose.y);
            [c * dx + s * dy, -s * dx + c * dy]
        })
        .collect()
}

fn params() -> CorrelativeParams {
    CorrelativeParams {
        prior_penalty: 0.05,
        ..CorrelativeParams::default()
    }
}

fn run(truth: &Pose2, predicted: &Pose2) -> CorrelativeMatch {
    let map = room();
    let scan = scan_from(truth, &map);
    let p = params();
    let field = field_for_search(map.iter().copied(), &scan, predicted, &p);
    search(&field, &scan, predicted, &p).unwrap()
}

#[test]
fn finds_a_known_offset_within_one_cell_and_one_step() {
    let truth = Pose2 {
        x: 1.5,
        y: 2.0,
        yaw: 0.3,
    };
    let predicted = Pose2 {
        x: 1.5 - 0.62,
        y: 2.0 + 0.41,
        yaw: 0.3 - 0.17,
    };
    let m = run(&truth, &predicted);
    let p = params();
    assert!((m.pose.x - truth.x).abs() <= p.cell_m, "{m:?}");
    assert!((m.pose.y - truth.y).abs() <= p.cell_m, "{m:?}");
    assert!(
        (m.pose.yaw - truth.yaw).abs() <= p.angular_step_rad,
        "{m:?}"
    );
    assert!(m.score > 0.8, "{m:?}");
}

#[test]
fn returns_the_prediction_when_the_truth_is_at_the_centre() {
    let truth = Pose2 {
        x: 1.2,
        y: 1.7,
        yaw: -0.4,
    };
    let m = run(&truth, &truth);
    assert_eq!(m.pose, truth);
}

/// The best score over every offset of the window, and whether one outside `excluded`
/// reaches `floor`, by brute force.
fn brute_force(
    field: &LikelihoodField,
    scan: &[[f64; 2]],
    predicted: &Pose2,
    p: &CorrelativeParams,
    excluded: ([f64; 2], f64),
    floor: f64,
) -> (f64, bool) {
    let w = Window::new(p, p.cell_m);
    let (mut best, mut elsewhere) = (f64::MIN, false);
    for a in -w.angles..=w.angles {
        let yaw = predicted.yaw + a as f64 * p.angular_step_rad;
        let cells = rotated_cells(field, scan, predicted, yaw);
        for dy in -w.cells..=w.cells {
            for dx in -w.cells..=w.cells {
                let s = fine_score(field, &cells, dx, dy) * w.prior(a, dx, dy);
                best = best.max(s);
                let x = predicted.x + dx as f64 * p.cell_m - excluded.0[0];
                let y = predicted.y + dy as f64 * p.cell_m - excluded.0[1];
                elsewhere |= x.hypot(y) >= excluded.1 && s >= floor;
            }
        }
    }
    (best, elsewhere)
}

/// The room, the truth (1, 1, 0.1 rad), a prediction 0.3 m / 0.2 m / 0.1 rad off it, and
/// the scan from the truth.
fn room_seen_off_the_prediction() -> (Vec<[f64; 2]>, Pose2, Pose2, Vec<[f64; 2]>) {
    let map = room();
    let truth = Pose2 {
        x: 1.0,
        y: 1.0,
        yaw: 0.1,
    };
    let predicted = Pose2 {
        x: 1.3,
        y: 0.8,
        yaw: 0.0,
    };
    let scan = scan_from(&truth, &map);
    (map, truth, predicted, scan)
}

#[test]
fn branch_and_bound_equals_brute_force_at_every_depth() {
    let (map, truth, predicted, scan) = room_seen_off_the_prediction();
    // 0.85 m: 35 offsets per axis, not a whole number of blocks at any level.
    for bound_levels in 1..=4 {
        let p = CorrelativeParams {
            window_m: 0.85,
            window_rad: 0.15,
            angular_step_rad: 0.05,
            bound_levels,
            ..params()
        };
        let field = field_for_search(map.iter().copied(), &scan, &predicted, &p);
        let m = search(&field, &scan, &predicted, &p).unwrap();
        let around_best = ([m.pose.x, m.pose.y], 0.3);
        for ratio in [0.5, 0.9, 0.999] {
            let floor = ratio * m.score;
            let (best, elsewhere) = brute_force(&field, &scan, &predicted, &p, around_best, floor);
            assert_eq!(m.score, best, "{bound_levels} levels");
            let found = scores_elsewhere(&field, &scan, &predicted, &p, around_best, floor);
            assert_eq!(found, elsewhere, "{bound_levels} levels, ratio {ratio}");
        }
        // The search lands within a cell and a step of the truth at every depth.
        assert!((m.pose.x - truth.x).abs() <= p.cell_m, "{m:?}");
        assert!((m.pose.y - truth.y).abs() <= p.cell_m, "{m:?}");
        assert!(
            (m.pose.yaw - truth.yaw).abs() <= p.angular_step_rad,
            "{m:?}"
        );
    }
}

#[test]
fn each_bound_level_is_the_max_over_its_block() {
    let (w, h) = (13, 9);
    let v: Vec<f32> = (0..w * h).map(|i| ((i * 7) % 11) as f32).collect();
    let k = 2;
    let levels = [block_max(&v, w, h, k)];
    let doubled = doubled_max(&levels[0], w, h, k);
    for y in 0..h {
        for x in 0..w {
            let mut want = 0.0f32;
            for yy in y..(y + 2 * k).min(h) {
                for xx in x..(x + 2 * k).min(w) {
                    want = want.max(v[yy * w + xx]);
                }
            }
            assert_eq!(doubled[y * w + x], want, "({x}, {y})");
        }
    }
}

#[test]
fn distance_transform_is_exact() {
    let (w, h) = (7, 5);
    let mut occ = vec![false; w * h];
    occ[2 * w + 3] = true;
    occ[4 * w] = true;
    let d2 = squared_distance_transform(&occ, w, h);
    for y in 0..h {
        for x in 0..w {
            let a = (x as f64 - 3.0).powi(2) + (y as f64 - 2.0).powi(2);
            let b = (x as f64).powi(2) + (y as f64 - 4.0).powi(2);
            assert_eq!(d2[y * w + x], a.min(b), "({x}, {y})");
        }
    }
}

#[test]
fn block_max_bounds_its_block() {
    let (w, h, k) = (5, 4, 2);
    let v: Vec<f32> = (0..w * h).map(|i| ((i * 7) % 11) as f32).collect();
    let m = block_max(&v, w, h, k);
    for y in 0..h {
        for x in 0..w {
            let mut want = 0.0f32;
            for yy in y..(y + k).min(h) {
                for xx in x..(x + k).min(w) {
                    want = want.max(v[yy * w + xx]);
                }
            }
            assert_eq!(m[y * w + x], want);
        }
    }
}

/// The likelihood of world point `w` by brute force over `map`: exp(−d²/2σ²) of the squared
/// distance d² between its cell and the nearest map point's cell, 0 beyond 3σ or outside
/// the square of half-width `half_m` around `centre` (the field's whole area).
fn likelihood_by_brute_force(
    map: &[[f64; 2]],
    w: [f64; 2],
    centre: [f64; 2],
    half_m: f64,
    p: &CorrelativeParams,
) -> f64 {
    let n = (2.0 * half_m / p.cell_m).ceil() as i64 + 1;
    let origin = [centre[0] - half_m, centre[1] - half_m];
    let cell = |q: [f64; 2]| {
        (
            ((q[0] - origin[0]) / p.cell_m).floor() as i64,
            ((q[1] - origin[1]) / p.cell_m).floor() as i64,
        )
    };
    let inside = |(x, y): (i64, i64)| x >= 0 && y >= 0 && x < n && y < n;
    let c = cell(w);
    if !inside(c) {
        return 0.0;
    }
    let d2 = map
        .iter()
        .map(|&q| cell(q))
        .filter(|&q| inside(q))
        .map(|q| ((q.0 - c.0).pow(2) + (q.1 - c.1).pow(2)) as f64)
        .fold(f64::INFINITY, f64::min);
    if d2 > (3.0 * p.sigma_m / p.cell_m).powi(2) {
        return 0.0;
    }
    (-d2 * p.cell_m * p.cell_m / (2.0 * p.sigma_m * p.sigma_m)).exp()
}

#[test]
fn a_field_stores_only_the_maps_box_and_scores_like_the_whole_square() {
    // The room spans [0, 5]²; the square spans [−9, 11]²: most of it is far from every wall.
    let map = room();
    let p = CorrelativeParams {
        bound_levels: 3,
        ..params()
    };
    let (centre, half_m) = ([1.0, 1.0], 10.0);
    let field = LikelihoodField::new(map.iter().copied(), centre, half_m, &p);
    let whole = (2.0 * half_m / p.cell_m).ceil() as usize + 1;
    assert!(
        field.width * field.height < whole * whole / 3,
        "{}",
        field.width
    );
    // Points every 7 cm over the square and beyond it, as one scan at the identity.
    let points: Vec<[f64; 2]> = (0..=340)
        .flat_map(|i| (0..=340).map(move |j| [-12.0 + 0.07 * i as f64, -12.0 + 0.07 * j as f64]))
        .collect();
    let brute: Vec<f64> = points
        .iter()
        .map(|&w| likelihood_by_brute_force(&map, w, centre, half_m, &p))
        .collect();
    for (i, (&w, &want)) in points.iter().zip(&brute).enumerate().step_by(97) {
        let got = field.score(
            &[w],
            &Pose2 {
                x: 0.0,
                y: 0.0,
                yaw: 0.0,
            },
        );
        assert!(
            (got - want).abs() < 1e-6,
            "point {i} {w:?}: {got} against {want}"
        );
    }
    // The mean over all points at once, repeated cells counted once per point.
    let cells = rotated_cells(
        &field,
        &points,
        &Pose2 {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        },
        0.0,
    );
    let want = brute.iter().sum::<f64>() / points.len() as f64;
    assert!((fine_score(&field, &cells, 0, 0) - want).abs() < 1e-6);
}

#[test]
fn a_floor_above_the_best_score_finds_nothing_and_one_below_finds_the_best() {
    let (map, _truth, predicted, scan) = room_seen_off_the_prediction();
    let p = CorrelativeParams {
        bound_levels: 3,
        ..params()
    };
    let field = field_for_search(map.iter().copied(), &scan, &predicted, &p);
    let best = search(&field, &scan, &predicted, &p).unwrap();
    let below = search_above(&field, &scan, &predicted, &p, best.score - 1e-9).unwrap();
    assert_eq!(below, best);
    assert!(search_above(&field, &scan, &predicted, &p, best.score + 1e-9).is_none());
}
