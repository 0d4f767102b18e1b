//! Maps: the log-odds occupancy grid with Bresenham ray tracing, and the texture map.

pub mod bev;
pub mod bresenham;
pub mod occupancy;
pub mod texture;
pub mod tiles;

pub use occupancy::{MappingConfig, OccupancyGrid, build_map};
