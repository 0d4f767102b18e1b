//! Speed of the correlative search as the wide loop-closure candidates use it (2D, a window
//! of ±4 m and ±0.5 rad, 0.1 m cells, four bound levels), on a synthetic office: a 3 × 3
//! grid of 4 m rooms with doorways, walls sampled every 5 cm. Three cases: the view matches
//! (no floor, and a floor of 0.5 mean likelihood), and a view of a different building with
//! the floor (the common case: most wide candidates are two different places).
//! Run: `cargo bench --bench correlative`.

use criterion::{Criterion, criterion_group, criterion_main};
use gridslam::geometry::{Point, Rigid};
use gridslam::matching::CorrelativeParams;
use gridslam::matching::correlative::{planar_points, search_around};
use nalgebra::Vector2;

/// Walls every 5 cm from `a` to `b`.
fn wall(a: [f64; 2], b: [f64; 2], out: &mut Vec<Point<2>>) {
    let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.05).ceil() as usize;
    for i in 0..=n {
        let t = i as f64 / n as f64;
        out.push(Vector2::new(
            a[0] + t * (b[0] - a[0]),
            a[1] + t * (b[1] - a[1]),
        ));
    }
}

/// `rooms` × `rooms` rooms of `size_m`, a 1 m doorway in the middle of every inner wall, and
/// a 0.5 m pillar in room (i, j) offset by (i, j) / 4 m so no two rooms look alike.
fn office(rooms: usize, size_m: f64) -> Vec<Point<2>> {
    let mut points = Vec::new();
    for k in 0..=rooms {
        let c = k as f64 * size_m;
        for r in 0..rooms {
            let (lo, hi) = (r as f64 * size_m, (r + 1) as f64 * size_m);
            let mid = (lo + hi) / 2.0;
            let outer = k == 0 || k == rooms;
            if outer {
                wall([c, lo], [c, hi], &mut points);
                wall([lo, c], [hi, c], &mut points);
            } else {
                wall([c, lo], [c, mid - 0.5], &mut points);
                wall([c, mid + 0.5], [c, hi], &mut points);
                wall([lo, c], [mid - 0.5, c], &mut points);
                wall([mid + 0.5, c], [hi, c], &mut points);
            }
        }
    }
    for i in 0..rooms {
        for j in 0..rooms {
            let x = i as f64 * size_m + 1.0 + i as f64 / 4.0;
            let y = j as f64 * size_m + 1.0 + j as f64 / 4.0;
            wall([x, y], [x + 0.5, y], &mut points);
            wall([x, y], [x, y + 0.5], &mut points);
        }
    }
    points
}

/// The map points within `range_m` of `pose`, in its frame, one every 10 cm.
fn view(map: &[Point<2>], pose: &Rigid<2>, range_m: f64) -> Vec<[f64; 2]> {
    let inverse = pose.inverse();
    let in_range: Vec<Point<2>> = map
        .iter()
        .filter(|p| (*p - pose.translation).norm() <= range_m)
        .step_by(2)
        .map(|p| inverse.transform_point(p))
        .collect();
    planar_points(&in_range)
}

fn wide_params() -> CorrelativeParams {
    CorrelativeParams {
        window_m: 4.0,
        window_rad: 0.5,
        angular_step_rad: 0.02,
        cell_m: 0.1,
        coarse_cells: 4,
        bound_levels: 4,
        sigma_m: 0.1,
        max_range_m: 15.0,
        prior_penalty: 0.0,
        ..CorrelativeParams::default()
    }
}

fn correlative(c: &mut Criterion) {
    let map = office(3, 4.0);
    let truth = Rigid::<2>::from_xy_yaw(5.3, 6.1, 0.4);
    let source = view(&map, &truth, 8.0);
    // The prior: 1.5 m and 0.2 rad off, as drift leaves a wide candidate.
    let prior = Rigid::<2>::from_xy_yaw(6.8, 5.1, 0.6);
    let params = wide_params();
    let found = search_around(&map, &source, &prior, &params, f64::NEG_INFINITY).1;
    let best = found.expect("a pose in the window");
    assert!((best.pose.x - 5.3).abs() < 0.15 && (best.pose.y - 6.1).abs() < 0.15);
    // A different building: the view of a long corridor with rooms on one side.
    let elsewhere_map = office(1, 12.0);
    let other = view(&elsewhere_map, &Rigid::<2>::from_xy_yaw(2.0, 6.0, 0.0), 8.0);
    let mut group = c.benchmark_group("wide search");
    group.bench_function("match, no floor", |b| {
        b.iter(|| search_around(&map, &source, &prior, &params, f64::NEG_INFINITY))
    });
    group.bench_function("match, floor 0.5", |b| {
        b.iter(|| search_around(&map, &source, &prior, &params, 0.5))
    });
    group.bench_function("different place, no floor", |b| {
        b.iter(|| search_around(&map, &other, &prior, &params, f64::NEG_INFINITY))
    });
    group.bench_function("different place, floor 0.5", |b| {
        b.iter(|| search_around(&map, &other, &prior, &params, 0.5))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = correlative
}
criterion_main!(benches);
