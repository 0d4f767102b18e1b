//! `gridslam run INPUT --out DIR`: the 2D pipeline. It only wires the stages —
//! dataset → odometry → matching → graph → maps → outputs — and times each one.

use crate::config::Config;
use crate::dataset::{self, Dataset2d, DatasetFormat};
use crate::error::{Error, Result};
use crate::geometry::{Point, Rigid2};
use crate::maps::occupancy::MapBuilder;
use crate::maps::{OccupancyGrid, build_map};
use crate::matching::{OdometryCalibration, OdometryCorrection, ScanToMap};
use crate::outputs::out_dir::OutputDir;
use crate::outputs::report::{RunReport, StageTimer, write_report};
use crate::outputs::{mapfiles, plot, tum};
use crate::pipeline::loop_closing::{LoopClosing, close_loops};
use std::path::{Path, PathBuf};

/// `--format` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    /// ECE 276A course layout (a folder with `data/Encoders{N}.npz`, ...).
    Ece276a,
    /// CARMEN log (`.clf`, `.log`, optionally `.bz2` / `.gz`).
    Carmen,
    /// ROS 1 `.bag`, or ROS 2 bag folder (`metadata.yaml`) / `.mcap` / `.db3` file.
    Rosbag,
}

/// Command-line arguments of `gridslam run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// A dataset folder (ECE 276A layout) or a CARMEN log file.
    pub input: PathBuf,
    /// Output folder (built under a temporary name, renamed when complete).
    #[arg(long)]
    pub out: PathBuf,
    /// Input format; detected from INPUT when omitted.
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// ECE 276A: process only dataset N (default: every N found, into DIR/N/).
    #[arg(long)]
    pub dataset: Option<u32>,
    /// TOML file overriding any subset of the defaults (see `gridslam config`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Write an interactive rerun recording (needs the `rerun` cargo feature).
    #[arg(long)]
    pub rerun: Option<PathBuf>,
    /// ROS bag: the sensor_msgs/LaserScan topic (default: the only one).
    #[arg(long)]
    pub scan_topic: Option<String>,
    /// ROS bag: the nav_msgs/Odometry topic (default: the only one; none: odom → base /tf).
    #[arg(long)]
    pub odom_topic: Option<String>,
}

/// Everything one run produced, as plain data (the demo and the tests read it).
pub struct SlamRun {
    pub dataset_name: String,
    /// Scan time stamps as logged (s): the stamps of every trajectory file.
    pub times_s: Vec<f64>,
    /// `T_world_robot` from odometry at every scan.
    pub odometry: Vec<Rigid2>,
    /// `T_world_robot` from scan matching at every scan.
    pub icp: Vec<Rigid2>,
    /// Valid scan endpoints in the robot frame (m).
    pub scans_robot: Vec<Vec<Point<2>>>,
    /// The LiDAR origin in the robot frame (m): where the maps' rays start.
    pub sensor_robot: Point<2>,
    /// The back-end's result (`None` when loop closing is off).
    pub loop_closing: Option<LoopClosing>,
    pub map_odometry: OccupancyGrid,
    pub map_icp: OccupancyGrid,
    pub map_optimized: Option<OccupancyGrid>,
    /// Kinect frames for the texture stage, when the dataset has images.
    pub kinect: Option<crate::maps::texture::KinectFrames>,
    /// The texture stage's map for the best trajectory ([`SlamRun::best`]), once
    /// [`process_dataset`] has run it (the recorder logs it instead of rebuilding it).
    pub best_texture: Option<crate::maps::texture::TextureMap>,
    pub report: RunReport,
}

impl SlamRun {
    /// The optimised trajectory, if the back-end ran.
    pub fn optimized(&self) -> Option<&[Rigid2]> {
        self.loop_closing.as_ref().map(|l| l.optimized.as_slice())
    }

    /// The best trajectory and map: optimised when available, else ICP.
    pub fn best(&self) -> (&'static str, &[Rigid2], &OccupancyGrid) {
        match (self.optimized(), &self.map_optimized) {
            (Some(poses), Some(map)) => ("optimized", poses, map),
            _ => ("icp", &self.icp, &self.map_icp),
        }
    }
}

