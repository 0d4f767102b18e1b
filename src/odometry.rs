//! Odometry: wheel encoders + IMU yaw rate, or logged odometry, at every scan time.
//!
//! Output: `T_world_robot` at each scan time, with the world frame defined by the robot pose at
//! the first scan (so the first pose is exactly the identity).
//!
//! Wheel + IMU (ECE 276A): each encoder reading k counts the ticks since reading k−1, so the
//! motion is integrated on the encoder intervals [t_{k−1}, t_k]: right distance
//! (FR+RR)/2·m_per_tick, left (FL+RL)/2·m_per_tick, travel d = (right+left)/2. The yaw change
//! Δθ over the interval is the integral of the bias-corrected IMU yaw rate, linearly
//! interpolated in time between IMU samples (not nearest sample). The robot moves along the
//! constant-curvature arc of length d and turn Δθ: chord d·sinc(Δθ/2) along the midpoint
//! heading θ + Δθ/2 — exact for constant speed and yaw rate. A scan time inside an interval
//! gets the proportional part of that interval (fraction of ticks, partial yaw integral).
//! Where the IMU does not cover an interval (it starts/ends a little inside the encoder span),
//! the wheels' yaw rate (right−left)/track is used for the uncovered part.
//!
//! Times outside the odometry's span hold the first / last pose (no extrapolation).
//!
//! Logged poses (CARMEN): linear interpolation in x, y and wrapped yaw between the two
//! neighbouring poses, holding the first / last pose outside their span.

use crate::dataset::OdometrySource;
use crate::dataset::ece276a::{Encoders, Imu};
use crate::error::{Error, Result};
use crate::geometry::{Rigid2, wrap_angle};
use serde::{Deserialize, Serialize};

/// Where the wheel odometry takes its yaw from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum YawSource {
    /// The IMU yaw rate (z gyro) minus its bias.
    #[default]
    Imu,
    /// The wheels: (right − left) / track width.
    Wheels,
}

/// Odometry settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryConfig {
    /// Wheel travel per encoder tick, m: π·0.254/360 = 0.0022166 (0.254 m wheels,
    /// 360 ticks/rev).
    pub m_per_tick: f64,
    /// Distance between the left and right wheel centres, m (0.3937, from the robot drawing;
    /// matters only for wheel yaw).
    pub track_width_m: f64,
    /// Yaw from "imu" (default) or "wheels".
    pub yaw_source: YawSource,
    /// Gyro z bias (rad/s) to subtract. Unset: estimated as the mean IMU yaw rate over the
    /// initial stationary period, i.e. until the last encoder reading before the first one
    /// with any non-zero count.
    pub gyro_bias_rad_s: Option<f64>,
    /// Cap on the bias window, s from the first IMU sample. Unset: the whole stationary
    /// period. (1.0 reproduces DATASETS.md's +0.0022 / −0.0016 rad/s for datasets 20 / 21.)
    pub gyro_bias_window_max_s: Option<f64>,
    /// Fewer IMU samples than this in the bias window → bias 0 (reported in
    /// [`GyroBias::samples`]).
    pub gyro_bias_min_samples: usize,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            m_per_tick: std::f64::consts::PI * 0.254 / 360.0,
            track_width_m: 0.3937,
            yaw_source: YawSource::Imu,
            gyro_bias_rad_s: None,
            gyro_bias_window_max_s: None,
            gyro_bias_min_samples: 10,
        }
    }
}

impl OdometryConfig {
    fn validate(&self) -> Result<()> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::msg(format!(
                    "odometry config: {name} must be a positive number, got {v}"
                )))
            }
        };
        positive("m_per_tick", self.m_per_tick)?;
        positive("track_width_m", self.track_width_m)?;
        if let Some(b) = self.gyro_bias_rad_s.filter(|b| !b.is_finite()) {
            return Err(Error::msg(format!(
                "odometry config: gyro_bias_rad_s must be finite, got {b}"
            )));
        }
        if let Some(w) = self.gyro_bias_window_max_s {
            positive("gyro_bias_window_max_s", w)?;
        }
        Ok(())
    }
}

/// The gyro bias used and where it came from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GyroBias {
    /// rad/s, subtracted from the IMU yaw rate.
    pub bias_rad_s: f64,
    /// The averaging window (s, IMU clock); both 0 when the bias was given.
    pub window_start_s: f64,
    pub window_end_s: f64,
    /// IMU samples averaged (0 when given, or when too few to estimate).
    pub samples: usize,
}

