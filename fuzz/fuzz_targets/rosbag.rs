//! ROS bags: `dataset::rosbag::load_rosbag_bytes` (ROS 1 v2.0 with none/bz2/lz4 chunks, ROS 2
//! MCAP with uncompressed/zstd chunks, ROS 2 SQLite through SQLite's in-memory deserialize),
//! then the whole conversion to a 2D dataset (topic choice, odometry from the topic or `/tf`,
//! the laser pose from `/tf_static`, time-order checks); and the three message decoders
//! (`sensor_msgs/LaserScan`, `nav_msgs/Odometry`, `tf2_msgs/TFMessage`) on the raw bytes in
//! both wire formats (CDR and ROS 1).
#![no_main]
use gridslam::dataset::rosbag::{self, RosbagOptions, Wire};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

/// Decompressed data per input: 4 MiB, far below the default (1 GiB), so that a decompression bomb
/// is refused within libFuzzer's time and memory limits; the same check as with the default.
const LIMIT: u64 = 4 << 20;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.bag");
    let _ = rosbag::load_rosbag_bytes(path, data, &RosbagOptions::default(), LIMIT);
    for wire in [Wire::Cdr, Wire::Ros1] {
        let _ = rosbag::decode_laser_scan(data, wire);
        let _ = rosbag::decode_odometry(data, wire);
        let _ = rosbag::decode_tf_message(data, wire);
    }
});
