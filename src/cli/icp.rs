//! `gridslam icp MODEL CLOUD`: arguments and glue; the alignment is
//! [`crate::pipeline::icp_warmup`].

use crate::base::out_dir::{OutputDir, check_target};
use crate::dataset::clouds::read_cloud;
use crate::error::{Error, Result};
use crate::pipeline::icp_warmup::{
    WarmupParams, WarmupReport, align_model_to_cloud, write_views_png,
};
use std::path::PathBuf;

/// Command-line arguments of `gridslam icp`.
#[derive(clap::Args, Debug)]
pub struct IcpArgs {
    /// The canonical model (`.mat` with `Mdata` (3, M) in mm, or `.npy` (N, 3) in m).
    pub model: PathBuf,
    /// The measured cloud (`.npy` (N, 3) in m, or `.mat`).
    pub cloud: PathBuf,
    /// Number of initial yaw angles (about z) tried; the best fit is kept.
    #[arg(long, default_value_t = 36)]
    pub yaw_grid: usize,
    /// Write `icp_views.png` (three orthographic views of the aligned model over the cloud).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs the `icp` subcommand.
pub fn run_icp(args: &IcpArgs) -> Result<()> {
    if args.yaw_grid == 0 {
        return Err(Error::msg("--yaw-grid must be at least 1"));
    }
    let inputs = [args.model.as_path(), args.cloud.as_path()];
    if let Some(dir) = &args.out {
        check_target(dir, &inputs)?;
    }
    let model = read_cloud(&args.model)?;
    let cloud = read_cloud(&args.cloud)?;
    let warmup = align_model_to_cloud(&model, &cloud, args.yaw_grid, &WarmupParams::default());
    if let Some(dir) = &args.out {
        let out = OutputDir::create(dir, &inputs)?;
        let aligned = warmup.t_cloud_model.transform_points(&model);
        write_views_png(&out.file("icp_views.png"), &aligned, &cloud)?;
        out.commit()?;
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&warmup.report).map_err(Error::msg)?
        );
    } else {
        print_report(&warmup.report);
    }
    Ok(())
}

/// The text form of the result.
fn print_report(r: &WarmupReport) {
    let iterations = match r.converged {
        true => format!("{} iterations", r.iterations),
        false => format!(
            "{} iterations, did not converge (the fine stage stopped at its cap of {})",
            r.iterations, r.fine_max_iterations
        ),
    };
    println!(
        "median cloud-to-model {:.4} m, inliers {:.1} % (rmse {:.4} m), {iterations}, start yaw {:.0}°",
        r.median_cloud_to_model_m,
        100.0 * r.inlier_fraction,
        r.inlier_rmse_m,
        r.best_start_yaw_deg
    );
    println!(
        "translation [m]: {:.4} {:.4} {:.4}",
        r.translation[0], r.translation[1], r.translation[2]
    );
    for row in &r.rotation {
        println!("rotation: {:8.5} {:8.5} {:8.5}", row[0], row[1], row[2]);
    }
}
