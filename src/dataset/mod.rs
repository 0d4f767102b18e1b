//! Dataset readers: the ECE 276A course layout, CARMEN logs, KITTI sequences.

pub mod ece276a;
pub mod kitti;

use std::path::PathBuf;

/// Where the shared real datasets live: `$GRIDSLAM_DATA`, else `../shared/datasets` beside
/// the crate root.
pub fn data_root() -> PathBuf {
    match std::env::var_os("GRIDSLAM_DATA") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/datasets"),
    }
}
