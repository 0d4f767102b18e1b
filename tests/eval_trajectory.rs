//! Relations metric and ATE / RPE: analytic cases, bad input, the CLI, and the real
//! ACES relations file.

mod common;

use gridslam::base::tum::{StampedPose, read_tum, write_tum};
use gridslam::eval::relations::Relation;
use gridslam::eval::{ate, relations};
use gridslam::geometry::{Rigid2, Rigid3, wrap_angle};
use nalgebra::{Rotation3, Vector3};
use std::path::Path;
use std::process::Command;

fn planar_path(n: usize) -> Vec<StampedPose> {
    // A curvy planar path: 0.3 m steps, heading changing smoothly.
    let mut pose = Rigid2::identity();
    (0..n)
        .map(|i| {
            let step = Rigid2::from_xy_yaw(0.3, 0.0, 0.15 * (i as f64 * 0.2).sin());
            let stamped = StampedPose {
                time_s: 100.0 + i as f64 * 0.025,
                pose: pose.to_rigid3(),
            };
            pose = pose.compose(&step);
            stamped
        })
        .collect()
}

fn exact_relations(traj: &[StampedPose], pairs: &[(usize, usize)]) -> Vec<Relation> {
    pairs
        .iter()
        .map(|&(a, b)| Relation {
            t1_s: traj[a].time_s,
            t2_s: traj[b].time_s,
            delta: traj[a].pose.between(&traj[b].pose),
        })
        .collect()
}

fn some_pairs(n: usize) -> Vec<(usize, usize)> {
    let mut pairs: Vec<(usize, usize)> = (0..n - 1).map(|i| (i, i + 1)).collect();
    pairs.extend((0..n / 2).map(|i| (i, n - 1 - i))); // long-range ones too
    pairs
}

#[test]
fn exact_relations_give_zero_error() {
    let traj = planar_path(60);
    let rels = exact_relations(&traj, &some_pairs(60));
    let report = relations::evaluate(&traj, &rels);
    assert_eq!(report.matched, rels.len());
    assert_eq!(report.unmatched, 0);
    assert!(report.trans_mean_m < 1e-12 && report.trans_sq_mean < 1e-20);
    assert!(report.rot_mean_deg < 1e-6, "{}", report.rot_mean_deg);
}

#[test]
fn perturbed_relations_give_hand_computed_errors() {
    // δ* = δ ⊕ c_k with c_k = (a_k, 0, b_k): the error δ*⁻¹ ⊕ δ = c_k⁻¹, so the translational
    // error is exactly a_k and the rotational error |b_k|.
    let traj = planar_path(40);
    let pairs = some_pairs(40);
    let mut rels = exact_relations(&traj, &pairs);
    let mut a = Vec::new();
    let mut b_deg = Vec::new();
    for (k, rel) in rels.iter_mut().enumerate() {
        let ak = 0.05 + 0.01 * (k % 5) as f64;
        let bk_deg: f64 = if k % 2 == 0 { 2.0 } else { -3.0 };
        let c = Rigid2::from_xy_yaw(0.0, ak, bk_deg.to_radians()).to_rigid3();
        rel.delta = rel.delta.compose(&c);
        a.push(ak);
        b_deg.push(f64::abs(bk_deg));
    }
    let report = relations::evaluate(&traj, &rels);
    let n = a.len() as f64;
    let mean = a.iter().sum::<f64>() / n;
    let std = (a.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    let rot_mean = b_deg.iter().sum::<f64>() / n;
    let rot_sq = b_deg.iter().map(|v| v * v).sum::<f64>() / n;
    assert!((report.trans_mean_m - mean).abs() < 1e-12);
    assert!((report.trans_std_m - std).abs() < 1e-12);
    assert!((report.trans_sq_mean - a.iter().map(|v| v * v).sum::<f64>() / n).abs() < 1e-12);
    assert!((report.rot_mean_deg - rot_mean).abs() < 1e-9);
    assert!((report.rot_sq_mean - rot_sq).abs() < 1e-7);
    let e = &report.errors[1];
    assert!((e.trans_m - 0.06).abs() < 1e-12 && (e.rot_deg - 3.0).abs() < 1e-9);
}

#[test]
fn rotational_error_is_wrapped() {
    // Estimate turns +179°, reference says −179°: the error is 2°, not 358°.
    let traj = vec![
        StampedPose {
            time_s: 1.0,
            pose: Rigid3::identity(),
        },
        StampedPose {
            time_s: 2.0,
            pose: Rigid2::from_xy_yaw(1.0, 0.0, 179f64.to_radians()).to_rigid3(),
        },
    ];
    let rel = Relation::from_xyz_rpy(1.0, 2.0, [1.0, 0.0, 0.0], [0.0, 0.0, -179f64.to_radians()]);
    let report = relations::evaluate(&traj, &[rel]);
    assert!(
        (report.rot_mean_deg - 2.0).abs() < 1e-9,
        "{}",
        report.rot_mean_deg
    );
    assert!(report.trans_mean_m < 1e-12);
}

#[test]
fn relation_rpy_is_z_y_x() {
    let (roll, pitch, yaw) = (0.1, -0.2, 0.3);
    let rel = Relation::from_xyz_rpy(0.0, 1.0, [1.0, 2.0, 3.0], [roll, pitch, yaw]);
    let expected = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), pitch)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), roll);
    assert!((rel.delta.rotation - expected.matrix()).norm() < 1e-12);
}

