//! Logs with a known truth from real scans: `gridslam simulate --from-log CORRECTED_LOG --out
//! DIR [--seed N]`.
//!
//! A GMapping-"corrected" CARMEN log holds real scans and their reference (corrected) poses.
//! This writes
//! - `DIR/log.clf`: the same scans (FLASER, ranges printed so they re-read to the same `f32`),
//!   the log's `PARAM` lines (they describe the robot and its laser), and as odometry — the
//!   pose inside each FLASER, `gridslam run`'s default CARMEN odometry source — a corrupted
//!   integration of the reference motion ([`OdometryCorruption`]); no ODOM lines;
//! - `DIR/groundtruth.tum`: the reference poses at the scans' stamps.
//!
//! Stamps: the corrected scans' `ipc_timestamp`s when they strictly increase; otherwise (zero,
//! repeated, as `1.01893e+09` for thousands of scans, or decreasing) scan k of the file gets
//! [`SYNTHETIC_PERIOD_S`]·k, the same in both files.
//!
//! Same input, settings and seed ⇒ the same bytes: the noise comes from one [`Rng`] stream,
//! drawn in scan order.

use crate::base::out_dir::OutputDir;
use crate::dataset::carmen::{self, LaserMessage};
use crate::error::{Error, Result, WithPath};
use crate::geometry::{Rigid2, wrap_angle};
use crate::sim::rng::Rng;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Random stream id of the odometry noise.
const STREAM_ODOMETRY: u64 = 11;

/// Seconds between synthetic stamps (scan k at k s) when the log's own are unusable: about
/// the corrected logs' real spacing (GMapping keeps a scan every 0.5–1 m, 1–2 s).
pub const SYNTHETIC_PERIOD_S: f64 = 1.0;

/// How the odometry is corrupted, per step between consecutive scans. With the reference
/// motion of a step (forward/sideways `dx`, `dy` in the previous pose's frame, turn `dθ`,
/// distance `d = |(dx, dy)|`) the odometry step is
///
/// - translation: `(dx, dy) · (distance_scale + distance_noise_per_m · g₁)`,
/// - rotation: `dθ · turn_scale + curvature_rad_per_m · d
///   + g₂ · (turn_noise_per_rad · |dθ| + turn_noise_rad_per_m · d)`,
///
/// g₁, g₂ standard normal draws. Systematic errors accumulate: 1000° of turning at scale 1.03
/// is 30° of heading error. Defaults are milder than Intel's real odometry (which turns ~5 %
/// too far and curves ~3.4°/m, 0.059 rad/m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryCorruption {
    /// Factor on every turn (1.03: turns 3 % too far).
    pub turn_scale: f64,
    /// Factor on every distance (0.98: 2 % short).
    pub distance_scale: f64,
    /// Heading drift (rad) per metre driven (0.01 rad/m = 0.57°/m, to the left when > 0).
    pub curvature_rad_per_m: f64,
    /// Standard deviation of the random distance factor per step (relative, i.e. m per m).
    pub distance_noise_per_m: f64,
    /// Standard deviation of the random turn error per radian turned in the step.
    pub turn_noise_per_rad: f64,
    /// Standard deviation of the random turn error (rad) per metre driven in the step.
    pub turn_noise_rad_per_m: f64,
}

impl Default for OdometryCorruption {
    fn default() -> Self {
        Self {
            turn_scale: 1.03,
            distance_scale: 0.98,
            curvature_rad_per_m: 0.01,
            distance_noise_per_m: 0.01,
            turn_noise_per_rad: 0.01,
            turn_noise_rad_per_m: 0.002,
        }
    }
}

impl OdometryCorruption {
    /// No error at all: the odometry integrates the reference motion exactly.
    pub fn none() -> Self {
        Self {
            turn_scale: 1.0,
            distance_scale: 1.0,
            curvature_rad_per_m: 0.0,
            distance_noise_per_m: 0.0,
            turn_noise_per_rad: 0.0,
            turn_noise_rad_per_m: 0.0,
        }
    }

