//! `gridslam eval`: arguments and glue; the scores are computed in [`crate::eval`].

use crate::base::tum::read_tum;
use crate::dataset::kitti::read_poses;
use crate::error::{Error, Result};
use crate::eval::{ate, ground_truth, kitti, map, relations};
use std::path::PathBuf;

/// `gridslam eval`: score a run.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    #[command(subcommand)]
    pub command: EvalCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum EvalCommand {
    /// Kümmerle et al. 2009 relations metric of a TUM trajectory (e.g. the Freiburg
    /// `aces.relations`); relation stamps must match trajectory stamps within 1e-4 s.
    Relations(RelationsArgs),
    /// ATE RMSE (after rigid alignment) and RPE (consecutive pairs) against a ground truth.
    Ate(AteArgs),
    /// IoU of occupied and of free cells between a ground-truth and an estimated map (PNG or PGM/YAML)
    /// (same cell size assumed; aligned by the integer cell offset of best occupied overlap).
    Map(MapArgs),
    /// The official KITTI odometry metric (t_rel %, r_rel deg/100 m) plus per-frame errors.
    Kitti(EvalKittiArgs),
}

#[derive(clap::Args, Debug)]
pub struct RelationsArgs {
    /// Estimated trajectory (TUM: `t x y z qx qy qz qw`).
    pub trajectory: PathBuf,
    /// Relations file (`t1 t2 x y z roll pitch yaw` per line).
    pub relations: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args, Debug)]
