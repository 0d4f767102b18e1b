//! A reference trajectory from a "corrected" CARMEN log (C. Stachniss' GMapping output: every
//! FLASER carries the corrected pose, stamped only with the logger clock, printed to six
//! significant digits) re-stamped onto the raw log's scans, so `gridslam`'s TUM files (stamped
//! with the raw `ipc_timestamp`) can be scored against it with [`crate::eval::ate`].

use crate::base::tum::StampedPose;
use crate::dataset::carmen::CarmenLog;
use crate::geometry::Rigid2;

/// Largest logger-clock difference (s) between a corrected scan and its raw original: the
/// corrected log prints 1087.19 for 1087.190332.
const LOGGER_TOLERANCE_S: f64 = 0.01;

/// The corrected poses as ground truth at the raw scans' `ipc_timestamp`s. A corrected scan is
/// matched to the raw scan with the same ranges among those within [`LOGGER_TOLERANCE_S`] of its
/// logger stamp (the Intel log records bursts of scans 1 ms apart); a scan with no or several
/// such matches is left out. Returned in the corrected log's order.
pub fn restamp_corrected(raw: &CarmenLog, corrected: &CarmenLog) -> Vec<StampedPose> {
    let mut by_logger: Vec<(f64, usize)> = raw
        .flaser
        .iter()
        .enumerate()
        .map(|(i, m)| (m.logger_timestamp, i))
        .collect();
    by_logger.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    corrected
        .flaser
        .iter()
        .filter_map(|reference| {
            let t = reference.logger_timestamp;
            let from = by_logger.partition_point(|&(lt, _)| lt < t - LOGGER_TOLERANCE_S);
            let mut same = by_logger[from..]
                .iter()
                .take_while(|&&(lt, _)| lt <= t + LOGGER_TOLERANCE_S)
                .filter(|&&(_, i)| raw.flaser[i].ranges == reference.ranges);
            let (_, i) = *same.next()?;
            if same.next().is_some() {
                return None;
            }
            let [x, y, yaw] = reference.robot_pose;
            Some(StampedPose {
                time_s: raw.flaser[i].ipc_timestamp,
                pose: Rigid2::from_xy_yaw(x, y, yaw).to_rigid3(),
            })
        })
        .collect()
}
