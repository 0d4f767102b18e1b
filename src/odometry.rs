//! Odometry: wheel encoders + IMU yaw rate, or logged odometry, at every scan time.