/// Runs the `run` subcommand.
pub fn run(args: &RunArgs) -> Result<()> {
    if args.rerun.is_some() && !cfg!(feature = "rerun") {
        return Err(Error::msg(
            "--rerun needs the rerun feature: build with `cargo build --release --features rerun`",
        ));
    }
    crate::outputs::out_dir::check_target(&args.out, &[&args.input])?;
    let config = Config::load(args.config.as_deref())?;
    let format = match args.format {
        Some(FormatArg::Ece276a) => DatasetFormat::Ece276a,
        Some(FormatArg::Carmen) => DatasetFormat::Carmen,
        Some(FormatArg::Rosbag) => DatasetFormat::Rosbag,
        None => dataset::detect_format(&args.input)?,
    };
    if args.dataset.is_some() && format != DatasetFormat::Ece276a {
        return Err(Error::file(
            &args.input,
            "--dataset N applies to ECE 276A folders only; this input has no dataset index",
        ));
    }
    let out = OutputDir::create(&args.out, &[&args.input])?;
    // Finished runs kept for the recording (only with --rerun).
    let mut recorded: Vec<SlamRun> = Vec::new();
    match format {
        DatasetFormat::Carmen => {
            let mut timer = StageTimer::new();
            let data = timer.time("load", || {
                dataset::load_carmen_with(&args.input, &config.dataset)
            })?;
            let run = process_dataset(data, &config, out.path(), timer, !args.quiet)?;
            if args.rerun.is_some() {
                recorded.push(run);
            }
        }
        DatasetFormat::Rosbag => {
            let options = dataset::rosbag::RosbagOptions {
                scan_topic: args.scan_topic.clone(),
                odom_topic: args.odom_topic.clone(),
            };
            let mut timer = StageTimer::new();
            let data = timer.time("load", || {
                dataset::rosbag::load_rosbag(&args.input, &options, &config.dataset)
            })?;
            let run = process_dataset(data, &config, out.path(), timer, !args.quiet)?;
            if args.rerun.is_some() {
                recorded.push(run);
            }
        }
        DatasetFormat::Ece276a => {
            let indices = match args.dataset {
                Some(n) => vec![n],
                None => dataset::ece276a::find_indices(&args.input)?,
            };
            for n in indices {
                let dir = out.file(&n.to_string());
                std::fs::create_dir_all(&dir).map_err(|e| Error::file(&dir, e))?;
                if !dataset::ece276a::hokuyo_path(&args.input, n).exists() {
                    use crate::pipeline::odometry_only::{run_odometry_only, warning};
                    eprintln!("warning: {}", warning(&args.input, n));
                    run_odometry_only(&args.input, n, &config, &dir)?;
                    continue;
                }
                let mut timer = StageTimer::new();
                let data = timer.time("load", || {
                    dataset::load_ece276a_with(&args.input, n, &config.dataset)
                })?;
                let run = process_dataset(data, &config, &dir, timer, !args.quiet)?;
                if args.rerun.is_some() {
                    recorded.push(run);
                }
            }
        }
    }
    // Before the output folder is committed: a failed recording fails the run.
    #[cfg(feature = "rerun")]
    if let Some(path) = &args.rerun {
        crate::outputs::recording::record_slam_runs(&recorded, &config, path)?;
        if !args.quiet {
            eprintln!("wrote {}", path.display());
        }
    }
    let target = out.commit()?;
    if !args.quiet {
        eprintln!("wrote {}", target.display());
    }
    Ok(())
}

/// Runs every stage on one dataset and writes its outputs into `dir`.
pub fn process_dataset(
    data: Dataset2d,
    config: &Config,
    dir: &Path,
    mut timer: StageTimer,
    progress: bool,
) -> Result<SlamRun> {
    let mut run = slam(&data, config, &mut timer, progress)?;
    run.best_texture = timer.time("texture", || write_textures(&run, config, dir, progress))?;
    timer.time("outputs", || write_outputs(&run, dir))?;
    let (stages, total_seconds) = timer.finish();
    run.report.stages = stages;
    run.report.total_seconds = total_seconds;
    write_report(&dir.join("report.json"), &run.report)?;
    Ok(run)
}

