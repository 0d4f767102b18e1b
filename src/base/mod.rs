//! The foundation every stage may use and that uses no stage: atomic files and output
//! folders, numeric text rows, and time-stamped trajectories (TUM files).

pub mod atomic;
pub mod limits;
pub mod numeric;
pub mod out_dir;
pub mod tum;
