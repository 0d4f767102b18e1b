//! `gridslam run` end to end: the real CARMEN benchmarks (ACES relations, Intel), the ECE 276A
//! layout written by the simulator, determinism, and bad input.

mod common;

use common::{gridslam, run};

use gridslam::base::tum::read_tum;
use gridslam::eval::relations::{RelationsReport, evaluate, read_relations};
use gridslam::graph::g2o::read_g2o;
use gridslam::graph::{Edge, Se2};
use std::path::{Path, PathBuf};

fn relations_of(trajectory: &Path, relations: &Path) -> RelationsReport {
    evaluate(
        &read_tum(trajectory).unwrap(),
        &read_relations(relations).unwrap(),
    )
}

const OUTPUTS: [&str; 14] = [
    "trajectory_odometry.tum",
    "trajectory_icp.tum",
    "trajectory_optimized.tum",
    "map_odometry.png",
    "map_icp.png",
    "map_icp.pgm",
    "map_icp.yaml",
    "map_optimized.png",
    "map_optimized.pgm",
    "map_optimized.yaml",
    "posegraph.g2o",
    "trajectories.png",
    "report.json",
    "trajectory_icp.tum",
];

#[test]
fn aces_icp_beats_odometry_and_loop_closure_beats_icp() {
    let log = common::real_data("carmen/radish_slamevaluation/aces.clf.bz2");
    let relations = common::real_data("carmen/radish_slamevaluation/aces.relations");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("aces");
    let o = run(&log, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in OUTPUTS {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let odometry = relations_of(&out.join("trajectory_odometry.tum"), &relations);
    let icp = relations_of(&out.join("trajectory_icp.tum"), &relations);
    let optimized = relations_of(&out.join("trajectory_optimized.tum"), &relations);
    for r in [&odometry, &icp, &optimized] {
        assert_eq!((r.matched, r.unmatched), (1279, 0));
    }
    // Kümmerle et al. 2009: scan matching 0.173 m, graph mapping 0.044 m on ACES.
    assert!(icp.trans_mean_m <= 0.10, "ICP {}", icp.trans_mean_m);
    assert!(icp.trans_mean_m < odometry.trans_mean_m);
    assert!(
        optimized.trans_mean_m <= 0.05,
        "optimised {}",
        optimized.trans_mean_m
    );
    assert!(optimized.trans_mean_m < icp.trans_mean_m);

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["scans"], 7374);
    assert_eq!(report["format"], "carmen");
    // ACES marks "no return" with 50 m readings.
    assert!(report["max_range_readings"].as_u64().unwrap() > 10_000);
    for stage in ["load", "odometry", "matching", "graph", "maps", "outputs"] {
        assert!(report["stages"][stage].as_f64().is_some(), "stage {stage}");
    }
    let lc = &report["loop_closures"];
    for key in ["tried", "accepted", "rejected", "chi2_before", "chi2_after"] {
        assert!(lc[key].is_number(), "loop_closures.{key}");
    }
    for kind in ["fixed_interval", "proximity"] {
        let k = &lc[kind];
        assert_eq!(
            k["tried"].as_u64().unwrap(),
            k["accepted"].as_u64().unwrap() + k["rejected"].as_u64().unwrap()
        );
    }
    assert!(lc["proximity"]["accepted"].as_u64().unwrap() > 50);
    assert!(lc["chi2_after"].as_f64().unwrap() < lc["chi2_before"].as_f64().unwrap());
    let yaml = std::fs::read_to_string(out.join("map_optimized.yaml")).unwrap();
    assert!(yaml.contains("image: map_optimized.pgm") && yaml.contains("resolution: 0.05"));
}

#[test]
fn intel_runs_all_scans_into_maps() {
    let log = common::real_data("carmen/radish_slamevaluation/intel.clf.bz2");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("intel");
    let o = run(&log, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["scans"], 13631);
    let traj = read_tum(&out.join("trajectory_optimized.tum")).unwrap();
    assert_eq!(traj.len(), 13631);
    // The lab is about 30 m × 30 m: a diverged track would leave it.
    let extent = |axis: usize| {
        let v: Vec<f64> = traj.iter().map(|p| p.pose.translation[axis]).collect();
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(
        extent(0) < 45.0 && extent(1) < 45.0,
        "{} × {}",
        extent(0),
        extent(1)
    );
    let png = image::open(out.join("map_optimized.png")).unwrap();
    assert!(png.width() > 400 && png.height() > 400);

    // Global consistency, measured: Stachniss' GMapping solution of the same log (the
    // "corrected" log, 910 scans) as the reference. The old default (uncalibrated odometry
    // seeds, no translation prior) was 2.3 m (ICP) and 2.0 m (optimised) off it.
    let raw = gridslam::dataset::carmen::read_log(&log, true).unwrap();
    let corrected = gridslam::dataset::carmen::read_log(
        &common::real_data("carmen/corrected_stachniss/intel-corrected.log.gz"),
        true,
    )
    .unwrap();
    let reference = gridslam::eval::reference::restamp_corrected(&raw, &corrected);
    assert!(reference.len() > 850, "{} of 910 matched", reference.len());
    let ate = |name: &str| {
        let est = read_tum(&out.join(name)).unwrap();
        // Exact stamps: the raw log's bursts put scans 1 ms apart.
        let exact = gridslam::eval::ate::AteParams {
            max_time_diff_s: 1e-5,
        };
        let r = gridslam::eval::ate::evaluate_with(&reference, &est, &exact);
        assert_eq!(r.matched, reference.len());
        println!("intel {name}: ATE vs GMapping {:.3} m", r.ate_rmse_m);
        r.ate_rmse_m
    };
    let (icp, optimized) = (ate("trajectory_icp.tum"), ate("trajectory_optimized.tum"));
    assert!(optimized <= 0.2, "optimised {optimized} m from GMapping");
    assert!(icp <= 0.5, "ICP {icp} m from GMapping");
    assert!(optimized < icp);

    // Closures' translation information follows the surface normals their registration met
    // (`closure_information_from_normals`): the lab's corridors give closures that hardly
    // measure along them, its rooms closures that measure both ways (measured: 29 % and 30 %
    // of 904), and each keeps the configured total, trace 2 / σ² (σ = 3 cm).
    let graph = read_g2o::<Se2>(&out.join("posegraph.g2o")).unwrap().graph;
    let ratios: Vec<f64> = graph
        .edges
        .iter()
        .filter(|e| e.to != e.from + 1)
        .map(closure_eigenvalue_ratio)
        .collect();
    assert_eq!(
        ratios.len() as u64,
        report["loop_closures"]["accepted"].as_u64().unwrap()
    );
    let share = |keep: fn(f64) -> bool| {
        ratios.iter().filter(|&&r| keep(r)).count() as f64 / ratios.len() as f64
    };
    assert!(
        share(|r| r < 0.3) > 0.15,
        "corridor closures {}",
        share(|r| r < 0.3)
    );
    assert!(
        share(|r| r > 0.6) > 0.15,
        "room closures {}",
        share(|r| r > 0.6)
    );
}

/// For a closure edge of a 2D pose graph, the ratio of the smaller to the larger eigenvalue of
/// its translation information, after checking that the block is positive definite with trace
/// 2 / (3 cm)².
fn closure_eigenvalue_ratio(edge: &Edge<Se2>) -> f64 {
    let translation = edge.information.fixed_view::<2, 2>(0, 0).into_owned();
    let trace = translation.trace();
    assert!(
        (trace - 2.0 / 0.03f64.powi(2)).abs() < 1e-6 * trace,
        "{} -> {}: {translation}",
        edge.from,
        edge.to
    );
    let eigenvalues = translation.symmetric_eigenvalues();
    let (small, large) = (eigenvalues.min(), eigenvalues.max());
    assert!(small > 0.0, "{} -> {}: {translation}", edge.from, edge.to);
    small / large
}

/// The first `lines` lines of the ACES log, as a plain `.clf`.
fn aces_prefix(dir: &Path, lines: usize) -> PathBuf {
    let bytes = gridslam::dataset::carmen::read_decompressed(&common::real_data(
        "carmen/radish_slamevaluation/aces.clf.bz2",
    ))
    .unwrap();
    let text = String::from_utf8(bytes).unwrap();
    let prefix: String = text.lines().take(lines).map(|l| format!("{l}\n")).collect();
    let path = dir.join("aces_prefix.clf");
    std::fs::write(&path, prefix).unwrap();
    path
}

#[test]
fn same_input_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let log = aces_prefix(dir.path(), 3000);
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    assert!(run(&log, &a, &[]).status.success());
    assert!(run(&log, &b, &[]).status.success());
    for f in OUTPUTS.iter().filter(|f| **f != "report.json") {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} differs"
        );
    }
}

