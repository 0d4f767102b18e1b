//! MATLAB 5 MAT-files: `dataset::clouds::parse_mat_cloud` (the ICP warm-up's `model.mat`,
//! variable `Mdata`, a (3, M) double matrix in millimetres).
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.mat");
    let _ = gridslam::dataset::clouds::parse_mat_cloud(path, data, "Mdata", 1e-3);
});