pub struct AteArgs {
    /// Ground truth, recognised by content: a TUM trajectory, or a GMapping-corrected CARMEN
    /// log (plain, .gz or .bz2; its FLASER poses are the reference, see --raw).
    pub ground_truth: PathBuf,
    /// Estimated trajectory (TUM).
    pub estimate: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Largest time difference (s) for pairing poses [default: 0.01, evo's t_max_diff; 1e-5
    /// with --raw, whose reference poses carry the raw scans' exact stamps].
    #[arg(long)]
    pub max_time_diff: Option<f64>,
    /// The raw CARMEN log of a corrected-log ground truth: each corrected scan is matched to
    /// the raw scan with the same ranges and scored at its ipc_timestamp (the stamps of
    /// `gridslam run`'s trajectories). Without it a corrected log is scored at its own stamps,
    /// which must increase and match the estimate's.
    #[arg(long, value_name = "RAW_LOG")]
    pub raw: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct MapArgs {
    /// Ground-truth occupancy map: PNG (black occupied, white free, grey unknown), or PGM/YAML.
    pub ground_truth: PathBuf,
    /// Estimated map: an occupancy PNG, or a run's map_server pair (`map_icp.pgm` or its
    /// `map_icp.yaml`). The PGM carries no trajectory drawing; on a `map_*.png` the drawn
    /// trajectory covers cells, which then count as unknown.
    pub map: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run_eval(args: &EvalArgs) -> Result<()> {
    match &args.command {
        EvalCommand::Relations(a) => run_relations(a),
        EvalCommand::Ate(a) => run_ate(a),
        EvalCommand::Map(a) => run_map(a),
        EvalCommand::Kitti(a) => run_eval_kitti(a),
    }
}

fn print_report<T: serde::Serialize>(json: bool, report: &T, table: String) -> Result<()> {
    if json {
        let text = serde_json::to_string(report).map_err(Error::msg)?;
        println!("{text}");
    } else {
        print!("{table}");
    }
    Ok(())
}

fn run_relations(args: &RelationsArgs) -> Result<()> {
    let trajectory = read_tum(&args.trajectory)?;
    let relations = relations::read_relations(&args.relations)?;
    let report = relations::evaluate(&trajectory, &relations);
    if report.unmatched > 0 {
        let first = &relations[report.unmatched_indices[0]];
        eprintln!(
            "warning: {} of {} relations in {} have a timestamp not in {} (first: t1 = {:.6}, t2 = {:.6})",
            report.unmatched,
            relations.len(),
            args.relations.display(),
            args.trajectory.display(),
            first.t1_s,
            first.t2_s
        );
    }
    if report.matched == 0 {
        return Err(Error::file(
            &args.relations,
            format!(
                "none of the {} relations matches a timestamp of {}",
                relations.len(),
                args.trajectory.display()
            ),
        ));
    }
    print_report(args.json, &report, relations::format_table(&report))
}

fn run_ate(args: &AteArgs) -> Result<()> {
    let gt = ground_truth::load(&args.ground_truth, args.raw.as_deref())?;
    let max_time_diff_s = match args.max_time_diff {
        Some(s) if s.is_finite() && s >= 0.0 => s,
        Some(s) => {
            return Err(Error::msg(format!(
                "--max-time-diff must be a non-negative number of seconds, got {s}"
            )));
        }
        None if gt.exact_stamps => ground_truth::EXACT_STAMP_S,
        None => ate::AteParams::default().max_time_diff_s,
    };
    let est = read_tum(&args.estimate)?;
    let params = ate::AteParams { max_time_diff_s };
    let report = ate::evaluate_with(&gt.poses, &est, &params);
    if !gt.note.is_empty() {
        eprintln!("{}", gt.note);
    }
    if report.matched == 0 {
        let hint = if gt.format == ground_truth::GroundTruthFormat::Carmen && args.raw.is_none() {
            " (a corrected CARMEN log's stamps are rarely the estimate's: pass --raw RAW_LOG)"
        } else {
            ""
        };
        return Err(Error::file(
            &args.estimate,
            format!(
                "no pose within {max_time_diff_s} s of a stamp of {}{hint}",
                args.ground_truth.display()
            ),
        ));
    }
    if gt.exact_stamps {
        // The reference covers only the scans GMapping processed: fewer pairs than estimated
        // poses is the normal case; a reference pose without its estimate is not.
        if report.matched < gt.poses.len() {
            eprintln!(
                "warning: {} of {} reference poses have no pose of {} at their stamp",
                gt.poses.len() - report.matched,
                gt.poses.len(),
                args.estimate.display()
            );
        }
    } else if report.matched < est.len() {
        eprintln!(
            "warning: {} of {} poses of {} have no ground-truth stamp within {} s",
            est.len() - report.matched,
            est.len(),
            args.estimate.display(),
            max_time_diff_s
        );
    }
    print_report(args.json, &report, ate::format_table(&report))
}

fn run_map(args: &MapArgs) -> Result<()> {
    let report = map::evaluate_files(&args.ground_truth, &args.map)?;
    if args.json {
        eprintln!(
            "alignment offset: dx = {} cells, dy = {} cells",
            report.offset_cells[0], report.offset_cells[1]
        );
    }
    print_report(args.json, &report, map::format_table(&report))
}

/// `gridslam eval kitti GT_POSES EST_POSES [--json]`.
#[derive(clap::Args, Debug)]
pub struct EvalKittiArgs {
    /// Ground-truth poses, KITTI format (12 values per line, line i = frame i).
    pub gt_poses: PathBuf,
    /// Estimated poses, KITTI format, one line per ground-truth line.
    pub est_poses: PathBuf,
    /// Print one JSON object on stdout instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run_eval_kitti(args: &EvalKittiArgs) -> Result<()> {
    let gt = read_poses(&args.gt_poses)?;
    let est = read_poses(&args.est_poses)?;
    let report = kitti::evaluate(&gt, &est).map_err(|e| {
        Error::msg(format!(
            "{} vs {}: {e}",
            args.gt_poses.display(),
            args.est_poses.display()
        ))
    })?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&report).map_err(|e| Error::msg(format!("JSON: {e}")))?
        );
    } else {
        print_kitti_table(&report);
    }
    Ok(())
}

/// The text form of `eval kitti`.
fn print_kitti_table(report: &kitti::EvalKittiReport) {
    println!(
        "frames: {}  (ground-truth path {:.1} m)",
        report.frames, report.gt_path_m
    );
    match (report.t_rel_percent, report.r_rel_deg_per_100m) {
        (Some(t), Some(r)) => {
            println!(
                "KITTI t_rel: {t:.4} %   r_rel: {r:.4} deg/100m   ({} segments)",
                report.segments
            );
            for l in &report.per_length {
                println!(
                    "  {:>4.0} m: t_rel {:.4} %  r_rel {:.4} deg/100m  ({} segments)",
                    l.length_m, l.t_rel_percent, l.r_rel_deg_per_100m, l.segments
                );
            }
        }
        _ => println!("KITTI t_rel / r_rel: not computable (path shorter than a 100 m segment)"),
    }
    println!(
        "per-frame: translation {:.4} m ({:.3} %), rotation {:.4} deg; end drift {:.3} m ({:.3} %)",
        report.rpe_trans_mean_m,
        report.rpe_trans_mean_percent,
        report.rpe_rot_mean_deg,
        report.drift_m,
        report.drift_percent
    );
}
