//! `gridslam batch DIR --out OUT` (glue in `crate::cli::batch`): every dataset under DIR
//! (CARMEN logs, ROS bags, ECE 276A folders, KITTI sequences), each into `OUT/NAME/`, N at a
//! time; a failing input is reported and the others finish. `OUT/summary.csv` and
//! `OUT/summary.md` list every input with its status and numbers, and the metrics where a
//! reference lies beside the input (`NAME.relations`, a GMapping-corrected log
//! `NAME-corrected.log.gz`, KITTI `poses/NN.txt`).
//!
//! Each `OUT/NAME/` follows the `--out` rule (`base::out_dir`): built under a temporary
//! name and committed when complete, so a folder with the marker is complete and a second call
//! skips it (`--force` redoes it). OUT itself is a container: created when missing, reused
//! when it holds only what batch writes (the summaries and gridslam output folders), refused
//! otherwise, before any work starts.

use crate::base::out_dir::{MARKER, OutputDir, Target, check_target};
use crate::config::Config;
use crate::dataset;
use crate::error::{Error, Result};
use crate::outputs::report::StageTimer;
use crate::pipeline::run2d::process_dataset;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// What `batch` runs and how (the `gridslam batch` flags, `crate::cli::batch`).
#[derive(Clone, Debug)]
pub struct BatchOptions {
    /// A folder; every dataset under it is run.
    pub dir: PathBuf,
    /// Output folder: one sub-folder per input, plus summary.csv and summary.md.
    pub out: PathBuf,
    /// Inputs run at a time (`None`: the number of cores).
    pub jobs: Option<usize>,
    /// TOML file overriding the 2D defaults; KITTI inputs use the KITTI defaults.
    pub config: Option<PathBuf>,
    /// Redo inputs whose output is already complete.
    pub force: bool,
    /// No per-input lines on stderr.
    pub quiet: bool,
}

/// The kinds of input batch finds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputKind {
    Carmen,
    Rosbag,
    Ece276a,
    Kitti,
}

impl InputKind {
    pub fn as_str(self) -> &'static str {
        match self {
            InputKind::Carmen => "carmen",
            InputKind::Rosbag => "rosbag",
            InputKind::Ece276a => "ece276a",
            InputKind::Kitti => "kitti",
        }
    }
}

/// One dataset found under DIR.
#[derive(Clone, Debug, PartialEq)]
pub struct BatchInput {
    pub path: PathBuf,
    /// The output sub-folder name: the file name without its dataset extensions (`aces` for
    /// `aces.clf.bz2`), made unique with `-2`, `-3` in path order.
    pub name: String,
    pub kind: InputKind,
}

/// Dataset extensions stripped from file names to give the output name.
const EXTENSIONS: &[&str] = &[".bz2", ".gz", ".clf", ".log", ".bag", ".mcap", ".db3"];

fn base_name(path: &Path) -> String {
    let mut name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    while let Some(stripped) = EXTENSIONS
        .iter()
        .find_map(|e| name.strip_suffix(e).filter(|s| !s.is_empty()))
    {
        name = stripped.to_string();
    }
    name
}

/// A CARMEN log named `NAME-corrected.*` is the GMapping reference of NAME, not an input.
fn is_corrected_log(path: &Path) -> bool {
    base_name(path).ends_with("-corrected")
}

fn is_carmen_file(path: &Path) -> bool {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let base = name
        .strip_suffix(".bz2")
        .or_else(|| name.strip_suffix(".gz"))
        .unwrap_or(&name);
    base.ends_with(".clf") || base.ends_with(".log")
}

fn has_file_with(dir: &Path, prefix: &str, suffix: &str) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries.flatten().any(|e| {
            e.file_name()
                .to_str()
                .is_some_and(|n| n.starts_with(prefix) && n.ends_with(suffix))
        })
    })
}

/// What a folder is, if it is a dataset itself (then batch does not look inside it).
fn folder_kind(dir: &Path) -> Option<InputKind> {
    if dataset::rosbag::is_rosbag(dir) {
        Some(InputKind::Rosbag)
    } else if has_file_with(&dir.join("data"), "Encoders", ".npz") {
        Some(InputKind::Ece276a)
    } else if has_file_with(&dir.join("velodyne"), "", ".bin") {
        Some(InputKind::Kitti)
    } else {
        None
    }
}

fn file_kind(path: &Path) -> Option<InputKind> {
    if is_carmen_file(path) {
        (!is_corrected_log(path)).then_some(InputKind::Carmen)
    } else if dataset::rosbag::is_rosbag(path) {
        Some(InputKind::Rosbag)
    } else {
        None
    }
}

