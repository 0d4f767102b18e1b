//! `gridslam eval ate` with a GMapping-corrected CARMEN log as ground truth (issue #13, item 1):
//! the command line gives the number the library gives, on real runs of the raw logs.

mod common;

use gridslam::base::tum::read_tum;
use gridslam::dataset::carmen::read_log;
use gridslam::eval::ate::{AteParams, evaluate_with};
use gridslam::eval::ground_truth::EXACT_STAMP_S;
use gridslam::eval::reference::restamp_corrected;
use std::ffi::OsStr;
use std::path::Path;
use std::process::{Command, Output};

fn gridslam(args: &[&OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(args)
        .output()
        .unwrap()
}

fn run_slam(log: &Path, out: &Path) {
    let o = gridslam(&[
        "run".as_ref(),
        log.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `gridslam eval ate GT EST [--raw RAW] --json`.
fn eval_ate(gt: &Path, est: &Path, raw: Option<&Path>) -> Output {
    let mut args: Vec<&OsStr> = vec![
        "eval".as_ref(),
        "ate".as_ref(),
        gt.as_os_str(),
        est.as_os_str(),
        "--json".as_ref(),
    ];
    if let Some(raw) = raw {
        args.extend(["--raw".as_ref(), raw.as_os_str()]);
    }
    gridslam(&args)
}

fn json_of(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Runs SLAM on the raw log, scores the optimised trajectory through the command line and
/// through the library, and returns (CLI ATE, matched pairs).
fn cli_equals_library(raw_name: &str, corrected_name: &str, corrected_scans: u64) -> f64 {
    let raw = common::real_data(&format!("carmen/radish_slamevaluation/{raw_name}"));
    let corrected = common::real_data(&format!("carmen/corrected_stachniss/{corrected_name}"));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    run_slam(&raw, &out);
    let est_path = out.join("trajectory_optimized.tum");
    let cli = json_of(&eval_ate(&corrected, &est_path, Some(&raw)));

    let reference = restamp_corrected(
        &read_log(&raw, true).unwrap(),
        &read_log(&corrected, true).unwrap(),
    );
    let library = evaluate_with(
        &reference,
        &read_tum(&est_path).unwrap(),
        &AteParams {
            max_time_diff_s: EXACT_STAMP_S,
        },
    );
    // Every corrected scan matched to its raw original and paired with its estimate.
    assert_eq!(cli["matched"], corrected_scans, "{cli}");
    assert_eq!(library.matched as u64, corrected_scans);
    let cli_ate = cli["ate_rmse_m"].as_f64().unwrap();
    assert_eq!(cli_ate, library.ate_rmse_m, "CLI and library differ");
    cli_ate
}

#[test]
fn intel_corrected_log_scores_the_run() {
    let ate = cli_equals_library("intel.clf.bz2", "intel-corrected.log.gz", 910);
    // As tests/run2d.rs asserts for the optimised Intel trajectory.
    assert!(ate < 0.2, "optimised Intel {ate} m from GMapping");
}

#[test]
fn csail_corrected_log_with_absolute_stamps_scores_the_run() {
    // MIT CSAIL's corrected stamps are `1.13486e+09` for hundreds of scans: only the ranges
    // can find the raw scans.
    let ate = cli_equals_library("mit-csail.clf.bz2", "csail-corrected.log.gz", 406);
    // The defaults' optimised trajectory: 0.167 m (0.167-0.225 m under 0.2-2 % perturbations
    // of unrelated parameters, scripts/bench_perturbed.sh); 0.467 m before the retries'
    // gate was capped (`[matching.retry] gate_m`). Issue #13 asks for 0.15 m.
    assert!(ate < 0.3, "optimised MIT CSAIL {ate} m from GMapping");
}

#[test]
fn corrected_log_without_raw_says_raw_is_needed() {
    // Intel's corrected stamps decrease 4 times: unusable on their own.
    let corrected = common::real_data("carmen/corrected_stachniss/intel-corrected.log.gz");
    let dir = tempfile::tempdir().unwrap();
    let est = dir.path().join("est.tum");
    std::fs::write(&est, "976052857.3 0 0 0 0 0 0 1\n").unwrap();
    let o = eval_ate(&corrected, &est, None);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("intel-corrected.log.gz")
            && err.contains("--raw")
            && !err.contains("panicked"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(o.stdout.is_empty());
}

#[test]
fn corrected_log_at_its_own_increasing_stamps() {
    // ACES' corrected stamps increase: without --raw they are the pairing stamps. An estimate
    // that is the reference itself scores zero.
    let corrected = common::real_data("carmen/corrected_stachniss/aces-corrected.log.gz");
    let log = read_log(&corrected, false).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let est = dir.path().join("est.tum");
    let poses: Vec<_> = log
        .flaser
        .iter()
        .map(|m| {
            gridslam::geometry::Rigid2::from_xy_yaw(
                m.robot_pose[0],
                m.robot_pose[1],
                m.robot_pose[2],
            )
        })
        .collect();
    let stamps: Vec<f64> = log.flaser.iter().map(|m| m.ipc_timestamp).collect();
    gridslam::base::tum::write_tum_2d(&est, &stamps, &poses).unwrap();
    let report = json_of(&eval_ate(&corrected, &est, None));
    assert_eq!(report["matched"], 440);
    assert!(report["ate_rmse_m"].as_f64().unwrap() < 1e-6, "{report}");
}

#[test]
fn raw_log_of_another_building_is_refused() {
    let corrected = common::real_data("carmen/corrected_stachniss/aces-corrected.log.gz");
    let wrong_raw = common::real_data("carmen/radish_slamevaluation/mit-csail.clf.bz2");
    let dir = tempfile::tempdir().unwrap();
    let est = dir.path().join("est.tum");
    std::fs::write(&est, "1 0 0 0 0 0 0 1\n").unwrap();
    let o = eval_ate(&corrected, &est, Some(&wrong_raw));
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("mit-csail.clf.bz2") && err.contains("raw log"),
        "{err}"
    );
    assert!(o.stdout.is_empty());
}

#[test]
fn raw_with_a_tum_ground_truth_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let tum = dir.path().join("gt.tum");
    std::fs::write(&tum, "1 0 0 0 0 0 0 1\n").unwrap();
    let o = eval_ate(&tum, &tum, Some(&tum));
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("gt.tum") && err.contains("TUM"), "{err}");
}