/// Wheel + IMU odometry at the encoder times (odometry frame = robot at the first encoder
/// reading).
#[derive(Clone, Debug, PartialEq)]
pub struct WheelImuTrajectory {
    /// The encoder time stamps (s).
    pub time_s: Vec<f64>,
    /// `T_odom_robot` at each encoder time; `poses[0]` is the identity.
    pub poses: Vec<Rigid2>,
    pub gyro_bias: GyroBias,
}

/// Bridges implausible odometry steps: a step longer than `max_speed_m_per_s` times the time
/// between the scans (at least 1 s, so stamp jitter never counts) is a corrupt pose, not
/// motion, so it is replaced by standing still and the poses after it keep their own steps.
/// Returns the poses and the number of steps bridged; without a jump the poses are returned
/// untouched (bit for bit).
pub fn bridge_jumps(
    poses: Vec<Rigid2>,
    times_s: &[f64],
    max_speed_m_per_s: f64,
) -> (Vec<Rigid2>, usize) {
    let is_jump = |i: usize, step: &Rigid2| {
        let dt_s = (times_s[i] - times_s[i - 1]).max(1.0);
        let plausible = step.translation.norm() <= max_speed_m_per_s * dt_s;
        // A NaN step is not plausible either.
        !plausible
    };
    let first_jump = (1..poses.len()).find(|&i| is_jump(i, &poses[i - 1].between(&poses[i])));
    let Some(first_jump) = first_jump else {
        return (poses, 0);
    };
    let mut bridged = poses[..first_jump].to_vec();
    let mut jumps = 0;
    for i in first_jump..poses.len() {
        let step = poses[i - 1].between(&poses[i]);
        let previous = bridged[i - 1];
        if is_jump(i, &step) {
            jumps += 1;
            bridged.push(previous);
        } else {
            bridged.push(previous.compose(&step));
        }
    }
    (bridged, jumps)
}

/// `T_world_robot` at every scan time (world = robot at the first scan).
pub fn poses_at(
    source: &OdometrySource,
    scan_times_s: &[f64],
    config: &OdometryConfig,
) -> Result<Vec<Rigid2>> {
    check_times("scan", scan_times_s)?;
    let odom = match source {
        OdometrySource::WheelImu { encoders, imu } => {
            let integrator = WheelImu::new(encoders, imu, config)?;
            scan_times_s
                .iter()
                .map(|&t| integrator.pose_at(t))
                .collect::<Vec<_>>()
        }
        OdometrySource::Poses { time_s, poses } => {
            check_poses(time_s, poses)?;
            scan_times_s
                .iter()
                .map(|&t| interpolate_pose(time_s, poses, t))
                .collect()
        }
    };
    Ok(relative_to_first(&odom))
}

/// Wheel + IMU odometry at the encoder times, with the bias used.
pub fn wheel_imu_trajectory(
    encoders: &Encoders,
    imu: &Imu,
    config: &OdometryConfig,
) -> Result<WheelImuTrajectory> {
    let integrator = WheelImu::new(encoders, imu, config)?;
    Ok(WheelImuTrajectory {
        time_s: encoders.time_stamps.clone(),
        poses: integrator.poses.iter().map(|p| p.to_rigid()).collect(),
        gyro_bias: integrator.bias,
    })
}

/// The gyro bias `config` asks for (given, or estimated over the stationary start).
pub fn estimate_gyro_bias(
    encoders: &Encoders,
    imu: &Imu,
    config: &OdometryConfig,
) -> Result<GyroBias> {
    config.validate()?;
    check_encoders(encoders)?;
    check_imu(imu)?;
    Ok(gyro_bias(encoders, imu, config))
}

/// Total distance travelled along `poses`, m.
pub fn path_length_m(poses: &[Rigid2]) -> f64 {
    poses
        .windows(2)
        .map(|w| (w[1].translation - w[0].translation).norm())
        .sum()
}

fn check_times(what: &str, times: &[f64]) -> Result<()> {
    for (k, &t) in times.iter().enumerate() {
        if !t.is_finite() {
            return Err(Error::msg(format!(
                "{what} time stamp {k} is not finite ({t})"
            )));
        }
        if k > 0 && t < times[k - 1] {
            return Err(Error::msg(format!(
                "{what} time stamps go backwards at index {k} ({t} after {})",
                times[k - 1]
            )));
        }
    }
    Ok(())
}

