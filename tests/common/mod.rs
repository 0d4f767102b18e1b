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

/// Exit code 1, exactly one stderr line holding every needle, and no panic.
pub fn assert_one_line_failure(o: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for needle in needles {
        assert!(stderr.contains(needle), "{stderr} lacks {needle}");
    }
}

/// The names in a folder, sorted.
pub fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// A tiny KITTI sequence folder `dir/seq`: `n` scans of 2000 finite points (a box of walls
/// seen from the middle, so registration has something to lock onto, 0.5 m further each
/// scan) and a calib with Tr.
pub fn write_kitti_sequence(dir: &Path, n: usize) -> PathBuf {
    let seq = dir.join("seq");
    std::fs::create_dir_all(seq.join("velodyne")).unwrap();
    for frame in 0..n {
        let mut bytes = Vec::new();
        for i in 0..2000 {
            let a = i as f32 * 0.0031415;
            let (x, y, z) = (
                10.0 * a.cos() - 0.5 * frame as f32,
                8.0 * a.sin(),
                (i % 7) as f32 * 0.3 - 1.0,
            );
            for v in [x, y, z, 0.5f32] {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        std::fs::write(seq.join(format!("velodyne/{frame:06}.bin")), bytes).unwrap();
    }
    std::fs::write(
        seq.join("calib.txt"),
        "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nTr: 0 -1 0 0 0 0 -1 0 1 0 0 0\n",
    )
    .unwrap();
    seq
}
