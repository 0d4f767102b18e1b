//! `--rerun FILE.rrd` (cargo feature `rerun`): the recordings decode with rerun's own decoder
//! and hold the documented entities on the scan-time timeline.
#![cfg(feature = "rerun")]

mod common;

use gridslam::base::tum::read_tum;
use gridslam::sim::{self, SimConfig};
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

fn gridslam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(args)
        .output()
        .unwrap()
}

/// `gridslam run INPUT --out OUT --rerun RRD --quiet`.
fn run_with_recording(input: &Path, out: &Path, rrd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .arg("run")
        .arg(input)
        .arg("--out")
        .arg(out)
        .arg("--rerun")
        .arg(rrd)
        .arg("--quiet")
        .output()
        .unwrap()
}

/// What a recording holds, as rerun's decoder reads it back.
#[derive(Debug, Default)]
struct Contents {
    /// Messages of any kind (store info + data chunks).
    messages: usize,
    /// Rows per entity path (static and temporal).
    rows: BTreeMap<String, usize>,
    /// Temporal rows per entity path.
    temporal_rows: BTreeMap<String, usize>,
    /// (min, max) per timeline: nanoseconds for durations, the value for sequences.
    timelines: BTreeMap<String, (i64, i64)>,
    /// Chunks of the blueprint store.
    blueprint_chunks: usize,
}

impl Contents {
    fn has(&self, entity: &str) -> bool {
        self.rows.contains_key(entity)
    }
}

fn decode(path: &Path) -> Contents {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut contents = Contents::default();
    for msg in DecoderApp::decode_lazy(file) {
        let msg = msg.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        contents.messages += 1;
        // The file also holds the default blueprint (a store of its own).
        let LogMsg::ArrowMsg(store, arrow) = &msg else {
            continue;
        };
        if store.kind() != rerun::StoreKind::Recording {
            contents.blueprint_chunks += 1;
            continue;
        }
        let chunk = Chunk::from_arrow_msg(arrow).unwrap();
        let entity = chunk.entity_path().to_string();
        *contents.rows.entry(entity.clone()).or_default() += chunk.num_rows();
        if !chunk.is_static() {
            *contents.temporal_rows.entry(entity).or_default() += chunk.num_rows();
        }
        for (name, column) in chunk.timelines() {
            let range = column.time_range();
            let (min, max) = (range.min().as_i64(), range.max().as_i64());
            let entry = contents
                .timelines
                .entry(name.to_string())
                .or_insert((min, max));
            *entry = (entry.0.min(min), entry.1.max(max));
        }
    }
    contents
}

#[test]
fn simulated_ece_run_records_scans_trajectories_map_and_texture() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let config = SimConfig {
        duration_s: 20.0,
        ..SimConfig::default()
    };
    let simulation = sim::simulate(&config).unwrap();
    sim::write_simulation(&data, &simulation).unwrap();
    let (out, rrd) = (dir.path().join("out"), dir.path().join("sim.rrd"));
    let o = run_with_recording(&data, &out, &rrd);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = decode(&rrd);
    for entity in [
        "/world",
        "/world/scan",
        "/world/robot",
        "/world/trajectory/odometry",
        "/world/trajectory/icp",
        "/world/trajectory/optimized",
        "/world/map",
        "/world/texture",
    ] {
        assert!(c.has(entity), "{entity} missing: {:?}", c.rows.keys());
    }
    // One scan-points row and one pose row per scan, on the scan timelines only.
    let stamps = read_tum(
        &out.join(config.index.to_string())
            .join("trajectory_icp.tum"),
    )
    .unwrap();
    let n = stamps.len();
    assert!(n > 100, "{n} scans");
    assert_eq!(c.temporal_rows["/world/scan"], n);
    assert_eq!(c.temporal_rows["/world/robot"], n);
    assert_eq!(
        c.timelines.keys().collect::<Vec<_>>(),
        ["scan", "scan_time"],
        "no wall-clock timelines"
    );
    assert_eq!(c.timelines["scan"], (0, n as i64 - 1));
    let duration_s = stamps[n - 1].time_s - stamps[0].time_s;
    let (t0, t1) = c.timelines["scan_time"];
    assert_eq!(t0, 0);
    assert!(
        (t1 as f64 * 1e-9 - duration_s).abs() < 1e-6,
        "{t1} ns vs {duration_s} s"
    );
    // Map snapshots every 5 s of scan time, plus the last scan.
    let snapshots = c.temporal_rows["/world/map"];
    let expected =
        (duration_s / gridslam::outputs::recording::SNAPSHOT_INTERVAL_S).floor() as usize;
    assert!(
        (expected..=expected + 2).contains(&snapshots),
        "{snapshots} map snapshots over {duration_s} s"
    );
    assert_eq!(c.temporal_rows["/world/texture"], 1);
    assert!(c.messages > 10);
    assert!(
        c.blueprint_chunks > 0,
        "the default blueprint is in the file"
    );
}

