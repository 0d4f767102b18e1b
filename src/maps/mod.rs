//! Maps: the log-odds occupancy grid with Bresenham ray tracing, and the texture map.

pub mod occupancy;
pub mod texture;
