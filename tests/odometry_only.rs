//! An ECE 276A folder without `Hokuyo{N}.npz` (the shared course data: encoders, IMU and Kinect
//! stamps only) runs odometry only, with one warning line per index.

mod common;

use gridslam::base::tum::read_tum;
use gridslam::dataset::ece276a;
use std::process::Command;

#[test]
fn shared_ece276a_data_runs_odometry_only() {
    let root = common::real_data("ece276a");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .arg("run")
        .arg(&root)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let warnings: Vec<&str> = stderr.lines().collect();
    assert_eq!(warnings.len(), 2, "{stderr}");
    for (line, n) in warnings.iter().zip([20, 21]) {
        assert!(
            line.starts_with("warning: ")
                && line.contains(&format!("Hokuyo{n}.npz: missing: odometry only")),
            "{line}"
        );
    }
    for n in [20u32, 21] {
        let run = out.join(n.to_string());
        for f in ["trajectory_odometry.tum", "trajectories.png", "report.json"] {
            assert!(run.join(f).is_file(), "{n}: missing {f}");
        }
        assert!(!run.join("map_icp.png").exists());
        let encoders = ece276a::read_encoders(&ece276a::encoders_path(&root, n)).unwrap();
        let track = read_tum(&run.join("trajectory_odometry.tum")).unwrap();
        assert_eq!(track.len(), encoders.time_stamps.len());
        assert_eq!(track[0].time_s, encoders.time_stamps[0]);
        // The same trajectory as the library's odometry, and the robot really drove.
        let imu = ece276a::read_imu(&ece276a::imu_path(&root, n)).unwrap();
        let expected =
            gridslam::odometry::wheel_imu_trajectory(&encoders, &imu, &Default::default()).unwrap();
        let last = track.last().unwrap().pose.to_rigid2();
        let want = expected.poses.last().unwrap();
        assert!((last.translation - want.translation).norm() < 1e-6, "{n}");
        let path_m: f64 = track
            .windows(2)
            .map(|w| (w[1].pose.translation - w[0].pose.translation).norm())
            .sum();
        println!("ece276a {n}: {} poses, path {path_m:.1} m", track.len());
        assert!(path_m > 10.0, "{n}: path {path_m} m");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(report["odometry_only"], true);
        assert_eq!(report["scans"], 0);
        assert_eq!(report["encoder_readings"], encoders.time_stamps.len());
    }
}

/// With the Kinect images there (a simulated recording whose Hokuyo file is removed), the
/// odometry-only run also paints the floor texture along the odometry.
#[test]
fn kinect_images_give_a_texture_along_the_odometry() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let gridslam = |args: &[&std::ffi::OsStr]| {
        let o = Command::new(env!("CARGO_BIN_EXE_gridslam"))
            .args(args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        o
    };
    gridslam(&[
        "simulate".as_ref(),
        "--out".as_ref(),
        sim.as_os_str(),
        "--duration".as_ref(),
        "10".as_ref(),
    ]);
    std::fs::remove_file(sim.join("data/Hokuyo20.npz")).unwrap();
    let out = dir.path().join("out");
    let o = gridslam(&[
        "run".as_ref(),
        sim.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert_eq!(String::from_utf8_lossy(&o.stderr).lines().count(), 1);
    let png = image::open(out.join("20/texture_odometry.png"))
        .unwrap()
        .to_rgb8();
    // Painted cells are coloured; the rest of the grid is white.
    let painted = png.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    assert!(painted > 1000, "{painted} painted pixels");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("20/report.json")).unwrap())
            .unwrap();
    assert!(report["texture_frames"].as_u64().unwrap() > 100);
}
