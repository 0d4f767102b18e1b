//! The progress display on stderr (indicatif): one line for the whole run, naming the stage,
//! with scans done / total, elapsed time and an integer rate where a stage counts scans. It is
//! drawn only on a terminal and never with `--quiet`; on a pipe nothing is drawn.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};
use std::io::IsTerminal;
use std::time::Duration;

/// One progress line, re-styled per stage; hidden unless enabled and stderr is a terminal.
#[derive(Clone, Debug)]
pub struct Progress {
    bar: ProgressBar,
    /// What is being processed (the dataset's name), shown before the stage.
    label: String,
}

impl Default for Progress {
    fn default() -> Self {
        Self::hidden()
    }
}

impl Progress {
    /// A display for `label` (e.g. the dataset name), drawn when `enabled` and stderr is a
    /// terminal.
    pub fn new(label: &str, enabled: bool) -> Self {
        if !enabled || !std::io::stderr().is_terminal() {
            return Self::hidden();
        }
        let bar = ProgressBar::new(0);
        bar.enable_steady_tick(Duration::from_millis(200));
        Self {
            bar,
            label: label.to_string(),
        }
    }

    /// Draws nothing.
    pub fn hidden() -> Self {
        Self {
            bar: ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::hidden()),
            label: String::new(),
        }
    }

    /// A stage without a count: its name and the elapsed time of the run.
    pub fn stage(&self, name: &str) {
        self.bar.set_style(
            ProgressStyle::with_template("{prefix} {msg:<10} {spinner} {elapsed}")
                .expect("static template"),
        );
        self.bar.set_prefix(self.label.clone());
        self.bar.set_message(name.to_string());
    }

    /// A stage over `total` scans: the line becomes a bar; advance it with the returned handle.
    pub fn counted(&self, name: &str, total: u64) -> ProgressBar {
        self.bar.set_style(
            ProgressStyle::with_template(
                "{prefix} {msg:<10} [{bar:30}] {pos}/{len} scans {elapsed} {rate}",
            )
            .expect("static template")
            .with_key(
                "rate",
                |state: &ProgressState, w: &mut dyn std::fmt::Write| {
                    write!(w, "{:.0}/s", state.per_sec()).ok();
                },
            )
            .progress_chars("=> "),
        );
        self.bar.set_prefix(self.label.clone());
        self.bar.set_message(name.to_string());
        self.bar.set_length(total);
        self.bar.set_position(0);
        self.bar.clone()
    }

    /// Removes the line.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
