//! How many threads a parallel stage may start.

/// The cores this process may run on (1 where the system cannot tell): the default number of
/// threads of every parallel stage (ICP's correspondences, bzip2 blocks, batch jobs, the
/// simulator's Kinect frames).
pub fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
