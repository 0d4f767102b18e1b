//! Outputs: atomic files and folders, trajectories (TUM), map images, plots, reports.

pub mod atomic;
pub mod mapfiles;
pub mod plot;
pub mod ply;
pub mod progress;
pub mod report;
pub mod tum;
