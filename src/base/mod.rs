//! The foundation every stage may use and that uses no stage: atomic files and output
//! folders, the number of cores, decompression (bzip2 on every core), numeric text rows,
//! order statistics, time-stamped trajectories (TUM files) and nearest-stamp look-ups.

pub mod atomic;
pub mod bzip2_blocks;
pub mod cores;
pub mod decompress;
pub mod limits;
pub mod numeric;
pub mod out_dir;
pub mod stats;
pub mod time_index;
pub mod tum;
