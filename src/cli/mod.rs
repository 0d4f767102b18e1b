//! The `gridslam` command line: one file of argument parsing and glue per subcommand, each
//! calling the library.

pub mod batch;
pub mod demo;
pub mod eval;
pub mod icp;
pub mod kitti;
pub mod posegraph;
pub mod run;
pub mod simulate;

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
    Run(run::RunArgs),
    /// Run every dataset under a folder, each into OUT/NAME/, with summary.csv and summary.md.
    Batch(batch::BatchArgs),
    /// Print the default configuration (TOML, documented).
    Config,
    /// 3D LiDAR odometry on a KITTI odometry sequence (velodyne/*.bin).
    Kitti(kitti::KittiArgs),
    /// Align a canonical model to a measured 3D cloud (ECE 276A ICP warm-up).
    Icp(icp::IcpArgs),
    /// Score a run: relations metric, ATE/RPE, map IoU, KITTI metric.
    Eval(eval::EvalArgs),
    /// Optimise a g2o pose graph (SE(2) or SE(3)).
    Posegraph(posegraph::PosegraphArgs),
    /// Write a simulated ECE 276A dataset with ground truth.
    Simulate(simulate::SimulateArgs),
    /// Simulate a dataset, run 2D SLAM on it and score the result against the ground truth.
    Demo(demo::DemoArgs),
}

/// `--rerun` is refused in one line when the `rerun` feature is not compiled in.
fn check_rerun_flag(rerun: Option<&std::path::Path>) -> crate::Result<()> {
    if rerun.is_some() && !cfg!(feature = "rerun") {
        return Err(crate::Error::msg(
            "--rerun needs the rerun feature: build with `cargo build --release --features rerun`",
        ));
    }
    Ok(())
}

/// Parses the command line, runs the command, and exits 1 with one line on stderr on error.
pub fn main() {
    let cli = Cli::parse();
    let result: crate::Result<()> = match &cli.command {
        Command::Run(args) => run::run(args),
        Command::Batch(args) => batch::run_batch(args),
        Command::Config => crate::config::run_config(),
        Command::Kitti(args) => kitti::run_kitti(args),
        Command::Icp(args) => icp::run_icp(args),
        Command::Eval(args) => eval::run_eval(args),
        Command::Posegraph(args) => posegraph::run_posegraph(args),
        Command::Simulate(args) => simulate::run_simulate(args),
        Command::Demo(args) => demo::run_demo(args),
    };
    if let Err(e) = result {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