#[test]
fn ece276a_layout_is_processed_per_index() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("sim");
    let o = gridslam(&[
        "simulate".as_ref(),
        "--out".as_ref(),
        data.as_os_str(),
        "--duration".as_ref(),
        "20".as_ref(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.path().join("run");
    let o = run(&data, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "trajectory_icp.tum",
        "map_icp.png",
        "report.json",
        "texture_icp.png",
        "texture_odometry.png",
    ] {
        assert!(out.join("20").join(f).is_file(), "missing 20/{f}");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("20/report.json")).unwrap())
            .unwrap();
    assert_eq!(report["format"], "ece276a");
    // 40 Hz for 20 s.
    assert!(
        (report["scans"].as_u64().unwrap() as i64 - 800).abs() <= 2,
        "{}",
        report["scans"]
    );
}

/// Runs on a bad input and checks: non-zero exit, one line naming `needle`, no output folder.
fn assert_clean_failure(input: &Path, needle: &str, extra: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = run(input, &out, extra);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{} succeeded", input.display());
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains(needle), "{stderr} lacks {needle}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "output left behind"
    );
}

#[test]
fn bad_input_fails_cleanly_with_no_output_left() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert_clean_failure(&d.join("missing.clf"), "missing.clf", &[]);
    let corrupt_bz2 = d.join("corrupt.clf.bz2");
    std::fs::write(&corrupt_bz2, b"BZh91AY&SY this is not bzip2").unwrap();
    assert_clean_failure(&corrupt_bz2, "corrupt.clf.bz2", &[]);
    let truncated_gz = d.join("truncated.log.gz");
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(
        &mut gz,
        b"ODOM 0 0 0 0 0 0 1.0 host 0.0\n".repeat(200).as_slice(),
    )
    .unwrap();
    let bytes = gz.finish().unwrap();
    std::fs::write(&truncated_gz, &bytes[..bytes.len() / 2]).unwrap();
    assert_clean_failure(&truncated_gz, "truncated.log.gz", &[]);
    let short_line = d.join("short.clf");
    std::fs::write(&short_line, "FLASER 180 1.0 2.0\n").unwrap();
    assert_clean_failure(&short_line, "line 1", &[]);
    let empty = d.join("empty.clf");
    std::fs::write(&empty, "# nothing here\n").unwrap();
    assert_clean_failure(&empty, "empty.clf", &[]);
    let bad_config = d.join("bad.toml");
    std::fs::write(&bad_config, "[mapping]\nresolutoin_m = 0.1\n").unwrap();
    let log = aces_prefix(d, 50);
    assert_clean_failure(
        &log,
        "bad.toml",
        &["--config", bad_config.to_str().unwrap()],
    );
}

#[test]
fn rerun_flag_without_the_feature_is_refused() {
    if cfg!(feature = "rerun") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let log = aces_prefix(dir.path(), 50);
    assert_clean_failure(&log, "--features rerun", &["--rerun", "x.rrd"]);
}

#[test]
fn kitti_rerun_flag_without_the_feature_is_refused() {
    if cfg!(feature = "rerun") {
        return;
    }
    // Refused before the sequence is even looked at.
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("x.rrd");
    let o = gridslam(&[
        "kitti".as_ref(),
        dir.path().join("no_sequence").as_os_str(),
        "--rerun".as_ref(),
        rrd.as_os_str(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("--features rerun"), "{stderr}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}
