//! CARMEN reader on the real Radish logs (Intel, ACES) and the corrected (gzip) logs.

mod common;

use common::real_data;
use gridslam::dataset::carmen;
use gridslam::dataset::{self, DatasetFormat, OdometrySource};
use gridslam::odometry::{self, OdometryConfig};
use std::f64::consts::{FRAC_PI_2, PI};
use std::io::Read;

#[test]
fn aces_counts_geometry_and_relations() {
    let path = real_data("carmen/radish_slamevaluation/aces.clf.bz2");
    let log = carmen::read_log(&path, true).unwrap();
    assert_eq!(log.odom.len(), 7375);
    assert_eq!(log.flaser.len(), 7374);
    assert_eq!(log.repaired_time_stamps, 0, "ACES stamps are clean");
    assert_eq!(log.param("robot_frontlaser_offset"), Some("0.0"));
    assert!(log.flaser.iter().all(|m| m.ranges.len() == 180));

    let ds = dataset::load_carmen(&path).unwrap();
    assert_eq!(ds.format, DatasetFormat::Carmen);
    assert_eq!(ds.name, "aces");
    assert_eq!(ds.scans.len(), 7374);
    let s = &ds.scans[0];
    assert_eq!(s.angle_min_rad, -FRAC_PI_2);
    assert_eq!(s.angle_increment_rad, PI / 180.0);
    // 50 m readings are "no return".
    assert!((s.range_max_m - 49.995).abs() < 1e-9, "{}", s.range_max_m);
    assert_eq!(ds.t_robot_lidar.to_xy_yaw(), [0.0, 0.0, 0.0]);
    let dropped: usize = ds
        .scans
        .iter()
        .map(|s| s.points_robot(&ds.t_robot_lidar).n_max_range)
        .sum();
    assert_eq!(dropped, 11139, "readings of exactly 50.00 m in aces.clf");

    // Every t1 / t2 of the benchmark relations is the logged ipc_timestamp of some FLASER.
    let mut stamps: Vec<f64> = ds.scans.iter().map(|s| s.logged_time_s).collect();
    stamps.sort_by(f64::total_cmp);
    let relations =
        std::fs::read_to_string(real_data("carmen/radish_slamevaluation/aces.relations")).unwrap();
    let mut n = 0;
    for line in relations.lines().filter(|l| !l.trim().is_empty()) {
        let f: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        for t in [f[0], f[1]] {
            assert!(
                stamps.binary_search_by(|s| s.total_cmp(&t)).is_ok(),
                "relation stamp {t}"
            );
            n += 1;
        }
    }
    assert_eq!(n, 2 * 1279);

    // Odometry at the scans: the pose logged in each FLASER; starts at the identity.
    let times: Vec<f64> = ds.scans.iter().map(|s| s.time_s).collect();
    let poses = odometry::poses_at(&ds.odometry, &times, &OdometryConfig::default()).unwrap();
    assert_eq!(poses[0].to_xy_yaw(), [0.0, 0.0, 0.0]);
    let length = odometry::path_length_m(&poses);
    println!("aces odometry path length at the scans: {length:.2} m");
    // ODOM path in the file (sum of steps between ODOM poses): 325.2 m.
    assert!((length - 325.2).abs() < 3.0, "{length}");
}