    /// Errors (one line, naming the setting) for values that cannot describe an odometry.
    pub fn validate(&self) -> Result<()> {
        let scales = [
            ("turn_scale", self.turn_scale),
            ("distance_scale", self.distance_scale),
        ];
        for (name, v) in scales {
            if !(v.is_finite() && v > 0.0 && v <= 10.0) {
                return Err(Error::msg(format!(
                    "odometry corruption: {name} must be in (0, 10], got {v}"
                )));
            }
        }
        if !self.curvature_rad_per_m.is_finite() {
            return Err(Error::msg(format!(
                "odometry corruption: curvature_rad_per_m must be finite, got {}",
                self.curvature_rad_per_m
            )));
        }
        let noises = [
            ("distance_noise_per_m", self.distance_noise_per_m),
            ("turn_noise_per_rad", self.turn_noise_per_rad),
            ("turn_noise_rad_per_m", self.turn_noise_rad_per_m),
        ];
        for (name, v) in noises {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::msg(format!(
                    "odometry corruption: {name} must be a non-negative number, got {v}"
                )));
            }
        }
        Ok(())
    }

    /// The corrupted version of one reference step `motion` (in the previous pose's frame).
    pub fn corrupt_step(&self, motion: &Rigid2, rng: &mut Rng) -> Rigid2 {
        let [dx, dy, dtheta] = motion.to_xy_yaw();
        let distance_m = dx.hypot(dy);
        // Both draws every step, so the stream stays aligned whatever the settings.
        let (g1, g2) = (rng.gaussian(), rng.gaussian());
        let factor = self.distance_scale + self.distance_noise_per_m * g1;
        let turn_sigma_rad =
            self.turn_noise_per_rad * dtheta.abs() + self.turn_noise_rad_per_m * distance_m;
        let turn_rad =
            dtheta * self.turn_scale + self.curvature_rad_per_m * distance_m + g2 * turn_sigma_rad;
        Rigid2::from_xy_yaw(dx * factor, dy * factor, turn_rad)
    }
}

/// The corrupted odometry: starts at `reference[0]`, then each reference step corrupted.
pub fn corrupt_odometry(
    reference: &[Rigid2],
    corruption: &OdometryCorruption,
    seed: u64,
) -> Vec<Rigid2> {
    let mut rng = Rng::stream(seed, STREAM_ODOMETRY, 0);
    let mut odometry = Vec::with_capacity(reference.len());
    let Some(first) = reference.first() else {
        return odometry;
    };
    let mut pose = *first;
    odometry.push(pose);
    for w in reference.windows(2) {
        let step = corruption.corrupt_step(&w[0].between(&w[1]), &mut rng);
        pose = pose.compose(&step);
        odometry.push(pose);
    }
    odometry
}

/// The scans' stamps: their own `ipc_timestamp`s when strictly increasing, else
/// [`SYNTHETIC_PERIOD_S`]·k. The flag says which.
pub fn scan_stamps(scans: &[LaserMessage]) -> (Vec<f64>, bool) {
    let own: Vec<f64> = scans.iter().map(|m| m.ipc_timestamp).collect();
    // Judged as printed (6 decimals): two stamps that print alike are not usable.
    let printed: Vec<String> = own.iter().map(|t| format!("{t:.6}")).collect();
    let usable = own.iter().all(|t| t.is_finite())
        && own
            .windows(2)
            .zip(printed.windows(2))
            .all(|(t, p)| t[1] > t[0] && p[1] != p[0]);
    if usable {
        (own, false)
    } else {
        let synthetic = (0..scans.len())
            .map(|k| k as f64 * SYNTHETIC_PERIOD_S)
            .collect();
        (synthetic, true)
    }
}

/// What [`write_from_log`] wrote.
#[derive(Clone, Debug, Serialize)]
pub struct FromLogSummary {
    pub out_dir: PathBuf,
    pub scans: usize,
    /// True when the log's stamps were unusable and scan k got k·[`SYNTHETIC_PERIOD_S`].
    pub restamped: bool,
    /// Reference path length (m) and total turning (rad).
    pub path_length_m: f64,
    pub total_turn_rad: f64,
    /// Odometry error at the last scan: position (m) and heading (deg).
    pub final_position_error_m: f64,
    pub final_heading_error_deg: f64,
}

