//! A reader that closes gridslam's stdout early (`gridslam config | head -1`): the process
//! ends quietly, as `cat` or `grep` do (default SIGPIPE action), instead of panicking with
//! "failed printing to stdout: Broken pipe" and exit 101.

mod common;

use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Command, Output};

/// Runs `gridslam ARGS` with stdout a pipe whose read end is already closed, so that the
/// first write to stdout fails with EPIPE whatever the timing.
fn with_closed_stdout(args: &[&std::ffi::OsStr]) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(args)
        .stdout(writer)
        .output()
        .unwrap()
}

fn assert_quiet_sigpipe(output: &Output, what: &str) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !stderr.contains("panicked") && !stderr.contains("Broken pipe"),
        "{what}: {stderr}"
    );
    assert_ne!(output.status.code(), Some(101), "{what}: {stderr}");
    // Ended by SIGPIPE (13), like coreutils, not by an error exit.
    assert_eq!(
        output.status.signal(),
        Some(13),
        "{what}: {:?} {stderr}",
        output.status
    );
    assert!(stderr.trim().is_empty(), "{what}: {stderr}");
}

#[test]
fn config_into_a_closed_pipe_ends_quietly() {
    let output = with_closed_stdout(&["config".as_ref()]);
    assert_quiet_sigpipe(&output, "config");
}

fn tum(path: &Path, dx: f64) {
    let text: String = (0..50)
        .map(|i| format!("{}.0 {} 0.5 0 0 0 0 1\n", i, i as f64 * (1.0 + dx)))
        .collect();
    std::fs::write(path, text).unwrap();
}

#[test]
fn eval_into_a_closed_pipe_ends_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let (gt, est) = (dir.path().join("gt.tum"), dir.path().join("est.tum"));
    tum(&gt, 0.0);
    tum(&est, 0.01);
    for json in [false, true] {
        let mut args: Vec<&std::ffi::OsStr> = vec!["eval".as_ref(), "ate".as_ref()];
        args.extend([gt.as_os_str(), est.as_os_str()]);
        if json {
            args.push("--json".as_ref());
        }
        // The same command into a pipe that is read prints its result (the test can fail).
        let read = common::gridslam(&args);
        assert!(
            read.status.success(),
            "{}",
            String::from_utf8_lossy(&read.stderr)
        );
        assert!(!read.stdout.is_empty());
        assert_quiet_sigpipe(&with_closed_stdout(&args), "eval ate");
    }
}

#[test]
fn icp_into_a_closed_pipe_ends_quietly_and_keeps_its_output_folder() {
    let dir = tempfile::tempdir().unwrap();
    let views = dir.path().join("views");
    let model = common::real_data("ece276a/icp_warm_up/drill/model.mat");
    let cloud = common::real_data("ece276a/icp_warm_up/drill/1.npy");
    let output = with_closed_stdout(&[
        "icp".as_ref(),
        "--yaw-grid".as_ref(),
        "4".as_ref(),
        "--out".as_ref(),
        views.as_os_str(),
        model.as_os_str(),
        cloud.as_os_str(),
    ]);
    assert_quiet_sigpipe(&output, "icp");
    // Printing comes after the output folder is committed: complete, no temporary folder.
    assert!(views.join("icp_views.png").is_file());
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["views".to_string()]);
}
