//! Motion prediction. Constant velocity, generic over the dimension: the next pose is the last
//! pose moved once more by the last frame-to-frame motion (KISS-ICP's `last_pose · last_delta`).
//! Used where no odometry is available (KITTI); the 2D robot predicts from its encoders instead,
//! through an [`OdometryCalibration`] learned online from the registered poses.

use crate::geometry::{Rigid, Rigid2, wrap_angle};
use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

/// Remembers the last pose and the last relative motion; predicts `T_world_sensor` for the next
/// frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct ConstantVelocity<const D: usize> {
    last_pose: Option<Rigid<D>>,
    /// `T_prev_last`: the motion between the last two poses (identity until two are known).
    last_delta: Rigid<D>,
}

impl<const D: usize> ConstantVelocity<D> {
    pub fn new() -> Self {
        Self::default()
    }

    /// The predicted `T_world_sensor` of the next frame (identity before any pose is known).
    pub fn predict(&self) -> Rigid<D> {
        match &self.last_pose {
            None => Rigid::identity(),
            Some(last) => last.compose(&self.last_delta),
        }
    }

    /// Records the pose chosen for the current frame.
    pub fn update(&mut self, pose: &Rigid<D>) {
        if let Some(last) = &self.last_pose {
            self.last_delta = last.between(pose);
        }
        self.last_pose = Some(*pose);
    }

    /// The last frame-to-frame motion `T_prev_last`.
    pub fn last_delta(&self) -> &Rigid<D> {
        &self.last_delta
    }
}

/// How the 2D ICP seed is predicted from wheel odometry (`[prediction]` in the config).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct PredictionConfig {
    /// Correct the odometry increments that seed ICP with a calibration learned online from
    /// the registered poses: yaw += a·Δyaw + b·Δforward, forward distance ×= 1 + c. Point-to-
    /// point ICP keeps a few per cent of its seed's error, so a systematic odometry error (Intel's
    /// odometry curves ~3°/m while driving straight) would otherwise become a heading drift.
    pub calibrate_odometry: bool,
    /// Also learn the forward-distance scale c (off: c = 0), from the intervals that pass
    /// `calibration_min_forward_information`. On by default together with
    /// `[matching.registration] translation_prior_half_weight_m` (session 10, whole table):
    /// alone it learned a scale short of the truth where ICP was held back by the constant
    /// prior (ACES −1.1 %), and worsened MIT CSAIL, ACES and edmonton-s1; once the prior's
    /// weight falls with the step, the long steps are no longer pulled short and the scale
    /// learned is close to the truth there (MIT CSAIL +2.2 %, its odometry being 2.2 % short;
    /// the simulations +1.7-1.9 %, theirs 2 %). With short steps a bias remains: ACES learns
    /// −0.8 % (its odometry's path is 0.3 % short), Intel −4.1 % (0.3 % long).
    pub calibrate_forward_scale: bool,
    /// Memory of the calibration, in registered scans (exponential forgetting 1 − 1/N), so it
    /// follows slow changes (load, floor, tyre wear).
    pub calibration_window_scans: f64,
    /// Intervals whose yaw disagrees with the odometry by more than this (rad) after
    /// correction are not learned from (slip, bumps, a bad ICP fit).
    pub calibration_max_yaw_error_rad: f64,
    /// ... or whose forward distance disagrees by more than this (m).
    pub calibration_max_forward_error_m: f64,
    /// Bound on every coefficient (|a|, |b| in rad/m, |c|): a fit outside it is clamped.
    pub calibration_max_coefficient: f64,
    /// The forward scale is learned only from intervals whose scan holds at least this
    /// fraction (0..=1) of its translation information along the robot's forward axis
    /// (`matching::degeneracy`; 0.5 in a room, near 0 in a corridor): along a corridor ICP
    /// only repeats its seed, or pairs points short of the true motion.
    pub calibration_min_forward_information: f64,
    /// The forward scale starts from this many metres (m) of error-free driving, forgotten
    /// like the real intervals: it stays near zero until the robot has driven several times
    /// this far, so the first intervals of a run (the local map still one scan) cannot set
    /// it (freiburg-101's first interval alone said −20 %).
    pub calibration_forward_prior_m: f64,
}

