//! KITTI text files: poses (`parse_poses`), `calib.txt` (`parse_calib_tr`) and `times.txt`
//! (`parse_times`) of `dataset::kitti`, all on the same input.
#![no_main]
use gridslam::dataset::kitti;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    // The readers use `read_to_string`: non-UTF-8 is an I/O error before parsing.
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.txt");
    let _ = kitti::parse_poses(path, text);
    let _ = kitti::parse_calib_tr(path, text);
    let _ = kitti::parse_times(path, text);
});
