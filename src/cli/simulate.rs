//! `gridslam simulate`: arguments and glue; the simulator is [`crate::sim`] (a world) and
//! [`crate::sim::from_log`] (`--from-log`: the real scans of a corrected log).

use crate::base::out_dir::check_target;
use crate::error::{Error, Result};
use crate::sim::from_log::{OdometryCorruption, write_from_log};
use crate::sim::{SimConfig, simulate, write_simulation};
use std::path::{Path, PathBuf};

/// `gridslam simulate`.
#[derive(clap::Args, Debug)]
pub struct SimulateArgs {
    /// Output folder (the dataset root).
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of all noise [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Recorded robot time (s) [default: 75, one loop plus 4 m].
    #[arg(long, conflicts_with = "from_log")]
    pub duration: Option<f64>,
    /// World: office (default) or hall.
    #[arg(long, conflicts_with = "from_log")]
    pub world: Option<String>,
    /// --from-log and its odometry corruption.
    #[command(flatten)]
    pub from_log: FromLogArgs,
    /// TOML file overriding any subset of the simulator settings (noise, sensor rates, motion;
    /// rates, motion; for --from-log the `[odometry_corruption]` section); the flags override
    /// it in turn.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The `gridslam simulate` flags of `--from-log`.
#[derive(clap::Args, Debug, Default, Clone)]
pub struct FromLogArgs {
    /// Instead of a world: the real scans of a GMapping-corrected CARMEN log. Writes
    /// DIR/log.clf (the scans, each FLASER's pose a corrupted integration of the reference
    /// motion, see the flags below) and DIR/groundtruth.tum (the reference poses at the scan
    /// stamps; scan k is stamped k s in both files when the log's stamps repeat or decrease).
    #[arg(long, value_name = "CORRECTED_LOG")]
    pub from_log: Option<PathBuf>,
    /// --from-log: factor on every turn [default: 1.03].
    #[arg(long, requires = "from_log")]
    pub turn_scale: Option<f64>,
    /// --from-log: factor on every distance [default: 0.98].
    #[arg(long, requires = "from_log")]
    pub distance_scale: Option<f64>,
    /// --from-log: heading drift, rad per metre driven [default: 0.01].
    #[arg(long, requires = "from_log", allow_negative_numbers = true)]
    pub curvature_per_m: Option<f64>,
    /// --from-log: std. dev. of the random distance factor per scan step [default: 0.01].
    #[arg(long, requires = "from_log")]
    pub distance_noise_per_m: Option<f64>,
    /// --from-log: std. dev. of the random turn error per radian turned [default: 0.01].
    #[arg(long, requires = "from_log")]
    pub turn_noise_per_rad: Option<f64>,
    /// --from-log: std. dev. of the random turn error, rad per metre driven [default: 0.002].
    #[arg(long, requires = "from_log")]
    pub turn_noise_per_m: Option<f64>,
}

/// The simulator settings of `gridslam simulate`: defaults, then `--config`, then the flags.
pub fn config_from_args(args: &SimulateArgs) -> Result<SimConfig> {
    let mut config = SimConfig::load(args.config.as_deref())?;
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    if let Some(duration) = args.duration {
        config.duration_s = duration;
    }
    if let Some(world) = &args.world {
        config.world = world.clone();
    }
    Ok(config)
}

/// The corruption settings of `gridslam simulate --from-log`: defaults, then the
/// `[odometry_corruption]` section of `--config`, then the flags.
pub fn corruption_from_args(base: &OdometryCorruption, args: &FromLogArgs) -> OdometryCorruption {
    let mut c = base.clone();
    let flags = [
        (args.turn_scale, &mut c.turn_scale),
        (args.distance_scale, &mut c.distance_scale),
        (args.curvature_per_m, &mut c.curvature_rad_per_m),
        (args.distance_noise_per_m, &mut c.distance_noise_per_m),
        (args.turn_noise_per_rad, &mut c.turn_noise_per_rad),
        (args.turn_noise_per_m, &mut c.turn_noise_rad_per_m),
    ];
    for (flag, value) in flags {
        if let Some(v) = flag {
            *value = v;
        }
    }
    c
}

/// Runs `gridslam simulate`.
pub fn run_simulate(args: &SimulateArgs) -> Result<()> {
    if let Some(log) = &args.from_log.from_log {
        return run_from_log(args, log);
    }
    let started = std::time::Instant::now();
    check_target(&args.out, &[])?;
    let config = config_from_args(args)?;
    let sim = simulate(&config)?;
    let summary = write_simulation(&args.out, &sim)?;
    let seconds = started.elapsed().as_secs_f64();
    if args.json {
        let mut value = serde_json::to_value(&summary).map_err(Error::msg)?;
        value["seconds"] = serde_json::json!(seconds);
        println!("{value}");
        return Ok(());
    }
    println!(
        "simulated {:.0} s in world `{}` (seed {}): {:.1} m driven, {} encoder / {} IMU readings, {} scans, {} disparity + {} RGB frames",
        config.duration_s,
        config.world,
        config.seed,
        summary.path_length_m,
        summary.encoder_readings,
        summary.imu_readings,
        summary.hokuyo_scans,
        summary.disparity_frames,
        summary.rgb_frames
    );
    println!(
        "wrote {} ({:.1} MB) in {:.1} s",
        summary.out_dir.display(),
        summary.bytes as f64 / 1e6,
        seconds
    );
    Ok(())
}

/// Runs `gridslam simulate --from-log`.
fn run_from_log(args: &SimulateArgs, corrected_log: &Path) -> Result<()> {
    let started = std::time::Instant::now();
    let config = config_from_args(args)?;
    let corruption = corruption_from_args(&config.odometry_corruption, &args.from_log);
    let summary = write_from_log(corrected_log, &args.out, &corruption, config.seed)?;
    let seconds = started.elapsed().as_secs_f64();
    if args.json {
        let mut value = serde_json::to_value(&summary).map_err(Error::msg)?;
        value["seed"] = serde_json::json!(config.seed);
        value["odometry_corruption"] = serde_json::to_value(&corruption).map_err(Error::msg)?;
        value["seconds"] = serde_json::json!(seconds);
        println!("{value}");
        return Ok(());
    }
    println!(
        "{} scans of {} ({:.1} m, {:.0}° turned), odometry corrupted (seed {}): {:.2} m and {:.1}° off at the end{}",
        summary.scans,
        corrected_log.display(),
        summary.path_length_m,
        summary.total_turn_rad.to_degrees(),
        config.seed,
        summary.final_position_error_m,
        summary.final_heading_error_deg,
        if summary.restamped {
            "; stamps unusable, scan k stamped k s"
        } else {
            ""
        }
    );
    println!("wrote {} in {:.1} s", summary.out_dir.display(), seconds);
    Ok(())
}
