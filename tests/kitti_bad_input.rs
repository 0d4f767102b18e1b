//! Bad KITTI input gives a one-line error naming the file and the problem, never a panic; and
//! non-finite points are dropped and counted.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

/// The common tiny sequence (`n` scans, calib) plus identity poses beside it.
fn write_sequence(dir: &Path, n: usize) -> PathBuf {
    let seq = common::write_kitti_sequence(dir, n);
    let identity = "1 0 0 0 0 1 0 0 0 0 1 0\n";
    std::fs::write(dir.join("poses.txt"), identity.repeat(n)).unwrap();
    seq
}

/// Runs the binary; returns (exit success, stdout, stderr).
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

/// Asserts a failed run with one error line that mentions every word of `needles`.
fn assert_one_line_error(args: &[&str], needles: &[&str]) {
    let (ok, _, stderr) = gridslam(args);
    assert!(!ok, "the run should fail: {args:?}");
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    assert_eq!(
        stderr.trim_end().lines().count(),
        1,
        "not one line: {stderr}"
    );
    for needle in needles {
        assert!(stderr.contains(needle), "{needle:?} missing from: {stderr}");
    }
}

#[test]
fn bin_size_not_multiple_of_16() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 3);
    let bad = seq.join("velodyne/000001.bin");
    let mut bytes = std::fs::read(&bad).unwrap();
    bytes.extend_from_slice(&[0u8; 5]);
    std::fs::write(&bad, bytes).unwrap();
    let out = dir.path().join("out");
    assert_one_line_error(
        &[
            "kitti",
            seq.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &["000001.bin", "multiple of 16"],
    );
    // A failed run leaves no output folder behind.
    assert!(!out.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        2,
        "only seq and poses.txt"
    );
}

#[test]
fn empty_velodyne_folder() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    std::fs::create_dir_all(seq.join("velodyne")).unwrap();
    assert_one_line_error(
        &["kitti", seq.to_str().unwrap()],
        &["velodyne", "no .bin scans"],
    );
}

#[test]
fn missing_velodyne_folder() {
    let dir = tempfile::tempdir().unwrap();
    assert_one_line_error(&["kitti", dir.path().to_str().unwrap()], &["velodyne"]);
}

#[test]
fn poses_with_wrong_column_count() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 3);
    let poses = dir.path().join("poses.txt");
    std::fs::write(
        &poses,
        "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n1 0 0 0 0 1 0 0 0 0 1 0\n",
    )
    .unwrap();
    assert_one_line_error(
        &[
            "kitti",
            seq.to_str().unwrap(),
            "--gt",
            poses.to_str().unwrap(),
        ],
        &["poses.txt", "line 2", "expected 12 values", "found 11"],
    );
    // The same check guards `eval kitti`.
    assert_one_line_error(
        &[
            "eval",
            "kitti",
            poses.to_str().unwrap(),
            poses.to_str().unwrap(),
        ],
        &["poses.txt", "line 2", "found 11"],
    );
}

#[test]
fn calib_without_tr_line() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 3);
    let calib = seq.join("calib.txt");
    std::fs::write(&calib, "P0: 1 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
    // Explicit --calib and the SEQ_DIR/calib.txt default both fail.
    assert_one_line_error(
        &[
            "kitti",
            seq.to_str().unwrap(),
            "--calib",
            calib.to_str().unwrap(),
        ],
        &["calib.txt", "Tr:"],
    );
    assert_one_line_error(&["kitti", seq.to_str().unwrap()], &["calib.txt", "Tr:"]);
}

#[test]
fn ground_truth_shorter_than_the_frames() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 4);
    let poses = dir.path().join("poses.txt");
    std::fs::write(&poses, "1 0 0 0 0 1 0 0 0 0 1 0\n".repeat(2)).unwrap();
    assert_one_line_error(
        &[
            "kitti",
            seq.to_str().unwrap(),
            "--gt",
            poses.to_str().unwrap(),
        ],
        &["poses.txt", "2 poses", "frame 3"],
    );
}

#[test]
fn frames_outside_the_scans() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 3);
    assert_one_line_error(
        &["kitti", seq.to_str().unwrap(), "--frames", "1..5"],
        &["000003.bin", "missing"],
    );
    // A malformed range is an argument error: clap's first line says why (it adds a usage hint).
    let (ok, _, stderr) = gridslam(&["kitti", seq.to_str().unwrap(), "--frames", "2..1"]);
    assert!(!ok && !stderr.contains("panicked"));
    assert!(
        stderr
            .lines()
            .next()
            .unwrap()
            .contains("the range is empty"),
        "{stderr}"
    );
}

#[test]
fn non_finite_points_are_dropped_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), 3);
    // Overwrite points 0 and 5 of frame 2 with NaN / inf coordinates.
    let path = seq.join("velodyne/000002.bin");
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[0..4].copy_from_slice(&f32::NAN.to_le_bytes());
    bytes[5 * 16 + 8..5 * 16 + 12].copy_from_slice(&f32::INFINITY.to_le_bytes());
    std::fs::write(&path, bytes).unwrap();
    let out = dir.path().join("out");
    let (ok, stdout, stderr) = gridslam(&[
        "kitti",
        seq.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let summary: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(summary["non_finite_points_dropped"], 2);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["summary"]["non_finite_points_dropped"], 2);
    let per_frame = report["per_frame"].as_array().unwrap();
    assert_eq!(per_frame[2]["non_finite_dropped"], 2);
    assert_eq!(per_frame[2]["points"], 1998);
    assert_eq!(per_frame[1]["non_finite_dropped"], 0);
}