#[test]
fn intel_counts_and_time_stamp_repair() {
    let path = real_data("carmen/radish_slamevaluation/intel.clf.bz2");
    let log = carmen::read_log(&path, true).unwrap();
    assert_eq!(log.odom.len(), 26915);
    assert_eq!(log.flaser.len(), 13631);
    assert!(log.flaser.iter().all(|m| m.ranges.len() == 180));
    // Intel's stamps lost the leading zeros of their microseconds ~10% of the time.
    println!("intel: {} time stamps repaired", log.repaired_time_stamps);
    assert!(log.repaired_time_stamps > 3000 && log.repaired_time_stamps < 4500);
    // Line 26: `ODOM ... 976052858.404130` between .940967 (line 24) and .139632 (line 28).
    let m = log.odom.iter().find(|m| m.line == 26).unwrap();
    assert_eq!(m.ipc_timestamp, 976052858.404130);
    assert!(
        (m.time_s - 976_052_858.040_413).abs() < 1e-6,
        "{}",
        m.time_s
    );
    // Afterwards every stream is monotone and ~10% of stamps fall in [s, s + 0.1).
    for w in log.flaser.windows(2) {
        assert!(w[1].time_s >= w[0].time_s);
    }
    let low = log
        .flaser
        .iter()
        .filter(|m| m.time_s - m.time_s.floor() < 0.1)
        .count();
    assert!((low as f64 / 13631.0 - 0.1).abs() < 0.02, "{low}");
    // Without repair the log is rejected, naming the line.
    let no_repair = dataset::DatasetConfig {
        carmen_repair_time_stamps: false,
        ..Default::default()
    };
    let e = dataset::load_carmen_with(&path, &no_repair)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("intel.clf.bz2: line ") && e.contains("goes backwards"),
        "{e}"
    );

    let ds = dataset::load_carmen(&path).unwrap();
    assert_eq!(ds.scans.len(), 13631);
    println!("intel notes: {:?}", ds.notes);
    assert!(ds.notes.contains(&format!(
        "{} time stamps repaired",
        log.repaired_time_stamps
    )));
    assert!((ds.scans[0].range_max_m - 81.825).abs() < 1e-4);
    let dropped: usize = ds
        .scans
        .iter()
        .map(|s| s.points_robot(&ds.t_robot_lidar).n_max_range)
        .sum();
    assert_eq!(dropped, 68313, "readings of 81.83 m in intel.clf");

    // The pose each FLASER carries vs the ODOM messages interpolated to the scan times.
    let times: Vec<f64> = ds.scans.iter().map(|s| s.time_s).collect();
    let OdometrySource::Poses {
        poses: laser_odom, ..
    } = &ds.odometry
    else {
        panic!()
    };
    // ODOM poses as load_carmen_with(carmen_odometry = "odom") builds them, from the log above.
    let odom_source = OdometrySource::Poses {
        time_s: log.odom.iter().map(|m| m.time_s).collect(),
        poses: log
            .odom
            .iter()
            .map(|m| gridslam::geometry::Rigid2::from_xy_yaw(m.pose[0], m.pose[1], m.pose[2]))
            .collect(),
    };
    let interpolated =
        odometry::poses_at(&odom_source, &times, &OdometryConfig::default()).unwrap();
    let from_laser = odometry::poses_at(&ds.odometry, &times, &OdometryConfig::default()).unwrap();
    let mut diffs: Vec<f64> = interpolated
        .iter()
        .zip(&from_laser)
        .map(|(a, b)| (a.translation - b.translation).norm())
        .collect();
    diffs.sort_by(f64::total_cmp);
    let median = diffs[diffs.len() / 2];
    let p99 = diffs[diffs.len() * 99 / 100];
    println!(
        "intel: FLASER odom vs interpolated ODOM: median {median:.4} m, p99 {p99:.4} m, max {:.4} m; path {:.1} m",
        diffs[diffs.len() - 1],
        odometry::path_length_m(&from_laser)
    );
    assert!(median < 0.01, "{median}");
    assert_eq!(laser_odom.len(), 13631);
}

#[test]
fn corrected_gzip_logs() {
    let path = real_data("carmen/corrected_stachniss/intel-corrected.log.gz");
    assert_eq!(
        dataset::detect_format(&path).unwrap(),
        DatasetFormat::Carmen
    );
    let log = carmen::read_log(&path, true).unwrap();
    assert_eq!(log.flaser.len(), 910);
    assert_eq!(log.odom.len(), 14541);
    assert_eq!(log.skipped_lines, 910, "NEFF lines");
    assert_eq!(log.unknown_lines, 0);
    // Pose and odom fields are the same corrected pose.
    assert!(log.flaser.iter().all(|m| m.laser_pose == m.robot_pose));
    let ds = dataset::load_carmen(&path).unwrap();
    assert_eq!(ds.scans.len(), 910);
    // Its (zeroed, unused) ODOM stream has a clock glitch the repair cannot place: only an
    // error when that stream is asked for.
    let odom_cfg = dataset::DatasetConfig {
        carmen_odometry: dataset::CarmenOdometry::Odom,
        ..Default::default()
    };
    let e = dataset::load_carmen_with(&path, &odom_cfg)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("ODOM time stamp") && e.contains("goes backwards"),
        "{e}"
    );
    // ACES' ODOM stream is clean: 7375 poses.
    let aces = real_data("carmen/radish_slamevaluation/aces.clf.bz2");
    let ds = dataset::load_carmen_with(&aces, &odom_cfg).unwrap();
    let OdometrySource::Poses { time_s, poses } = &ds.odometry else {
        panic!()
    };
    assert_eq!((time_s.len(), poses.len()), (7375, 7375));
}