#[test]
fn unmatched_relations_are_counted_not_dropped() {
    let traj = planar_path(20);
    let mut rels = exact_relations(&traj, &some_pairs(20));
    let total = rels.len();
    rels[3].t2_s += 0.01; // 10 ms off: beyond the 1e-4 s tolerance
    rels[7].t1_s = 5.0; // not in the trajectory at all
    rels[9].t1_s += 5e-5; // within tolerance: still matched
    let report = relations::evaluate(&traj, &rels);
    assert_eq!(report.unmatched, 2);
    assert_eq!(report.matched, total - 2);
    assert_eq!(report.unmatched_indices, vec![3, 7]);
    let json = serde_json::to_value(&report).unwrap();
    assert_eq!(json["unmatched"], 2);
}

#[test]
fn report_json_has_exactly_the_contract_keys() {
    let traj = planar_path(10);
    let report = relations::evaluate(&traj, &exact_relations(&traj, &some_pairs(10)));
    let json = serde_json::to_value(&report).unwrap();
    let mut keys: Vec<&str> = json
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "matched",
            "rot_mean_deg",
            "rot_sq_mean",
            "rot_std_deg",
            "trans_mean_m",
            "trans_sq_mean",
            "trans_std_m",
            "unmatched"
        ]
    );
    let ate = ate::evaluate(&traj, &traj);
    let json = serde_json::to_value(&ate).unwrap();
    let mut keys: Vec<&str> = json
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "ate_rmse_m",
            "matched",
            "rpe_rot_rmse_deg",
            "rpe_trans_rmse_m"
        ]
    );
}