fn check_encoders(e: &Encoders) -> Result<()> {
    if e.time_stamps.is_empty() {
        return Err(Error::msg("odometry: no encoder readings"));
    }
    if e.counts.len() != e.time_stamps.len() {
        return Err(Error::msg(format!(
            "odometry: {} encoder counts but {} encoder time stamps",
            e.counts.len(),
            e.time_stamps.len()
        )));
    }
    check_times("encoder", &e.time_stamps)
}

fn check_imu(imu: &Imu) -> Result<()> {
    if imu.angular_velocity.len() != imu.time_stamps.len() {
        return Err(Error::msg(format!(
            "odometry: {} IMU angular velocities but {} IMU time stamps",
            imu.angular_velocity.len(),
            imu.time_stamps.len()
        )));
    }
    if let Some(k) = imu.angular_velocity.iter().position(|w| !w[2].is_finite()) {
        return Err(Error::msg(format!(
            "odometry: IMU yaw rate {k} is not finite"
        )));
    }
    check_times("IMU", &imu.time_stamps)
}

fn check_poses(time_s: &[f64], poses: &[Rigid2]) -> Result<()> {
    if time_s.is_empty() {
        return Err(Error::msg("odometry: no poses"));
    }
    if time_s.len() != poses.len() {
        return Err(Error::msg(format!(
            "odometry: {} pose times but {} poses",
            time_s.len(),
            poses.len()
        )));
    }
    if let Some(k) = poses
        .iter()
        .position(|p| !p.to_xy_yaw().iter().all(|v| v.is_finite()))
    {
        return Err(Error::msg(format!("odometry: pose {k} is not finite")));
    }
    check_times("odometry pose", time_s)
}

/// Poses relative to the first: `T_first⁻¹ · T_i`, computed from (x, y, yaw) so the first is
/// exactly the identity.
fn relative_to_first(odom: &[Rigid2]) -> Vec<Rigid2> {
    let Some(first) = odom.first() else {
        return Vec::new();
    };
    let [x0, y0, yaw0] = first.to_xy_yaw();
    let (s, c) = yaw0.sin_cos();
    odom.iter()
        .map(|p| {
            let [x, y, yaw] = p.to_xy_yaw();
            let (dx, dy) = (x - x0, y - y0);
            Rigid2::from_xy_yaw(c * dx + s * dy, -s * dx + c * dy, wrap_angle(yaw - yaw0))
        })
        .collect()
}

/// `T_world_robot` at time `t` (s) from poses at non-decreasing `time_s`: linear in x, y and
/// the wrapped yaw; holds the first/last pose outside the span.
pub fn interpolate_pose(time_s: &[f64], poses: &[Rigid2], t: f64) -> Rigid2 {
    let n = time_s.len();
    if t <= time_s[0] {
        return poses[0];
    }
    if t >= time_s[n - 1] {
        return poses[n - 1];
    }
    // First index with time > t; 1 ≤ hi ≤ n−1 here.
    let hi = time_s.partition_point(|&s| s <= t);
    let lo = hi - 1;
    let dt = time_s[hi] - time_s[lo];
    if dt <= 0.0 {
        return poses[hi];
    }
    poses[lo].interpolate(&poses[hi], (t - time_s[lo]) / dt)
}

/// An unwrapped planar pose (yaw accumulates past ±π).
#[derive(Clone, Copy, Debug)]
struct Pose {
    x: f64,
    y: f64,
    yaw: f64,
}

impl Pose {
    /// Moves `distance` along the arc that turns by `d_yaw`.
    fn advance(self, distance: f64, d_yaw: f64) -> Pose {
        let half = 0.5 * d_yaw;
        // sin(h)/h, with its Taylor series near 0 to avoid 0/0.
        let sinc = if half.abs() < 1e-6 {
            1.0 - half * half / 6.0
        } else {
            half.sin() / half
        };
        let chord = distance * sinc;
        let heading = self.yaw + half;
        Pose {
            x: self.x + chord * heading.cos(),
            y: self.y + chord * heading.sin(),
            yaw: self.yaw + d_yaw,
        }
    }

    fn to_rigid(self) -> Rigid2 {
        Rigid2::from_xy_yaw(self.x, self.y, self.yaw)
    }
}

/// The wheel + IMU integrator: poses at encoder times plus what is needed to evaluate any
/// time in between.
struct WheelImu<'a> {
    enc_t: &'a [f64],
    /// Per interval k (ending at reading k; index 0 unused): travel (m), wheel yaw (rad).
    travel_m: Vec<f64>,
    wheel_yaw: Vec<f64>,
    poses: Vec<Pose>,
    yaw_source: YawSource,
    imu_t: &'a [f64],
    /// Bias-corrected yaw rate at each IMU sample, and its integral from the first sample.
    imu_rate: Vec<f64>,
    imu_integral: Vec<f64>,
    bias: GyroBias,
}

