//! Verification of one candidate: ICP from the prior (an optional coarse stage on a subset of
//! the source, then a fine stage on all of it), then the acceptance gate.

use super::config::{GateConfig, VerificationConfig};
use crate::geometry::{Point, Rigid};
use crate::matching::icp::{IcpParams, KdTarget, RobustKernel, align};
use nalgebra::SMatrix;

/// Fewer points than this on either side cannot verify anything.
const MIN_POINTS: usize = 10;

/// The result of verifying one candidate.
#[derive(Clone, Copy, Debug)]
pub struct Verification<const D: usize> {
    /// `T_older_newer` measured by ICP (the prior when there were too few points).
    pub t_older_newer: Rigid<D>,
    pub inlier_fraction: f64,
    pub inlier_rmse_m: f64,
    /// How far the registration moved the prior (m).
    pub correction_m: f64,
    pub accepted: bool,
    /// Which translation directions the registration measured, in the newer place's frame
    /// (trace 1; see [`crate::matching::degeneracy::matched_normal_tensor`]): only computed
    /// for accepted closures when `closure_information_from_normals` is on.
    pub measured_directions: Option<SMatrix<f64, D, D>>,
}

impl<const D: usize> Verification<D> {
    /// Nothing registered: the prior, rejected.
    pub fn rejected(prior: &Rigid<D>) -> Self {
        Self {
            t_older_newer: *prior,
            inlier_fraction: 0.0,
            inlier_rmse_m: f64::NAN,
            correction_m: 0.0,
            accepted: false,
            measured_directions: None,
        }
    }
}

/// Aligns `source` (the newer place's points, its frame) to `target` (the older place's
/// points, its frame) starting from `prior` = `T_older_newer`, and applies the gate.
pub fn verify<const D: usize>(
    source: &[Point<D>],
    target: &KdTarget<D>,
    prior: &Rigid<D>,
    verification: &VerificationConfig,
    gate: &GateConfig,
) -> Verification<D> {
    if target.len() < MIN_POINTS || source.len() < MIN_POINTS {
        return Verification::rejected(prior);
    }
    let stage = |max_iterations: usize, max_correspondence_m: f64| IcpParams {
        max_iterations,
        max_correspondence_m,
        kernel: RobustKernel::GemanMcClure,
        ..IcpParams::default()
    };
    let start = if verification.coarse_max_iterations > 0 {
        // The coarse slide on a fraction of the points (it is most of the verification
        // time); the fine stage and the gate use them all.
        let stride = verification.coarse_source_stride.max(1);
        let coarse_source: Vec<Point<D>> = source.iter().step_by(stride).copied().collect();
        let coarse = stage(
            verification.coarse_max_iterations,
            verification.coarse_gate_m,
        );
        align(&coarse_source, target, prior, &coarse).transform
    } else {
        *prior
    };
    let fine = stage(verification.fine_max_iterations, verification.fine_gate_m);
    let result = align(source, target, &start, &fine);
    let deviation = prior.between(&result.transform);
    let correction_m = deviation.translation.norm();
    let accepted = result.inlier_fraction >= gate.min_inlier_fraction
        && result.inlier_rmse_m <= gate.max_inlier_rmse_m
        && correction_m <= gate.max_correction_m
        && deviation.rotation_angle() <= gate.max_correction_rad;
    Verification {
        t_older_newer: result.transform,
        inlier_fraction: result.inlier_fraction,
        inlier_rmse_m: result.inlier_rmse_m,
        correction_m,
        accepted,
        measured_directions: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Rigid2;
    use nalgebra::Vector2;

    /// A 6 m × 4 m room with a 1 m box in it, walls sampled every 2.5 cm.
    fn room() -> Vec<Point<2>> {
        let mut points = Vec::new();
        let mut segment = |a: (f64, f64), b: (f64, f64)| {
            let n = ((b.0 - a.0).hypot(b.1 - a.1) / 0.025) as usize;
            for k in 0..n {
                let t = k as f64 / n as f64;
                points.push(Vector2::new(a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
            }
        };
        let corners = [(0.0, 0.0), (6.0, 0.0), (6.0, 4.0), (0.0, 4.0)];
        let boxed = [(2.0, 1.5), (3.0, 1.5), (3.0, 2.5), (2.0, 2.5)];
        for shape in [corners, boxed] {
            for k in 0..4 {
                segment(shape[k], shape[(k + 1) % 4]);
            }
        }
        points
    }

    /// The room (target), the room as seen from a known pose `truth` (source), and `truth`.
    fn room_seen_from_offset() -> (Vec<Point<2>>, Vec<Point<2>>, Rigid2) {
        let target_points = room();
        let truth = Rigid2::from_xy_yaw(0.15, -0.1, 0.04);
        let source = target_points
            .iter()
            .map(|p| truth.inverse().transform_point(p))
            .collect();
        (target_points, source, truth)
    }

    #[test]
    fn a_known_offset_is_recovered_and_accepted() {
        let (target_points, source, truth) = room_seen_from_offset();
        let target = KdTarget::new(target_points);
        let result = verify(
            &source,
            &target,
            &Rigid2::identity(),
            &VerificationConfig::default(),
            &GateConfig::default(),
        );
        assert!(result.accepted, "{result:?}");
        let error = truth.between(&result.t_older_newer);
        // 30 + 30 point-to-point iterations from 18 cm / 2.3° off: within 3 cm and 0.5°.
        assert!(error.translation.norm() < 0.03, "{error:?}");
        assert!(error.rotation_angle() < 0.5_f64.to_radians(), "{error:?}");
        assert!((result.correction_m - truth.translation.norm()).abs() < 0.03);
    }

    #[test]
    fn the_gate_rejects_a_correction_beyond_its_bound() {
        let (target_points, source, _) = room_seen_from_offset();
        let gate = GateConfig {
            max_correction_m: 0.1,
            ..GateConfig::default()
        };
        let target = KdTarget::new(target_points);
        let verification = VerificationConfig::default();
        let result = verify(&source, &target, &Rigid2::identity(), &verification, &gate);
        assert!(!result.accepted);
        let few = verify(
            &source[..5],
            &target,
            &Rigid2::identity(),
            &verification,
            &gate,
        );
        assert!(!few.accepted);
    }
}
