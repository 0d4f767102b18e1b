//! Real KITTI scans (shared dataset): accuracy against ground truth, outputs, determinism.
//!
//! Reference numbers: kiss-icp 1.3.0 (default KITTI config, deskew off) measured on the same
//! frames with scripts/bench_kitti_kissicp.py: mean per-frame translation error 0.0440 m on
//! 00 frames 10–15 and 0.0621 m on 01 frames 0–9. These tests fail if we do worse.

mod common;

use gridslam::dataset::kitti::{FrameRange, read_poses};
use gridslam::outputs::ply::read_ply_binary;
use gridslam::pipeline::kitti::{KittiRunOptions, run_sequence};
use std::path::Path;
use std::process::Command;

const KISS_ICP_00_10_15_M: f64 = 0.0440;
const KISS_ICP_01_0_9_M: f64 = 0.0621;

fn options(seq: &str, frames: &str) -> KittiRunOptions {
    KittiRunOptions {
        frames: Some(frames.parse::<FrameRange>().unwrap()),
        gt: Some(common::real_data(&format!("kitti/poses/{seq}.txt"))),
        ..KittiRunOptions::default()
    }
}

#[test]
fn sequence_00_frames_10_to_15_beats_kiss_icp() {
    let seq = common::real_data("kitti/sequences/00");
    let run = run_sequence(&seq, &options("00", "10..=15")).unwrap();
    assert_eq!(run.frames, (10..16).collect::<Vec<_>>());
    let eval = run.evaluation.as_ref().unwrap();
    assert_eq!(eval.run.pairs, 5);
    // The ground truth moves 0.86 m per frame here (a check of the cam0 → Velodyne conversion).
    for e in &eval.frame_errors {
        assert!((e.gt_step_m - 0.86).abs() < 0.01, "{}", e.gt_step_m);
    }
    assert!(
        eval.run.rpe_trans_mean_m <= KISS_ICP_00_10_15_M,
        "{} m",
        eval.run.rpe_trans_mean_m
    );
    assert!(
        eval.run.rpe_rot_mean_deg < 0.15,
        "{} deg",
        eval.run.rpe_rot_mean_deg
    );
    assert!(
        eval.official.is_none(),
        "4 m is far shorter than a 100 m segment"
    );
    assert_eq!(
        run.stats.iter().filter(|s| s.registration.fallback).count(),
        0
    );
    assert!(
        run.tr.is_some(),
        "calib.txt is found in the sequence folder"
    );
}

#[test]
fn sequence_01_frames_0_to_9_beats_kiss_icp() {
    let seq = common::real_data("kitti/sequences/01");
    let run = run_sequence(&seq, &options("01", "0..10")).unwrap();
    let eval = run.evaluation.as_ref().unwrap();
    assert_eq!(eval.run.pairs, 9);
    assert!(
        eval.run.rpe_trans_mean_m <= KISS_ICP_01_0_9_M,
        "{} m",
        eval.run.rpe_trans_mean_m
    );
    assert!(eval.run.drift_percent < 3.0, "{} %", eval.run.drift_percent);
}

#[test]
fn vertical_correction_can_be_turned_off() {
    let seq = common::real_data("kitti/sequences/00");
    let mut opts = options("00", "10..13");
    let on = run_sequence(&seq, &opts).unwrap();
    opts.config.vertical_correction = false;
    let off = run_sequence(&seq, &opts).unwrap();
    assert_ne!(on.poses_velo[2], off.poses_velo[2]);
    // Both still register: the correction is a refinement, not a rescue.
    let off_eval = off.evaluation.unwrap();
    assert!(
        off_eval.run.rpe_trans_mean_m < 0.2,
        "{}",
        off_eval.run.rpe_trans_mean_m
    );
}

fn run_cli(seq: &Path, gt: &Path, out: &Path) -> serde_json::Value {
    let result = Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(["kitti", seq.to_str().unwrap(), "--gt", gt.to_str().unwrap()])
        .args([
            "--frames",
            "10..16",
            "--json",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let stdout = String::from_utf8(result.stdout).unwrap();
    assert_eq!(
        stdout.trim_end().lines().count(),
        1,
        "one JSON object: {stdout}"
    );
    serde_json::from_str(&stdout).unwrap()
}

#[test]
fn cli_writes_all_outputs_deterministically() {
    let seq = common::real_data("kitti/sequences/00");
    let gt = common::real_data("kitti/poses/00.txt");
    let dir = tempfile::tempdir().unwrap();
    let (out_a, out_b) = (dir.path().join("a"), dir.path().join("b"));
    let json = run_cli(&seq, &gt, &out_a);
    run_cli(&seq, &gt, &out_b);
    for key in [
        "frames",
        "seconds_per_frame",
        "rpe_trans_mean_m",
        "rpe_rot_mean_deg",
        "drift_percent",
    ] {
        assert!(json.get(key).is_some(), "{key} missing from {json}");
    }
    assert!(json.get("t_rel_percent").is_none(), "not computable on 4 m");
    assert_eq!(json["frames"], 6);

    // Same input, same output, bit for bit (timings live only in report.json).
    for file in ["poses.txt", "trajectory.tum", "map.ply", "map_bev.png"] {
        let a = std::fs::read(out_a.join(file)).unwrap();
        assert_eq!(
            a,
            std::fs::read(out_b.join(file)).unwrap(),
            "{file} differs"
        );
    }

    // poses.txt: 6 cam0 poses, the first the identity.
    let poses = read_poses(&out_a.join("poses.txt")).unwrap();
    assert_eq!(poses.len(), 6);
    assert!(poses[0].translation.norm() < 1e-12);
    // Against the ground-truth lines 10..16: rotation errors do not depend on the frame the
    // poses are expressed in, so `eval`'s cam0 number equals the pipeline's Velodyne one.
    let gt_all = read_poses(&gt).unwrap();
    let report = gridslam::eval::kitti::evaluate(&gt_all[10..16], &poses).unwrap();
    let pipeline_rot = json["rpe_rot_mean_deg"].as_f64().unwrap();
    assert!((report.rpe_rot_mean_deg - pipeline_rot).abs() < 1e-4);
    // ... and translation errors agree to the lever arm (cm level).
    assert!((report.rpe_trans_mean_m - json["rpe_trans_mean_m"].as_f64().unwrap()).abs() < 0.02);

    // TUM: 6 lines with times from times.txt.
    let tum = gridslam::base::tum::read_tum(&out_a.join("trajectory.tum")).unwrap();
    assert_eq!(tum.len(), 6);
    assert!((tum[1].time_s - tum[0].time_s - 0.1036).abs() < 0.002);

    // PLY: a few thousand points around the trajectory; PNG decodes.
    let map = read_ply_binary(&out_a.join("map.ply")).unwrap();
    assert!(map.len() > 10_000, "{} map points", map.len());
    assert!(map.iter().all(|p| p.norm() < 110.0));
    let png = image::open(out_a.join("map_bev.png")).unwrap();
    assert!(png.width() > 100 && png.height() > 100);

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_a.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["per_frame"].as_array().unwrap().len(), 6);
    assert_eq!(report["summary"]["non_finite_points_dropped"], 0);
    assert!(report["summary"]["seconds_per_frame"].as_f64().unwrap() > 0.0);
}
