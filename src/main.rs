//! The `gridslam` binary: everything is in [`gridslam::cli`].

fn main() {
    gridslam::cli::main();
}
