//! Wheel encoders, IMU and Hokuyo models: each samples the true trajectory at its own jittered
//! times and adds its own noise from its own random stream.

use crate::dataset::ece276a::{Encoders, Hokuyo, Imu};
use crate::geometry::Point;
use crate::sim::motion::Trajectory;
use crate::sim::rng::Rng;
use crate::sim::world::{Face, cast_ray};
use serde::{Deserialize, Serialize};

/// Metres per encoder tick: π · 0.254 m / 360.
pub const METERS_PER_TICK: f64 = std::f64::consts::PI * 0.254 / 360.0;
/// LiDAR position ahead of the robot centre (m).
pub const LIDAR_OFFSET_X_M: f64 = 0.133;
/// Hokuyo angles as the course files store them.
pub const HOKUYO_ANGLE_MIN: f64 = -2.356_194_49;
pub const HOKUYO_ANGLE_MAX: f64 = 2.356_194_49;
pub const HOKUYO_ANGLE_INCREMENT: f64 = 0.004_363_32;
pub const HOKUYO_BEAMS: usize = 1081;

/// Sample times: `start + k/rate + uniform(±jitter)`, strictly increasing, within `end`.
pub fn sample_times(
    start_s: f64,
    end_s: f64,
    rate_hz: f64,
    jitter_s: f64,
    rng: &mut Rng,
) -> Vec<f64> {
    let n = ((end_s - start_s) * rate_hz).floor() as usize + 1;
    let mut times = Vec::with_capacity(n);
    for k in 0..n {
        let t = start_s + k as f64 / rate_hz + rng.uniform_in(-jitter_s, jitter_s);
        let t = t.clamp(0.0, end_s);
        if times.last().is_none_or(|&last| t > last) {
            times.push(t);
        }
    }
    times
}

/// Wheel encoder model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderConfig {
    /// Reading rate (Hz).
    pub rate_hz: f64,
    /// Time stamp jitter, uniform ± (s).
    pub jitter_s: f64,
    /// Track width the wheels actually scrub through when turning (m); a skid-steer's is
    /// wider than the 0.3937 m between wheel centres.
    pub effective_track_m: f64,
    /// Per-reading relative wheel travel noise (standard deviation, fraction).
    pub slip_sigma: f64,
    /// Probability per wheel and reading of a slip event (the wheel spins extra).
    pub slip_event_probability: f64,
    /// Extra relative travel of a slipping wheel (fraction).
    pub slip_event_extra: f64,
}

impl Default for EncoderConfig {
    fn default() -> Self {
        Self {
            rate_hz: 40.0,
            jitter_s: 0.002,
            effective_track_m: 0.45,
            slip_sigma: 0.02,
            slip_event_probability: 0.003,
            slip_event_extra: 0.5,
        }
    }
}

/// Encoder readings at `times` (recording seconds): integer ticks per wheel since the previous
/// reading. Fractional ticks carry over, so quantisation never drifts.
pub fn simulate_encoders(
    traj: &Trajectory,
    times: &[f64],
    config: &EncoderConfig,
    rng: &mut Rng,
) -> Vec<[i16; 4]> {
    // Cumulative (unrounded) ticks of FR, FL, RR, RL.
    let mut cumulative = [0.0f64; 4];
    let mut previous = traj.at(times.first().copied().unwrap_or(0.0));
    let mut counts = Vec::with_capacity(times.len());
    for &t in times {
        let now = traj.at(t);
        let ds = now.distance_m - previous.distance_m;
        let dyaw = now.yaw_rad - previous.yaw_rad;
        let right = ds + dyaw * config.effective_track_m / 2.0;
        let left = ds - dyaw * config.effective_track_m / 2.0;
        let mut reading = [0i16; 4];
        for (w, travel) in [right, left, right, left].into_iter().enumerate() {
            let mut factor = 1.0 + rng.normal(config.slip_sigma);
            if rng.chance(config.slip_event_probability) {
                factor += config.slip_event_extra;
            }
            let before = cumulative[w].floor();
            cumulative[w] += travel * factor / METERS_PER_TICK;
            let ticks = cumulative[w].floor() - before;
            reading[w] = ticks.clamp(i16::MIN as f64, i16::MAX as f64) as i16;
        }
        counts.push(reading);
        previous = now;
    }
    counts
}

