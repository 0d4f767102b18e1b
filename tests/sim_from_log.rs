//! `gridslam simulate --from-log` (issue #13, item 2): real scans of a corrected log with a
//! corrupted odometry and the reference as ground truth.

mod common;

use gridslam::base::tum::read_tum;
use gridslam::dataset::carmen::read_log;
use gridslam::geometry::wrap_angle;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Flags that switch every corruption off.
const NO_CORRUPTION: [&str; 12] = [
    "--turn-scale",
    "1",
    "--distance-scale",
    "1",
    "--curvature-per-m",
    "0",
    "--distance-noise-per-m",
    "0",
    "--turn-noise-per-rad",
    "0",
    "--turn-noise-per-m",
    "0",
];

fn corrected(building: &str) -> PathBuf {
    common::real_data(&format!(
        "carmen/corrected_stachniss/{building}-corrected.log.gz"
    ))
}

fn simulate(log: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<&OsStr> = vec![
        "simulate".as_ref(),
        "--from-log".as_ref(),
        log.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ];
    args.extend(extra.iter().map(OsStr::new));
    Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(args)
        .output()
        .unwrap()
}

fn simulate_ok(log: &Path, out: &Path, extra: &[&str]) {
    let o = simulate(log, out, extra);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Unwrapped headings (rad) of the FLASER odometry poses of `log.clf`.
fn odometry_headings(log: &Path) -> Vec<f64> {
    let poses: Vec<f64> = read_log(log, false)
        .unwrap()
        .flaser
        .iter()
        .map(|m| m.robot_pose[2])
        .collect();
    unwrap(&poses)
}

fn unwrap(angles: &[f64]) -> Vec<f64> {
    let mut out = vec![angles[0]];
    for w in angles.windows(2) {
        let last = out[out.len() - 1];
        out.push(last + wrap_angle(w[1] - w[0]));
    }
    out
}

#[test]
fn same_seed_same_bytes_other_seed_other_noise() {
    let log = corrected("seattle");
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        dir.path().join("a"),
        dir.path().join("b"),
        dir.path().join("c"),
    );
    simulate_ok(&log, &a, &["--seed", "7"]);
    simulate_ok(&log, &b, &["--seed", "7"]);
    simulate_ok(&log, &c, &["--seed", "8"]);
    for f in ["log.clf", "groundtruth.tum"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    assert_ne!(
        std::fs::read(a.join("log.clf")).unwrap(),
        std::fs::read(c.join("log.clf")).unwrap()
    );
    // The truth does not depend on the seed.
    assert_eq!(
        std::fs::read(a.join("groundtruth.tum")).unwrap(),
        std::fs::read(c.join("groundtruth.tum")).unwrap()
    );
}

/// Without corruption the odometry is the reference, the scans are the corrected log's, and
/// the two files share their stamps. `restamped`: whether the log's stamps are unusable.
fn round_trip(building: &str, restamped: bool) {
    let source = corrected(building);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim");
    simulate_ok(&source, &out, &NO_CORRUPTION);
    let original = read_log(&source, false).unwrap();
    let written = read_log(&out.join("log.clf"), true).unwrap();
    let truth = read_tum(&out.join("groundtruth.tum")).unwrap();
    assert_eq!(written.flaser.len(), original.flaser.len());
    assert_eq!(truth.len(), original.flaser.len());
    for (k, ((w, o), t)) in written
        .flaser
        .iter()
        .zip(&original.flaser)
        .zip(&truth)
        .enumerate()
    {
        assert_eq!(w.ranges, o.ranges, "scan {k}: ranges");
        // Print precision: 6 decimals in log.clf.
        for i in 0..3 {
            let tol = 2e-6;
            let angle = i == 2;
            let d = |a: f64, b: f64| if angle { wrap_angle(a - b) } else { a - b };
            assert!(
                d(w.robot_pose[i], o.robot_pose[i]).abs() < tol,
                "scan {k} odometry"
            );
            assert!(
                d(w.laser_pose[i], o.laser_pose[i]).abs() < tol,
                "scan {k} laser pose"
            );
        }
        let p = t.pose.to_rigid2();
        assert!((p.x() - o.robot_pose[0]).abs() < 1e-8 && (p.y() - o.robot_pose[1]).abs() < 1e-8);
        assert!(wrap_angle(p.yaw() - o.robot_pose[2]).abs() < 1e-8);
        assert_eq!(
            format!("{:.6}", t.time_s),
            format!("{:.6}", w.ipc_timestamp),
            "scan {k}"
        );
        let expected = if restamped { k as f64 } else { o.ipc_timestamp };
        assert!(
            (w.ipc_timestamp - expected).abs() < 1e-6,
            "scan {k}: {}",
            w.ipc_timestamp
        );
    }
    // gridslam run's loader reads it without repairing a stamp.
    assert_eq!(written.repaired_time_stamps, 0);
}

#[test]
fn round_trip_with_usable_stamps() {
    round_trip("seattle", false);
}

#[test]
fn round_trip_with_zero_stamps_restamped_in_file_order() {
    // orebro's stamps are all 0.
    round_trip("orebro", true);
}

#[test]
fn heading_error_grows_as_configured() {
    let source = corrected("freiburg-101");
    let dir = tempfile::tempdir().unwrap();
    let (exact, scaled, curved) = (
        dir.path().join("e"),
        dir.path().join("s"),
        dir.path().join("c"),
    );
    simulate_ok(&source, &exact, &NO_CORRUPTION);
    let mut flags = NO_CORRUPTION;
    flags[1] = "1.05";
    simulate_ok(&source, &scaled, &flags);
    let mut flags = NO_CORRUPTION;
    flags[5] = "0.02";
    simulate_ok(&source, &curved, &flags);

    let reference = odometry_headings(&exact.join("log.clf"));
    let turned: Vec<f64> = reference.iter().map(|h| h - reference[0]).collect();
    // Turn scale 1.05: the heading error is 5 % of the (signed) heading change.
    let scaled = odometry_headings(&scaled.join("log.clf"));
    for (k, (s, r)) in scaled.iter().zip(&reference).enumerate() {
        let expected = 0.05 * turned[k];
        assert!(
            (s - r - expected).abs() < 1e-4,
            "scan {k}: {} vs {expected}",
            s - r
        );
    }
    assert!(turned.iter().any(|t| t.abs() > 3.0), "freiburg-101 turns");
    // Curvature 0.02 rad/m: the heading error is 0.02 rad per metre driven.
    let log = read_log(&exact.join("log.clf"), false).unwrap();
    let mut driven_m = 0.0;
    let curved = odometry_headings(&curved.join("log.clf"));
    for k in 1..log.flaser.len() {
        let (a, b) = (log.flaser[k - 1].robot_pose, log.flaser[k].robot_pose);
        driven_m += (b[0] - a[0]).hypot(b[1] - a[1]);
        let error = curved[k] - reference[k];
        assert!(
            (error - 0.02 * driven_m).abs() < 1e-4,
            "scan {k}: {error} after {driven_m} m"
        );
    }
    assert!(driven_m > 50.0, "{driven_m} m");
}

#[test]
fn written_log_runs_and_slam_beats_its_odometry() {
    let source = corrected("freiburg-101");
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    simulate_ok(&source, &sim, &["--seed", "1"]);
    let out = dir.path().join("run");
    let o = Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args([
            "run".as_ref(),
            sim.join("log.clf").as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--quiet".as_ref(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let truth = read_tum(&sim.join("groundtruth.tum")).unwrap();
    let ate = |name: &str| {
        let est = read_tum(&out.join(name)).unwrap();
        let r = gridslam::eval::ate::evaluate(&truth, &est);
        assert_eq!(r.matched, truth.len());
        r.ate_rmse_m
    };
    let (odometry, optimized) = (
        ate("trajectory_odometry.tum"),
        ate("trajectory_optimized.tum"),
    );
    // The default corruption is visible, and SLAM removes most of it.
    assert!(odometry > 1.0, "odometry {odometry} m");
    assert!(
        optimized < 0.5 * odometry,
        "optimised {optimized} m, odometry {odometry} m"
    );
}

#[test]
fn bad_input_one_line_error_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let not_a_log = dir.path().join("notes.txt");
    std::fs::write(&not_a_log, "hello\n").unwrap();
    let out = dir.path().join("out");
    let o = simulate(&not_a_log, &out, &[]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("notes.txt") && err.contains("FLASER"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!out.exists());

    let o = simulate(&corrected("orebro"), &out, &["--turn-scale", "0"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("turn_scale"), "{err}");
    assert!(!out.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "only notes.txt"
    );
}
