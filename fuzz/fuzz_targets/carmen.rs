//! CARMEN logs (plain, bzip2, gzip): `dataset::carmen::parse_log_bytes_limited` with and
//! without the time-stamp repair, then the time-order checks and the numeric PARAM lookups the
//! loader uses.
#![no_main]
use gridslam::dataset::carmen::{self, LaserKind};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

/// Decompressed data per input: 40 KiB, far below the default (1 GiB), so that a decompression
/// bomb is refused within libFuzzer's time and memory limits; the same check as with the default.
/// Above two of the reader's 16 KiB chunks under the fuzzer (`cfg(fuzzing)`), so inputs still
/// reach the threaded (multi-chunk) path.
const LIMIT: u64 = 40 << 10;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.clf");
    for repair in [false, true] {
        if let Ok(log) = carmen::parse_log_bytes_limited(path, data, repair, LIMIT) {
            let _ = log.check_odom_time_order(path);
            let _ = log.check_laser_time_order(path, LaserKind::Flaser);
            let _ = log.check_laser_time_order(path, LaserKind::RobotLaser1);
            for name in ["robot_front_laser_max", "robot_frontlaser_offset"] {
                let _ = log.param_f64(path, name);
            }
        }
    }
});