/// Reads `corrected_log`, writes `out_dir/log.clf` and `out_dir/groundtruth.tum` (built under
/// a temporary name, see [`crate::base::out_dir`]).
pub fn write_from_log(
    corrected_log: &Path,
    out_dir: &Path,
    corruption: &OdometryCorruption,
    seed: u64,
) -> Result<FromLogSummary> {
    corruption.validate()?;
    crate::base::out_dir::check_target(out_dir, &[corrected_log])?;
    let log = carmen::read_log(corrected_log, false)?;
    let scans = &log.flaser;
    if scans.len() < 2 {
        return Err(Error::file(
            corrected_log,
            format!(
                "has {} FLASER scans, at least 2 are needed (a corrected log: FLASER lines with reference poses)",
                scans.len()
            ),
        ));
    }
    let reference: Vec<Rigid2> = scans.iter().map(|m| xy_yaw(m.robot_pose)).collect();
    let odometry = corrupt_odometry(&reference, corruption, seed);
    let (stamps_s, restamped) = scan_stamps(scans);

    let out = OutputDir::create(out_dir, &[corrected_log])?;
    let text = format_log(corrected_log, &log.params, scans, &odometry, &stamps_s);
    let log_path = out.file("log.clf");
    std::fs::write(&log_path, text).with_path(&log_path)?;
    crate::base::tum::write_tum_2d(&out.file("groundtruth.tum"), &stamps_s, &reference)?;
    let out_dir = out.commit()?;

    let (last_ref, last_odo) = (reference[reference.len() - 1], odometry[odometry.len() - 1]);
    let error = last_ref.between(&last_odo);
    Ok(FromLogSummary {
        out_dir,
        scans: scans.len(),
        restamped,
        path_length_m: reference
            .windows(2)
            .map(|w| w[0].between(&w[1]).translation.norm())
            .sum(),
        total_turn_rad: reference
            .windows(2)
            .map(|w| w[0].between(&w[1]).yaw().abs())
            .sum(),
        final_position_error_m: error.translation.norm(),
        final_heading_error_deg: error.yaw().to_degrees(),
    })
}

fn xy_yaw(p: [f64; 3]) -> Rigid2 {
    Rigid2::from_xy_yaw(p[0], p[1], p[2])
}

/// The CARMEN text of `log.clf`. Each FLASER's laser pose keeps its offset from the robot
/// pose in the corrected log (zero in the Freiburg files).
fn format_log(
    source: &Path,
    params: &[(String, String)],
    scans: &[LaserMessage],
    odometry: &[Rigid2],
    stamps_s: &[f64],
) -> String {
    let mut s = String::with_capacity(scans.len() * (scans[0].ranges.len() * 6 + 160));
    let name = source.file_name().unwrap_or_default().to_string_lossy();
    writeln!(s, "# written by gridslam simulate --from-log {name}: real scans, corrupted odometry (the FLASER poses); truth in groundtruth.tum").ok();
    writeln!(s, "# FLASER num_readings [range_readings] x y theta odom_x odom_y odom_theta ipc_timestamp ipc_hostname logger_timestamp").ok();
    let t0 = stamps_s[0];
    for (name, value) in params {
        writeln!(s, "PARAM {name} {value} {t0:.6} gridslam {t0:.6}").ok();
    }
    for ((m, odo), &t) in scans.iter().zip(odometry).zip(stamps_s) {
        let offset = xy_yaw(m.robot_pose).between(&xy_yaw(m.laser_pose));
        let laser = odo.compose(&offset);
        write!(s, "FLASER {}", m.ranges.len()).ok();
        for r in &m.ranges {
            // `{}` of an f32 is its shortest round-tripping form: re-reads to the same bits.
            write!(s, " {r}").ok();
        }
        for p in [laser, *odo] {
            let [x, y, yaw] = p.to_xy_yaw();
            write!(s, " {x:.6} {y:.6} {:.6}", wrap_angle(yaw)).ok();
        }
        writeln!(s, " {t:.6} gridslam {t:.6}").ok();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn systematic_errors_follow_the_formula() {
        let c = OdometryCorruption {
            distance_noise_per_m: 0.0,
            turn_noise_per_rad: 0.0,
            turn_noise_rad_per_m: 0.0,
            ..OdometryCorruption::default()
        };
        let step = c.corrupt_step(&Rigid2::from_xy_yaw(1.0, 0.0, 0.5), &mut Rng::new(3));
        let [x, y, yaw] = step.to_xy_yaw();
        assert!((x - 0.98).abs() < 1e-12 && y.abs() < 1e-12);
        assert!((yaw - (0.5 * 1.03 + 0.01)).abs() < 1e-12);
    }

    #[test]
    fn bad_settings_are_refused() {
        let c = OdometryCorruption {
            turn_scale: 0.0,
            ..OdometryCorruption::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("turn_scale"));
        let c = OdometryCorruption {
            turn_noise_per_rad: -1.0,
            ..OdometryCorruption::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("turn_noise_per_rad")
        );
        assert!(OdometryCorruption::default().validate().is_ok());
    }
}
