//! The `gridslam` command line: a thin layer that parses arguments and calls the library.

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "gridslam",
    version,
    about = "2D occupancy-grid LiDAR SLAM (and a 3D KITTI mode)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Optimise a g2o pose graph (SE(2) or SE(3)).
    Posegraph(gridslam::graph::PosegraphArgs),
}

fn main() {
    let cli = Cli::parse();
    let result: gridslam::Result<()> = match cli.command {
        Command::Posegraph(args) => gridslam::graph::run_posegraph(&args),
    };
    if let Err(e) = result {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
