//! gridslam: 2D occupancy-grid LiDAR SLAM with a 3D mode on the same generic core.