/// IMU model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImuConfig {
    /// Reading rate (Hz).
    pub rate_hz: f64,
    /// Time stamp jitter, uniform ± (s).
    pub jitter_s: f64,
    /// Constant yaw-rate bias (rad/s).
    pub gyro_bias_rps: f64,
    /// Bias random walk per reading (rad/s, standard deviation).
    pub gyro_bias_walk_rps: f64,
    /// White gyro noise (rad/s, standard deviation).
    pub gyro_noise_rps: f64,
    /// White accelerometer noise (g, standard deviation).
    pub accel_noise_g: f64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            jitter_s: 0.001,
            gyro_bias_rps: 0.002,
            gyro_bias_walk_rps: 0.000_01,
            gyro_noise_rps: 0.01,
            accel_noise_g: 0.01,
        }
    }
}

/// (angular velocity rad/s, linear acceleration g) per time in `times`.
pub fn simulate_imu(
    traj: &Trajectory,
    times: &[f64],
    config: &ImuConfig,
    rng: &mut Rng,
) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
    const G: f64 = 9.80665;
    let mut bias = config.gyro_bias_rps;
    let mut gyro = Vec::with_capacity(times.len());
    let mut accel = Vec::with_capacity(times.len());
    for &t in times {
        let s = traj.at(t);
        bias += rng.normal(config.gyro_bias_walk_rps);
        gyro.push([
            rng.normal(config.gyro_noise_rps),
            rng.normal(config.gyro_noise_rps),
            s.omega_rps + bias + rng.normal(config.gyro_noise_rps),
        ]);
        accel.push([
            s.accel_mps2 / G + rng.normal(config.accel_noise_g),
            s.v_mps * s.omega_rps / G + rng.normal(config.accel_noise_g),
            1.0 + rng.normal(config.accel_noise_g),
        ]);
    }
    (gyro, accel)
}

/// Hokuyo model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HokuyoConfig {
    /// Scan rate (Hz).
    pub rate_hz: f64,
    /// Time stamp jitter, uniform ± (s).
    pub jitter_s: f64,
    /// Range noise up to 10 m (m, standard deviation; the UTM-30LX's ±30 mm is ≈ 3σ).
    pub range_noise_m: f64,
    /// Range noise beyond 10 m (m, standard deviation).
    pub far_range_noise_m: f64,
    /// Probability that a beam drops out (reads 0, below range_min).
    pub dropout_probability: f64,
    /// What a beam with nothing within range_max reads (m; > range_max, so invalid).
    pub no_return_m: f64,
}

impl Default for HokuyoConfig {
    fn default() -> Self {
        Self {
            rate_hz: 40.0,
            jitter_s: 0.002,
            range_noise_m: 0.01,
            far_range_noise_m: 0.017,
            dropout_probability: 0.005,
            no_return_m: 65.533,
        }
    }
}

/// Scans at `times`: 1081 ranges each, from the LiDAR 0.133 m ahead of the robot centre.
pub fn simulate_hokuyo(
    traj: &Trajectory,
    faces: &[Face],
    times: &[f64],
    config: &HokuyoConfig,
    rng: &mut Rng,
) -> Hokuyo {
    let range_max = 30i64;
    let ranges = times
        .iter()
        .map(|&t| {
            let pose = traj.pose_at(t);
            let lidar = pose.transform_point(&Point::<2>::new(LIDAR_OFFSET_X_M, 0.0));
            let yaw = pose.yaw();
            (0..HOKUYO_BEAMS)
                .map(|i| {
                    let angle = yaw + HOKUYO_ANGLE_MIN + i as f64 * HOKUYO_ANGLE_INCREMENT;
                    let (s, c) = angle.sin_cos();
                    let hit = cast_ray(faces, [lidar.x, lidar.y], c, s)
                        .filter(|&(r, _)| r <= range_max as f64);
                    let noise_sigma = |r: f64| {
                        if r <= 10.0 {
                            config.range_noise_m
                        } else {
                            config.far_range_noise_m
                        }
                    };
                    let range = match hit {
                        Some((r, _)) => (r + rng.normal(noise_sigma(r))).max(0.0),
                        None => config.no_return_m,
                    };
                    if rng.chance(config.dropout_probability) {
                        0.0
                    } else {
                        range as f32
                    }
                })
                .collect()
        })
        .collect();
    Hokuyo {
        angle_min: HOKUYO_ANGLE_MIN,
        angle_max: HOKUYO_ANGLE_MAX,
        angle_increment: HOKUYO_ANGLE_INCREMENT,
        range_min: 0.1,
        range_max,
        ranges,
        time_stamps: times.to_vec(),
    }
}

