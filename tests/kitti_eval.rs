//! The official KITTI odometry metric on synthetic trajectories with analytic answers.

use gridslam::eval::kitti::{SEGMENT_LENGTHS_M, SEGMENT_STEP_FRAMES, evaluate, odometry_metric};
use gridslam::geometry::Rigid3;
use nalgebra::Vector3;

/// Frame spacing (m): 100 m / 0.75 m is not an integer, so every segment end is unambiguous
/// (the devkit ends a segment at the first frame *beyond* the length).
const STEP_M: f64 = 0.75;

/// Frames needed past `first` for a segment longer than `length`: the first k with k·step > L.
fn segment_steps(length: f64) -> usize {
    (length / STEP_M).floor() as usize + 1
}

/// (number of segments, mean of f(steps, length)) over the devkit's segment enumeration for a
/// straight or constant-curvature trajectory of `n` frames spaced `STEP_M` apart.
fn expected_mean(n: usize, f: impl Fn(usize, f64) -> f64) -> (usize, f64) {
    let (mut count, mut sum) = (0, 0.0);
    for first in (0..n).step_by(SEGMENT_STEP_FRAMES) {
        for &length in &SEGMENT_LENGTHS_M {
            let steps = segment_steps(length);
            if first + steps < n {
                count += 1;
                sum += f(steps, length);
            }
        }
    }
    (count, sum / count as f64)
}

/// 1.2 km straight along x: long enough for all lengths.
fn straight(n: usize) -> Vec<Rigid3> {
    (0..n)
        .map(|i| {
            Rigid3::new(
                nalgebra::Matrix3::identity(),
                Vector3::new(i as f64 * STEP_M, 0.0, 0.0),
            )
        })
        .collect()
}

#[test]
fn constant_scale_error_gives_its_percentage() {
    let n = 1600;
    let gt = straight(n);
    let scale = 1.02;
    let est: Vec<Rigid3> = gt
        .iter()
        .map(|p| Rigid3::new(p.rotation, p.translation * scale))
        .collect();
    let metric = odometry_metric(&gt, &est).unwrap();
    // Error of a segment = |1 − s| · (actual GT length) = 0.02 · steps · 0.75 m.
    let (count, mean) = expected_mean(n, |steps, length| 0.02 * steps as f64 * STEP_M / length);
    assert_eq!(metric.segments, count);
    assert_eq!(metric.per_length.len(), 8, "all lengths present");
    assert!(
        (metric.t_rel_percent - 100.0 * mean).abs() < 1e-9,
        "{}",
        metric.t_rel_percent
    );
    // ~2 %: the segment overshoots its length by < 1 step.
    assert!((metric.t_rel_percent - 2.0).abs() < 0.02);
    assert!(metric.r_rel_deg_per_100m.abs() < 1e-9);
}

#[test]
fn constant_yaw_drift_gives_its_rate() {
    // Ground truth straight; the estimate integrates the same steps with an extra yaw of
    // `drift` rad per step, so a segment of k steps is off by exactly k·drift in rotation.
    let n = 1600;
    let gt = straight(n);
    let drift = 1e-4;
    let step = Rigid3::from_yaw_translation(drift, Vector3::new(STEP_M, 0.0, 0.0));
    let mut est = vec![Rigid3::identity()];
    for _ in 1..n {
        let next = *est.last().unwrap() * step;
        est.push(next);
    }
    let metric = odometry_metric(&gt, &est).unwrap();
    let (count, mean) = expected_mean(n, |steps, length| steps as f64 * drift / length);
    assert_eq!(metric.segments, count);
    let expected_deg_per_100m = mean.to_degrees() * 100.0;
    assert!((metric.r_rel_deg_per_100m - expected_deg_per_100m).abs() < 1e-7);
    // ≈ 1e-4 rad per 0.75 m = 0.764 deg / 100 m.
    assert!((metric.r_rel_deg_per_100m - (drift / STEP_M).to_degrees() * 100.0).abs() < 0.01);
}