/// CPU seconds (user + system, all threads) of this process so far, from /proc (Linux).
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    // Fields 14 and 15 of stat (utime, stime) are 12 and 13 after the ")"; 100 ticks/s.
    (ticks(11) + ticks(12)) / 100.0
}

/// Parse times (not asserted; run with `--ignored --nocapture`).
#[test]
#[ignore]
fn bench_parse_times() {
    for name in ["intel", "aces"] {
        let path = real_data(&format!("carmen/radish_slamevaluation/{name}.clf.bz2"));
        let t0 = std::time::Instant::now();
        let bytes = carmen::read_decompressed(&path).unwrap();
        let t1 = std::time::Instant::now();
        let text = String::from_utf8_lossy(&bytes);
        let log = carmen::parse_log(&path, &text, true).unwrap();
        let t2 = std::time::Instant::now();
        let streamed = carmen::read_log(&path, true).unwrap();
        let t3 = std::time::Instant::now();
        let cpu0 = cpu_s();
        let ds = dataset::load_carmen(&path).unwrap();
        let t4 = std::time::Instant::now();
        println!("{name}: load_carmen used {:.2} CPU s", cpu_s() - cpu0);
        println!(
            "{name}: {:.1} MB; bunzip2 alone {:.3} s, parse alone {:.3} s ({} FLASER); read_log (bunzip2 on a 2nd thread + parse) {:.3} s ({} FLASER); load_carmen {:.3} s ({} scans)",
            bytes.len() as f64 / 1e6,
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64(),
            log.flaser.len(),
            (t3 - t2).as_secs_f64(),
            streamed.flaser.len(),
            (t4 - t3).as_secs_f64(),
            ds.scans.len()
        );
        let plain = std::env::temp_dir().join(format!("gridslam-bench-{name}.clf"));
        std::fs::write(&plain, &bytes).unwrap();
        let t4 = std::time::Instant::now();
        let ds = dataset::load_carmen(&plain).unwrap();
        println!(
            "{name}: plain-text load_carmen {:.3} s ({} scans)",
            t4.elapsed().as_secs_f64(),
            ds.scans.len()
        );
        std::fs::remove_file(&plain).ok();
    }
}

/// The real Radish logs decoded block by block on two and three threads are byte for byte what
/// the sequential decoder gives (Intel: 18 blocks).
#[test]
fn real_logs_decode_the_same_block_by_block_on_several_threads() {
    use gridslam::base::bzip2_blocks::{Decoded, decode_parallel};
    for name in ["intel", "aces", "mit-csail"] {
        let path = real_data(&format!("carmen/radish_slamevaluation/{name}.clf.bz2"));
        let raw = std::fs::read(&path).unwrap();
        let mut sequential = Vec::new();
        bzip2::read::MultiBzDecoder::new(&raw[..])
            .read_to_end(&mut sequential)
            .unwrap();
        for threads in [2, 3] {
            let mut blocks = 0;
            let mut parallel = Vec::new();
            let outcome = decode_parallel(&raw, u64::MAX, threads, |block| {
                blocks += 1;
                parallel.extend_from_slice(block);
                Ok::<(), ()>(())
            });
            assert!(matches!(outcome, Decoded::Done), "{name}: {outcome:?}");
            assert!(blocks >= 2, "{name}: {blocks} blocks");
            assert!(
                parallel == sequential,
                "{name}, {threads} threads: the text differs"
            );
        }
    }
}