/// Every dataset under `dir`, in path order; `skip` (the output folder) is not searched.
/// Hidden entries are skipped; files that are no dataset (READMEs, references) are ignored.
pub fn find_inputs(dir: &Path, skip: &Path) -> Result<Vec<BatchInput>> {
    if !dir.is_dir() {
        return Err(Error::file(dir, "not a folder"));
    }
    if let Some(kind) = folder_kind(dir) {
        return Ok(name_inputs(vec![(dir.to_path_buf(), kind)]));
    }
    let skip = std::fs::canonicalize(skip).ok();
    let mut found = Vec::new();
    walk(dir, skip.as_deref(), &mut found)?;
    Ok(name_inputs(found))
}

fn walk(dir: &Path, skip: Option<&Path>, found: &mut Vec<(PathBuf, InputKind)>) -> Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::file(dir, e))?
        .flatten()
        .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
        .map(|e| e.path())
        .collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            if skip.is_some_and(|s| std::fs::canonicalize(&path).is_ok_and(|p| p == s)) {
                continue;
            }
            match folder_kind(&path) {
                Some(kind) => found.push((path, kind)),
                None => walk(&path, skip, found)?,
            }
        } else if let Some(kind) = file_kind(&path) {
            found.push((path, kind));
        }
    }
    Ok(())
}

fn name_inputs(found: Vec<(PathBuf, InputKind)>) -> Vec<BatchInput> {
    let mut used = std::collections::BTreeMap::<String, usize>::new();
    found
        .into_iter()
        .map(|(path, kind)| {
            let base = base_name(&path);
            let n = used.entry(base.clone()).or_insert(0);
            *n += 1;
            let name = if *n == 1 { base } else { format!("{base}-{n}") };
            BatchInput { path, name, kind }
        })
        .collect()
}

/// One line of the summary.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BatchRow {
    /// The input path relative to DIR.
    pub input: String,
    pub format: String,
    /// `ok`, `ok (earlier output)` when skipped, or the error line.
    pub status: String,
    pub scans: Option<usize>,
    pub icp_fallbacks: Option<usize>,
    pub loop_closures_accepted: Option<usize>,
    /// Wall seconds of the run (of the earlier run when skipped).
    pub seconds: Option<f64>,
    /// `eval relations` of the best trajectory against `NAME.relations`.
    pub relations_trans_mean_m: Option<f64>,
    pub relations_rot_mean_deg: Option<f64>,
    pub relations_matched: Option<String>,
    /// ATE RMSE against the GMapping-corrected log (CARMEN inputs).
    pub ate_gmapping_m: Option<f64>,
    /// KITTI: mean frame-to-frame translation error (m) against `poses/NN.txt`, and the
    /// official metric (sequences of 100 m or more).
    pub kitti_rpe_trans_mean_m: Option<f64>,
    pub kitti_t_rel_percent: Option<f64>,
    pub kitti_r_rel_deg_per_100m: Option<f64>,
}

impl BatchRow {
    pub fn failed(&self) -> bool {
        !self.status.starts_with("ok")
    }
}

/// The CSV header (the same columns, in the same order, in summary.md).
pub const COLUMNS: [&str; 14] = [
    "input",
    "format",
    "status",
    "scans",
    "icp_fallbacks",
    "loop_closures_accepted",
    "seconds",
    "relations_trans_mean_m",
    "relations_rot_mean_deg",
    "relations_matched",
    "ate_gmapping_m",
    "kitti_rpe_trans_mean_m",
    "kitti_t_rel_percent",
    "kitti_r_rel_deg_per_100m",
];

