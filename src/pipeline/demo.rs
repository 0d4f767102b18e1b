//! `gridslam demo [--out outputs/demo] [--json]` (glue in `crate::cli::demo`): simulate a
//! dataset, run the 2D pipeline on it, and score the result against the simulator's ground
//! truth.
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
use std::path::{Path, PathBuf};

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

/// What the demo did: its scores, the phases' wall times, what was scored and where it is.
pub struct DemoRun {
    pub report: DemoReport,
    /// Simulated robot time (s).
    pub duration_s: f64,
    /// Wall time (s) of the simulation, and of the pipeline run on it.
    pub simulate_s: f64,
    pub run_s: f64,
    /// The trajectory and map scored: `optimized` when the back-end ran, else `icp`.
    pub best_name: &'static str,
    /// The committed output folder.
    pub out_dir: PathBuf,
}

/// Simulates a dataset into `out/dataset`, runs the 2D pipeline into `out/run` and scores it
/// (progress shown unless `quiet`).
pub fn simulate_and_score(out: &Path, quiet: bool) -> Result<DemoRun> {
    let started = std::time::Instant::now();
    let out = OutputDir::create(out, &[])?;
    let progress = crate::outputs::progress::Progress::new("demo", !quiet);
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
    Ok(DemoRun {
        report,
        duration_s: sim_config.duration_s,
        simulate_s,
        run_s,
        best_name,
        out_dir: target,
    })
}
