//! The foundation every stage may use and that uses no stage: atomic files and output
//! folders, numeric text rows, order statistics, time-stamped trajectories (TUM files) and nearest-stamp
//! look-ups.

pub mod atomic;
pub mod limits;
pub mod numeric;
pub mod out_dir;
pub mod stats;
pub mod time_index;
pub mod tum;
