//! `gridslam demo` end to end: simulate, run, evaluate against the simulator's ground truth
//! (issue #4's done criteria). Needs no external data.

use std::process::Command;

#[test]
fn demo_meets_its_ground_truth_targets() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let o = Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(["demo", "--json", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let num = |k: &str| {
        v[k].as_f64()
            .unwrap_or_else(|| panic!("{k} missing in {v}"))
    };
    assert!(num("ate_optimized_m") <= 0.05, "{v}");
    assert!(num("ate_icp_m") < num("ate_odometry_m"), "{v}");
    assert!(num("iou_occupied") >= 0.8, "{v}");
    assert!(num("iou_free") >= 0.9, "{v}");
    // The checker tiles differ by 100+ per channel: an error this small needs the pattern.
    assert!(num("texture_error") <= 10.0, "{v}");
    for f in [
        "run/map_optimized.png",
        "run/texture_optimized.png",
        "run/trajectories.png",
        "dataset/groundtruth/occupancy.png",
        "dataset/groundtruth/texture.png",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
}
