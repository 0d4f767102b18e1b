//! Outputs: map images, plots, reports, and (with
//! the `rerun` feature) interactive recordings.

pub mod mapfiles;
pub mod plot;
pub mod ply;
pub mod progress;
#[cfg(feature = "rerun")]
pub mod recording;
pub mod report;
pub mod results;