impl Default for PredictionConfig {
    fn default() -> Self {
        Self {
            calibrate_odometry: true,
            calibrate_forward_scale: true,
            calibration_window_scans: 500.0,
            calibration_max_yaw_error_rad: 0.05,
            calibration_max_forward_error_m: 0.1,
            calibration_max_coefficient: 0.2,
            calibration_min_forward_information: 0.2,
            calibration_forward_prior_m: 10.0,
        }
    }
}

/// The learned odometry correction (plain data; reported in `report.json`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct OdometryCorrection {
    /// Yaw error per radian the odometry turned (a; −0.04 = odometry turns 4 % too far).
    pub yaw_per_rad: f64,
    /// Yaw error per metre driven forward (b, rad/m; wheel-radius mismatch).
    pub yaw_per_m: f64,
    /// Relative forward-distance error (c; −0.04 = odometry overestimates distance by 4 %).
    pub forward_scale: f64,
}

impl OdometryCorrection {
    /// The corrected increment `T_prev_next` for an odometry increment.
    pub fn apply(&self, odometry_increment: &Rigid2) -> Rigid2 {
        let [dx, dy, dyaw] = odometry_increment.to_xy_yaw();
        let yaw = dyaw * (1.0 + self.yaw_per_rad) + self.yaw_per_m * dx;
        Rigid2::from_xy_yaw(dx * (1.0 + self.forward_scale), dy, yaw)
    }
}

/// Online least squares with exponential forgetting for [`OdometryCorrection`]: each
/// registered interval contributes its yaw residual against (Δyaw, Δforward) and its forward
/// residual against Δforward. Deterministic: the estimate depends only on the sequence fed in.
#[derive(Clone, Debug)]
pub struct OdometryCalibration {
    config: PredictionConfig,
    /// Normal equations of the yaw model (a, b).
    yaw_normal: Matrix2<f64>,
    yaw_rhs: Vector2<f64>,
    /// The forward model (c) as a ratio: forward distance error over distance driven (m),
    /// both forgotten alike.
    forward_distance_m: f64,
    forward_error_m: f64,
    correction: OdometryCorrection,
    /// Intervals learned from / rejected by the error gates.
    pub learned: usize,
    pub rejected: usize,
}

/// Ridge weight keeping the fit at zero until the data carries information (a few turns or
/// metres): in units of rad² (Δyaw²) and m² (Δforward²).
const PRIOR_WEIGHT: f64 = 1e-3;

impl OdometryCalibration {
    pub fn new(config: PredictionConfig) -> Self {
        Self {
            config,
            yaw_normal: Matrix2::identity() * PRIOR_WEIGHT,
            yaw_rhs: Vector2::zeros(),
            // Pseudo-data: this far driven without error, forgotten like real data.
            forward_distance_m: config.calibration_forward_prior_m,
            forward_error_m: 0.0,
            correction: OdometryCorrection::default(),
            learned: 0,
            rejected: 0,
        }
    }

    pub fn correction(&self) -> &OdometryCorrection {
        &self.correction
    }

    /// The seed increment for an odometry increment (unchanged when calibration is off).
    pub fn correct(&self, odometry_increment: &Rigid2) -> Rigid2 {
        match self.config.calibrate_odometry {
            true => self.correction.apply(odometry_increment),
            false => *odometry_increment,
        }
    }

