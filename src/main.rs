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
    /// Run 2D SLAM on a dataset folder (ECE 276A layout) or a CARMEN log.
    Run(gridslam::pipeline::run2d::RunArgs),
    /// Run every dataset under a folder, each into OUT/NAME/, with summary.csv and summary.md.
    Batch(gridslam::pipeline::batch::BatchArgs),
    /// Print the default configuration (TOML, documented).
    Config,
    /// 3D LiDAR odometry on a KITTI odometry sequence (velodyne/*.bin).
    Kitti(gridslam::pipeline::kitti::KittiArgs),
    /// Align a canonical model to a measured 3D cloud (ECE 276A ICP warm-up).
    Icp(gridslam::pipeline::icp_warmup::IcpArgs),
    /// Score a run: relations metric, ATE/RPE, map IoU, KITTI metric.
    Eval(gridslam::eval::EvalArgs),
    /// Optimise a g2o pose graph (SE(2) or SE(3)).
    Posegraph(gridslam::graph::PosegraphArgs),
    /// Write a simulated ECE 276A dataset with ground truth.
    Simulate(gridslam::sim::SimulateArgs),
    /// Simulate a dataset, run 2D SLAM on it and score the result against the ground truth.
    Demo(gridslam::sim::demo::DemoArgs),
}

fn main() {
    let cli = Cli::parse();
    let result: gridslam::Result<()> = match &cli.command {
        Command::Run(args) => gridslam::pipeline::run2d::run(args),
        Command::Batch(args) => gridslam::pipeline::batch::run_batch(args),
        Command::Config => gridslam::config::run_config(),
        Command::Kitti(args) => gridslam::pipeline::kitti::run_kitti(args),
        Command::Icp(args) => gridslam::pipeline::icp_warmup::run_icp(args),
        Command::Eval(args) => gridslam::eval::run_eval(args),
        Command::Posegraph(args) => gridslam::graph::run_posegraph(args),
        Command::Simulate(args) => gridslam::sim::run_simulate(args),
        Command::Demo(args) => gridslam::sim::demo::run_demo(args),
    };
    if let Err(e) = result {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
