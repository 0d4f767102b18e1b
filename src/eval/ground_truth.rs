//! The ground truth of `gridslam eval ate`, recognised by its content (not its name): a TUM
//! trajectory, or a GMapping-"corrected" CARMEN log (plain, gzip or bzip2) whose FLASER poses
//! are the reference.
//!
//! A corrected log is scored
//! - with `--raw RAW_LOG`: its scans are matched to the raw log's by their ranges
//!   ([`crate::eval::reference`]) and its poses scored at the raw scans' `ipc_timestamp`s, the
//!   stamps `gridslam run` writes; pairs need the exact stamp ([`EXACT_STAMP_S`]);
//! - without: at its own FLASER stamps, when they are usable (strictly increasing) and the
//!   estimate has poses there (a run on the corrected log itself). Otherwise the error says
//!   `--raw` is needed: the collection's stamps are logger-clock, rounded, zero or decreasing.

use crate::base::tum::{StampedPose, read_tum};
use crate::dataset::carmen::{self, CarmenLog};
use crate::error::{Error, Result};
use crate::eval::reference;
use crate::geometry::Rigid2;
use std::path::Path;

/// Pairing tolerance (s) for poses restamped onto raw scans: their stamps are the raw
/// scans' own (printed to 1 µs), and Intel's bursts put scans 1 ms apart, so anything wider
/// would pair an estimated pose with its neighbour's reference.
pub const EXACT_STAMP_S: f64 = 1e-5;

/// What a ground-truth file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GroundTruthFormat {
    Tum,
    Carmen,
}

/// A loaded ground truth and how to pair it.
#[derive(Clone, Debug)]
pub struct GroundTruth {
    pub poses: Vec<StampedPose>,
    pub format: GroundTruthFormat,
    /// True for a corrected log matched to a raw log: pair only exact stamps.
    pub exact_stamps: bool,
    /// One line for stderr on how the reference was built (empty for TUM).
    pub note: String,
}

/// Recognises the format from the bytes: compressed (gzip / bzip2 magic) or a first data line
/// starting with a word (`PARAM`, `FLASER`, ...) is CARMEN; a first number is TUM.
pub fn detect_format(bytes: &[u8]) -> GroundTruthFormat {
    if bytes.starts_with(b"BZh") || bytes.starts_with(&[0x1f, 0x8b]) {
        return GroundTruthFormat::Carmen;
    }
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(1 << 16)]);
    let first = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .and_then(|l| l.split_ascii_whitespace().next());
    match first {
        Some(token) if token.parse::<f64>().is_err() => GroundTruthFormat::Carmen,
        _ => GroundTruthFormat::Tum,
    }
}

/// Reads `path` as TUM or as a corrected CARMEN log (see the module docs).
pub fn load(path: &Path, raw: Option<&Path>) -> Result<GroundTruth> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, e))?;
    match detect_format(&bytes) {
        GroundTruthFormat::Tum => {
            if let Some(raw) = raw {
                return Err(Error::file(
                    path,
                    format!(
                        "is a TUM trajectory: --raw {} applies only to a corrected CARMEN log",
                        raw.display()
                    ),
                ));
            }
            Ok(GroundTruth {
                poses: read_tum(path)?,
                format: GroundTruthFormat::Tum,
                exact_stamps: false,
                note: String::new(),
            })
        }
        GroundTruthFormat::Carmen => load_corrected(path, raw),
    }
}

fn load_corrected(path: &Path, raw: Option<&Path>) -> Result<GroundTruth> {
    let corrected = carmen::read_log(path, false)?;
    let scans = if corrected.flaser.is_empty() {
        &corrected.robotlaser
    } else {
        &corrected.flaser
    };
    if scans.is_empty() {
        return Err(Error::file(
            path,
            "neither a TUM trajectory nor a CARMEN log with laser scans (no FLASER or ROBOTLASER1 line); a TUM ground truth must be plain text",
        ));
    }
    match raw {
        Some(raw_path) => restamp_onto_raw(path, &corrected, raw_path),
        None => own_stamps(path, &corrected),
    }
}

fn restamp_onto_raw(path: &Path, corrected: &CarmenLog, raw_path: &Path) -> Result<GroundTruth> {
    let raw = carmen::read_log(raw_path, false)?;
    if raw.flaser.is_empty() && raw.robotlaser.is_empty() {
        return Err(Error::file(
            raw_path,
            "no laser scans (FLASER or ROBOTLASER1) to match the corrected log's scans to",
        ));
    }
    let total = corrected.flaser.len().max(corrected.robotlaser.len());
    let restamped = reference::restamp_corrected_report(&raw, corrected);
    if restamped.poses.is_empty() {
        return Err(Error::file(
            raw_path,
            format!(
                "none of the {total} scans of {} has the ranges of a scan here: is this its raw log?",
                path.display()
            ),
        ));
    }
    let note = format!(
        "ground truth: {} of {total} corrected scans matched to scans of {} by their ranges ({} without a match, {} ambiguous)",
        restamped.poses.len(),
        raw_path.display(),
        restamped.unmatched,
        restamped.ambiguous
    );
    Ok(GroundTruth {
        poses: restamped.poses,
        format: GroundTruthFormat::Carmen,
        exact_stamps: true,
        note,
    })
}

/// The corrected poses at their own `ipc_timestamp`s, when those are strictly increasing.
fn own_stamps(path: &Path, corrected: &CarmenLog) -> Result<GroundTruth> {
    let scans = if corrected.flaser.is_empty() {
        &corrected.robotlaser
    } else {
        &corrected.flaser
    };
    let not_increasing = scans
        .windows(2)
        .filter(|w| w[1].ipc_timestamp <= w[0].ipc_timestamp)
        .count();
    if not_increasing > 0 {
        return Err(Error::file(
            path,
            format!(
                "is a CARMEN log whose scan stamps are unusable ({not_increasing} of {} repeat or decrease): pass --raw RAW_LOG to match its scans to the raw log's by their ranges",
                scans.len()
            ),
        ));
    }
    let poses = scans
        .iter()
        .map(|m| {
            let [x, y, yaw] = m.robot_pose;
            StampedPose {
                time_s: m.ipc_timestamp,
                pose: Rigid2::from_xy_yaw(x, y, yaw).to_rigid3(),
            }
        })
        .collect();
    Ok(GroundTruth {
        poses,
        format: GroundTruthFormat::Carmen,
        exact_stamps: false,
        note: format!(
            "ground truth: the {} FLASER poses of the CARMEN log {} at their own stamps (no --raw)",
            scans.len(),
            path.display()
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_from_content() {
        assert_eq!(
            detect_format(b"# t x y\n\n1.5 0 0 0 0 0 0 1\n"),
            GroundTruthFormat::Tum
        );
        assert_eq!(
            detect_format(b"# CARMEN\nPARAM a b\nFLASER 1 2.0\n"),
            GroundTruthFormat::Carmen
        );
        assert_eq!(
            detect_format(&[0x1f, 0x8b, 8, 0]),
            GroundTruthFormat::Carmen
        );
        assert_eq!(detect_format(b"BZh91AY"), GroundTruthFormat::Carmen);
        // Empty: TUM, whose reader then says "no poses".
        assert_eq!(detect_format(b""), GroundTruthFormat::Tum);
    }
}
