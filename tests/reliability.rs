//! Issue #14's "Why" cases, run through the binary: each bad input gives exit code 1, one line
//! naming the file (or key) and the cause, no panic and nothing left behind; a corrupt
//! odometry pose is bridged and counted instead.

mod common;

use common::{gridslam, run};

use std::path::{Path, PathBuf};
use std::process::Output;

fn os(s: &str) -> &std::ffi::OsStr {
    s.as_ref()
}

/// Exit code 1, one stderr line holding every needle, no panic, and `dir` left as it was
/// (`before` entries): no output folder, no `*.partial*`.
fn assert_clean_failure(o: &Output, needles: &[&str], dir: &Path, before: usize) {
    common::assert_one_line_failure(o, needles);
    let left = common::entries(dir);
    assert_eq!(left.len(), before, "left behind: {left:?}");
}

/// The lines of the first `n` lines of the ACES log.
fn aces_lines(n: usize) -> Vec<String> {
    let bytes = gridslam::dataset::carmen::read_decompressed(&common::real_data(
        "carmen/radish_slamevaluation/aces.clf.bz2",
    ))
    .unwrap();
    String::from_utf8(bytes)
        .unwrap()
        .lines()
        .take(n)
        .map(str::to_string)
        .collect()
}

/// Writes the lines with `edit` applied to every FLASER line (its index among them and its
/// fields), as `dir/name`.
fn write_log(
    dir: &Path,
    name: &str,
    lines: &[String],
    mut edit: impl FnMut(usize, &mut Vec<String>),
) -> PathBuf {
    let mut flaser = 0;
    let text: String = lines
        .iter()
        .map(|line| {
            if !line.starts_with("FLASER ") {
                return format!("{line}\n");
            }
            let mut fields: Vec<String> = line.split_whitespace().map(str::to_string).collect();
            edit(flaser, &mut fields);
            flaser += 1;
            format!("{}\n", fields.join(" "))
        })
        .collect();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// FLASER fields: tag, n, n ranges, laser x y θ, odometry x y θ, ipc time, host, logger time.
fn beams(fields: &[String]) -> usize {
    fields[1].parse().unwrap()
}

#[test]
fn bad_configuration_values_are_refused_naming_file_section_key_and_range() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let log = d.join("x.clf");
    std::fs::write(&log, "# not read: the configuration is checked first\n").unwrap();
    let config = d.join("bad.toml");
    for (text, needles) in [
        (
            "[matching.voxels]\nmap_voxel_m = 0\n",
            &["bad.toml: [matching.voxels] map_voxel_m = 0: must be a finite number > 0"][..],
        ),
        (
            "[matching.voxels]\nmap_voxel_m = -1\n",
            &["map_voxel_m = -1"],
        ),
        (
            "[matching.voxels]\nscan_voxel_m = 0\n",
            &["scan_voxel_m = 0: must be"],
        ),
        (
            "[matching.voxels]\nscan_voxel_m = nan\n",
            &["scan_voxel_m = NaN: must be"],
        ),
        (
            "[matching]\nmap_voxel_m = 0.05\n",
            &[
                "bad.toml: line 2: unknown key \"map_voxel_m\" in [matching]: it moved to \
               [matching.voxels] map_voxel_m",
            ],
        ),
        (
            "[mapping]\nresolutoin_m = 0.1\n",
            &["line 2", "[mapping]", "did you mean \"resolution_m\""],
        ),
        (
            "\n[loop_closure]\nenabled = \"yes\"\n",
            &["line 3", "[loop_closure] enabled", "expected a boolean"],
        ),
        ("[mapping\nresolution_m = 0.1\n", &["bad.toml: line 1"]),
        (
            "[kitti.loop_closure.gate]\nmin_inlier_fraction = 2\n",
            &[
                "[kitti.loop_closure.gate] min_inlier_fraction = 2",
                "[0, 1]",
            ],
        ),
    ] {
        std::fs::write(&config, text).unwrap();
        let before = std::fs::read_dir(d).unwrap().count();
        let o = run(
            &log,
            &d.join("out"),
            &["--config", config.to_str().unwrap()],
        );
        assert_clean_failure(&o, needles, d, before);
    }
}