fn cells(row: &BatchRow) -> [String; 14] {
    let int = |v: Option<usize>| v.map(|v| v.to_string()).unwrap_or_default();
    let num = |v: Option<f64>, digits: usize| {
        v.filter(|x| x.is_finite())
            .map(|x| format!("{x:.digits$}"))
            .unwrap_or_default()
    };
    [
        row.input.clone(),
        row.format.clone(),
        row.status.clone(),
        int(row.scans),
        int(row.icp_fallbacks),
        int(row.loop_closures_accepted),
        num(row.seconds, 1),
        num(row.relations_trans_mean_m, 4),
        num(row.relations_rot_mean_deg, 3),
        row.relations_matched.clone().unwrap_or_default(),
        num(row.ate_gmapping_m, 3),
        num(row.kitti_rpe_trans_mean_m, 4),
        num(row.kitti_t_rel_percent, 3),
        num(row.kitti_r_rel_deg_per_100m, 3),
    ]
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

pub fn format_csv(rows: &[BatchRow]) -> String {
    let mut out = COLUMNS.join(",") + "\n";
    for row in rows {
        let line: Vec<String> = cells(row).iter().map(|c| csv_field(c)).collect();
        out += &(line.join(",") + "\n");
    }
    out
}

pub fn format_markdown(rows: &[BatchRow]) -> String {
    let mut out = format!("| {} |\n", COLUMNS.join(" | "));
    out += &format!("|{}\n", "---|".repeat(COLUMNS.len()));
    for row in rows {
        let line: Vec<String> = cells(row).iter().map(|c| c.replace('|', "\\|")).collect();
        out += &format!("| {} |\n", line.join(" | "));
    }
    let failed = rows.iter().filter(|r| r.failed()).count();
    out += &format!(
        "\n{} inputs, {} ok, {failed} failed.\n",
        rows.len(),
        rows.len() - failed
    );
    out
}

/// Checks OUT before any work starts (see the module docs).
fn check_batch_out(out: &Path) -> Result<()> {
    let meta = match std::fs::symlink_metadata(out) {
        Ok(meta) => meta,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(Error::file(out, e)),
    };
    if meta.file_type().is_symlink() || !meta.is_dir() {
        return Err(Error::file(
            out,
            "exists and is not a folder; refusing to write there: name a new folder for --out",
        ));
    }
    for entry in std::fs::read_dir(out)
        .map_err(|e| Error::file(out, e))?
        .flatten()
    {
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        let ours = match name.as_str() {
            "summary.csv" | "summary.md" => path.is_file(),
            // A run killed by SIGKILL leaves its temporary folder; it is ignored, not removed.
            _ if name.contains(".partial-") => true,
            _ => {
                path.is_dir() && check_target(&path, &[]).is_ok_and(|t| t == Target::EarlierOutput)
            }
        };
        if !ours {
            return Err(Error::file(
                out,
                format!(
                    "holds {name}, which gridslam batch did not write; refusing to write there: \
                     move it away or name a new folder for --out"
                ),
            ));
        }
    }
    Ok(())
}

/// Runs every input under `args.dir` and writes the summaries; returns the rows.
pub fn batch(args: &BatchOptions) -> Result<Vec<BatchRow>> {
    check_batch_out(&args.out)?;
    let config = Config::load(args.config.as_deref())?;
    let inputs = find_inputs(&args.dir, &args.out)?;
    if inputs.is_empty() {
        return Err(Error::file(
            &args.dir,
            "no dataset found (CARMEN logs, ROS bags, ECE 276A folders, KITTI sequences)",
        ));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| Error::file(&args.out, e))?;
    let jobs = args
        .jobs
        .unwrap_or_else(crate::base::cores::available_cores)
        .clamp(1, inputs.len());
    let next = AtomicUsize::new(0);
    let rows: Mutex<Vec<Option<BatchRow>>> = Mutex::new(vec![None; inputs.len()]);
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(input) = inputs.get(i) else { break };
                    let row = run_input(input, args, &config);
                    if !args.quiet {
                        eprintln!("{}: {}", row.input, row.status);
                    }
                    rows.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(row);
                }
            });
        }
    });
    let rows: Vec<BatchRow> = rows
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .flatten()
        .collect();
    crate::base::atomic::write_file(&args.out.join("summary.csv"), format_csv(&rows).as_bytes())?;
    crate::base::atomic::write_file(
        &args.out.join("summary.md"),
        format_markdown(&rows).as_bytes(),
    )?;
    Ok(rows)
}

/// Runs (or skips) one input and fills its row; never fails: errors become the status.
fn run_input(input: &BatchInput, args: &BatchOptions, config: &Config) -> BatchRow {
    let mut row = BatchRow {
        input: input
            .path
            .strip_prefix(&args.dir)
            .unwrap_or(&input.path)
            .display()
            .to_string(),
        format: input.kind.as_str().to_string(),
        ..BatchRow::default()
    };
    if row.input.is_empty() {
        row.input = input.path.display().to_string();
    }
    let target = args.out.join(&input.name);
    let done = check_target(&target, &[&input.path]).is_ok_and(|t| t == Target::EarlierOutput)
        && target.join(MARKER).is_file();
    let started = Instant::now();
    let result = if done && !args.force {
        row.status = "ok (earlier output)".into();
        Ok(())
    } else {
        row.status = "ok".into();
        run_one(input, &target, config)
    };
    let seconds = started.elapsed().as_secs_f64();
    match result.and_then(|()| fill_from_reports(&mut row, input, &target)) {
        Ok(()) => {
            if row.status == "ok" {
                row.seconds = Some(seconds);
            }
        }
        Err(e) => row.status = e.to_string(),
    }
    row
}