impl<'a> WheelImu<'a> {
    fn new(encoders: &'a Encoders, imu: &'a Imu, config: &OdometryConfig) -> Result<Self> {
        config.validate()?;
        check_encoders(encoders)?;
        if config.yaw_source == YawSource::Imu {
            check_imu(imu)?;
            if imu.time_stamps.is_empty() {
                return Err(Error::msg(
                    "odometry: yaw_source = \"imu\" but the IMU has no readings",
                ));
            }
        }
        let bias = match config.yaw_source {
            YawSource::Imu => gyro_bias(encoders, imu, config),
            YawSource::Wheels => GyroBias {
                bias_rad_s: 0.0,
                window_start_s: 0.0,
                window_end_s: 0.0,
                samples: 0,
            },
        };
        let (imu_t, imu_rate, imu_integral) = match config.yaw_source {
            YawSource::Imu => {
                let rate: Vec<f64> = imu
                    .angular_velocity
                    .iter()
                    .map(|w| w[2] - bias.bias_rad_s)
                    .collect();
                let mut integral = Vec::with_capacity(rate.len());
                let mut acc = 0.0;
                for i in 0..rate.len() {
                    if i > 0 {
                        acc += 0.5
                            * (rate[i] + rate[i - 1])
                            * (imu.time_stamps[i] - imu.time_stamps[i - 1]);
                    }
                    integral.push(acc);
                }
                (&imu.time_stamps[..], rate, integral)
            }
            YawSource::Wheels => (&imu.time_stamps[..0], Vec::new(), Vec::new()),
        };
        let n = encoders.counts.len();
        let mut travel_m = vec![0.0; n];
        let mut wheel_yaw = vec![0.0; n];
        // Reading 0 counts ticks from before the recording: it has no interval.
        for k in 1..n {
            let [fr, fl, rr, rl] = encoders.counts[k].map(f64::from);
            let right = 0.5 * (fr + rr) * config.m_per_tick;
            let left = 0.5 * (fl + rl) * config.m_per_tick;
            travel_m[k] = 0.5 * (right + left);
            wheel_yaw[k] = (right - left) / config.track_width_m;
        }
        let mut integrator = WheelImu {
            enc_t: &encoders.time_stamps,
            travel_m,
            wheel_yaw,
            poses: Vec::with_capacity(n),
            yaw_source: config.yaw_source,
            imu_t,
            imu_rate,
            imu_integral,
            bias,
        };
        let mut pose = Pose {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        };
        integrator.poses.push(pose);
        for k in 1..n {
            let (a, b) = (integrator.enc_t[k - 1], integrator.enc_t[k]);
            pose = pose.advance(integrator.travel_m[k], integrator.yaw_between(k, a, b));
            integrator.poses.push(pose);
        }
        Ok(integrator)
    }

    /// Integral of the IMU yaw rate from the first IMU sample to `t` (t inside the IMU span).
    fn imu_integral_at(&self, t: f64) -> f64 {
        let hi = self.imu_t.partition_point(|&s| s <= t);
        if hi == 0 {
            return 0.0;
        }
        let lo = hi - 1;
        if hi == self.imu_t.len() {
            return self.imu_integral[lo];
        }
        let (t0, t1) = (self.imu_t[lo], self.imu_t[hi]);
        let w0 = self.imu_rate[lo];
        let w_t = if t1 > t0 {
            w0 + (self.imu_rate[hi] - w0) * (t - t0) / (t1 - t0)
        } else {
            w0
        };
        self.imu_integral[lo] + 0.5 * (w0 + w_t) * (t - t0)
    }

    /// Yaw change over [a, b] ⊆ encoder interval k.
    fn yaw_between(&self, k: usize, a: f64, b: f64) -> f64 {
        let interval = self.enc_t[k] - self.enc_t[k - 1];
        let wheel_part = |length: f64| {
            if interval > 0.0 {
                self.wheel_yaw[k] * length / interval
            } else {
                // Ticks with no elapsed time: apply the wheel turn once, in full.
                self.wheel_yaw[k]
            }
        };
        match self.yaw_source {
            YawSource::Wheels => wheel_part(b - a),
            YawSource::Imu => {
                let (first, last) = (self.imu_t[0], self.imu_t[self.imu_t.len() - 1]);
                let (ca, cb) = (a.clamp(first, last), b.clamp(first, last));
                let imu_part = self.imu_integral_at(cb) - self.imu_integral_at(ca);
                let uncovered = (b - a) - (cb - ca);
                if uncovered > 0.0 {
                    imu_part + wheel_part(uncovered)
                } else {
                    imu_part
                }
            }
        }
    }

