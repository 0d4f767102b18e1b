//! The robot's true motion: a unicycle driven through the world's waypoints by a simple
//! turn-then-drive controller with acceleration limits, sampled densely so every sensor can
//! read the exact state at its own (jittered) sample times.

use crate::geometry::{Rigid2, wrap_angle};
use serde::{Deserialize, Serialize};

/// Controller and timing of the robot's motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionConfig {
    /// Cruise speed (m/s).
    pub max_speed_mps: f64,
    /// Top turn rate (rad/s).
    pub max_turn_rate_rps: f64,
    /// Linear acceleration limit (m/s²).
    pub max_accel_mps2: f64,
    /// Angular acceleration limit (rad/s²).
    pub max_turn_accel_rps2: f64,
    /// Heading error (rad) above which the robot stops and turns in place.
    pub turn_in_place_rad: f64,
    /// Distance (m) at which a waypoint counts as reached.
    pub waypoint_radius_m: f64,
    /// Time (s) the robot stands still at the start (the gyro-bias window).
    pub stationary_s: f64,
    /// Integration step of the true motion (s).
    pub step_s: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            max_speed_mps: 0.6,
            max_turn_rate_rps: 0.8,
            max_accel_mps2: 0.5,
            max_turn_accel_rps2: 2.0,
            turn_in_place_rad: 0.3,
            waypoint_radius_m: 0.2,
            stationary_s: 1.0,
            step_s: 0.002,
        }
    }
}

/// The true state at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrueState {
    /// Seconds since the start of the recording.
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    /// Unwrapped yaw (rad), continuous through ±π.
    pub yaw_rad: f64,
    /// Forward speed (m/s).
    pub v_mps: f64,
    /// Yaw rate (rad/s).
    pub omega_rps: f64,
    /// Forward acceleration (m/s²).
    pub accel_mps2: f64,
    /// Distance travelled (m), forward positive.
    pub distance_m: f64,
}

/// The dense true trajectory.
#[derive(Clone, Debug)]
pub struct Trajectory {
    pub step_s: f64,
    pub states: Vec<TrueState>,
}

impl Trajectory {
    /// Drives the route for `duration_s` seconds.
    pub fn drive(waypoints: &[[f64; 2]], config: &MotionConfig, duration_s: f64) -> Trajectory {
        let dt = config.step_s;
        let n = (duration_s / dt).ceil() as usize + 1;
        let mut states = Vec::with_capacity(n);
        let start = waypoints.first().copied().unwrap_or([0.0, 0.0]);
        let (mut x, mut y, mut yaw) = (start[0], start[1], 0.0f64);
        let (mut v, mut omega, mut dist) = (0.0f64, 0.0f64, 0.0f64);
        let mut target = 1usize;
        for k in 0..n {
            let t = k as f64 * dt;
            // Command for this step.
            let (mut v_cmd, mut omega_cmd) = (0.0, 0.0);
            if t >= config.stationary_s {
                while target < waypoints.len() {
                    let w = waypoints[target];
                    if (w[0] - x).hypot(w[1] - y) < config.waypoint_radius_m {
                        target += 1;
                    } else {
                        break;
                    }
                }
                if let Some(w) = waypoints.get(target) {
                    let (dx, dy) = (w[0] - x, w[1] - y);
                    let heading_error = wrap_angle(dy.atan2(dx) - yaw);
                    omega_cmd = (2.0 * heading_error)
                        .clamp(-config.max_turn_rate_rps, config.max_turn_rate_rps);
                    if heading_error.abs() < config.turn_in_place_rad {
                        // Slow down for the last metre so the corner turn starts near the
                        // waypoint.
                        let dist_to_go = dx.hypot(dy);
                        v_cmd = config.max_speed_mps
                            * heading_error.cos()
                            * (dist_to_go / 1.0).clamp(0.3, 1.0);
                    }
                }
            }
            let dv = (v_cmd - v).clamp(-config.max_accel_mps2 * dt, config.max_accel_mps2 * dt);
            let dw = (omega_cmd - omega).clamp(
                -config.max_turn_accel_rps2 * dt,
                config.max_turn_accel_rps2 * dt,
            );
            let accel = dv / dt;
            states.push(TrueState {
                t_s: t,
                x_m: x,
                y_m: y,
                yaw_rad: yaw,
                v_mps: v,
                omega_rps: omega,
                accel_mps2: accel,
                distance_m: dist,
            });
            // Midpoint integration of the unicycle over one step.
            let v_next = v + dv;
            let omega_next = omega + dw;
            let v_mid = 0.5 * (v + v_next);
            let omega_mid = 0.5 * (omega + omega_next);
            let yaw_mid = yaw + 0.5 * omega_mid * dt;
            x += v_mid * yaw_mid.cos() * dt;
            y += v_mid * yaw_mid.sin() * dt;
            yaw += omega_mid * dt;
            dist += v_mid * dt;
            v = v_next;
            omega = omega_next;
        }
        Trajectory { step_s: dt, states }
    }

    /// Duration covered (s).
    pub fn end_s(&self) -> f64 {
        self.states.last().map_or(0.0, |s| s.t_s)
    }

    /// The state at time `t_s` (clamped to the covered span), linearly interpolated.
    pub fn at(&self, t_s: f64) -> TrueState {
        let last = self.states.len() - 1;
        let u = (t_s / self.step_s).clamp(0.0, last as f64);
        let i = (u.floor() as usize).min(last.saturating_sub(1));
        let s = u - i as f64;
        let a = &self.states[i];
        let b = &self.states[(i + 1).min(last)];
        let lerp = |p: f64, q: f64| p + (q - p) * s;
        TrueState {
            t_s,
            x_m: lerp(a.x_m, b.x_m),
            y_m: lerp(a.y_m, b.y_m),
            yaw_rad: lerp(a.yaw_rad, b.yaw_rad),
            v_mps: lerp(a.v_mps, b.v_mps),
            omega_rps: lerp(a.omega_rps, b.omega_rps),
            accel_mps2: a.accel_mps2,
            distance_m: lerp(a.distance_m, b.distance_m),
        }
    }

    /// `T_world_robot` at time `t_s`.
    pub fn pose_at(&self, t_s: f64) -> Rigid2 {
        let s = self.at(t_s);
        Rigid2::from_xy_yaw(s.x_m, s.y_m, s.yaw_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drives_the_loop_and_returns() {
        let w = crate::sim::world::World::office();
        let traj = Trajectory::drive(&w.waypoints, &MotionConfig::default(), 100.0);
        // Still for the first second.
        assert_eq!(traj.at(0.99).distance_m, 0.0);
        // Passes close to (10, 6), the far corner, and comes back near the start.
        let near = |p: [f64; 2]| {
            traj.states
                .iter()
                .map(|s| (s.x_m - p[0]).hypot(s.y_m - p[1]))
                .fold(f64::INFINITY, f64::min)
        };
        assert!(near([10.0, 6.0]) < 0.3);
        let late_min = traj.states[traj.states.len() / 2..]
            .iter()
            .map(|s| s.x_m.hypot(s.y_m))
            .fold(f64::INFINITY, f64::min);
        assert!(late_min < 0.3, "closest return to the start {late_min}");
        // A full loop turns the robot by 2π.
        let end = traj.states.last().unwrap();
        assert!((end.yaw_rad - 2.0 * std::f64::consts::PI).abs() < 0.2);
    }
}
