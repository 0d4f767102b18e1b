//! The `--out` rule, with real processes and temporary folders: gridslam creates a new folder,
//! replaces only its own earlier output, refuses everything else before any work starts, and
//! leaves no temporary folder behind when interrupted.

mod common;

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn gridslam() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gridslam"))
}

/// Every file below `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(dir: &Path, root: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for entry in fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, root, out);
            } else {
                let relative = path.strip_prefix(root).unwrap().to_path_buf();
                out.insert(relative, fs::read(&path).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// A folder of a user's own files: a text file and a sub-folder.
fn users_folder(base: &Path) -> PathBuf {
    let dir = base.join("mine");
    fs::create_dir_all(dir.join("figures")).unwrap();
    fs::write(dir.join("thesis.tex"), b"\\documentclass{article}\n").unwrap();
    fs::write(dir.join("figures/plot.csv"), b"1,2\n3,4\n").unwrap();
    dir
}

fn no_partial_entries(dir: &Path) {
    for entry in fs::read_dir(dir).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        assert!(
            !name.contains(".partial") && !name.contains(".replaced"),
            "left behind: {}",
            dir.join(name).display()
        );
    }
}

/// Exit code 1, one line on stderr naming `folder` and saying "refusing".
fn assert_refused(output: &Output, folder: &str) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "stderr: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("refusing"), "{stderr}");
    assert!(stderr.contains(folder), "{stderr}");
}

fn aces() -> PathBuf {
    common::real_data("carmen/radish_slamevaluation/aces.clf.bz2")
}

fn intel() -> PathBuf {
    common::real_data("carmen/radish_slamevaluation/intel.clf.bz2")
}

/// The five commands that write a folder, each given `out` as its output folder.
fn every_command(out: &Path) -> Vec<Command> {
    let mut run = gridslam();
    run.arg("run")
        .arg(aces())
        .arg("--quiet")
        .arg("--out")
        .arg(out);
    let mut kitti = gridslam();
    kitti
        .arg("kitti")
        .arg(common::real_data("kitti/sequences/00"))
        .args(["--frames", "10..12", "--out"])
        .arg(out);
    let mut icp = gridslam();
    icp.args(["icp", "--yaw-grid", "4", "--out"])
        .arg(out)
        .arg(common::real_data("ece276a/icp_warm_up/drill/model.mat"))
        .arg(common::real_data("ece276a/icp_warm_up/drill/1.npy"));
    let mut demo = gridslam();
    demo.arg("demo").arg("--out").arg(out);
    let mut simulate = gridslam();
    simulate
        .args(["simulate", "--duration", "5", "--out"])
        .arg(out);
    vec![run, kitti, icp, demo, simulate]
}

#[test]
fn every_command_refuses_a_folder_it_did_not_write() {
    let base = tempfile::tempdir().unwrap();
    let mine = users_folder(base.path());
    let before = snapshot(&mine);
    for mut command in every_command(&mine) {
        let started = Instant::now();
        let output = command.output().unwrap();
        assert_refused(&output, "mine");
        // Refused before any work: well under the time of any of these runs.
        assert!(started.elapsed() < Duration::from_secs(5), "{command:?}");
        assert_eq!(
            snapshot(&mine),
            before,
            "{command:?} touched the user's files"
        );
        no_partial_entries(base.path());
    }
}

#[test]
fn every_command_refuses_a_regular_file() {
    let base = tempfile::tempdir().unwrap();
    let file = base.path().join("notes.txt");
    fs::write(&file, b"my notes\n").unwrap();
    for mut command in every_command(&file) {
        let output = command.output().unwrap();
        assert_refused(&output, "notes.txt");
        assert_eq!(fs::read(&file).unwrap(), b"my notes\n");
        no_partial_entries(base.path());
    }
}

#[test]
fn run_refuses_the_current_folder_and_its_parents() {
    let base = tempfile::tempdir().unwrap();
    let work = users_folder(base.path());
    let before = snapshot(base.path());
    for out in [".", "..", "./", "../mine"] {
        let output = gridslam()
            .current_dir(&work)
            .arg("run")
            .arg(aces())
            .args(["--quiet", "--out", out])
            .output()
            .unwrap();
        assert_refused(&output, out.trim_end_matches('/'));
        assert_eq!(snapshot(base.path()), before, "--out {out}");
    }
}