    /// `T_odom_robot` at time `t` (holds the first / last pose outside the encoder span).
    fn pose_at(&self, t: f64) -> Rigid2 {
        let n = self.enc_t.len();
        if t <= self.enc_t[0] {
            return self.poses[0].to_rigid();
        }
        if t >= self.enc_t[n - 1] {
            return self.poses[n - 1].to_rigid();
        }
        let k = self.enc_t.partition_point(|&s| s <= t);
        let start = self.enc_t[k - 1];
        let interval = self.enc_t[k] - start;
        let fraction = if interval > 0.0 {
            (t - start) / interval
        } else {
            1.0
        };
        self.poses[k - 1]
            .advance(self.travel_m[k] * fraction, self.yaw_between(k, start, t))
            .to_rigid()
    }
}

/// The bias per `config` (inputs already checked).
fn gyro_bias(encoders: &Encoders, imu: &Imu, config: &OdometryConfig) -> GyroBias {
    if let Some(b) = config.gyro_bias_rad_s {
        return GyroBias {
            bias_rad_s: b,
            window_start_s: 0.0,
            window_end_s: 0.0,
            samples: 0,
        };
    }
    let none = GyroBias {
        bias_rad_s: 0.0,
        window_start_s: 0.0,
        window_end_s: 0.0,
        samples: 0,
    };
    let Some(&imu_start) = imu.time_stamps.first() else {
        return none;
    };
    // Stationary until the reading before the first one with ticks (reading 0's ticks are
    // from before the recording, but ticks there mean the robot was already moving).
    let first_moving = encoders
        .counts
        .iter()
        .position(|c| c.iter().any(|&v| v != 0));
    let mut end = match first_moving {
        Some(0) => return none,
        Some(k) => encoders.time_stamps[k - 1],
        None => encoders.time_stamps[encoders.time_stamps.len() - 1],
    };
    if let Some(max) = config.gyro_bias_window_max_s {
        end = end.min(imu_start + max);
    }
    let (sum, samples) = imu
        .time_stamps
        .iter()
        .zip(&imu.angular_velocity)
        .take_while(|(t, _)| **t <= end)
        .fold((0.0, 0usize), |(s, n), (_, w)| (s + w[2], n + 1));
    if samples < config.gyro_bias_min_samples.max(1) {
        return GyroBias {
            window_start_s: imu_start,
            window_end_s: end,
            ..none
        };
    }
    GyroBias {
        bias_rad_s: sum / samples as f64,
        window_start_s: imu_start,
        window_end_s: end,
        samples,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_clamps_and_blends() {
        let times = [1.0, 2.0];
        let poses = [
            Rigid2::from_xy_yaw(0.0, 0.0, 0.0),
            Rigid2::from_xy_yaw(2.0, 0.0, 0.2),
        ];
        assert_eq!(interpolate_pose(&times, &poses, 0.0), poses[0]);
        assert_eq!(interpolate_pose(&times, &poses, 3.0), poses[1]);
        let mid = interpolate_pose(&times, &poses, 1.5);
        assert!((mid.x() - 1.0).abs() < 1e-12 && (mid.yaw() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn one_corrupt_pose_is_bridged() {
        let times: Vec<f64> = (0..5).map(|k| k as f64 * 0.1).collect();
        let walk = |k: usize| Rigid2::from_xy_yaw(0.1 * k as f64, 0.0, 0.0);
        let mut poses: Vec<Rigid2> = (0..5).map(walk).collect();
        let (same, jumps) = bridge_jumps(poses.clone(), &times, 10.0);
        assert_eq!((same, jumps), (poses.clone(), 0));
        poses[2] = Rigid2::from_xy_yaw(1e9, 0.0, 0.0);
        let (bridged, jumps) = bridge_jumps(poses, &times, 10.0);
        // The steps into and out of the corrupt pose are both ignored.
        assert_eq!(jumps, 2);
        assert_eq!(bridged[2], bridged[1]);
        assert!((bridged[4].x() - 0.2).abs() < 1e-12, "{}", bridged[4].x());
    }
}
