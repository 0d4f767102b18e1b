//! The run report (`report.json`): what was read, what went wrong along the way, and how long
//! each pipeline stage took (wall seconds, in the order the stages ran).

use crate::error::Result;
use serde::ser::{Serialize, SerializeMap, Serializer};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

/// Per-stage wall times in the order the stages first ran; serialised as one JSON object
/// whose keys keep that order (no `preserve_order` feature needed).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stages(pub Vec<(String, f64)>);

impl Stages {
    /// Adds `seconds` to stage `name` (a stage timed twice accumulates, so keys stay unique).
    pub fn add(&mut self, name: &str, seconds: f64) {
        match self.0.iter_mut().find(|(n, _)| n == name) {
            Some((_, s)) => *s += seconds,
            None => self.0.push((name.to_string(), seconds)),
        }
    }

    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, s)| *s)
    }
}

impl Serialize for Stages {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (name, seconds) in &self.0 {
            map.serialize_entry(name, seconds)?;
        }
        map.end()
    }
}

/// Measures wall time per pipeline stage, and in total since creation.
///
/// ```
/// let mut timer = gridslam::outputs::report::StageTimer::new();
/// let n = timer.time("read", || 42);
/// timer.start("match");
/// // ... work ...
/// timer.stop();
/// assert_eq!(n, 42);
/// assert_eq!(timer.stages().0.len(), 2);
/// ```
#[derive(Debug)]
pub struct StageTimer {
    created: Instant,
    stages: Stages,
    running: Option<(String, Instant)>,
    /// Shows the running stage (hidden by default).
    progress: crate::outputs::progress::Progress,
}

impl Default for StageTimer {
    fn default() -> Self {
        Self::new()
    }
}

impl StageTimer {
    /// Starts the total clock.
    pub fn new() -> Self {
        Self {
            created: Instant::now(),
            stages: Stages::default(),
            running: None,
            progress: crate::outputs::progress::Progress::hidden(),
        }
    }

    /// [`StageTimer::new`] that shows each stage on `progress`.
    pub fn with_progress(progress: crate::outputs::progress::Progress) -> Self {
        Self {
            progress,
            ..Self::new()
        }
    }

    /// The display the stages are shown on.
    pub fn progress(&self) -> &crate::outputs::progress::Progress {
        &self.progress
    }

    /// Starts stage `name` over `total` scans; the display becomes a bar advanced by the
    /// returned handle.
    pub fn start_counted(&mut self, name: &str, total: u64) -> indicatif::ProgressBar {
        self.stop();
        self.running = Some((name.to_string(), Instant::now()));
        self.progress.counted(name, total)
    }

    /// Starts stage `name`, ending the running stage (if any) first.
    pub fn start(&mut self, name: &str) {
        self.stop();
        self.running = Some((name.to_string(), Instant::now()));
        self.progress.stage(name);
    }

    /// Ends the running stage (no-op if none).
    pub fn stop(&mut self) {
        if let Some((name, started)) = self.running.take() {
            self.stages.add(&name, started.elapsed().as_secs_f64());
        }
    }

    /// Runs `f` as stage `name` and returns its result.
    pub fn time<T>(&mut self, name: &str, f: impl FnOnce() -> T) -> T {
        self.start(name);
        let value = f();
        self.stop();
        value
    }

    /// Records a stage measured elsewhere.
    pub fn record(&mut self, name: &str, seconds: f64) {
        self.stages.add(name, seconds);
    }

    /// The finished stages so far (the running one is not included).
    pub fn stages(&self) -> &Stages {
        &self.stages
    }

    /// Wall seconds since [`StageTimer::new`].
    pub fn total_seconds(&self) -> f64 {
        self.created.elapsed().as_secs_f64()
    }

    /// Stops the running stage and returns (stages, total seconds).
    pub fn finish(mut self) -> (Stages, f64) {
        self.stop();
        self.progress.finish();
        let total = self.total_seconds();
        (self.stages, total)
    }
}

/// The contents of `report.json`. The pipeline fills in the values; `extra` holds any further
/// facts a command wants to report (serialised after the fixed keys, sorted by name).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RunReport {
    /// The input given on the command line (path as typed).
    pub input: String,
    /// The input format that was read (e.g. "ece276a", "carmen", "kitti").
    pub format: String,
    /// Number of scans processed.
    pub scans: usize,
    /// Range readings rejected as invalid (outside [range_min, range_max], max-range, NaN).
    pub invalid_readings: usize,
    /// Scans where ICP was rejected and the odometry prediction was kept instead.
    pub icp_fallbacks: usize,
    /// Wall seconds per stage, in run order.
    pub stages: Stages,
    /// Wall seconds of the whole run.
    pub total_seconds: f64,
    /// Command-specific extra keys.
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

/// Writes `report` as pretty JSON to `path`, atomically.
pub fn write_report(path: &Path, report: &RunReport) -> Result<()> {
    crate::base::atomic::write_json(path, report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stages_keep_insertion_order_and_accumulate() {
        let mut timer = StageTimer::new();
        timer.record("zeta", 1.0);
        timer.record("alpha", 2.0);
        timer.record("zeta", 0.5);
        let (stages, total) = timer.finish();
        let json = serde_json::to_string(&stages).unwrap();
        assert_eq!(json, r#"{"zeta":1.5,"alpha":2.0}"#);
        assert!(total >= 0.0);
    }

    #[test]
    fn report_has_contract_keys_in_order() {
        let mut report = RunReport {
            input: "data".into(),
            format: "carmen".into(),
            scans: 3,
            ..Default::default()
        };
        report.stages.add("read", 0.25);
        report.extra.insert("loops".into(), serde_json::json!(2));
        let json = serde_json::to_string(&report).unwrap();
        assert_eq!(
            json,
            r#"{"input":"data","format":"carmen","scans":3,"invalid_readings":0,"icp_fallbacks":0,"stages":{"read":0.25},"total_seconds":0.0,"loops":2}"#
        );
    }
}