#[test]
fn one_corrupt_odometry_pose_is_bridged_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let lines = aces_lines(3000);
    // x = 1e9 m in one FLASER line: both its laser and its odometry pose.
    let log = write_log(dir.path(), "jump.clf", &lines, |k, f| {
        if k == 100 {
            let n = beams(f);
            f[2 + n] = "1e9".into();
            f[2 + n + 3] = "1e9".into();
        }
    });
    let out = dir.path().join("out");
    let o = run(&log, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    // The step into the corrupt pose and the step back out of it.
    assert_eq!(report["odometry_jumps"], 2, "{report}");
    let clean = write_log(dir.path(), "clean.clf", &lines, |_, _| {});
    let o = run(&clean, &dir.path().join("clean"), &[]);
    assert!(o.status.success());
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("clean/report.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(report["odometry_jumps"], 0);
}

#[test]
fn a_map_beyond_the_cell_limit_is_refused_naming_the_scan() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lines = aces_lines(3000);
    // One reading of 1e9 m: the map over it would need ~1e21 cells.
    let log = write_log(d, "range.clf", &lines, |k, f| {
        if k == 100 {
            f[12] = "1e9".into();
        }
    });
    let before = std::fs::read_dir(d).unwrap().count();
    let o = run(&log, &d.join("out"), &[]);
    assert_clean_failure(
        &o,
        &[
            "range.clf: scan 100 at predicted pose",
            "mapping.max_map_cells = 134217728",
        ],
        d,
        before,
    );
    // A valid log under a tiny limit: refused at its first scan, by the same rule.
    let clean = write_log(d, "clean.clf", &lines, |_, _| {});
    let config = d.join("small.toml");
    std::fs::write(&config, "[mapping]\nmax_map_cells = 10000\n").unwrap();
    let before = std::fs::read_dir(d).unwrap().count();
    let o = run(
        &clean,
        &d.join("out"),
        &["--config", config.to_str().unwrap()],
    );
    assert_clean_failure(
        &o,
        &["clean.clf: scan 0 at", "max_map_cells = 10000"],
        d,
        before,
    );
}

#[test]
fn logs_without_readings_or_time_name_the_cause() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lines = aces_lines(3000);
    // ACES's no-return range is 50 m (the plateau of its readings).
    let no_return = write_log(d, "noreturn.clf", &lines, |_, f| {
        let n = beams(f);
        for r in &mut f[2..2 + n] {
            *r = "50.0".into();
        }
    });
    let before = std::fs::read_dir(d).unwrap().count();
    let o = run(&no_return, &d.join("out"), &[]);
    assert_clean_failure(
        &o,
        &["noreturn.clf: no valid reading in any scan"],
        d,
        before,
    );

    let same_time: Vec<String> = lines
        .iter()
        .map(|l| {
            let mut f: Vec<String> = l.split_whitespace().map(str::to_string).collect();
            let n = f.len();
            if l.starts_with("FLASER ") || l.starts_with("ODOM ") {
                // The ipc and logger time stamps (the host name is between them).
                f[n - 3] = "1000.0".into();
                f[n - 1] = "1000.0".into();
            }
            f.join(" ")
        })
        .collect();
    let stamped = write_log(d, "stamps.clf", &same_time, |_, _| {});
    let before = std::fs::read_dir(d).unwrap().count();
    let o = run(&stamped, &d.join("out"), &[]);
    assert_clean_failure(&o, &["stamps.clf: time stamps never increase"], d, before);
}

