//! KITTI Velodyne scans: `dataset::kitti::parse_velodyne_bin` (x, y, z, reflectance float32).
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let mut points = Vec::new();
    let path = Path::new("fuzz.bin");
    if let Ok(dropped) = gridslam::dataset::kitti::parse_velodyne_bin(path, data, &mut points) {
        assert_eq!(points.len() + dropped, data.len() / 16);
        assert!(points.iter().all(|p| p.iter().all(|v| v.is_finite())));
    }
});