#[test]
fn aces_relations_parse_and_score_identity_trajectory() {
    let path = common::real_data("carmen/radish_slamevaluation/aces.relations");
    let rels = relations::read_relations(&path).unwrap();
    assert_eq!(rels.len(), 1279);
    // Independent reading of the raw text for the checks below.
    let text = std::fs::read_to_string(&path).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(
        rows.iter()
            .all(|r| r.len() == 8 && r[4] == 0.0 && r[5] == 0.0 && r[6] == 0.0)
    );
    let dt: Vec<f64> = rows.iter().map(|r| r[1] - r[0]).collect();
    let (dt_min, dt_max) = dt
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &d| (a.min(d), b.max(d)));
    assert!(
        (0.1..0.12).contains(&dt_min) && (1100.0..1102.0).contains(&dt_max),
        "{dt_min} {dt_max}"
    );

    // A trajectory standing still at every relation stamp, written to and read from TUM (6
    // decimals): every relation matches, and the error of each is the reference motion
    // itself: ‖(x, y)‖ and |yaw|.
    let mut stamps: Vec<f64> = rows.iter().flat_map(|r| [r[0], r[1]]).collect();
    stamps.sort_by(f64::total_cmp);
    stamps.dedup();
    let traj: Vec<StampedPose> = stamps
        .iter()
        .map(|&t| StampedPose {
            time_s: t,
            pose: Rigid3::identity(),
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let tum = dir.path().join("still.tum");
    write_tum(&tum, &traj).unwrap();
    let traj = read_tum(&tum).unwrap();
    let report = relations::evaluate(&traj, &rels);
    assert_eq!((report.matched, report.unmatched), (1279, 0));
    let n = rows.len() as f64;
    let trans_mean = rows.iter().map(|r| r[2].hypot(r[3])).sum::<f64>() / n;
    let rot_mean = rows
        .iter()
        .map(|r| wrap_angle(r[7]).abs().to_degrees())
        .sum::<f64>()
        / n;
    assert!(
        (report.trans_mean_m - trans_mean).abs() < 1e-9,
        "{} {}",
        report.trans_mean_m,
        trans_mean
    );
    assert!(
        (report.rot_mean_deg - rot_mean).abs() < 1e-7,
        "{} {}",
        report.rot_mean_deg,
        rot_mean
    );

    // Dropping the poses of every tenth stamp leaves those relations unmatched and counted.
    let kept: Vec<StampedPose> = traj
        .iter()
        .enumerate()
        .filter(|(i, _)| i % 10 != 0)
        .map(|(_, p)| *p)
        .collect();
    let dropped: Vec<f64> = traj.iter().step_by(10).map(|p| p.time_s).collect();
    let expected_unmatched = rows
        .iter()
        .filter(|r| {
            dropped
                .iter()
                .any(|&t| (t - r[0]).abs() < 1e-4 || (t - r[1]).abs() < 1e-4)
        })
        .count();
    let report = relations::evaluate(&kept, &rels);
    assert!(expected_unmatched > 0);
    assert_eq!(report.unmatched, expected_unmatched);
    assert_eq!(report.matched + report.unmatched, 1279);
}

// ---- ATE / RPE ----

fn helix(n: usize) -> Vec<StampedPose> {
    (0..n)
        .map(|i| {
            let a = i as f64 * 0.1;
            StampedPose {
                time_s: i as f64 * 0.1,
                pose: Rigid3::new(
                    *Rotation3::from_euler_angles(0.1 * a.sin(), 0.05 * a.cos(), a).matrix(),
                    Vector3::new(5.0 * a.cos(), 5.0 * a.sin(), 0.2 * a),
                ),
            }
        })
        .collect()
}

#[test]
fn ate_of_rigidly_moved_copy_is_zero() {
    let gt = helix(80);
    let t_est_gt = Rigid3::new(
        *Rotation3::from_euler_angles(0.3, -0.2, 1.4).matrix(),
        Vector3::new(10.0, -4.0, 2.0),
    );
    let est: Vec<StampedPose> = gt
        .iter()
        .map(|p| StampedPose {
            time_s: p.time_s,
            pose: t_est_gt.compose(&p.pose),
        })
        .collect();
    let report = ate::evaluate(&gt, &est);
    assert_eq!(report.matched, 80);
    assert!(report.ate_rmse_m < 1e-9, "{}", report.ate_rmse_m);
    assert!(report.rpe_trans_rmse_m < 1e-9 && report.rpe_rot_rmse_deg < 1e-5);
    assert!((report.t_gt_est.compose(&t_est_gt).translation).norm() < 1e-9);
}

#[test]
fn ate_and_rpe_of_alternating_height_offsets() {
    // Each planar ground-truth position is visited twice; the estimate puts it d above, then
    // d below. The best rigid alignment is the identity (the offsets cancel in the centroid
    // and the cross-covariance), so ATE = d; consecutive offsets differ by 2d, so RPE = 2d,
    // and no rotation error.
    let d = 0.07;
    let planar = planar_path(30);
    let mut gt = Vec::new();
    let mut est = Vec::new();
    for (k, p) in planar.iter().enumerate() {
        for (j, sign) in [1.0, -1.0].into_iter().enumerate() {
            let time_s = (2 * k + j) as f64 * 0.05;
            gt.push(StampedPose {
                time_s,
                pose: p.pose,
            });
            let mut q = p.pose;
            q.translation.z += sign * d;
            est.push(StampedPose { time_s, pose: q });
        }
    }
    let report = ate::evaluate(&gt, &est);
    assert_eq!(report.matched, 60);
    assert!(
        (report.ate_rmse_m - d).abs() < 1e-9,
        "{}",
        report.ate_rmse_m
    );
    assert!((report.rpe_trans_rmse_m - 2.0 * d).abs() < 1e-9);
    assert!(report.rpe_rot_rmse_deg < 1e-6);
}

#[test]
fn rpe_of_alternating_heading_errors() {
    // Straight line, 0.5 m steps; the estimate's heading is alternately +α and −α off with
    // correct positions: ATE = 0, the relative rotation error is 2α, and the relative
    // translation error is ‖(R(∓α) − I) t‖ = 2 sin(α/2) · 0.5 m.
    let alpha = 3f64.to_radians();
    let gt: Vec<StampedPose> = (0..50)
        .map(|i| StampedPose {
            time_s: i as f64,
            pose: Rigid2::from_xy_yaw(0.5 * i as f64, 0.0, 0.0).to_rigid3(),
        })
        .collect();
    let est: Vec<StampedPose> = gt
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let a = if i % 2 == 0 { alpha } else { -alpha };
            StampedPose {
                time_s: p.time_s,
                pose: p
                    .pose
                    .compose(&Rigid2::from_xy_yaw(0.0, 0.0, a).to_rigid3()),
            }
        })
        .collect();
    let report = ate::evaluate(&gt, &est);
    assert!(report.ate_rmse_m < 1e-9);
    assert!(
        (report.rpe_rot_rmse_deg - 6.0).abs() < 1e-9,
        "{}",
        report.rpe_rot_rmse_deg
    );
    let expected = 2.0 * (alpha / 2.0).sin() * 0.5;
    assert!((report.rpe_trans_rmse_m - expected).abs() < 1e-12);
}

