//! `gridslam kitti`: arguments and glue.

use crate::base::out_dir::check_target;
use crate::dataset::kitti::FrameRange;
use crate::error::{Error, Result};

use crate::outputs::progress::Progress;
use crate::pipeline::kitti::*;
use std::path::PathBuf;

/// `gridslam kitti SEQ_DIR [--gt POSES.txt] [--calib calib.txt] [--frames A..B] [--out DIR]
/// [--json]`.
#[derive(clap::Args, Debug)]
pub struct KittiArgs {
    /// Sequence folder holding velodyne/*.bin (and calib.txt, times.txt).
    pub seq_dir: PathBuf,
    /// Ground-truth cam0 poses (KITTI format, line i = frame i), e.g. poses/00.txt.
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// Calibration with the Tr: line [default: SEQ_DIR/calib.txt when present].
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Frames to run, Rust range syntax: A..B (B excluded), A..=B (B included), A.., or A.
    #[arg(long)]
    pub frames: Option<FrameRange>,
    /// Output folder for poses.txt, trajectory.tum, map_bev.png, map.ply, report.json
    /// (nothing is written without it).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Turn off the 0.205° vertical-angle correction of the scans.
    #[arg(long)]
    pub no_vertical_correction: bool,
    /// Close loops: SE(3) pose graph over the odometry with verified proximity loop closures.
    #[arg(long)]
    pub loop_closure: bool,
    /// TOML file overriding any subset of the defaults, KITTI's under `[kitti]` (see
    /// `gridslam config`; unknown keys are errors).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// No progress display.
    #[arg(long)]
    pub quiet: bool,
    /// Write an interactive rerun recording (needs the `rerun` cargo feature).
    #[arg(long)]
    pub rerun: Option<PathBuf>,
}

pub fn run_kitti(args: &KittiArgs) -> Result<()> {
    super::check_rerun_flag(args.rerun.as_deref())?;
    if let Some(out) = &args.out {
        let mut inputs = vec![args.seq_dir.as_path()];
        inputs.extend(args.gt.as_deref());
        inputs.extend(args.calib.as_deref());
        check_target(out, &inputs)?;
    }
    let mut config = crate::config::Config::load(args.config.as_deref())?.kitti;
    if args.no_vertical_correction {
        config.vertical_correction = false;
    }
    if args.loop_closure {
        config.loop_closure.enabled = true;
    }
    let options = KittiRunOptions {
        frames: args.frames,
        gt: args.gt.clone(),
        calib: args.calib.clone(),
        // The recording shows the global map too.
        build_map: args.out.is_some() || args.rerun.is_some(),
        config,
        progress: Progress::new(&sequence_name(&args.seq_dir), !args.quiet),
    };
    let run = run_sequence(&args.seq_dir, &options)?;
    let out = match &args.out {
        Some(out) => Some(write_outputs(&run, &args.seq_dir, &config, out)?),
        None => None,
    };
    #[cfg(feature = "rerun")]
    if let Some(path) = &args.rerun {
        let vertical_correction_deg = config
            .vertical_correction
            .then_some(config.vertical_correction_deg);
        crate::outputs::recording::record_kitti_run(
            &run,
            &args.seq_dir,
            vertical_correction_deg,
            path,
        )?;
        if !args.json {
            println!("recording in {}", path.display());
        }
    }
    let summary = run.summary(out);
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&summary).map_err(|e| Error::msg(format!("JSON: {e}")))?
        );
        return Ok(());
    }
    println!(
        "{} frames ({}..={}): {:.4} s/frame registration, {:.4} s/frame loading; {} non-finite \
         points dropped; {} fallback frames",
        summary.frames,
        summary.first_frame,
        summary.last_frame,
        summary.seconds_per_frame,
        summary.load_seconds_per_frame,
        summary.non_finite_points_dropped,
        summary.fallback_frames
    );
    if let Some(e) = &run.evaluation {
        println!(
            "per-frame error: translation {:.4} m ({:.3} %), rotation {:.4} deg; end drift {:.3} m \
             ({:.3} % of {:.1} m)",
            e.run.rpe_trans_mean_m,
            e.run.rpe_trans_mean_percent,
            e.run.rpe_rot_mean_deg,
            e.run.drift_m,
            e.run.drift_percent,
            e.run.gt_path_m
        );
        match &e.official {
            Some(m) => println!(
                "KITTI t_rel {:.4} %, r_rel {:.4} deg/100m over {} segments",
                m.t_rel_percent, m.r_rel_deg_per_100m, m.segments
            ),
            None => println!("KITTI t_rel / r_rel: run shorter than one 100 m segment"),
        }
    }
    if let Some(out) = &summary.out {
        println!("outputs in {}", out.display());
    }
    Ok(())
}

/// `kitti 00` for `.../sequences/00`.
fn sequence_name(seq_dir: &std::path::Path) -> String {
    let name = seq_dir.file_name().map_or_else(
        || seq_dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    format!("kitti {name}")
}