/// The SLAM stages proper, no file output.
pub fn slam(
    data: &Dataset2d,
    config: &Config,
    timer: &mut StageTimer,
    progress: bool,
) -> Result<SlamRun> {
    let times_s: Vec<f64> = data.scans.iter().map(|s| s.logged_time_s).collect();
    let sync_times_s: Vec<f64> = data.scans.iter().map(|s| s.time_s).collect();
    let odometry = timer.time("odometry", || {
        crate::odometry::poses_at(&data.odometry, &sync_times_s, &config.odometry)
    })?;

    timer.start("scan_points");
    let mut invalid_readings = 0;
    let mut max_range_readings = 0;
    let scans_robot: Vec<Vec<Point<2>>> = data
        .scans
        .iter()
        .map(|scan| {
            let pts = scan.points_robot(&data.t_robot_lidar);
            invalid_readings += pts.n_invalid;
            max_range_readings += pts.n_max_range;
            pts.points_robot
        })
        .collect();

    let sensor_robot = data.t_robot_lidar.translation;
    let map_of = |poses: &[Rigid2]| build_map(&scans_robot, poses, sensor_robot, &config.mapping);
    // Two cores, while ICP (single-threaded) runs: the second builds the odometry map, which
    // needs nothing from the later stages, then the ICP map from each pose as it is chosen.
    // Scans are integrated in the same order as `build_map` would, so the maps are the same.
    let (matched, loop_closing, map_odometry, map_optimized, map_icp) =
        std::thread::scope(|s| -> Result<_> {
            let (pose_tx, pose_rx) = std::sync::mpsc::channel::<(usize, Rigid2)>();
            let side_maps = s.spawn(|| {
                let map_odometry = map_of(&odometry);
                let mut icp_map = MapBuilder::new(sensor_robot, &config.mapping);
                for (i, pose) in pose_rx {
                    icp_map.add_scan(&scans_robot[i], &pose);
                }
                (map_odometry, icp_map.into_grid())
            });
            timer.start("matching");
            let matched = match_scans(&scans_robot, &odometry, config, progress, |i, pose| {
                // A closed receiver only means the map thread died; its join reports that.
                pose_tx.send((i, *pose)).ok();
            });
            drop(pose_tx);
            timer.start("graph");
            let loop_closing = match config.loop_closure.enabled {
                true => Some(close_loops(
                    &scans_robot,
                    &matched.poses,
                    &odometry,
                    &config.loop_closure,
                )?),
                false => None,
            };
            timer.start("maps");
            let map_optimized = loop_closing.as_ref().map(|l| map_of(&l.optimized));
            let (map_odometry, map_icp) = side_maps.join().expect("map thread panicked");
            Ok((matched, loop_closing, map_odometry, map_optimized, map_icp))
        })?;
    let MatchedScans {
        poses: icp,
        fallbacks: icp_fallbacks,
        odometry_correction,
    } = matched;
    timer.stop();

    let mut report = RunReport {
        input: data.path.display().to_string(),
        format: serde_json::to_value(data.format)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default(),
        scans: data.scans.len(),
        invalid_readings,
        icp_fallbacks,
        ..RunReport::default()
    };
    report
        .extra
        .insert("max_range_readings".into(), max_range_readings.into());
    if config.prediction.calibrate_odometry {
        report.extra.insert(
            "odometry_correction".into(),
            serde_json::to_value(odometry_correction).map_err(Error::msg)?,
        );
    }
    if let Some(l) = &loop_closing {
        report.extra.insert(
            "loop_closures".into(),
            serde_json::to_value(&l.report).map_err(Error::msg)?,
        );
    }
    // The texture stage's own check: stamps present and both image folders there.
    let kinect = data.kinect.as_ref().and_then(|k| {
        let stamps = crate::dataset::ece276a::Kinect {
            disparity_time_stamps: k.disparity_time_stamps.clone(),
            rgb_time_stamps: k.rgb_time_stamps.clone(),
        };
        crate::maps::texture::KinectFrames::discover(&k.root, k.index, Some(&stamps))
    });
    Ok(SlamRun {
        dataset_name: data.name.clone(),
        report,
        times_s,
        odometry,
        icp,
        scans_robot,
        sensor_robot,
        loop_closing,
        map_odometry,
        map_icp,
        map_optimized,
        kinect,
        best_texture: None,
    })
}

/// What the matching stage produced.
pub struct MatchedScans {
    /// `T_world_robot` per scan.
    pub poses: Vec<Rigid2>,
    /// Scans whose ICP result was implausible and kept the prediction.
    pub fallbacks: usize,
    /// The odometry correction learned by the end of the run.
    pub odometry_correction: OdometryCorrection,
}

/// Scan-to-map ICP seeded by the (online-calibrated) odometry increment.
/// `on_pose(i, T_world_robot)` is called for each scan as soon as its pose is chosen.
pub fn match_scans(
    scans_robot: &[Vec<Point<2>>],
    odometry: &[Rigid2],
    config: &Config,
    progress: bool,
    mut on_pose: impl FnMut(usize, &Rigid2),
) -> MatchedScans {
    let mut matcher = ScanToMap::<2>::new(config.matching);
    let mut calibration = OdometryCalibration::new(config.prediction);
    let mut poses: Vec<Rigid2> = Vec::with_capacity(scans_robot.len());
    let mut fallbacks = 0;
    // The last scan whose pose was measured (registered, or the first), the start of the
    // interval the calibration learns from next.
    let mut last_measured: Option<usize> = None;
    let bar = crate::outputs::progress::bar(scans_robot.len() as u64, "matching", progress);
    for (i, scan) in scans_robot.iter().enumerate() {
        let predicted = match i {
            0 => odometry[0],
            _ => poses[i - 1].compose(&calibration.correct(&odometry[i - 1].between(&odometry[i]))),
        };
        let registered = matcher.register(scan, &predicted);
        matcher.update_threshold(&predicted, &registered.pose);
        fallbacks += registered.fallback as usize;
        if registered.fallback {
            last_measured = None;
        } else if registered.icp.is_some() || i == 0 {
            if let Some(j) = last_measured {
                calibration.observe(
                    &odometry[j].between(&odometry[i]),
                    &poses[j].between(&registered.pose),
                );
            }
            last_measured = Some(i);
        }
        on_pose(i, &registered.pose);
        poses.push(registered.pose);
        bar.inc(1);
    }
    bar.finish_and_clear();
    MatchedScans {
        poses,
        fallbacks,
        odometry_correction: *calibration.correction(),
    }
}

