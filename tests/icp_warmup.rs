//! The ECE 276A ICP warm-up on the real Kinect clouds: every view must align to its model.

mod common;

use gridslam::dataset::clouds::read_cloud;
use gridslam::pipeline::icp_warmup::{WarmupParams, align_model_to_cloud};
use std::process::Command;

#[test]
fn all_eight_real_clouds_align_to_their_models() {
    for object in ["drill", "liq_container"] {
        let model = read_cloud(&common::real_data(&format!(
            "ece276a/icp_warm_up/{object}/model.mat"
        )))
        .unwrap();
        for view in 0..4 {
            let cloud = read_cloud(&common::real_data(&format!(
                "ece276a/icp_warm_up/{object}/{view}.npy"
            )))
            .unwrap();
            let w = align_model_to_cloud(&model, &cloud, 36, &WarmupParams::default());
            let r = &w.report;
            assert!(
                r.median_cloud_to_model_m <= 0.015,
                "{object} {view}: median {} m",
                r.median_cloud_to_model_m
            );
            assert!(
                r.inlier_fraction >= 0.5,
                "{object} {view}: inliers {}",
                r.inlier_fraction
            );
            let rot = w.t_cloud_model.rotation;
            assert!((rot.transpose() * rot - nalgebra::Matrix3::identity()).norm() < 1e-9);
            assert!((rot.determinant() - 1.0).abs() < 1e-9);
        }
    }
}

#[test]
fn model_is_read_in_metres() {
    // Mdata is stored in millimetres; the drill is about 16 cm × 12 cm × 19 cm.
    let model = read_cloud(&common::real_data("ece276a/icp_warm_up/drill/model.mat")).unwrap();
    assert_eq!(model.len(), 14298);
    let extent = |axis: usize| {
        let v: Vec<f64> = model.iter().map(|p| p[axis]).collect();
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!((extent(2) - 0.1879).abs() < 1e-3, "{}", extent(2));
}

#[test]
fn cli_prints_the_json_contract_and_writes_views() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("views");
    let output = Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(["icp", "--yaw-grid", "12", "--json", "--out"])
        .arg(&dir)
        .arg(common::real_data("ece276a/icp_warm_up/drill/model.mat"))
        .arg(common::real_data("ece276a/icp_warm_up/drill/1.npy"))
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    for key in [
        "rotation",
        "translation",
        "inlier_rmse_m",
        "inlier_fraction",
        "iterations",
        "median_cloud_to_model_m",
    ] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
    assert!(v["median_cloud_to_model_m"].as_f64().unwrap() <= 0.015);
    let png = image::open(dir.join("icp_views.png")).unwrap();
    assert_eq!((png.width(), png.height()), (1200, 400));
}

#[test]
fn bad_clouds_give_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.npy");
    let bad_shape = dir.path().join("shape.npy");
    std::fs::write(&bad_shape, npy_f64(&[4, 2], &[0.0; 8])).unwrap();
    let garbage = dir.path().join("model.mat");
    std::fs::write(&garbage, b"MATLAB 5.0 MAT-file, truncated").unwrap();
    for (path, needle) in [
        (&missing, "nope.npy"),
        (&bad_shape, "expected (N, 3)"),
        (&garbage, "MAT-file"),
    ] {
        let output = Command::new(env!("CARGO_BIN_EXE_gridslam"))
            .arg("icp")
            .arg(path)
            .arg(path)
            .output()
            .unwrap();
        assert!(!output.status.success());
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(needle), "{stderr}");
    }
}

/// A minimal .npy v1.0 file of little-endian float64 in C order.
fn npy_f64(shape: &[usize], values: &[f64]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let mut header = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': ({},), }}",
        dims.join(", ")
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((header.len() as u16).to_le_bytes());
    bytes.extend(header.as_bytes());
    for v in values {
        bytes.extend(v.to_le_bytes());
    }
    bytes
}