#[test]
fn inputs_of_another_kind_say_which_option_or_command_to_use() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lines = aces_lines(1500);
    let txt = write_log(d, "aces.txt", &lines, |_, _| {});
    let before = std::fs::read_dir(d).unwrap().count();
    let o = run(&txt, &d.join("out"), &[]);
    assert_clean_failure(&o, &["aces.txt: ", "--format carmen"], d, before);
    let o = run(&txt, &d.join("out"), &["--format", "carmen"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let kitti = d.join("kitti00");
    std::fs::create_dir_all(kitti.join("velodyne")).unwrap();
    let before = std::fs::read_dir(d).unwrap().count();
    let o = run(&kitti, &d.join("out2"), &[]);
    assert_clean_failure(
        &o,
        &["kitti00: a KITTI sequence", "gridslam kitti"],
        d,
        before,
    );

    let not_g2o = d.join("notes.g2o");
    std::fs::write(&not_g2o, "hello world\n").unwrap();
    let before = std::fs::read_dir(d).unwrap().count();
    let o = gridslam(&[
        os("posegraph"),
        not_g2o.as_os_str(),
        os("--out"),
        d.join("out3").as_os_str(),
    ]);
    assert_clean_failure(
        &o,
        &[
            "notes.g2o: not a g2o pose graph",
            "VERTEX_SE3:QUAT",
            "line 1",
        ],
        d,
        before,
    );
}

#[test]
fn a_datasets_data_folder_points_at_its_parent() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sim = d.join("sim");
    let o = gridslam(&[
        os("simulate"),
        os("--out"),
        sim.as_os_str(),
        os("--duration"),
        os("5"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let before = std::fs::read_dir(d).unwrap().count();
    let o = run(&sim.join("data"), &d.join("out"), &[]);
    let parent = sim.canonicalize().unwrap();
    assert_clean_failure(
        &o,
        &[
            "data: this is the data/ folder",
            &parent.display().to_string(),
        ],
        d,
        before,
    );
}

#[test]
fn eval_map_scores_the_pgm_pair_like_the_png() {
    use gridslam::maps::OccupancyGrid;
    use gridslam::outputs::mapfiles::{write_map_png, write_map_server};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A room: a wall ring around free space, unknown outside.
    let (w, h): (usize, usize) = (40, 30);
    let log_odds: Vec<f32> = (0..w * h)
        .map(|i| {
            let (c, r) = (i % w, i / w);
            let ring = c.abs_diff(20).max(r.abs_diff(15));
            match ring {
                10 => 4.0,
                0..10 => -4.0,
                _ => 0.0,
            }
        })
        .collect();
    let grid = OccupancyGrid::from_log_odds(0.05, [0.0, 0.0], [w, h], &log_odds, 0.05);
    write_map_png(&d.join("gt.png"), &grid, &[]).unwrap();
    write_map_server(&d.join("est.pgm"), &d.join("est.yaml"), &grid).unwrap();
    for est in ["est.pgm", "est.yaml"] {
        let o = gridslam(&[
            os("eval"),
            os("map"),
            d.join("gt.png").as_os_str(),
            d.join(est).as_os_str(),
            os("--json"),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(report["iou_occupied"], 1.0, "{est}: {report}");
        assert_eq!(report["iou_free"], 1.0, "{est}: {report}");
    }
}

#[test]
fn icp_says_when_it_stopped_at_the_cap() {
    let model = common::real_data("ece276a/icp_warm_up/drill/model.mat");
    let run_view = |view: &str, json: bool| {
        let cloud = common::real_data(&format!("ece276a/icp_warm_up/drill/{view}.npy"));
        let mut args = vec![os("icp"), os("--yaw-grid"), os("12")];
        if json {
            args.push(os("--json"));
        }
        args.extend([model.as_os_str(), cloud.as_os_str()]);
        let o = gridslam(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    // View 0 ends at the caps (40 coarse + 60 fine), view 1 converges (measured).
    let capped = run_view("0", false);
    assert!(
        capped
            .contains("100 iterations, did not converge (the fine stage stopped at its cap of 60)"),
        "{capped}"
    );
    let report: serde_json::Value = serde_json::from_str(&run_view("0", true)).unwrap();
    assert_eq!(report["converged"], false);
    let converged = run_view("1", false);
    assert!(!converged.contains("did not converge"), "{converged}");
}

#[test]
fn a_log_whose_odometry_never_moves_is_run_with_a_warning_and_flagged_in_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let lines = aces_lines(3000);
    // Every laser and odometry pose of every FLASER line zeroed: a log without odometry.
    let log = write_log(dir.path(), "still.clf", &lines, |_, f| {
        let n = beams(f);
        for field in &mut f[2 + n..2 + n + 6] {
            *field = "0".into();
        }
    });
    let out = dir.path().join("out");
    // Without --quiet: the warning is one of the run's notices.
    let o = gridslam(&[os("run"), log.as_os_str(), os("--out"), out.as_os_str()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("still.clf: warning: the odometry never moves"),
        "{stderr}"
    );
    let report = |dir: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
    };
    assert_eq!(report(&out)["odometry_moves"], false);
    let clean = write_log(dir.path(), "clean.clf", &lines, |_, _| {});
    let clean_out = dir.path().join("clean");
    let o = gridslam(&[
        os("run"),
        clean.as_os_str(),
        os("--out"),
        clean_out.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("never moves"));
    assert_eq!(report(&dir.path().join("clean"))["odometry_moves"], true);
}
