//! `.npz` archives: `dataset::npz::NpzFile::from_bytes_limited`, every typed accessor on every array
//! it lists, and the four ECE 276A readers (encoders, IMU, Hokuyo, Kinect) on the same bytes.
#![no_main]
use gridslam::dataset::ece276a;
use gridslam::dataset::npz::NpzFile;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

/// Decompressed bytes per array: 32 KiB, far below the default (1 GiB), so that a deflate bomb is
/// refused within libFuzzer's time and memory limits; the same check as with the default. Every
/// accessor below inflates its array again, so the limit bounds the cost of an input eight times
/// over (at 4 MiB the target ran under 200 executions a second, at 256 KiB near 60 under load).
const LIMIT: u64 = 32 << 10;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.npz");
    let Ok(mut npz) = NpzFile::from_bytes_limited(path, data.to_vec(), LIMIT) else {
        return;
    };
    let names = npz.array_names().to_vec();
    for name in &names {
        let _ = npz.array(name);
        let _ = npz.scalar_f64(name);
        let _ = npz.scalar_i64(name);
        let _ = npz.vector_f64(name);
        let _ = npz.columns_f64::<3>(name);
        let _ = npz.columns_i16::<4>(name);
        let _ = npz.matrix_columns_f32(name);
    }
    let _ = npz.array("missing");
    let open =
        || NpzFile::from_bytes_limited(path, data.to_vec(), LIMIT).expect("opened once already");
    let _ = ece276a::encoders_from_npz(open());
    let _ = ece276a::imu_from_npz(open());
    let _ = ece276a::hokuyo_from_npz(open());
    let _ = ece276a::kinect_from_npz(open());
});
