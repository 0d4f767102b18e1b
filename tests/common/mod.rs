//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A file of the shared real datasets. Panics (the test fails, it does not skip) when the data
/// is missing: CI provides `../shared/datasets`.
pub fn real_data(relative: &str) -> PathBuf {
    let path = gridslam::dataset::data_root().join(relative);
    assert!(
        path.exists(),
        "real dataset file {} is missing: set GRIDSLAM_DATA or provide ../shared/datasets",
        path.display()
    );
    path
}

/// Runs the `gridslam` binary with `args` and waits for it.
pub fn gridslam(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gridslam"))
        .args(args)
        .output()
        .unwrap()
}

/// `gridslam run INPUT --out OUT --quiet EXTRA...`.
pub fn run(input: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "run".as_ref(),
        input.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ];
    args.extend(extra.iter().map(|s| std::ffi::OsStr::new(*s)));
    gridslam(&args)
}
