//! ROS bags as `gridslam run` input, on the shared bags of the real CARMEN logs
//! (`../shared/datasets/rosbag/README.md`): the same scans as the CARMEN reader, the same
//! benchmark scores as the CARMEN run within a small margin (the bags carry the ODOM messages,
//! the CARMEN run uses the pose in each FLASER), and one-line errors for bad bags.

mod common;

use common::run;

use gridslam::base::tum::read_tum;
use gridslam::dataset::rosbag::{RosbagOptions, load_rosbag};
use gridslam::dataset::{DatasetConfig, OdometrySource, load_carmen};
use gridslam::eval::relations::{evaluate, read_relations};
use std::path::{Path, PathBuf};

/// Runs each input into `dir/NAME` two at a time (CI has two cores), asserting success.
fn run_all(dir: &Path, inputs: &[(&str, PathBuf)]) -> Vec<PathBuf> {
    std::thread::scope(|s| {
        let handles: Vec<_> = inputs
            .chunks(2)
            .map(|pair| {
                pair.iter()
                    .map(|(name, input)| {
                        let out = dir.join(name);
                        s.spawn(move || {
                            let o = run(input, &out, &[]);
                            assert!(
                                o.status.success(),
                                "{name}: {}",
                                String::from_utf8_lossy(&o.stderr)
                            );
                            out
                        })
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        handles
            .into_iter()
            .flatten()
            .map(|h| h.join().unwrap())
            .collect()
    })
}

fn bag(relative: &str) -> PathBuf {
    common::real_data(&format!("rosbag/{relative}"))
}

#[test]
fn aces_bags_read_the_same_scans_as_the_carmen_log() {
    let carmen = load_carmen(&common::real_data(
        "carmen/radish_slamevaluation/aces.clf.bz2",
    ))
    .unwrap();
    let options = RosbagOptions::default();
    let mcap = load_rosbag(&bag("aces_ros2_mcap"), &options, &DatasetConfig::default()).unwrap();
    let sqlite = load_rosbag(
        &bag("aces_ros2_sqlite3"),
        &options,
        &DatasetConfig::default(),
    )
    .unwrap();
    assert_eq!(mcap.scans, sqlite.scans);
    assert_eq!(mcap.odometry, sqlite.odometry);
    assert_eq!(mcap.scans.len(), 7374);
    assert_eq!(mcap.name, "aces_ros2_mcap");
    let mut no_returns = 0;
    for (b, c) in mcap.scans.iter().zip(&carmen.scans) {
        assert!((b.logged_time_s - c.logged_time_s).abs() < 1e-6);
        assert!((b.angle_min_rad - c.angle_min_rad).abs() < 1e-6);
        assert!((b.angle_increment_rad - c.angle_increment_rad).abs() < 1e-7);
        assert_eq!(b.ranges_m.len(), 180);
        for (rb, rc) in b.ranges_m.iter().zip(&c.ranges_m) {
            if *rb == f32::INFINITY {
                // The CARMEN reader finds ACES' no-return plateau at 50 m.
                assert!(f64::from(*rc) >= c.range_max_m, "{rc}");
                no_returns += 1;
            } else {
                assert_eq!(rb, rc);
            }
        }
    }
    assert!(no_returns > 10_000, "{no_returns}");
    let OdometrySource::Poses { time_s, poses } = &mcap.odometry else {
        panic!("poses expected");
    };
    assert_eq!((time_s.len(), poses.len()), (7375, 7375));
    assert_eq!(mcap.t_robot_lidar, gridslam::geometry::Rigid2::identity());
    // The bag's /odom is the log's ODOM: the same poses as the CARMEN reader's ODOM option.
    let config = DatasetConfig {
        carmen_odometry: gridslam::dataset::CarmenOdometry::Odom,
        ..DatasetConfig::default()
    };
    let carmen_odom = gridslam::dataset::load_carmen_with(
        &common::real_data("carmen/radish_slamevaluation/aces.clf.bz2"),
        &config,
    )
    .unwrap();
    let OdometrySource::Poses {
        time_s: t_carmen,
        poses: p_carmen,
    } = &carmen_odom.odometry
    else {
        panic!("poses expected");
    };
    assert_eq!(t_carmen.len(), time_s.len());
    for ((tb, pb), (tc, pc)) in time_s.iter().zip(poses).zip(t_carmen.iter().zip(p_carmen)) {
        assert!((tb - tc).abs() < 1e-6);
        assert!((pb.translation - pc.translation).norm() < 1e-9);
        assert!((pb.yaw() - pc.yaw()).abs() < 1e-9);
    }
}

#[test]
fn aces_bags_score_like_the_carmen_run() {
    let relations = read_relations(&common::real_data(
        "carmen/radish_slamevaluation/aces.relations",
    ))
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let outs = run_all(
        dir.path(),
        &[
            (
                "carmen",
                common::real_data("carmen/radish_slamevaluation/aces.clf.bz2"),
            ),
            ("mcap", bag("aces_ros2_mcap")),
            ("sqlite", bag("aces_ros2_sqlite3")),
        ],
    );
    let score = |out: &Path| {
        let r = evaluate(
            &read_tum(&out.join("trajectory_optimized.tum")).unwrap(),
            &relations,
        );
        assert_eq!((r.matched, r.unmatched), (1279, 0), "{}", out.display());
        r.trans_mean_m
    };
    let carmen = score(&outs[0]);
    for out in &outs[1..] {
        let b = score(out);
        println!(
            "ACES relations: CARMEN {carmen:.4} m, {} {b:.4} m",
            out.display()
        );
        // Not the same input: the bag's odometry is the log's ODOM messages interpolated to
        // the scans, the CARMEN run's each FLASER's own pose (`carmen_odometry = "laser"`).
        // Session 10's defaults: 0.0387 m from the bags, 0.0441 m from the log.
        assert!(b <= 0.05, "{}: {b}", out.display());
        assert!(
            (b - carmen).abs() <= 0.01,
            "{}: {b} vs CARMEN {carmen}",
            out.display()
        );
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(report["format"], "rosbag");
        assert_eq!(report["scans"], 7374);
    }
}

#[test]
fn intel_ros1_bag_scores_like_the_carmen_run() {
    let log = common::real_data("carmen/radish_slamevaluation/intel.clf.bz2");
    let dir = tempfile::tempdir().unwrap();
    let outs = run_all(
        dir.path(),
        &[("carmen", log.clone()), ("bag", bag("intel_ros1.bag"))],
    );
    let raw = gridslam::dataset::carmen::read_log(&log, true).unwrap();
    let corrected = gridslam::dataset::carmen::read_log(
        &common::real_data("carmen/corrected_stachniss/intel-corrected.log.gz"),
        true,
    )
    .unwrap();
    let reference = gridslam::eval::reference::restamp_corrected(&raw, &corrected);
    let ate = |out: &Path| {
        let est = read_tum(&out.join("trajectory_optimized.tum")).unwrap();
        assert_eq!(est.len(), 13631);
        let exact = gridslam::eval::ate::AteParams {
            max_time_diff_s: 1e-5,
        };
        let r = gridslam::eval::ate::evaluate_with(&reference, &est, &exact);
        assert_eq!(r.matched, reference.len());
        r.ate_rmse_m
    };
    let (carmen, bag) = (ate(&outs[0]), ate(&outs[1]));
    println!("Intel ATE vs GMapping: CARMEN {carmen:.3} m, ROS 1 bag {bag:.3} m");
    assert!((bag - carmen).abs() <= 0.05, "bag {bag} vs CARMEN {carmen}");
}

/// Asserts a failed run: exit 1, one stderr line naming `needle` and `cause`, no output.
fn assert_clean_failure(input: &Path, extra: &[&str], needle: &str, cause: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = run(input, &out, extra);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains(needle) && stderr.contains(cause),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!out.exists(), "output left behind");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "temporary folder left"
    );
    stderr
}

fn truncated_copy(src: &Path, dst: &Path, keep: f64) {
    let bytes = std::fs::read(src).unwrap();
    std::fs::write(dst, &bytes[..(bytes.len() as f64 * keep) as usize]).unwrap();
}

#[test]
fn truncated_and_foreign_bags_fail_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let ros1 = dir.path().join("intel_cut.bag");
    truncated_copy(&bag("intel_ros1.bag"), &ros1, 0.5);
    assert_clean_failure(&ros1, &[], "intel_cut.bag", "truncated");

    let mcap_dir = dir.path().join("aces_cut");
    std::fs::create_dir(&mcap_dir).unwrap();
    std::fs::copy(
        bag("aces_ros2_mcap/metadata.yaml"),
        mcap_dir.join("metadata.yaml"),
    )
    .unwrap();
    truncated_copy(
        &bag("aces_ros2_mcap/aces_ros2_mcap.mcap"),
        &mcap_dir.join("aces_ros2_mcap.mcap"),
        0.7,
    );
    assert_clean_failure(&mcap_dir, &[], "aces_ros2_mcap.mcap", "MCAP");

    let db_dir = dir.path().join("aces_db_cut");
    std::fs::create_dir(&db_dir).unwrap();
    std::fs::copy(
        bag("aces_ros2_sqlite3/metadata.yaml"),
        db_dir.join("metadata.yaml"),
    )
    .unwrap();
    truncated_copy(
        &bag("aces_ros2_sqlite3/aces_ros2_sqlite3.db3"),
        &db_dir.join("aces_ros2_sqlite3.db3"),
        0.5,
    );
    assert_clean_failure(&db_dir, &[], "aces_ros2_sqlite3.db3", "SQLite");

    let foreign = common::real_data("carmen/radish_slamevaluation/aces.relations");
    assert_clean_failure(
        &foreign,
        &["--format", "rosbag"],
        "aces.relations",
        "not a ROS bag",
    );
}

/// A copy of the ACES SQLite bag changed by `sql`.
fn edited_sqlite_bag(dir: &Path, sql: &str) -> PathBuf {
    let bag_dir = dir.join("edited");
    std::fs::create_dir(&bag_dir).unwrap();
    std::fs::copy(
        bag("aces_ros2_sqlite3/metadata.yaml"),
        bag_dir.join("metadata.yaml"),
    )
    .unwrap();
    let db = bag_dir.join("aces_ros2_sqlite3.db3");
    std::fs::copy(bag("aces_ros2_sqlite3/aces_ros2_sqlite3.db3"), &db).unwrap();
    let mut perms = std::fs::metadata(&db).unwrap().permissions();
    #[allow(clippy::permissions_set_readonly_false)]
    perms.set_readonly(false);
    std::fs::set_permissions(&db, perms).unwrap();
    rusqlite::Connection::open(&db)
        .unwrap()
        .execute_batch(sql)
        .unwrap();
    bag_dir
}

#[test]
fn topics_are_chosen_or_the_error_lists_the_candidates() {
    let dir = tempfile::tempdir().unwrap();
    // A second LaserScan topic with one message.
    let two_scans = edited_sqlite_bag(
        dir.path(),
        "INSERT INTO topics (id, name, type, serialization_format, offered_qos_profiles, type_description_hash)
           VALUES (9, '/scan_rear', 'sensor_msgs/msg/LaserScan', 'cdr', '', '');
         INSERT INTO messages (topic_id, timestamp, data)
           SELECT 9, timestamp, data FROM messages WHERE topic_id = 4 LIMIT 1;",
    );
    let e = assert_clean_failure(&two_scans, &[], "edited", "/scan, /scan_rear");
    assert!(e.contains("--scan-topic"), "{e}");
    let e = assert_clean_failure(
        &two_scans,
        &["--scan-topic", "/front"],
        "edited",
        "/scan, /scan_rear",
    );
    assert!(e.contains("--scan-topic /front"), "{e}");
    assert_clean_failure(
        &two_scans,
        &["--scan-topic", "/scan", "--odom-topic", "/wheels"],
        "edited",
        "/odom",
    );
    let options = RosbagOptions {
        scan_topic: Some("/scan_rear".into()),
        odom_topic: None,
    };
    let data = load_rosbag(&two_scans, &options, &DatasetConfig::default()).unwrap();
    assert_eq!(data.scans.len(), 1);
}

#[test]
fn odometry_comes_from_tf_without_an_odometry_topic() {
    let dir = tempfile::tempdir().unwrap();
    let no_odom = edited_sqlite_bag(
        dir.path(),
        "DELETE FROM messages WHERE topic_id = 2; DELETE FROM topics WHERE id = 2;",
    );
    let config = DatasetConfig::default();
    let from_tf = load_rosbag(&no_odom, &RosbagOptions::default(), &config).unwrap();
    let from_odom = load_rosbag(
        &bag("aces_ros2_sqlite3"),
        &RosbagOptions::default(),
        &config,
    )
    .unwrap();
    assert_eq!(from_tf.scans, from_odom.scans);
    let (
        OdometrySource::Poses {
            time_s: t1,
            poses: p1,
        },
        OdometrySource::Poses {
            time_s: t2,
            poses: p2,
        },
    ) = (&from_tf.odometry, &from_odom.odometry)
    else {
        panic!("poses expected");
    };
    assert_eq!(t1, t2);
    for (a, b) in p1.iter().zip(p2) {
        assert!((a.translation - b.translation).norm() < 1e-9);
        assert!((a.yaw() - b.yaw()).abs() < 1e-9);
    }
    assert!(
        from_tf
            .notes
            .iter()
            .any(|n| n.contains("/tf odom → base_link")),
        "{:?}",
        from_tf.notes
    );

    let sub = dir.path().join("x");
    std::fs::create_dir(&sub).unwrap();
    let no_scans = edited_sqlite_bag(
        &sub,
        "DELETE FROM messages WHERE topic_id = 4; DELETE FROM topics WHERE id = 4;",
    );
    let e = load_rosbag(&no_scans, &RosbagOptions::default(), &config)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no sensor_msgs/LaserScan topic") && e.contains("/odom (nav_msgs/Odometry)"),
        "{e}"
    );
}
