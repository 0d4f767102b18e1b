//! Dataset readers: the ECE 276A course layout, CARMEN logs, KITTI sequences.

pub mod ece276a;
