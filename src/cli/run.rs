//! `gridslam run INPUT --out DIR`: arguments and glue; the stages are wired in
//! [`crate::pipeline::run2d`].

use crate::base::out_dir::{OutputDir, check_target};
use crate::config::Config;
use crate::dataset::{self, DatasetFormat};
use crate::error::{Error, Result};
use crate::outputs::progress::Progress;
use crate::outputs::report::StageTimer;
use crate::pipeline::run2d::{SlamRun, process_dataset};
use std::path::PathBuf;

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
    /// ROS bag: the sensor_msgs/LaserScan topic (default: the only one).
    #[arg(long)]
    pub scan_topic: Option<String>,
    /// ROS bag: the nav_msgs/Odometry topic (default: the only one; none: odom → base /tf).
    #[arg(long)]
    pub odom_topic: Option<String>,
    /// Write an interactive rerun recording (needs the `rerun` cargo feature).
    #[arg(long)]
    pub rerun: Option<PathBuf>,
}

/// Refuses an ECE 276A dataset's own `data/` folder: every path below it is relative to the
/// dataset folder (`data/Encoders{N}.npz`, `dataRGBD/`), so the parent is what to point at.
fn check_dataset_level(format: DatasetFormat, input: &std::path::Path) -> Result<()> {
    let has_encoders = std::fs::read_dir(input).is_ok_and(|entries| {
        entries.flatten().any(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.starts_with("Encoders") && name.ends_with(".npz")
        })
    });
    if format != DatasetFormat::Ece276a || input.join("data").is_dir() || !has_encoders {
        return Ok(());
    }
    let parent = input
        .canonicalize()
        .ok()
        .and_then(|p| p.parent().map(|p| p.display().to_string()))
        .unwrap_or_else(|| "..".into());
    Err(Error::file(
        input,
        format!(
            "this is the data/ folder of an ECE 276A dataset, not the dataset: point `run` at \
             its parent folder ({parent})"
        ),
    ))
}

/// Runs the `run` subcommand.
pub fn run(args: &RunArgs) -> Result<()> {
    super::check_rerun_flag(args.rerun.as_deref())?;
    check_target(&args.out, &[&args.input])?;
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
    check_dataset_level(format, &args.input)?;
    let out = OutputDir::create(&args.out, &[&args.input])?;
    // Finished runs kept for the recording (only with --rerun).
    let mut recorded: Vec<SlamRun> = Vec::new();
    // One summary line per run and the sub-folder it wrote into (ECE 276A: `N/`).
    let mut summaries: Vec<(String, Option<String>)> = Vec::new();
    let input_name = args.input.file_name().map_or_else(
        || args.input.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let timer_for = |label: &str| StageTimer::with_progress(Progress::new(label, !args.quiet));
    let record = args.rerun.is_some();
    let mut keep = |run: SlamRun, subfolder: Option<String>, summaries: &mut Vec<_>| {
        summaries.push((summary_line(&run), subfolder));
        if record {
            recorded.push(run);
        }
    };
    match format {
        DatasetFormat::Carmen => {
            let mut timer = timer_for(&input_name);
            let data = timer.time("load", || {
                dataset::load_carmen_with(&args.input, &config.dataset)
            })?;
            keep(
                process_dataset(data, &config, out.path(), timer, !args.quiet)?,
                None,
                &mut summaries,
            );
        }
        DatasetFormat::Rosbag => {
            let options = dataset::rosbag::RosbagOptions {
                scan_topic: args.scan_topic.clone(),
                odom_topic: args.odom_topic.clone(),
            };
            let mut timer = timer_for(&input_name);
            let data = timer.time("load", || {
                dataset::rosbag::load_rosbag(&args.input, &options, &config.dataset)
            })?;
            keep(
                process_dataset(data, &config, out.path(), timer, !args.quiet)?,
                None,
                &mut summaries,
            );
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
                    summaries.push((format!("ece276a-{n}: odometry only"), Some(n.to_string())));
                    continue;
                }
                let mut timer = timer_for(&format!("ece276a-{n}"));
                let data = timer.time("load", || {
                    dataset::load_ece276a_with(&args.input, n, &config.dataset)
                })?;
                let run = process_dataset(data, &config, &dir, timer, !args.quiet)?;
                keep(run, Some(n.to_string()), &mut summaries);
            }
        }
    }
    // Before the output folder is committed: a failed recording fails the run.
    #[cfg(feature = "rerun")]
    if let Some(path) = &args.rerun {
        crate::outputs::recording::record_slam_runs(&recorded, &config.mapping, path)?;
        if !args.quiet {
            eprintln!("wrote {}", path.display());
        }
    }
    let target = out.commit()?;
    if !args.quiet {
        for (line, subfolder) in &summaries {
            let folder = match subfolder {
                Some(sub) => target.join(sub),
                None => target.clone(),
            };
            eprintln!("{line}; wrote {}", folder.display());
        }
    }
    Ok(())
}

/// The end-of-run summary: scans, fallbacks, closures accepted / tried, per-stage seconds.
fn summary_line(run: &SlamRun) -> String {
    let report = &run.report;
    let closures = run.loop_closing.as_ref().map_or(String::new(), |l| {
        format!(
            ", loop closures {} accepted / {} tried",
            l.report.accepted, l.report.tried
        )
    });
    let stages: Vec<String> = report
        .stages
        .0
        .iter()
        .map(|(name, seconds)| format!("{name} {seconds:.1}"))
        .collect();
    format!(
        "{}: {} scans, {} ICP fallbacks{closures}; {} s ({:.1} s in all)",
        run.dataset_name,
        report.scans,
        report.icp_fallbacks,
        stages.join(", "),
        report.total_seconds
    )
}
