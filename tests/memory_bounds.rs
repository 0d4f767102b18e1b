//! Issue #14: no input can make gridslam allocate without bound. Decompressed data is capped
//! (`base::limits`: 1 GiB by default, `GRIDSLAM_MAX_DECOMPRESSED_MB`), KITTI scans are capped
//! (`dataset::kitti::MAX_SCAN_BYTES`); beyond a cap the input is refused in one line naming
//! the file and the cause. Each bound is tested with a small synthetic input built here.

mod common;

use std::io::Write;
use std::path::Path;
use std::process::{Command, Output};

/// Exit code 1, one stderr line holding every needle, no panic, and `dir` holding only `keep`.
fn assert_clean_failure(o: &Output, needles: &[&str], dir: &Path, keep: &[&str]) {
    common::assert_one_line_failure(o, needles);
    assert_eq!(common::entries(dir), keep, "left behind");
}

/// `gridslam ARGS` with `GRIDSLAM_MAX_DECOMPRESSED_MB` set to `limit_mb` (or unset).
fn gridslam_with_limit(args: &[&std::ffi::OsStr], limit_mb: Option<&str>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_gridslam"));
    cmd.args(args);
    match limit_mb {
        Some(mb) => cmd.env("GRIDSLAM_MAX_DECOMPRESSED_MB", mb),
        None => cmd.env_remove("GRIDSLAM_MAX_DECOMPRESSED_MB"),
    };
    cmd.output().unwrap()
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

#[test]
fn a_gzip_log_beyond_the_decompression_limit_is_refused_naming_the_file() {
    // The first 3 MiB of ACES (real lines), gzip-compressed.
    let text = gridslam::dataset::carmen::read_decompressed(&common::real_data(
        "carmen/radish_slamevaluation/aces.clf.bz2",
    ))
    .unwrap();
    let cut = text[..3 << 20].iter().rposition(|&b| b == b'\n').unwrap() + 1;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("aces.clf.gz");
    std::fs::write(&log, gzip(&text[..cut])).unwrap();
    let out = dir.path().join("out");
    let args = [
        "run".as_ref(),
        log.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ];
    let o = gridslam_with_limit(&args, Some("1"));
    assert_clean_failure(
        &o,
        &[
            "aces.clf.gz: ",
            "gzip data decompresses to more than 1 MiB",
            "GRIDSLAM_MAX_DECOMPRESSED_MB",
        ],
        dir.path(),
        &["aces.clf.gz"],
    );
    let o = gridslam_with_limit(&args, Some("lots"));
    assert_clean_failure(
        &o,
        &["GRIDSLAM_MAX_DECOMPRESSED_MB is \"lots\"", "MiB"],
        dir.path(),
        &["aces.clf.gz"],
    );
    // The same log under the default limit runs (the limit, not the log, refused it).
    let o = gridslam_with_limit(&args, None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("report.json").is_file());
}

#[test]
fn a_bzip2_bomb_stops_at_the_limit() {
    // 3 MiB of empty lines: 100 bytes of bzip2.
    let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::best());
    e.write_all(&vec![b'\n'; 3 << 20]).unwrap();
    let bomb = e.finish().unwrap();
    assert!(bomb.len() < 1000, "{}", bomb.len());
    let path = Path::new("bomb.clf.bz2");
    let err = gridslam::dataset::carmen::parse_log_bytes_limited(path, &bomb, false, 1 << 20)
        .expect_err("beyond the limit");
    let msg = err.to_string();
    assert!(
        msg.starts_with("bomb.clf.bz2: bzip2 data decompresses to more than 1 MiB"),
        "{msg}"
    );
    // Under a limit above its size it reads (an empty log: no messages).
    let log =
        gridslam::dataset::carmen::parse_log_bytes_limited(path, &bomb, false, 4 << 20).unwrap();
    assert!(log.flaser.is_empty() && log.odom.is_empty());
}

#[test]
fn an_npz_array_beyond_the_decompression_limit_is_refused() {
    use gridslam::dataset::npz::{NpyArray, NpyData, NpzFile, NpzWriter};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("Hokuyo20.npz");
    let mut w = NpzWriter::new(&path);
    // 2.4 MB of zeros: a few kB deflated.
    w.add(
        "ranges",
        &NpyArray::vector(NpyData::F64(vec![0.0; 300_000])),
    )
    .unwrap();
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.len() < 20_000, "{}", bytes.len());
    let mut npz = NpzFile::from_bytes_limited(&path, bytes.clone(), 1 << 20).unwrap();
    let msg = npz.array("ranges").unwrap_err().to_string();
    assert!(msg.contains("Hokuyo20.npz: array \"ranges\": "), "{msg}");
    assert!(msg.contains("decompresses to more than 1 MiB"), "{msg}");
    let mut npz = NpzFile::from_bytes_limited(&path, bytes, 4 << 20).unwrap();
    assert_eq!(npz.vector_f64("ranges").unwrap().len(), 300_000);
}

#[test]
fn a_kitti_scan_beyond_the_scan_limit_is_refused_before_it_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let seq = common::write_kitti_sequence(dir.path(), 3);
    // 65 MiB, a multiple of 16, sparse (no disk space used).
    let big = seq.join("velodyne/000001.bin");
    std::fs::OpenOptions::new()
        .write(true)
        .open(&big)
        .unwrap()
        .set_len(65 << 20)
        .unwrap();
    let out = dir.path().join("out");
    let args = [
        "kitti".as_ref(),
        seq.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ];
    let o = gridslam_with_limit(&args, None);
    assert_clean_failure(
        &o,
        &["000001.bin: ", "more than 64 MiB, the limit for one scan"],
        dir.path(),
        &["seq"],
    );
    // A "scan" without an end (a symlink to /dev/zero) is refused the same way, not read on.
    std::fs::remove_file(&big).unwrap();
    std::os::unix::fs::symlink("/dev/zero", &big).unwrap();
    let o = gridslam_with_limit(&args, None);
    assert_clean_failure(
        &o,
        &["000001.bin: ", "more than 64 MiB, the limit for one scan"],
        dir.path(),
        &["seq"],
    );
}

#[test]
fn an_absurd_ground_truth_pose_allocates_nothing_unbounded() {
    // The ground truth's second pose 1e12 m away: the KITTI metric, the plots and the
    // bird's-eye view are sized by fixed limits, not by the extent. Run under a 4 GiB address
    // space limit, so that an allocation scaled by the extent would abort the run.
    let dir = tempfile::tempdir().unwrap();
    let seq = common::write_kitti_sequence(dir.path(), 4);
    let gt = dir.path().join("poses.txt");
    std::fs::write(
        &gt,
        "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1e12 0 1 0 0 0 0 1 -1e12\n1 0 0 0 0 1 0 0 0 0 1 0\n\
         1 0 0 0 0 1 0 0 0 0 1 0\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let script = "ulimit -v 4194304 && exec \"$0\" kitti \"$1\" --gt \"$2\" --out \"$3\" --quiet";
    let o = Command::new("sh")
        .args(["-c", script, env!("CARGO_BIN_EXE_gridslam")])
        .arg(&seq)
        .arg(&gt)
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{:?} {stderr}", o.status);
    for file in ["report.json", "map_bev.png"] {
        assert!(out.join(file).is_file(), "{file}");
    }
}
