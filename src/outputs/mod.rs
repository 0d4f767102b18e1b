//! Outputs: atomic files and folders, trajectories (TUM), map images, plots, reports.

pub mod atomic;
pub mod ply;
pub mod tum;