/// Packs encoder readings as the course struct (times shifted to unix seconds by the caller).
pub fn encoders(counts: Vec<[i16; 4]>, time_stamps: Vec<f64>) -> Encoders {
    Encoders {
        counts,
        time_stamps,
    }
}

/// Packs IMU readings as the course struct.
pub fn imu(gyro: Vec<[f64; 3]>, accel: Vec<[f64; 3]>, time_stamps: Vec<f64>) -> Imu {
    Imu {
        angular_velocity: gyro,
        linear_acceleration: accel,
        time_stamps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::motion::MotionConfig;
    use crate::sim::world::World;

    fn trajectory() -> Trajectory {
        Trajectory::drive(&World::office().waypoints, &MotionConfig::default(), 30.0)
    }

    #[test]
    fn encoders_zero_while_still_and_sum_to_distance() {
        let traj = trajectory();
        let mut rng = Rng::new(3);
        let times = sample_times(0.0, traj.end_s(), 40.0, 0.002, &mut rng);
        let config = EncoderConfig {
            slip_event_probability: 0.0,
            ..EncoderConfig::default()
        };
        let counts = simulate_encoders(&traj, &times, &config, &mut rng);
        let still = times.iter().take_while(|&&t| t < 1.0).count();
        assert!(counts[..still].iter().all(|c| *c == [0; 4]));
        let total: f64 = counts
            .iter()
            .map(|c| (c[0] as f64 + c[1] as f64 + c[2] as f64 + c[3] as f64) / 4.0)
            .sum::<f64>()
            * METERS_PER_TICK;
        let truth = traj.at(*times.last().unwrap()).distance_m - traj.at(times[0]).distance_m;
        // 2 % per-reading noise averages out; quantisation carries over.
        assert!(
            (total - truth).abs() < 0.01 * truth + 0.01,
            "{total} vs {truth}"
        );
    }

    #[test]
    fn gyro_bias_shows_while_still() {
        let traj = trajectory();
        let mut rng = Rng::new(4);
        let times = sample_times(0.0, 1.0, 100.0, 0.001, &mut rng);
        let (gyro, _) = simulate_imu(&traj, &times, &ImuConfig::default(), &mut rng);
        let mean = gyro.iter().map(|g| g[2]).sum::<f64>() / gyro.len() as f64;
        // σ of the mean: 0.01/√100 = 0.001.
        assert!((mean - 0.002).abs() < 0.004, "{mean}");
    }

    #[test]
    fn scan_sees_the_south_wall() {
        let traj = trajectory();
        let faces = World::office().faces();
        let config = HokuyoConfig {
            dropout_probability: 0.0,
            range_noise_m: 0.0,
            ..HokuyoConfig::default()
        };
        let scan = simulate_hokuyo(&traj, &faces, &[0.5], &config, &mut Rng::new(5));
        // Beam at −90° (index 180 = 45°/0.25° after −135°): lidar at (0.133, 0) → the south
        // wall at y = −1.5 + FACE_OFFSET_M.
        let r = scan.ranges[0][180];
        let wall_y = -1.5 + crate::sim::world::FACE_OFFSET_M;
        assert!((r as f64 + wall_y).abs() < 1e-4, "{r}");
        assert_eq!(scan.ranges[0].len(), HOKUYO_BEAMS);
    }
}
