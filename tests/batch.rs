//! `gridslam batch` end to end: a folder with the shared CARMEN logs (and references beside
//! them), the ROS bags of the same logs and one corrupt log. Every good input is run, the
//! corrupt one is reported, the exit code is 1, and a second call skips the finished inputs.

mod common;

use std::os::unix::fs::symlink;
use std::path::Path;
use std::process::{Command, Output};

fn batch(dir: &Path, out: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .arg("batch")
        .arg(dir)
        .arg("--out")
        .arg(out)
        .args(["--jobs", "2"])
        .args(extra)
        .output()
        .unwrap()
}

/// The summary.csv rows as (column → cell) maps, by input.
fn read_summary(
    out: &Path,
) -> std::collections::BTreeMap<String, std::collections::BTreeMap<String, String>> {
    let text = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header, gridslam::pipeline::batch::COLUMNS);
    lines
        .map(|line| {
            let cells = split_csv(line);
            assert_eq!(cells.len(), header.len(), "{line}");
            let row: std::collections::BTreeMap<String, String> =
                header.iter().map(|h| h.to_string()).zip(cells).collect();
            (row["input"].clone(), row)
        })
        .collect()
}

/// Splits one CSV line (quoted cells may hold commas and doubled quotes).
fn split_csv(line: &str) -> Vec<String> {
    let mut cells = vec![String::new()];
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                chars.next();
                cells.last_mut().unwrap().push('"');
            }
            ('"', _) => quoted = !quoted,
            (',', false) => cells.push(String::new()),
            _ => cells.last_mut().unwrap().push(c),
        }
    }
    cells
}

fn num(row: &std::collections::BTreeMap<String, String>, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|_| panic!("{key} = {:?}", row[key]))
}

#[test]
fn batch_runs_every_good_input_and_reports_the_corrupt_one() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("logs");
    std::fs::create_dir(&input).unwrap();
    let link = |relative: &str, name: &str| {
        symlink(common::real_data(relative), input.join(name)).unwrap()
    };
    let radish = "carmen/radish_slamevaluation";
    link(&format!("{radish}/aces.clf.bz2"), "aces.clf.bz2");
    link(&format!("{radish}/aces.relations"), "aces.relations");
    link(&format!("{radish}/intel.clf.bz2"), "intel.clf.bz2");
    link(
        "carmen/corrected_stachniss/intel-corrected.log.gz",
        "intel-corrected.log.gz",
    );
    link(&format!("{radish}/mit-csail.clf.bz2"), "mit-csail.clf.bz2");
    std::fs::create_dir(input.join("bags")).unwrap();
    link("rosbag/aces_ros2_mcap", "bags/aces_ros2_mcap");
    link(
        &format!("{radish}/aces.relations"),
        "bags/aces_ros2_mcap.relations",
    );
    link("rosbag/aces_ros2_sqlite3", "bags/aces_ros2_sqlite3");
    link("rosbag/intel_ros1.bag", "bags/intel_ros1.bag");
    std::fs::write(input.join("broken.clf"), "FLASER 180 1.0 2.0\n").unwrap();
    std::fs::write(input.join("README.md"), "not a dataset\n").unwrap();

    let out = tmp.path().join("out");
    let o = batch(&input, &out, &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("1 of 7 inputs failed"), "{stderr}");
    let rows = read_summary(&out);
    let names: Vec<&str> = rows.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            "aces.clf.bz2",
            "bags/aces_ros2_mcap",
            "bags/aces_ros2_sqlite3",
            "bags/intel_ros1.bag",
            "broken.clf",
            "intel.clf.bz2",
            "mit-csail.clf.bz2"
        ]
    );
    let broken = &rows["broken.clf"];
    assert!(
        broken["status"].contains("broken.clf: line 1"),
        "{:?}",
        broken["status"]
    );
    assert!(!out.join("broken").exists());
    for (input, folder, scans) in [
        ("aces.clf.bz2", "aces", 7374),
        ("bags/aces_ros2_mcap", "aces_ros2_mcap", 7374),
        ("bags/aces_ros2_sqlite3", "aces_ros2_sqlite3", 7374),
        ("bags/intel_ros1.bag", "intel_ros1", 13631),
        ("intel.clf.bz2", "intel", 13631),
    ] {
        let row = &rows[input];
        assert_eq!(row["status"], "ok", "{input}");
        assert_eq!(num(row, "scans"), f64::from(scans), "{input}");
        assert!(num(row, "loop_closures_accepted") > 50.0, "{input}");
        assert!(
            out.join(folder).join("trajectory_optimized.tum").is_file(),
            "{input}"
        );
    }
    assert_eq!(rows["mit-csail.clf.bz2"]["status"], "ok");
    // References beside the inputs: ACES relations (CARMEN and the MCAP bag), Intel GMapping.
    let aces = &rows["aces.clf.bz2"];
    assert_eq!(aces["relations_matched"], "1279/1279");
    assert!(num(aces, "relations_trans_mean_m") <= 0.05);
    // Not the same input: the bag's odometry is the log's ODOM messages interpolated to the
    // scans, the CARMEN run's each FLASER's own pose (session 10's defaults: 0.0387 m from the
    // bag, 0.0441 m from the log), so within 1 cm, both under the bar.
    let bag = &rows["bags/aces_ros2_mcap"];
    assert!(num(bag, "relations_trans_mean_m") <= 0.05);
    assert!(
        (num(bag, "relations_trans_mean_m") - num(aces, "relations_trans_mean_m")).abs() <= 0.01
    );
    assert!(num(&rows["intel.clf.bz2"], "ate_gmapping_m") <= 0.2);
    assert_eq!(rows["mit-csail.clf.bz2"]["relations_matched"], "");
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(md.contains("7 inputs, 6 ok, 1 failed."), "{md}");

    // Second call: the finished inputs are skipped (their files untouched), the corrupt one
    // fails again; the numbers are the same.
    let modified = || {
        std::fs::metadata(out.join("aces/report.json"))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before = modified();
    let o = batch(&input, &out, &[]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let again = read_summary(&out);
    assert_eq!(modified(), before);
    for (input, row) in &again {
        if input == "broken.clf" {
            assert_eq!(row["status"], rows[input]["status"]);
            continue;
        }
        assert_eq!(row["status"], "ok (earlier output)", "{input}");
        for key in [
            "scans",
            "icp_fallbacks",
            "loop_closures_accepted",
            "relations_trans_mean_m",
            "ate_gmapping_m",
        ] {
            assert_eq!(row[key], rows[input][key], "{input} {key}");
        }
    }
}

#[test]
fn batch_refuses_an_out_folder_it_did_not_write() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("logs");
    std::fs::create_dir(&input).unwrap();
    std::fs::write(input.join("broken.clf"), "FLASER 180 1.0 2.0\n").unwrap();
    let out = tmp.path().join("thesis");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("thesis.tex"), "mine").unwrap();
    let o = batch(&input, &out, &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("thesis.tex") && stderr.contains("refusing"),
        "{stderr}"
    );
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("thesis.tex")]);
    // An empty folder with no dataset: a clear error.
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = batch(&empty, &tmp.path().join("out2"), &[]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("no dataset found"));
}