fn run_one(input: &BatchInput, target: &Path, config: &Config) -> Result<()> {
    match input.kind {
        InputKind::Carmen | InputKind::Rosbag => {
            let out = OutputDir::create(target, &[&input.path])?;
            let mut timer = StageTimer::new();
            let data = timer.time("load", || match input.kind {
                InputKind::Carmen => dataset::load_carmen_with(&input.path, &config.dataset),
                _ => {
                    dataset::rosbag::load_rosbag(&input.path, &Default::default(), &config.dataset)
                }
            })?;
            process_dataset(data, config, out.path(), timer, false)?;
            out.commit().map(drop)
        }
        InputKind::Ece276a => {
            let out = OutputDir::create(target, &[&input.path])?;
            for n in dataset::ece276a::find_indices(&input.path)? {
                let dir = out.file(&n.to_string());
                std::fs::create_dir_all(&dir).map_err(|e| Error::file(&dir, e))?;
                if !dataset::ece276a::hokuyo_path(&input.path, n).exists() {
                    crate::pipeline::odometry_only::run_odometry_only(
                        &input.path,
                        n,
                        config,
                        &dir,
                    )?;
                    continue;
                }
                let mut timer = StageTimer::new();
                let data = timer.time("load", || {
                    dataset::load_ece276a_with(&input.path, n, &config.dataset)
                })?;
                process_dataset(data, config, &dir, timer, false)?;
            }
            out.commit().map(drop)
        }
        InputKind::Kitti => {
            use crate::pipeline::kitti;
            // The `[kitti]` section of the batch's configuration.
            let kitti_config = config.kitti;
            let options = kitti::KittiRunOptions {
                frames: None,
                gt: kitti_poses(&input.path),
                calib: None,
                build_map: true,
                config: kitti_config,
                progress: Default::default(),
            };
            let run = kitti::run_sequence(&input.path, &options)?;
            kitti::write_outputs(&run, &input.path, &kitti_config, target).map(drop)
        }
    }
}

/// KITTI ground truth beside a sequence: `sequences/NN` → `poses/NN.txt` (the official
/// layout), else `NN/poses.txt`.
fn kitti_poses(seq_dir: &Path) -> Option<PathBuf> {
    let nn = seq_dir.file_name()?;
    let official = seq_dir
        .parent()?
        .parent()?
        .join("poses")
        .join(format!("{}.txt", nn.to_string_lossy()));
    let inside = seq_dir.join("poses.txt");
    [official, inside].into_iter().find(|p| p.is_file())
}

fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::file(path, e))
}

fn as_usize(v: &serde_json::Value) -> Option<usize> {
    v.as_u64().map(|n| n as usize)
}

