//! Constant-velocity motion prediction, generic over the dimension: the next pose is the last
//! pose moved once more by the last frame-to-frame motion (KISS-ICP's `last_pose · last_delta`).
//! Used where no odometry is available (KITTI); the 2D robot predicts from its encoders instead.

use crate::geometry::Rigid;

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
}