#[test]
fn ate_association_tolerance() {
    let gt = planar_path(40); // 25 ms apart
    let shifted = |dt: f64| -> Vec<StampedPose> {
        gt.iter()
            .map(|p| StampedPose {
                time_s: p.time_s + dt,
                pose: p.pose,
            })
            .collect()
    };
    assert_eq!(ate::evaluate(&gt, &shifted(0.004)).matched, 40);
    // 12 ms late: beyond the 10 ms default, and 13 ms from the next stamp.
    assert_eq!(ate::evaluate(&gt, &shifted(0.012)).matched, 0);
    let wide = ate::AteParams {
        max_time_diff_s: 0.02,
    };
    let report = ate::evaluate_with(&gt, &shifted(0.012), &wide);
    // The last estimate (12 ms after the last stamp) has only that stamp; the others pair
    // with the nearest stamp, the one 12 ms earlier.
    assert_eq!(report.matched, 40);
    assert!(report.pairs.iter().all(|&(g, e)| g == e));
    assert!(report.ate_rmse_m < 1e-9);
}

// ---- CLI and bad input ----

fn gridslam(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn one_line_error(stderr: &str, must_contain: &[&str]) {
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    for s in must_contain {
        assert!(lines[0].contains(s), "{stderr} lacks {s}");
    }
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn cli_relations_json_and_table() {
    let dir = tempfile::tempdir().unwrap();
    let traj = planar_path(30);
    let tum = dir.path().join("est.tum");
    write_tum(&tum, &traj).unwrap();
    let mut text = String::new();
    for r in exact_relations(&traj, &some_pairs(30)) {
        let d = r.delta.to_rigid2();
        // Reference 0.1 m further ahead than the estimate: error 0.1 m each.
        text += &format!(
            "{:.6} {:.6} {} {} 0 0 0 {}\n",
            r.t1_s,
            r.t2_s,
            d.x() + 0.1,
            d.y(),
            d.yaw()
        );
    }
    text += "999.0 1000.0 1 0 0 0 0 0\n";
    let rel = write(dir.path(), "r.relations", &text);
    let tum = tum.display().to_string();
    let (ok, stdout, stderr) = gridslam(&["eval", "relations", &tum, &rel, "--json"]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(stdout.trim().lines().count(), 1);
    assert_eq!(v["matched"], some_pairs(30).len());
    assert_eq!(v["unmatched"], 1);
    assert!((v["trans_mean_m"].as_f64().unwrap() - 0.1).abs() < 1e-5);
    assert!(
        stderr.contains("1 of") && stderr.contains("not in"),
        "{stderr}"
    );
    let (ok, stdout, _) = gridslam(&["eval", "relations", &tum, &rel]);
    assert!(
        ok && stdout.contains("trans [m]") && stdout.contains("rot [deg]"),
        "{stdout}"
    );
}

#[test]
fn cli_ate_json() {
    let dir = tempfile::tempdir().unwrap();
    let gt = helix(30);
    let (g, e) = (dir.path().join("gt.tum"), dir.path().join("est.tum"));
    write_tum(&g, &gt).unwrap();
    write_tum(&e, &gt).unwrap();
    let (ok, stdout, stderr) = gridslam(&[
        "eval",
        "ate",
        &g.display().to_string(),
        &e.display().to_string(),
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["matched"], 30);
    assert!(v["ate_rmse_m"].as_f64().unwrap() < 1e-6);
}

#[test]
fn bad_inputs_give_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let traj = planar_path(5);
    let tum = dir.path().join("est.tum");
    write_tum(&tum, &traj).unwrap();
    let tum = tum.display().to_string();
    let missing = dir.path().join("missing.relations").display().to_string();
    let (ok, _, err) = gridslam(&["eval", "relations", &tum, &missing]);
    assert!(!ok);
    one_line_error(&err, &["missing.relations"]);

    let short = write(dir.path(), "short.relations", "1 2 3 4 5 6 7\n");
    let (ok, _, err) = gridslam(&["eval", "relations", &tum, &short]);
    assert!(!ok);
    one_line_error(
        &err,
        &["short.relations", "line 1", "expected 8 values", "found 7"],
    );

    let empty = write(dir.path(), "empty.relations", "\n# nothing\n");
    let (ok, _, err) = gridslam(&["eval", "relations", &tum, &empty]);
    assert!(!ok);
    one_line_error(&err, &["empty.relations", "no relations"]);

    let words = write(dir.path(), "words.relations", "1 2 x 4 5 6 7 8\n");
    let (ok, _, err) = gridslam(&["eval", "relations", &tum, &words]);
    assert!(!ok);
    one_line_error(&err, &["words.relations", "line 1"]);

    let far = write(dir.path(), "far.relations", "1 2 0 0 0 0 0 0\n");
    let (ok, _, err) = gridslam(&["eval", "relations", &tum, &far]);
    assert!(!ok);
    let last = err.lines().last().unwrap();
    assert!(
        last.starts_with("error: ") && last.contains("far.relations"),
        "{err}"
    );

    let empty_tum = write(dir.path(), "empty.tum", "");
    let (ok, _, err) = gridslam(&["eval", "ate", &empty_tum, &tum]);
    assert!(!ok);
    one_line_error(&err, &["empty.tum", "no poses"]);

    let bad_tum = write(dir.path(), "bad.tum", "1 2 3 4 5 6 7 8 9\n");
    let (ok, _, err) = gridslam(&["eval", "ate", &tum, &bad_tum, "--json"]);
    assert!(!ok);
    one_line_error(&err, &["bad.tum", "expected 8 values"]);

    let missing_tum = dir.path().join("nope.tum").display().to_string();
    let (ok, _, err) = gridslam(&["eval", "ate", &missing_tum, &tum]);
    assert!(!ok);
    one_line_error(&err, &["nope.tum"]);

    // Library: the same errors come back as values.
    let e = relations::read_relations(Path::new(&short))
        .unwrap_err()
        .to_string();
    assert!(e.contains("short.relations") && !e.contains('\n'), "{e}");
}