/// Copies every file under `from` into `to`, keeping relative paths.
fn copy_tree(from: &Path, to: &Path) {
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            std::fs::create_dir_all(&target).unwrap();
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

#[test]
fn several_ece_datasets_get_one_root_each() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    for index in [20, 21] {
        let mut config = SimConfig {
            duration_s: 5.0,
            index,
            ..SimConfig::default()
        };
        config.kinect.enabled = false;
        let one = dir.path().join(format!("sim{index}"));
        sim::write_simulation(&one, &sim::simulate(&config).unwrap()).unwrap();
        // The ECE file names carry the index, so the two datasets share one folder.
        std::fs::create_dir_all(data.join("data")).unwrap();
        copy_tree(&one.join("data"), &data.join("data"));
    }
    let (out, rrd) = (dir.path().join("out"), dir.path().join("two.rrd"));
    let o = run_with_recording(&data, &out, &rrd);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = decode(&rrd);
    for root in ["/ece276a-20", "/ece276a-21"] {
        for entity in ["world/scan", "world/map", "world/trajectory/icp"] {
            let path = format!("{root}/{entity}");
            assert!(c.has(&path), "{path} missing: {:?}", c.rows.keys());
        }
    }
    assert!(!c.has("/world/scan"));
}

#[test]
fn aces_prefix_records_loop_closures() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = gridslam::dataset::carmen::read_decompressed(&common::real_data(
        "carmen/radish_slamevaluation/aces.clf.bz2",
    ))
    .unwrap();
    let text = String::from_utf8(bytes).unwrap();
    let prefix: String = text.lines().take(6000).map(|l| format!("{l}\n")).collect();
    let log = dir.path().join("aces_prefix.clf");
    std::fs::write(&log, prefix).unwrap();
    let (out, rrd) = (dir.path().join("out"), dir.path().join("aces.rrd"));
    let o = run_with_recording(&log, &out, &rrd);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = decode(&rrd);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert!(
        c.has("/world/loop_closures/accepted"),
        "{:?}",
        c.rows.keys()
    );
    assert!(c.has("/world/loop_closures/rejected"));
    assert_eq!(
        c.temporal_rows["/world/scan"],
        report["scans"].as_u64().unwrap() as usize
    );
    assert!(
        !c.has("/world/texture"),
        "CARMEN logs have no Kinect images"
    );
    // No temporary file left next to the recording.
    let mut names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, ["aces.rrd", "aces_prefix.clf", "out"]);
}

#[test]
fn kitti_run_records_scans_trajectory_and_map() {
    let seq = common::real_data("kitti/sequences/00");
    let gt = common::real_data("kitti/poses/00.txt");
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("kitti.rrd");
    let o = gridslam(&[
        "kitti",
        seq.to_str().unwrap(),
        "--frames",
        "10..=15",
        "--gt",
        gt.to_str().unwrap(),
        "--rerun",
        rrd.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // --json still prints exactly one JSON object.
    let _: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let c = decode(&rrd);
    for entity in [
        "/world/scan",
        "/world/sensor",
        "/world/trajectory/estimate",
        "/world/trajectory/ground_truth",
        "/world/map",
    ] {
        assert!(c.has(entity), "{entity} missing: {:?}", c.rows.keys());
    }
    assert_eq!(c.temporal_rows["/world/scan"], 6);
    assert_eq!(c.timelines["frame"], (10, 15));
    assert_eq!(c.timelines["scan_time"].0, 0);
}

#[test]
fn unwritable_recording_is_a_one_line_error_and_leaves_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let simulation = sim::simulate(&SimConfig {
        duration_s: 5.0,
        ..SimConfig::default()
    })
    .unwrap();
    sim::write_simulation(&data, &simulation).unwrap();
    let out = dir.path().join("out");
    // A regular file where the recording's folder should be.
    let not_a_folder = dir.path().join("file");
    std::fs::write(&not_a_folder, "").unwrap();
    let rrd = not_a_folder.join("x.rrd");
    let o = run_with_recording(&data, &out, &rrd);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains(not_a_folder.to_str().unwrap()), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        !out.exists(),
        "the output folder is committed only with the recording"
    );
}