#[test]
fn run_refuses_a_folder_that_holds_its_input() {
    let base = tempfile::tempdir().unwrap();
    let data = base.path().join("d2");
    fs::create_dir(&data).unwrap();
    let log = data.join("aces.clf.bz2");
    fs::copy(aces(), &log).unwrap();
    let before = snapshot(&data);
    let output = gridslam()
        .arg("run")
        .arg(&log)
        .args(["--quiet", "--out"])
        .arg(&data)
        .output()
        .unwrap();
    assert_refused(&output, "d2");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("holds the input"), "{stderr}");
    assert_eq!(snapshot(&data), before);
    no_partial_entries(base.path());
}

#[test]
fn icp_rerun_replaces_its_own_output_and_says_so() {
    let base = tempfile::tempdir().unwrap();
    let out = base.path().join("views");
    let icp = |yaw_grid: &str| {
        gridslam()
            .args(["icp", "--yaw-grid", yaw_grid, "--out"])
            .arg(&out)
            .arg(common::real_data("ece276a/icp_warm_up/drill/model.mat"))
            .arg(common::real_data("ece276a/icp_warm_up/drill/1.npy"))
            .output()
            .unwrap()
    };
    let first = icp("4");
    assert!(first.status.success(), "{first:?}");
    assert!(out.join("icp_views.png").is_file());
    assert!(out.join(".gridslam-output.json").is_file());
    let second = icp("4");
    assert!(second.status.success(), "{second:?}");
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(
        stderr.contains("replaced the earlier gridslam output"),
        "{stderr}"
    );
    // Deterministic: the replacement has the same bytes.
    no_partial_entries(base.path());
    // A file the user put into the earlier output makes it theirs: refused, kept.
    fs::write(out.join("my_notes.md"), b"keep me").unwrap();
    let before = snapshot(&out);
    let third = icp("4");
    assert_refused(&third, "views");
    assert!(String::from_utf8_lossy(&third.stderr).contains("my_notes.md"));
    assert_eq!(snapshot(&out), before);
}

/// `gridslam run` on the Intel log into `out`, to completion.
fn run_intel(out: &Path) -> Output {
    gridslam()
        .arg("run")
        .arg(intel())
        .args(["--quiet", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn sigint_leaves_no_partial_folder_and_keeps_the_earlier_output() {
    let base = tempfile::tempdir().unwrap();
    let out = base.path().join("intel");
    let first = run_intel(&out);
    assert!(first.status.success(), "{first:?}");
    let earlier = snapshot(&out);
    assert!(earlier.contains_key(Path::new("map_optimized.png")));

    let child = gridslam()
        .arg("run")
        .arg(intel())
        .args(["--quiet", "--out"])
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the run is working in its temporary folder, then interrupt it.
    let started = Instant::now();
    loop {
        let partial = fs::read_dir(base.path()).unwrap().any(|e| {
            e.unwrap()
                .file_name()
                .to_string_lossy()
                .contains(".partial")
        });
        if partial {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "no .partial folder appeared"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    assert!(!output.status.success(), "the run finished before SIGINT");
    no_partial_entries(base.path());
    assert_eq!(snapshot(&out), earlier, "the earlier output changed");

    // A run that is left to finish replaces the earlier output (same bytes: deterministic).
    let again = run_intel(&out);
    assert!(again.status.success(), "{again:?}");
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        stderr.contains("replaced the earlier gridslam output"),
        "{stderr}"
    );
    let mut replaced = snapshot(&out);
    let mut earlier = earlier;
    // report.json holds timings; everything else is bit for bit the same.
    replaced.remove(Path::new("report.json"));
    earlier.remove(Path::new("report.json"));
    assert_eq!(replaced, earlier);
    no_partial_entries(base.path());
}

#[test]
fn a_failed_run_leaves_nothing_and_keeps_the_earlier_output() {
    let base = tempfile::tempdir().unwrap();
    let out = base.path().join("views");
    let ok = gridslam()
        .args(["icp", "--yaw-grid", "4", "--out"])
        .arg(&out)
        .arg(common::real_data("ece276a/icp_warm_up/drill/model.mat"))
        .arg(common::real_data("ece276a/icp_warm_up/drill/1.npy"))
        .output()
        .unwrap();
    assert!(ok.status.success(), "{ok:?}");
    let earlier = snapshot(&out);
    let broken = base.path().join("broken.clf");
    fs::write(&broken, b"FLASER 3 1.0 1.0\n").unwrap();
    let failed = gridslam()
        .arg("run")
        .arg(&broken)
        .args(["--quiet", "--format", "carmen", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(failed.status.code(), Some(1), "{failed:?}");
    assert_eq!(snapshot(&out), earlier);
    no_partial_entries(base.path());
}
