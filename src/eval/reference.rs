//! A reference trajectory from a "corrected" CARMEN log (C. Stachniss' GMapping output: every
//! FLASER carries the corrected pose) re-stamped onto the raw log's scans, so `gridslam`'s TUM
//! files (stamped with the raw `ipc_timestamp`) can be scored against it with
//! [`crate::eval::ate`].
//!
//! The corrected logs' stamps cannot be trusted to find the raw scan: Intel's and ACES' are the
//! raw `logger_timestamp` to six significant digits, MIT CSAIL's are the absolute
//! `ipc_timestamp` printed as `1.13486e+09` (thousands of scans share it), others of the
//! collection are zero or decrease. The ranges can: the corrected file reprints the raw
//! readings with fewer digits (`1.4` for `1.40`), which parse to the same `f32`. On Intel
//! (910 corrected scans), ACES (440) and MIT CSAIL (406) every corrected scan has exactly one
//! raw scan with the same ranges (checked when this was written).

use crate::base::tum::StampedPose;
use crate::dataset::carmen::{CarmenLog, LaserMessage};
use crate::geometry::Rigid2;
use std::collections::HashMap;

/// Largest logger-clock difference (s) between a corrected scan and its raw original, used
/// only to choose between raw scans with identical ranges: the corrected log prints 1087.19
/// for 1087.190332.
const LOGGER_TOLERANCE_S: f64 = 0.01;

/// The outcome of [`restamp_corrected_report`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Restamped {
    /// The corrected poses at the matched raw scans' `ipc_timestamp`s, in the corrected log's
    /// order.
    pub poses: Vec<StampedPose>,
    /// Corrected scans whose ranges appear in no raw scan.
    pub unmatched: usize,
    /// Corrected scans whose ranges appear in several raw scans that neither the scan order
    /// nor the logger stamp tells apart.
    pub ambiguous: usize,
}

/// [`restamp_corrected_report`]'s poses.
pub fn restamp_corrected(raw: &CarmenLog, corrected: &CarmenLog) -> Vec<StampedPose> {
    restamp_corrected_report(raw, corrected).poses
}

/// The corrected poses as ground truth at the raw scans' `ipc_timestamp`s. Each corrected
/// scan is matched to the raw scan (FLASER, else ROBOTLASER1) with bit-identical ranges. When
/// several raw scans have those ranges (a stationary robot, a repeated message), the ones
/// after the previous match are kept (both logs are in time order), then the one whose logger
/// stamp is within [`LOGGER_TOLERANCE_S`]; a scan still ambiguous is left out, never guessed.
pub fn restamp_corrected_report(raw: &CarmenLog, corrected: &CarmenLog) -> Restamped {
    let raw_scans = laser_scans(raw);
    let mut by_ranges: HashMap<Vec<u32>, Vec<usize>> = HashMap::with_capacity(raw_scans.len());
    for (i, m) in raw_scans.iter().enumerate() {
        by_ranges.entry(range_bits(m)).or_default().push(i);
    }
    let mut out = Restamped::default();
    let mut previous: Option<usize> = None;
    for reference in laser_scans(corrected) {
        let Some(candidates) = by_ranges.get(&range_bits(reference)) else {
            out.unmatched += 1;
            continue;
        };
        let Some(i) = choose(candidates, previous, |i| {
            (raw_scans[i].logger_timestamp - reference.logger_timestamp).abs() <= LOGGER_TOLERANCE_S
        }) else {
            out.ambiguous += 1;
            continue;
        };
        previous = Some(i);
        let [x, y, yaw] = reference.robot_pose;
        out.poses.push(StampedPose {
            time_s: raw_scans[i].ipc_timestamp,
            pose: Rigid2::from_xy_yaw(x, y, yaw).to_rigid3(),
        });
    }
    out
}

/// The one candidate (ascending raw indices) left after keeping those after `previous`, then
/// those `near_in_time`; `None` when several remain.
fn choose(
    candidates: &[usize],
    previous: Option<usize>,
    near_in_time: impl Fn(usize) -> bool,
) -> Option<usize> {
    if let [only] = candidates {
        return Some(*only);
    }
    let after: Vec<usize> = candidates
        .iter()
        .copied()
        .filter(|&i| previous.is_none_or(|p| i > p))
        .collect();
    // A corrected log out of the raw order: fall back to all candidates.
    let pool = if after.is_empty() {
        candidates.to_vec()
    } else {
        after
    };
    if let [only] = pool[..] {
        return Some(only);
    }
    let near: Vec<usize> = pool.into_iter().filter(|&i| near_in_time(i)).collect();
    match near[..] {
        [only] => Some(only),
        _ => None,
    }
}

/// The log's scans: FLASER, else ROBOTLASER1.
fn laser_scans(log: &CarmenLog) -> &[LaserMessage] {
    if log.flaser.is_empty() {
        &log.robotlaser
    } else {
        &log.flaser
    }
}

/// The ranges as bits, a hashable key (NaN readings compare equal to themselves here).
fn range_bits(m: &LaserMessage) -> Vec<u32> {
    m.ranges.iter().map(|r| r.to_bits()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choose_prefers_order_then_stamp() {
        assert_eq!(choose(&[4], Some(9), |_| false), Some(4));
        assert_eq!(choose(&[2, 7], Some(3), |_| false), Some(7));
        assert_eq!(choose(&[5, 7], Some(3), |i| i == 5), Some(5));
        assert_eq!(choose(&[5, 7], Some(3), |_| true), None);
        assert_eq!(choose(&[1, 2], Some(8), |i| i == 2), Some(2));
    }
}
