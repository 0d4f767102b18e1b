//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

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
