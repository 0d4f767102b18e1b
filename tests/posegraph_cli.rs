//! `gridslam posegraph` end to end: JSON output, --out round trip, and one clear error (file,
//! line, what) with a non-zero exit for each kind of bad input.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn gridslam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(args)
        .output()
        .expect("run gridslam")
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

const SE2_INFO: &str = "100 0 0 100 0 1000";

/// A 4-pose SE(2) square with one loop closure, slightly wrong initial guess.
fn square_g2o() -> String {
    let mut s = String::new();
    let guess = [
        (0.0, 0.0, 0.0),
        (1.1, 0.1, 1.5),
        (1.0, 1.2, 3.2),
        (-0.1, 0.9, -1.5),
    ];
    for (k, (x, y, t)) in guess.iter().enumerate() {
        s.push_str(&format!("VERTEX_SE2 {k} {x} {y} {t}\n"));
    }
    let quarter = std::f64::consts::FRAC_PI_2;
    for k in 0..4 {
        s.push_str(&format!(
            "EDGE_SE2 {k} {} 1 0 {quarter} {SE2_INFO}\n",
            (k + 1) % 4
        ));
    }
    s
}

fn assert_fails_with(path: &Path, expected: &[&str]) {
    let out = gridslam(&["posegraph", path.to_str().unwrap(), "--json"]);
    assert!(!out.status.success(), "should fail on {}", path.display());
    assert!(out.stdout.is_empty(), "no JSON on failure");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "one-line error: {err}");
    assert!(
        err.contains(path.to_str().unwrap()),
        "names the file: {err}"
    );
    for e in expected {
        assert!(err.contains(e), "{err:?} should contain {e:?}");
    }
}

#[test]
fn json_has_the_contract_keys_and_out_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let input = write(dir.path(), "square.g2o", &square_g2o());
    let output = dir.path().join("opt.g2o");
    let out = gridslam(&[
        "posegraph",
        input.to_str().unwrap(),
        "--out",
        output.to_str().unwrap(),
        "--method",
        "lm",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "poses",
        "edges",
        "chi2_initial",
        "chi2_final",
        "sesync_objective",
        "iterations",
        "load_seconds",
        "optimize_seconds",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["poses"], 4);
    assert_eq!(v["edges"], 4);
    // Consistent square: the optimum fits all measurements exactly.
    assert!(v["chi2_initial"].as_f64().unwrap() > 1.0);
    assert!(v["chi2_final"].as_f64().unwrap() < 1e-12, "{v}");
    assert!(v["sesync_objective"].as_f64().unwrap() < 1e-12, "{v}");
    // Re-optimising the written result changes nothing.
    let again = gridslam(&["posegraph", output.to_str().unwrap(), "--json"]);
    let w: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert!(w["chi2_initial"].as_f64().unwrap() < 1e-12, "{w}");
}

#[test]
fn chordal_init_and_sesync_cost_on_real_intel() {
    let path = common::real_data("posegraph/2d/intel_sesync.g2o");
    let out = gridslam(&[
        "posegraph",
        path.to_str().unwrap(),
        "--init",
        "chordal",
        "--cost",
        "sesync",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = v["sesync_objective"].as_f64().unwrap();
    assert!((f - 52.35).abs() / 52.35 < 1e-3, "{v}");
    assert_eq!(v["poses"], 1728);
    assert_eq!(v["edges"], 2512);
}

#[test]
fn malformed_line_is_reported_with_line_number() {
    let dir = tempfile::tempdir().unwrap();
    let text = square_g2o().replace("VERTEX_SE2 2 1 1.2 3.2", "VERTEX_SE2 2 1 1.2");
    let path = write(dir.path(), "short.g2o", &text);
    assert_fails_with(
        &path,
        &["line 3", "VERTEX_SE2", "expected 4 fields, found 3"],
    );
    let text = square_g2o().replace("VERTEX_SE2 1 1.1", "VERTEX_SE2 1 1,1");
    let path = write(dir.path(), "comma.g2o", &text);
    assert_fails_with(&path, &["line 2", "bad number \"1,1\""]);
}

#[test]
fn unknown_tag_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!("{}EDGE2 0 2 1 0 0 1 0 1 1 0 0\n", square_g2o());
    let path = write(dir.path(), "toro.g2o", &text);
    assert_fails_with(&path, &["line 9", "unknown tag \"EDGE2\""]);
}

#[test]
fn edge_to_missing_vertex_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!("{}EDGE_SE2 1 7 1 0 0 {SE2_INFO}\n", square_g2o());
    let path = write(dir.path(), "missing.g2o", &text);
    assert_fails_with(&path, &["line 9", "vertex 7 does not exist"]);
}

#[test]
fn non_finite_value_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let text = square_g2o().replace("EDGE_SE2 1 2 1 0", "EDGE_SE2 1 2 nan 0");
    let path = write(dir.path(), "nan.g2o", &text);
    assert_fails_with(&path, &["line 6", "non-finite value \"nan\""]);
    let text = square_g2o().replace("VERTEX_SE2 3 -0.1", "VERTEX_SE2 3 inf");
    let path = write(dir.path(), "inf.g2o", &text);
    assert_fails_with(&path, &["line 4", "non-finite value \"inf\""]);
}

#[test]
fn indefinite_information_matrix_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    // Off-diagonal 200 > sqrt(100 · 100): indefinite.
    let text = square_g2o().replacen(SE2_INFO, "100 200 0 100 0 1000", 3);
    let path = write(dir.path(), "indefinite.g2o", &text);
    assert_fails_with(
        &path,
        &["line 5", "EDGE_SE2 0 1", "not symmetric positive definite"],
    );
}

#[test]
fn edges_only_file_starts_from_the_odometry_chain() {
    // No VERTEX lines: poses come from composing the edges; the loop closure is consistent,
    // so the chain already is the optimum.
    let dir = tempfile::tempdir().unwrap();
    let edges: String = square_g2o()
        .lines()
        .filter(|l| l.starts_with("EDGE"))
        .map(|l| format!("{l}\n"))
        .collect();
    let path = write(dir.path(), "edges.g2o", &edges);
    let out = gridslam(&["posegraph", path.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["poses"], 4);
    assert!(v["chi2_initial"].as_f64().unwrap() < 1e-20, "{v}");
}
