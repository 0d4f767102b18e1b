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

/// The end of a run on a pipe: no progress drawing, one summary line per dataset naming the
/// folder the files are in (an ECE 276A run writes into `OUT/N/`); `--quiet` prints nothing.
#[test]
fn a_run_ends_with_a_summary_naming_the_folder_it_wrote() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("sim");
    let simulated = Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(["simulate", "--duration", "20", "--out"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(simulated.status.success(), "{simulated:?}");
    let out = dir.path().join("run");
    let o = Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .arg("run")
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(!stderr.contains('\r') && !stderr.contains("[="), "{stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("20/report.json")).unwrap()).unwrap();
    let scans = report["scans"].as_u64().unwrap();
    let line = lines[0];
    assert!(line.starts_with("ece276a-20: "), "{line}");
    assert!(line.contains(&format!("{scans} scans")), "{line}");
    assert!(line.contains("ICP fallbacks"), "{line}");
    assert!(
        line.contains("accepted /") && line.contains("tried"),
        "{line}"
    );
    assert!(line.contains("matching "), "{line}");
    let folder = out.join("20");
    assert!(
        line.ends_with(&format!("wrote {}", folder.display())),
        "{line}"
    );

    let quiet = Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .arg("run")
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(quiet.status.success());
    // Only the replacement notice of the --out rule.
    let quiet_err = String::from_utf8_lossy(&quiet.stderr);
    assert!(
        quiet_err
            .lines()
            .all(|l| l.starts_with("replaced the earlier gridslam output")),
        "{quiet_err}"
    );
}