    /// Learns from one interval between two registered scans: what odometry said, what
    /// registration found, and (asked only when the forward scale is learned) the fraction of
    /// the registered scan's translation information along the forward axis.
    pub fn observe(
        &mut self,
        odometry_increment: &Rigid2,
        registered_increment: &Rigid2,
        forward_information: impl FnOnce() -> f64,
    ) {
        if !self.config.calibrate_odometry {
            return;
        }
        let [odo_forward_m, _, odo_yaw_rad] = odometry_increment.to_xy_yaw();
        let [reg_forward_m, _, reg_yaw_rad] = registered_increment.to_xy_yaw();
        let predicted = self.correction.apply(odometry_increment);
        let yaw_error = wrap_angle(reg_yaw_rad - predicted.yaw());
        let forward_error = reg_forward_m - predicted.x();
        if yaw_error.abs() > self.config.calibration_max_yaw_error_rad
            || forward_error.abs() > self.config.calibration_max_forward_error_m
        {
            self.rejected += 1;
            return;
        }
        self.learned += 1;
        let keep = 1.0 - 1.0 / self.config.calibration_window_scans.max(1.0);
        let prior = Matrix2::identity() * PRIOR_WEIGHT;
        let regressors = Vector2::new(odo_yaw_rad, odo_forward_m);
        let yaw_residual = wrap_angle(reg_yaw_rad - odo_yaw_rad);
        // Forget towards the prior, not towards zero information.
        self.yaw_normal =
            prior + (self.yaw_normal - prior) * keep + regressors * regressors.transpose();
        self.yaw_rhs = self.yaw_rhs * keep + regressors * yaw_residual;
        if self.config.calibrate_forward_scale
            && forward_information() >= self.config.calibration_min_forward_information
        {
            // Weighted least squares of (reg − odo) = c · odo with weights 1 / |odo|: each
            // metre counts once, so one long interval of a sparse log (scans a metre apart)
            // does not outweigh the pseudo-data the way its squared length would.
            self.forward_distance_m = self.forward_distance_m * keep + odo_forward_m.abs();
            self.forward_error_m = self.forward_error_m * keep
                + (reg_forward_m - odo_forward_m) * odo_forward_m.signum();
        }
        let bound = self.config.calibration_max_coefficient;
        let yaw_fit = self
            .yaw_normal
            .cholesky()
            .map_or(Vector2::zeros(), |c| c.solve(&self.yaw_rhs));
        self.correction = OdometryCorrection {
            yaw_per_rad: yaw_fit.x.clamp(-bound, bound),
            yaw_per_m: yaw_fit.y.clamp(-bound, bound),
            forward_scale: match self.config.calibrate_forward_scale {
                true => (self.forward_error_m / self.forward_distance_m.max(f64::MIN_POSITIVE))
                    .clamp(-bound, bound),
                false => 0.0,
            },
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Rigid2, Rigid3};
    use nalgebra::Vector3;

    #[test]
    fn extrapolates_a_constant_turn() {
        let step = Rigid2::from_xy_yaw(1.0, 0.0, 0.1);
        let mut cv = ConstantVelocity::<2>::new();
        assert_eq!(cv.predict(), Rigid2::identity());
        let p0 = Rigid2::from_xy_yaw(5.0, 2.0, 0.3);
        cv.update(&p0);
        // One pose known: no motion yet, predict standing still.
        assert_eq!(cv.predict(), p0);
        let p1 = p0 * step;
        cv.update(&p1);
        let predicted = cv.predict();
        let truth = p1 * step;
        assert!((predicted.translation - truth.translation).norm() < 1e-12);
        assert!((predicted.yaw() - truth.yaw()).abs() < 1e-12);
    }

    #[test]
    fn works_in_3d() {
        let step = Rigid3::from_yaw_translation(0.02, Vector3::new(0.9, 0.05, 0.01));
        let mut cv = ConstantVelocity::<3>::new();
        let mut pose = Rigid3::identity();
        for _ in 0..3 {
            cv.update(&pose);
            pose = pose * step;
        }
        assert!((cv.predict().translation - pose.translation).norm() < 1e-12);
        assert!((cv.last_delta().translation - step.translation).norm() < 1e-12);
    }

    /// Odometry with a known systematic error (turns 5 % too far, drifts 0.05 rad per metre
    /// forward, overstates distance by 3 %) against the true motion: the fit recovers it.
    #[test]
    fn calibration_recovers_a_known_odometry_error() {
        let config = PredictionConfig {
            calibrate_forward_scale: true,
            ..PredictionConfig::default()
        };
        let mut calibration = OdometryCalibration::new(config);
        let truth = OdometryCorrection {
            yaw_per_rad: -0.05 / 1.05,
            yaw_per_m: 0.05,
            forward_scale: -0.03 / 1.03,
        };
        for k in 0..2000 {
            // A deterministic mix of forward motion and turns of both signs.
            let forward_m = 0.05 + 0.05 * ((k % 7) as f64 / 6.0);
            let yaw_rad = 0.03 * ((k % 11) as f64 - 5.0) / 5.0;
            let odometry = Rigid2::from_xy_yaw(forward_m, 0.0, yaw_rad);
            calibration.observe(&odometry, &truth.apply(&odometry), || 1.0);
        }
        let learned = calibration.correction();
        assert!(
            (learned.yaw_per_rad - truth.yaw_per_rad).abs() < 1e-3,
            "{learned:?}"
        );
        assert!(
            (learned.yaw_per_m - truth.yaw_per_m).abs() < 1e-3,
            "{learned:?}"
        );
        assert!(
            (learned.forward_scale - truth.forward_scale).abs() < 1e-3,
            "{learned:?}"
        );
        assert_eq!((calibration.learned, calibration.rejected), (2000, 0));
        // The corrected prediction now matches the motion.
        let odometry = Rigid2::from_xy_yaw(0.1, 0.0, 0.02);
        let [x, _, yaw] = calibration.correct(&odometry).to_xy_yaw();
        let [tx, _, tyaw] = truth.apply(&odometry).to_xy_yaw();
        assert!((x - tx).abs() < 1e-4 && (yaw - tyaw).abs() < 1e-4);
    }

    /// Intervals whose scan carries no forward information (a corridor) teach the yaw model
    /// but not the forward scale, however far the registered distance is from the odometry's.
    #[test]
    fn the_forward_scale_learns_only_where_the_scan_measures_forward() {
        let config = PredictionConfig {
            calibrate_forward_scale: true,
            ..PredictionConfig::default()
        };
        let truth = OdometryCorrection {
            yaw_per_rad: -0.05,
            yaw_per_m: 0.0,
            forward_scale: 0.03,
        };
        let learn = |forward_information: f64| {
            let mut calibration = OdometryCalibration::new(config);
            for k in 0..3000 {
                let yaw_rad = 0.03 * ((k % 11) as f64 - 5.0) / 5.0;
                let odometry = Rigid2::from_xy_yaw(0.1, 0.0, yaw_rad);
                calibration.observe(&odometry, &truth.apply(&odometry), || forward_information);
            }
            *calibration.correction()
        };
        let corridor = learn(0.05);
        assert_eq!(corridor.forward_scale, 0.0);
        assert!(
            (corridor.yaw_per_rad - truth.yaw_per_rad).abs() < 2e-3,
            "{corridor:?}"
        );
        let room = learn(0.5);
        assert!(
            (room.forward_scale - truth.forward_scale).abs() < 1e-3,
            "{room:?}"
        );
    }

    /// A gross disagreement (a failed fit, a wheel slip) is not learned from; with the feature
    /// off the increment passes through untouched.
    #[test]
    fn calibration_ignores_outliers_and_can_be_off() {
        let mut calibration = OdometryCalibration::new(PredictionConfig::default());
        let odometry = Rigid2::from_xy_yaw(0.1, 0.0, 0.0);
        calibration.observe(&odometry, &Rigid2::from_xy_yaw(0.1, 0.0, 0.3), || 1.0);
        assert_eq!((calibration.learned, calibration.rejected), (0, 1));
        assert_eq!(*calibration.correction(), OdometryCorrection::default());
        let off = OdometryCalibration::new(PredictionConfig {
            calibrate_odometry: false,
            ..PredictionConfig::default()
        });
        let turned = Rigid2::from_xy_yaw(0.1, 0.02, 0.05);
        assert_eq!(off.correct(&turned), turned);
    }
}