fn xy(poses: &[Rigid2]) -> Vec<[f64; 2]> {
    poses.iter().map(|p| [p.x(), p.y()]).collect()
}

/// Colours of the trajectories in every picture.
pub const COLOUR_ODOMETRY: [u8; 3] = [230, 120, 20];
pub const COLOUR_ICP: [u8; 3] = [30, 110, 220];
pub const COLOUR_OPTIMIZED: [u8; 3] = [20, 160, 60];

/// The texture stage: `texture_{odometry,icp,optimized}.png`, each masked by its own map's
/// free space; returns the best trajectory's texture (the last one built, as the optimised
/// track is added exactly when [`SlamRun::best`] picks it). Skipped with a notice when the
/// dataset has no Kinect images.
fn write_textures(
    run: &SlamRun,
    config: &Config,
    dir: &Path,
    progress: bool,
) -> Result<Option<crate::maps::texture::TextureMap>> {
    let Some(frames) = &run.kinect else {
        if progress {
            eprintln!(
                "{}: no Kinect images, texture maps skipped",
                run.dataset_name
            );
        }
        return Ok(None);
    };
    let mut tracks: Vec<(&str, &[Rigid2], &OccupancyGrid)> = vec![
        ("odometry", &run.odometry, &run.map_odometry),
        ("icp", &run.icp, &run.map_icp),
    ];
    if let (Some(poses), Some(map)) = (run.optimized(), &run.map_optimized) {
        tracks.push(("optimized", poses, map));
    }
    let mut best = None;
    for (name, poses, grid) in tracks {
        let pose_at = |t: f64| crate::odometry::interpolate_pose(&run.times_s, poses, t);
        let texture = crate::maps::texture::build_texture(frames, pose_at, grid, &config.texture)?;
        crate::maps::texture::write_texture_png(
            &dir.join(format!("texture_{name}.png")),
            &texture,
            Some(grid),
        )?;
        best = Some(texture);
    }
    Ok(best)
}

fn write_outputs(run: &SlamRun, dir: &Path) -> Result<()> {
    tum::write_tum_2d(
        &dir.join("trajectory_odometry.tum"),
        &run.times_s,
        &run.odometry,
    )?;
    tum::write_tum_2d(&dir.join("trajectory_icp.tum"), &run.times_s, &run.icp)?;
    let (odo_xy, icp_xy) = (xy(&run.odometry), xy(&run.icp));
    mapfiles::write_map_png(
        &dir.join("map_odometry.png"),
        &run.map_odometry,
        &[(&odo_xy, COLOUR_ODOMETRY)],
    )?;
    mapfiles::write_map_png(
        &dir.join("map_icp.png"),
        &run.map_icp,
        &[(&icp_xy, COLOUR_ICP)],
    )?;
    mapfiles::write_map_server(
        &dir.join("map_icp.pgm"),
        &dir.join("map_icp.yaml"),
        &run.map_icp,
    )?;
    let mut tracks = vec![
        plot::Track {
            label: "odometry".into(),
            colour: COLOUR_ODOMETRY,
            points_xy_m: odo_xy,
        },
        plot::Track {
            label: "ICP".into(),
            colour: COLOUR_ICP,
            points_xy_m: icp_xy,
        },
    ];
    if let (Some(l), Some(map)) = (&run.loop_closing, &run.map_optimized) {
        tum::write_tum_2d(
            &dir.join("trajectory_optimized.tum"),
            &run.times_s,
            &l.optimized,
        )?;
        let opt_xy = xy(&l.optimized);
        mapfiles::write_map_png(
            &dir.join("map_optimized.png"),
            map,
            &[(&opt_xy, COLOUR_OPTIMIZED)],
        )?;
        mapfiles::write_map_server(
            &dir.join("map_optimized.pgm"),
            &dir.join("map_optimized.yaml"),
            map,
        )?;
        crate::graph::g2o::write_g2o(&dir.join("posegraph.g2o"), &l.graph, None)?;
        tracks.push(plot::Track {
            label: "optimized".into(),
            colour: COLOUR_OPTIMIZED,
            points_xy_m: opt_xy,
        });
    }
    plot::write_trajectories_png(&dir.join("trajectories.png"), &tracks, &run.dataset_name)
}
