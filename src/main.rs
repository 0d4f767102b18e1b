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
    /// 3D LiDAR odometry on a KITTI odometry sequence (velodyne/*.bin).
    Kitti(gridslam::pipeline::kitti::KittiArgs),
    /// Score results against ground truth.
    Eval {
        #[command(subcommand)]
        which: EvalCommand,
    },
    /// Optimise a g2o pose graph (SE(2) or SE(3)).
    Posegraph(gridslam::graph::PosegraphArgs),
}

#[derive(Subcommand)]
enum EvalCommand {
    /// The official KITTI odometry metric (t_rel %, r_rel deg/100 m) plus per-frame errors.
    Kitti(gridslam::eval::kitti::EvalKittiArgs),
}

fn main() {
    let cli = Cli::parse();
    let result: gridslam::Result<()> = match cli.command {
        Command::Kitti(args) => gridslam::pipeline::kitti::run_kitti(&args),
        Command::Eval { which } => match which {
            EvalCommand::Kitti(args) => gridslam::eval::kitti::run_eval_kitti(&args),
        },
        Command::Posegraph(args) => gridslam::graph::run_posegraph(&args),
    };
    if let Err(e) = result {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
