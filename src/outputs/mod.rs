//! Outputs: atomic files and folders, trajectories (TUM), map images, plots, reports, and (with
//! the `rerun` feature) interactive recordings.

pub mod atomic;
pub mod mapfiles;
pub mod out_dir;
pub mod plot;
pub mod ply;
pub mod progress;
#[cfg(feature = "rerun")]
pub mod recording;
pub mod report;
pub mod tum;