#[test]
fn scale_error_on_a_circle_uses_chords() {
    // On a circle of radius ρ with the heading along the tangent, scaling positions by s about
    // the centre leaves a segment error of |1 − s| · chord, chord = 2ρ sin(arc / 2ρ).
    let n = 1500;
    let radius = 200.0;
    let pose = |i: usize, s: f64| {
        let theta = i as f64 * STEP_M / radius;
        Rigid3::from_yaw_translation(
            theta + std::f64::consts::FRAC_PI_2,
            Vector3::new(radius * theta.cos(), radius * theta.sin(), 0.0) * s,
        )
    };
    let gt: Vec<Rigid3> = (0..n).map(|i| pose(i, 1.0)).collect();
    let est: Vec<Rigid3> = (0..n).map(|i| pose(i, 0.97)).collect();
    let metric = odometry_metric(&gt, &est).unwrap();
    // The devkit measures distance along the chords between frames: per-step chord.
    let step_chord = 2.0 * radius * (STEP_M / (2.0 * radius)).sin();
    let steps_for = |length: f64| (length / step_chord).floor() as usize + 1;
    let (mut count, mut sum) = (0, 0.0);
    for first in (0..n).step_by(SEGMENT_STEP_FRAMES) {
        for &length in &SEGMENT_LENGTHS_M {
            let steps = steps_for(length);
            if first + steps < n {
                let chord = 2.0 * radius * (steps as f64 * STEP_M / (2.0 * radius)).sin();
                count += 1;
                sum += 0.03 * chord / length;
            }
        }
    }
    assert_eq!(metric.segments, count);
    assert!((metric.t_rel_percent - 100.0 * sum / count as f64).abs() < 1e-9);
    // Rotations agree exactly; acos near 1 resolves angles only to ~1e-8 rad (as the devkit).
    assert!(metric.r_rel_deg_per_100m.abs() < 1e-5);
}

#[test]
fn short_runs_have_no_official_metric_but_frame_errors() {
    let gt = straight(100); // 74 m
    let est: Vec<Rigid3> = gt
        .iter()
        .map(|p| Rigid3::new(p.rotation, p.translation * 1.1))
        .collect();
    assert!(odometry_metric(&gt, &est).is_none());
    let report = evaluate(&gt, &est).unwrap();
    assert!(report.t_rel_percent.is_none() && report.segments == 0);
    // Every step is 10 % too long: 0.075 m per frame, end drift 10 % of 74.25 m.
    assert!((report.rpe_trans_mean_m - 0.075).abs() < 1e-12);
    assert!((report.rpe_trans_mean_percent - 10.0).abs() < 1e-9);
    assert!((report.drift_percent - 10.0).abs() < 1e-9);
    assert!(evaluate(&gt, &est[..50]).is_err());
}

#[test]
fn cli_prints_the_metric_as_json() {
    let dir = tempfile::tempdir().unwrap();
    let gt = straight(1600);
    let est: Vec<Rigid3> = gt
        .iter()
        .map(|p| Rigid3::new(p.rotation, p.translation * 1.02))
        .collect();
    let (gt_path, est_path) = (dir.path().join("gt.txt"), dir.path().join("est.txt"));
    gridslam::dataset::kitti::write_poses(&gt_path, &gt).unwrap();
    gridslam::dataset::kitti::write_poses(&est_path, &est).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args([
            "eval",
            "kitti",
            gt_path.to_str().unwrap(),
            est_path.to_str().unwrap(),
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let expected = odometry_metric(&gt, &est).unwrap();
    // Written with 9 decimals: agrees to ~1e-9 relative.
    assert!((json["t_rel_percent"].as_f64().unwrap() - expected.t_rel_percent).abs() < 1e-6);
    assert!(json["r_rel_deg_per_100m"].as_f64().unwrap().abs() < 1e-6);
    assert_eq!(json["frames"], 1600);
}
