//! `gridslam demo`: arguments and printing; the demo itself is [`crate::pipeline::demo`].

use crate::error::{Error, Result};
use crate::pipeline::demo::{DemoRun, simulate_and_score};
use std::path::PathBuf;

/// `gridslam demo`.
#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Output folder (replaced only if it is an earlier gridslam output).
    #[arg(long, default_value = "outputs/demo")]
    pub out: PathBuf,
    /// Print one JSON object: ate_odometry_m, ate_icp_m, ate_optimized_m, iou_occupied,
    /// iou_free, texture_error, seconds.
    #[arg(long)]
    pub json: bool,
    /// No progress display.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `gridslam demo`.
pub fn run_demo(args: &DemoArgs) -> Result<()> {
    let run = simulate_and_score(&args.out, args.quiet)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&run.report).map_err(Error::msg)?
        );
    } else {
        print_summary(&run);
    }
    Ok(())
}

/// The text summary: phases' times, the scores, where the pictures are.
fn print_summary(run: &DemoRun) {
    let (report, best_name, target) = (&run.report, run.best_name, run.out_dir.display());
    let fmt = |v: Option<f64>| {
        v.map_or("n/a (no optimised trajectory yet)".into(), |v| {
            format!("{v:.3} m")
        })
    };
    println!(
        "simulated {:.0} s of robot time ({:.1} s), ran the pipeline ({:.1} s)",
        run.duration_s, run.simulate_s, run.run_s
    );
    println!("ATE odometry   {:.3} m", report.ate_odometry_m);
    println!("ATE ICP        {:.3} m", report.ate_icp_m);
    println!("ATE optimised  {}", fmt(report.ate_optimized_m));
    println!(
        "map IoU ({best_name}): occupied {:.3}, free {:.3}",
        report.iou_occupied, report.iou_free
    );
    println!(
        "texture error ({best_name}): {:.2} (mean |ΔRGB|, 0–255)",
        report.texture_error
    );
    println!(
        "pictures: {target}/run/ (map_*.png, trajectories.png, texture_*.png); ground truth: {target}/dataset/groundtruth/"
    );
    println!("total {:.1} s", report.seconds);
}
