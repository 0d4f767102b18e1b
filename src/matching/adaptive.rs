//! KISS-ICP's adaptive correspondence threshold: the gate follows the spread of how far the
//! motion prediction was off in past frames, so it shrinks on smooth motion and opens on jerks.

use crate::geometry::Rigid;

#[derive(Clone, Debug)]
pub struct AdaptiveThreshold {
    /// Gate (m) used until enough motion has been seen.
    pub initial_threshold_m: f64,
    /// Prediction errors below this are not counted (robot standing still).
    pub min_motion_m: f64,
    /// Sensor range (m) that turns a rotation error into a displacement at the far end.
    pub max_range_m: f64,
    /// Lower bound on the returned gate (m).
    pub min_threshold_m: f64,
    /// Upper bound on the returned gate (m); 0 = none.
    pub max_threshold_m: f64,
    sum_squared_error: f64,
    samples: usize,
}

impl AdaptiveThreshold {
    pub fn new(
        initial_threshold_m: f64,
        min_motion_m: f64,
        max_range_m: f64,
        min_threshold_m: f64,
    ) -> Self {
        Self {
            initial_threshold_m,
            min_motion_m,
            max_range_m,
            min_threshold_m,
            max_threshold_m: 0.0,
            sum_squared_error: 0.0,
            samples: 0,
        }
    }

    /// The same estimator with [`AdaptiveThreshold::max_threshold_m`] set.
    pub fn with_max_threshold(mut self, max_threshold_m: f64) -> Self {
        self.max_threshold_m = max_threshold_m;
        self
    }

    /// Records how far the registration moved the prediction (`correction` = prediction⁻¹ · estimate).
    pub fn update<const D: usize>(&mut self, correction: &Rigid<D>) {
        let error = self.model_error(correction);
        if error > self.min_motion_m {
            self.sum_squared_error += error * error;
            self.samples += 1;
        }
    }

    /// The displacement (m) a transform causes at `max_range_m`: translation plus chord of the
    /// rotation.
    fn model_error<const D: usize>(&self, t: &Rigid<D>) -> f64 {
        let theta = t.rotation_angle();
        t.translation.norm() + 2.0 * self.max_range_m * (theta / 2.0).sin()
    }

    /// The current gate: 3σ of the past prediction errors (m), within the bounds.
    pub fn threshold_m(&self) -> f64 {
        let gate = if self.samples < 1 {
            self.initial_threshold_m
        } else {
            (3.0 * (self.sum_squared_error / self.samples as f64).sqrt()).max(self.min_threshold_m)
        };
        if self.max_threshold_m > 0.0 {
            gate.min(self.max_threshold_m)
        } else {
            gate
        }
    }
}
