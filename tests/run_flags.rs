//! `gridslam run` flags that do not apply to the input are errors, not silently ignored.

mod common;

use std::process::Command;

#[test]
fn dataset_index_on_a_log_or_bag_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    for input in [
        common::real_data("carmen/radish_slamevaluation/aces.clf.bz2"),
        common::real_data("rosbag/intel_ros1.bag"),
    ] {
        let out = dir.path().join("out");
        let o = Command::new(env!("CARGO_BIN_EXE_gridslam"))
            .arg("run")
            .arg(&input)
            .args([
                "--out".as_ref(),
                out.as_os_str(),
                "--dataset".as_ref(),
                "3".as_ref(),
            ])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains("--dataset N applies to ECE 276A folders only"),
            "{stderr}"
        );
        assert!(stderr.contains(&*input.to_string_lossy()), "{stderr}");
        assert!(!out.exists());
    }
}
