//! `gridslam demo [--out outputs/demo] [--json]`: simulate a dataset, run the 2D pipeline on
//! it, and score the result against the simulator's ground truth.
//!
//! Layout: `OUT/dataset/` (the simulated ECE 276A folder with `groundtruth/`), `OUT/run/` (the
//! pipeline's outputs for dataset 20, plus `texture_odometry.png` / `texture_icp.png` /
//! `texture_optimized.png` when the pipeline did not write them).
//!
//! Scores: ATE RMSE (m, after rigid alignment, `eval::ate`) of each trajectory against
//! `groundtruth/trajectory.tum`; map IoU (`eval::map`) of the best map (optimised if the
//! pipeline produced one, else ICP) against `groundtruth/occupancy.png`, scored from the run's
//! `map_{optimized,icp}.pgm` exactly as `gridslam eval map GT.png MAP.pgm` scores it; texture error
//! ([`crate::maps::texture::compare_textures`], mean absolute RGB error 0–255) of that map's
//! texture against `groundtruth/texture.png`. The map frame is the robot's first pose, which
//! the simulator puts at the world origin, so the texture needs no alignment.

use crate::base::out_dir::OutputDir;
use crate::base::tum::{StampedPose, read_tum};
use crate::config::Config;
use crate::error::{Error, Result, WithPath};
use crate::eval::{ate, map::CellMap};
use crate::geometry::Rigid2;
use crate::maps::texture::GridGeometry;
use crate::outputs::report::StageTimer;
use crate::sim::{self, SimConfig, groundtruth};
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

/// The demo's scores (the `--json` keys).
#[derive(Clone, Debug, serde::Serialize)]
pub struct DemoReport {
    pub ate_odometry_m: f64,
    pub ate_icp_m: f64,
    /// `None` (JSON null) while the pipeline produces no optimised trajectory.
    pub ate_optimized_m: Option<f64>,
    pub iou_occupied: f64,
    pub iou_free: f64,
    pub texture_error: f64,
    pub seconds: f64,
}

fn stamped(times_s: &[f64], poses: &[Rigid2]) -> Vec<StampedPose> {
    times_s
        .iter()
        .zip(poses)
        .map(|(&time_s, p)| StampedPose {
            time_s,
            pose: p.to_rigid3(),
        })
        .collect()
}

/// Runs `gridslam demo`.
pub fn run_demo(args: &DemoArgs) -> Result<()> {
    let started = std::time::Instant::now();
    let out = OutputDir::create(&args.out, &[])?;
    let progress = crate::outputs::progress::Progress::new("demo", !args.quiet);
    progress.stage("simulate");
    let sim_config = SimConfig::default();
    let simulation = sim::simulate(&sim_config)?;
    let dataset_dir = out.file("dataset");
    sim::write_simulation(&dataset_dir, &simulation)?;
    let gt_dir = dataset_dir.join("groundtruth");
    let simulate_s = started.elapsed().as_secs_f64();

    let index = sim_config.index;
    let config = Config::default();
    let data = crate::dataset::load_ece276a_with(&dataset_dir, index, &config.dataset)?;
    let run_dir = out.file("run");
    std::fs::create_dir_all(&run_dir).with_path(&run_dir)?;
    let run = crate::pipeline::run2d::process_dataset(
        data,
        &config,
        &run_dir,
        StageTimer::with_progress(progress.clone()),
        false,
    )?;
    progress.stage("evaluate");
    let run_s = started.elapsed().as_secs_f64() - simulate_s;

    let gt = read_tum(&gt_dir.join("trajectory.tum"))?;
    let ate_of = |poses: &[Rigid2]| ate::evaluate(&gt, &stamped(&run.times_s, poses)).ate_rmse_m;
    let ate_odometry_m = ate_of(&run.odometry);
    let ate_icp_m = ate_of(&run.icp);
    let ate_optimized_m = run.optimized().map(ate_of);
    // The best map and trajectory: the optimised ones when the back-end ran.
    let (best_name, _, best_map) = run.best();
    // Scored from the map_server PGM the run wrote, read back as `gridslam eval map` reads
    // it, so both give the same numbers for the same map (the map PNG has the trajectory
    // drawn over cells, and the PGM's classes are map_saver's, not the grid's own).
    let map_report = crate::eval::map::evaluate(
        &CellMap::read(&gt_dir.join("occupancy.png"))?,
        &CellMap::read(&run_dir.join(format!("map_{best_name}.pgm")))?,
    );
    // `gridslam run` wrote texture_{odometry,icp,optimized}.png (the simulator writes images).
    if run.kinect.is_none() {
        return Err(Error::file(
            &dataset_dir,
            "the simulated dataset has no Kinect images",
        ));
    }
    let texture_error = groundtruth::groundtruth_texture_error(
        &run_dir.join(format!("texture_{best_name}.png")),
        GridGeometry::of(best_map),
        &gt_dir,
    )?;
    progress.finish();
    let target = out.commit()?;
    let report = DemoReport {
        ate_odometry_m,
        ate_icp_m,
        ate_optimized_m,
        iou_occupied: map_report.iou_occupied,
        iou_free: map_report.iou_free,
        texture_error,
        seconds: started.elapsed().as_secs_f64(),
    };
    if args.json {
        println!("{}", serde_json::to_string(&report).map_err(Error::msg)?);
    } else {
        let fmt = |v: Option<f64>| {
            v.map_or("n/a (no optimised trajectory yet)".into(), |v| {
                format!("{v:.3} m")
            })
        };
        println!(
            "simulated {:.0} s of robot time ({:.1} s), ran the pipeline ({:.1} s)",
            sim_config.duration_s, simulate_s, run_s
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
            "pictures: {}/run/ (map_*.png, trajectories.png, texture_*.png); ground truth: {}/dataset/groundtruth/",
            target.display(),
            target.display()
        );
        println!("total {:.1} s", report.seconds);
    }
    Ok(())
}
