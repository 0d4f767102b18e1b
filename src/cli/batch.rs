//! `gridslam batch DIR --out OUT`: arguments and glue; the batch run is
//! [`crate::pipeline::batch`].

use crate::error::{Error, Result};
use crate::pipeline::batch::{BatchOptions, batch};
use std::path::PathBuf;

/// Command-line arguments of `gridslam batch`.
#[derive(clap::Args, Debug)]
pub struct BatchArgs {
    /// A folder; every dataset under it is run.
    pub dir: PathBuf,
    /// Output folder: one sub-folder per input, plus summary.csv and summary.md.
    #[arg(long)]
    pub out: PathBuf,
    /// Inputs run at a time (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// TOML file overriding the 2D defaults (see `gridslam config`); KITTI inputs use the
    /// KITTI defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Redo inputs whose output is already complete.
    #[arg(long)]
    pub force: bool,
    /// No per-input lines on stderr.
    #[arg(long)]
    pub quiet: bool,
}

impl BatchArgs {
    fn options(&self) -> BatchOptions {
        BatchOptions {
            dir: self.dir.clone(),
            out: self.out.clone(),
            jobs: self.jobs,
            config: self.config.clone(),
            force: self.force,
            quiet: self.quiet,
        }
    }
}

/// Runs the `batch` subcommand; an error (exit code 1) when any input failed.
pub fn run_batch(args: &BatchArgs) -> Result<()> {
    let rows = batch(&args.options())?;
    let failed = rows.iter().filter(|r| r.failed()).count();
    if failed > 0 {
        return Err(Error::msg(format!(
            "{failed} of {} inputs failed (see {})",
            rows.len(),
            args.out.join("summary.md").display()
        )));
    }
    if !args.quiet {
        eprintln!("wrote {}", args.out.display());
    }
    Ok(())
}
