//! The Kabsch / Umeyama closed-form update: the rigid transform that best maps one weighted
//! point set onto another in the least-squares sense, via an SVD of the cross-covariance.

use crate::geometry::{Point, Rigid, project_to_rotation};
use nalgebra::SMatrix;

/// Weighted sums for one Kabsch solve; accumulate pairs, then [`KabschSums::solve`].
#[derive(Clone, Debug)]
pub struct KabschSums<const D: usize> {
    weight: f64,
    sum_source: Point<D>,
    sum_target: Point<D>,
    /// Σ w · s tᵀ (uncentred; centred at solve time).
    sum_source_target_t: SMatrix<f64, D, D>,
}

impl<const D: usize> Default for KabschSums<D> {
    fn default() -> Self {
        Self {
            weight: 0.0,
            sum_source: Point::zeros(),
            sum_target: Point::zeros(),
            sum_source_target_t: SMatrix::zeros(),
        }
    }
}

impl<const D: usize> KabschSums<D> {
    pub fn add(&mut self, source: &Point<D>, target: &Point<D>, weight: f64) {
        self.weight += weight;
        self.sum_source += source * weight;
        self.sum_target += target * weight;
        self.sum_source_target_t += (source * weight) * target.transpose();
    }

    /// Adds the pairs accumulated in `other` (for sums built in parallel over chunks).
    pub fn merge(&mut self, other: &Self) {
        self.weight += other.weight;
        self.sum_source += other.sum_source;
        self.sum_target += other.sum_target;
        self.sum_source_target_t += other.sum_source_target_t;
    }

    pub fn total_weight(&self) -> f64 {
        self.weight
    }

    /// The transform T minimising Σ w ‖T s − t‖², or `None` without any weight.
    pub fn solve(&self) -> Option<Rigid<D>> {
        if self.weight <= 0.0 {
            return None;
        }
        let centroid_source = self.sum_source / self.weight;
        let centroid_target = self.sum_target / self.weight;
        // Centred cross-covariance H = Σ w (s − s̄)(t − t̄)ᵀ.
        let h = self.sum_source_target_t
            - (centroid_source * centroid_target.transpose()) * self.weight;
        // R = V Uᵀ for H = U Σ Vᵀ, i.e. the rotation closest to Hᵀ.
        let rotation = project_to_rotation(&h.transpose());
        let translation = centroid_target - rotation * centroid_source;
        Some(Rigid::new(rotation, translation))
    }
}

/// Convenience: Kabsch on paired slices with unit weights.
pub fn kabsch<const D: usize>(source: &[Point<D>], target: &[Point<D>]) -> Option<Rigid<D>> {
    let mut sums = KabschSums::default();
    for (s, t) in source.iter().zip(target) {
        sums.add(s, t, 1.0);
    }
    sums.solve()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Rigid2, Rigid3};
    use nalgebra::Vector3;

    #[test]
    fn recovers_exact_2d_transform() {
        let truth = Rigid2::from_xy_yaw(0.3, -1.2, 2.5);
        let src: Vec<Point<2>> = (0..20)
            .map(|i| Point::<2>::new((i as f64 * 0.37).sin() * 3.0, (i as f64 * 0.91).cos()))
            .collect();
        let dst = truth.transform_points(&src);
        let est = kabsch(&src, &dst).unwrap();
        assert!((est.yaw() - truth.yaw()).abs() < 1e-12);
        assert!((est.translation - truth.translation).norm() < 1e-12);
    }

    #[test]
    fn recovers_exact_3d_transform_without_reflection() {
        let truth = Rigid3::from_translation_quaternion([1.0, 2.0, -0.5], [0.2, 0.4, -0.1, 0.88]);
        let src: Vec<Point<3>> = (0..30)
            .map(|i| {
                let f = i as f64;
                Vector3::new((f * 0.3).sin(), (f * 0.7).cos() * 2.0, f * 0.05)
            })
            .collect();
        let dst = truth.transform_points(&src);
        let est = kabsch(&src, &dst).unwrap();
        assert!((est.rotation - truth.rotation).norm() < 1e-10);
        assert!((est.rotation.determinant() - 1.0).abs() < 1e-12);
        assert!((est.translation - truth.translation).norm() < 1e-10);
    }
}