/// Numbers from the output's `report.json` (per index for ECE 276A, summed) and the metrics
/// against the references beside the input.
fn fill_from_reports(row: &mut BatchRow, input: &BatchInput, target: &Path) -> Result<()> {
    if input.kind == InputKind::Kitti {
        let report = read_json(&target.join("report.json"))?;
        let s = &report["summary"];
        let frames = as_usize(&s["frames"]);
        row.scans = frames;
        row.icp_fallbacks = as_usize(&s["fallback_frames"]);
        row.loop_closures_accepted = as_usize(&s["loop_closures"]);
        let per_frame = s["seconds_per_frame"].as_f64().unwrap_or(0.0)
            + s["load_seconds_per_frame"].as_f64().unwrap_or(0.0);
        row.seconds = frames.map(|n| n as f64 * per_frame);
        row.kitti_rpe_trans_mean_m = s["rpe_trans_mean_m"].as_f64();
        row.kitti_t_rel_percent = s["t_rel_percent"].as_f64();
        row.kitti_r_rel_deg_per_100m = s["r_rel_deg_per_100m"].as_f64();
        return Ok(());
    }
    let reports: Vec<PathBuf> = if input.kind == InputKind::Ece276a {
        let mut dirs: Vec<PathBuf> = std::fs::read_dir(target)
            .map_err(|e| Error::file(target, e))?
            .flatten()
            .map(|e| e.path().join("report.json"))
            .filter(|p| p.is_file())
            .collect();
        dirs.sort();
        dirs
    } else {
        vec![target.join("report.json")]
    };
    let (mut scans, mut fallbacks, mut closures, mut seconds) = (0, 0, 0, 0.0);
    for path in &reports {
        let r = read_json(path)?;
        scans += as_usize(&r["scans"]).unwrap_or(0);
        fallbacks += as_usize(&r["icp_fallbacks"]).unwrap_or(0);
        closures += as_usize(&r["loop_closures"]["accepted"]).unwrap_or(0);
        seconds += r["total_seconds"].as_f64().unwrap_or(0.0);
    }
    row.scans = Some(scans);
    row.icp_fallbacks = Some(fallbacks);
    row.loop_closures_accepted = Some(closures);
    row.seconds = Some(seconds);
    if input.kind == InputKind::Ece276a {
        return Ok(());
    }
    let best = ["trajectory_optimized.tum", "trajectory_icp.tum"]
        .iter()
        .map(|f| target.join(f))
        .find(|p| p.is_file())
        .ok_or_else(|| Error::file(target, "no trajectory file"))?;
    let name = base_name(&input.path);
    let beside = input.path.parent().unwrap_or(Path::new("."));
    let relations = beside.join(format!("{name}.relations"));
    if relations.is_file() {
        let report = crate::eval::relations::evaluate(
            &crate::base::tum::read_tum(&best)?,
            &crate::eval::relations::read_relations(&relations)?,
        );
        row.relations_trans_mean_m = Some(report.trans_mean_m);
        row.relations_rot_mean_deg = Some(report.rot_mean_deg);
        row.relations_matched = Some(format!(
            "{}/{}",
            report.matched,
            report.matched + report.unmatched
        ));
    }
    if input.kind == InputKind::Carmen
        && let Some(corrected) = corrected_log(beside, &name)
    {
        row.ate_gmapping_m = Some(ate_against_gmapping(&input.path, &corrected, &best)?);
    }
    Ok(())
}

/// `NAME-corrected.{log,clf}[.gz|.bz2]` beside the input.
fn corrected_log(dir: &Path, name: &str) -> Option<PathBuf> {
    ["log", "clf"]
        .iter()
        .flat_map(|ext| ["", ".gz", ".bz2"].map(|z| format!("{name}-corrected.{ext}{z}")))
        .map(|f| dir.join(f))
        .find(|p| p.is_file())
}

/// ATE RMSE (m) of `trajectory` against the GMapping poses of `corrected`, re-stamped onto
/// the raw log's scans (as `tests/run2d.rs` scores Intel).
fn ate_against_gmapping(raw_log: &Path, corrected: &Path, trajectory: &Path) -> Result<f64> {
    let raw = dataset::carmen::read_log(raw_log, true)?;
    let corrected_log = dataset::carmen::read_log(corrected, true)?;
    let reference = crate::eval::reference::restamp_corrected(&raw, &corrected_log);
    if reference.is_empty() {
        return Err(Error::file(corrected, "no scan matches the raw log's"));
    }
    let est = crate::base::tum::read_tum(trajectory)?;
    // Exact stamps: the raw logs' bursts put scans 1 ms apart.
    let params = crate::eval::ate::AteParams {
        max_time_diff_s: 1e-5,
    };
    Ok(crate::eval::ate::evaluate_with(&reference, &est, &params).ate_rmse_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_strip_dataset_extensions_and_stay_unique() {
        assert_eq!(base_name(Path::new("a/aces.clf.bz2")), "aces");
        assert_eq!(base_name(Path::new("intel_ros1.bag")), "intel_ros1");
        assert_eq!(
            base_name(Path::new("x/intel-corrected.log.gz")),
            "intel-corrected"
        );
        assert!(is_corrected_log(Path::new("intel-corrected.log.gz")));
        let found = vec![
            (PathBuf::from("a/aces.clf"), InputKind::Carmen),
            (PathBuf::from("b/aces.log.gz"), InputKind::Carmen),
        ];
        let names: Vec<String> = name_inputs(found).into_iter().map(|i| i.name).collect();
        assert_eq!(names, vec!["aces", "aces-2"]);
    }

    #[test]
    fn csv_quotes_error_lines_with_commas() {
        let row = BatchRow {
            input: "bad.clf".into(),
            format: "carmen".into(),
            status: "bad.clf: line 3: FLASER has 2 fields, expected 11".into(),
            ..BatchRow::default()
        };
        let csv = format_csv(std::slice::from_ref(&row));
        assert!(
            csv.contains("\"bad.clf: line 3: FLASER has 2 fields, expected 11\""),
            "{csv}"
        );
        assert!(row.failed());
        let md = format_markdown(&[row]);
        assert!(md.contains("1 inputs, 0 ok, 1 failed."), "{md}");
    }
}
