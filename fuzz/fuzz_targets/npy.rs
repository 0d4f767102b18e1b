//! Single `.npy` arrays: `dataset::npz::parse_npy` (any dtype and shape) and the ICP warm-up's
//! (N, 3) cloud reader `dataset::clouds::parse_npy_cloud`.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let _ = gridslam::dataset::npz::parse_npy(data);
    let _ = gridslam::dataset::clouds::parse_npy_cloud(Path::new("fuzz.npy"), data);
});
