//! Point-to-point ICP, generic over the dimension: kd-tree correspondences (kiddo), robust
//! weights, a weighted Kabsch update each iteration, and a convergence test on the update size.
//!
//! Built from small parts so each can be swapped (as in small_gicp): [`KdTarget`] answers
//! nearest-neighbour queries, [`RobustKernel`] turns residuals into weights, and
//! [`crate::matching::kabsch::KabschSums`] solves the weighted alignment.

use crate::geometry::{Point, Rigid};
use crate::matching::kabsch::KabschSums;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use serde::{Deserialize, Serialize};

/// A fixed point set with a kd-tree over it: the "target" (map) side of ICP.
pub struct KdTarget<const D: usize> {
    points: Vec<Point<D>>,
    tree: ImmutableKdTree<f64, D>,
}

impl<const D: usize> KdTarget<D> {
    pub fn new(points: Vec<Point<D>>) -> Self {
        let coords: Vec<[f64; D]> = points.iter().map(|p| (*p).into()).collect();
        let tree = ImmutableKdTree::new_from_slice(&coords);
        Self { points, tree }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    pub fn points(&self) -> &[Point<D>] {
        &self.points
    }

    /// The nearest target point to `query` and the squared distance to it (m²), if any.
    pub fn nearest(&self, query: &Point<D>) -> Option<(&Point<D>, f64)> {
        if self.points.is_empty() {
            return None;
        }
        let q: [f64; D] = (*query).into();
        let nn = self.tree.nearest_one::<SquaredEuclidean>(&q);
        Some((&self.points[nn.item as usize], nn.distance))
    }
}

/// Robust M-estimator weights w(r) for a residual r (m). `scale_m` is the kernel width.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustKernel {
    /// Plain least squares: w = 1.
    None,
    /// w = 1 inside `scale_m`, k/r beyond.
    Huber,
    /// w = 1 / (1 + (r/k)²).
    Cauchy,
    /// w = (k² / (k² + r²))², the kernel KISS-ICP uses.
    GemanMcClure,
}

impl RobustKernel {
    pub fn weight(self, residual_m: f64, scale_m: f64) -> f64 {
        let k2 = scale_m * scale_m;
        let r2 = residual_m * residual_m;
        match self {
            RobustKernel::None => 1.0,
            RobustKernel::Huber => {
                if residual_m <= scale_m {
                    1.0
                } else {
                    scale_m / residual_m
                }
            }
            RobustKernel::Cauchy => 1.0 / (1.0 + r2 / k2),
            RobustKernel::GemanMcClure => {
                let w = k2 / (k2 + r2);
                w * w
            }
        }
    }
}

/// ICP parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct IcpParams {
    /// Most Kabsch iterations per alignment.
    pub max_iterations: usize,
    /// Pairs farther apart than this (m) are not correspondences.
    pub max_correspondence_m: f64,
    /// Robust kernel applied to the residuals of the kept pairs.
    pub kernel: RobustKernel,
    /// Kernel width as a fraction of `max_correspondence_m` (KISS-ICP uses 1/3).
    pub kernel_scale_fraction: f64,
    /// Converged when an update moves less than this (m) ...
    pub convergence_translation_m: f64,
    /// ... and turns less than this (rad).
    pub convergence_rotation_rad: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            max_correspondence_m: 0.5,
            kernel: RobustKernel::GemanMcClure,
            kernel_scale_fraction: 1.0 / 3.0,
            convergence_translation_m: 1e-4,
            convergence_rotation_rad: 1e-4,
        }
    }
}

/// What one alignment produced, and how well the result fits.
#[derive(Clone, Copy, Debug)]
pub struct IcpResult<const D: usize> {
    /// The estimated transform mapping source points onto the target.
    pub transform: Rigid<D>,
    pub iterations: usize,
    pub converged: bool,
    /// Source points whose nearest target point is within `max_correspondence_m` at the end.
    pub inliers: usize,
    /// `inliers / source.len()`.
    pub inlier_fraction: f64,
    /// RMS distance (m) of those inlier pairs.
    pub inlier_rmse_m: f64,
}

/// Aligns `source` to `target`, starting at `initial` (maps source coordinates into the
/// target frame).
pub fn align<const D: usize>(
    source: &[Point<D>],
    target: &KdTarget<D>,
    initial: &Rigid<D>,
    params: &IcpParams,
) -> IcpResult<D> {
    let max_d2 = params.max_correspondence_m * params.max_correspondence_m;
    let kernel_scale = params.max_correspondence_m * params.kernel_scale_fraction;
    let mut transform = *initial;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < params.max_iterations {
        iterations += 1;
        let mut sums = KabschSums::<D>::default();
        for s in source {
            let p = transform.transform_point(s);
            if let Some((t, d2)) = target.nearest(&p)
                && d2 <= max_d2
            {
                sums.add(&p, t, params.kernel.weight(d2.sqrt(), kernel_scale));
            }
        }
        // Kabsch needs at least D pairs to fix a rotation.
        let Some(update) = sums.solve().filter(|_| sums.total_weight() > 0.0) else {
            break;
        };
        transform = update.compose(&transform);
        if update.translation.norm() < params.convergence_translation_m
            && update.rotation_angle() < params.convergence_rotation_rad
        {
            converged = true;
            break;
        }
    }
    let (inliers, sse) = fit_statistics(source, target, &transform, max_d2);
    IcpResult {
        transform: transform.renormalized(),
        iterations,
        converged,
        inliers,
        inlier_fraction: if source.is_empty() {
            0.0
        } else {
            inliers as f64 / source.len() as f64
        },
        inlier_rmse_m: if inliers == 0 {
            f64::INFINITY
        } else {
            (sse / inliers as f64).sqrt()
        },
    }
}

/// Number of source points within `max_d2` (m²) of the target after `transform`, and the sum
/// of their squared distances.
pub fn fit_statistics<const D: usize>(
    source: &[Point<D>],
    target: &KdTarget<D>,
    transform: &Rigid<D>,
    max_d2: f64,
) -> (usize, f64) {
    let mut inliers = 0;
    let mut sse = 0.0;
    for s in source {
        if let Some((_, d2)) = target.nearest(&transform.transform_point(s))
            && d2 <= max_d2
        {
            inliers += 1;
            sse += d2;
        }
    }
    (inliers, sse)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Rigid2;

    /// 400 well-spread, irregular points over 10 m × 10 m (mean spacing ≈ 0.5 m), so the
    /// nearest neighbour of every point is unambiguous near the truth.
    fn scattered_points() -> Vec<Point<2>> {
        (0..400)
            .map(|i| {
                let f = i as f64;
                Point::<2>::new(
                    5.0 * (f * 0.618).fract() * 2.0,
                    10.0 * (f * 0.414 + 0.1 * f.sin()).fract(),
                )
            })
            .collect()
    }

    #[test]
    fn converges_from_offset_seed() {
        let target = KdTarget::new(scattered_points());
        let truth = Rigid2::from_xy_yaw(0.15, -0.1, 0.08);
        // Source = target seen from the "truth" pose: source = truth⁻¹ · target.
        let source = truth.inverse().transform_points(target.points());
        let res = align(&source, &target, &Rigid2::identity(), &IcpParams::default());
        assert!(res.converged);
        assert!((res.transform.translation - truth.translation).norm() < 1e-6);
        assert!((res.transform.yaw() - truth.yaw()).abs() < 1e-6);
        assert!(res.inlier_fraction > 0.99 && res.inlier_rmse_m < 1e-6);
    }

    #[test]
    fn robust_to_outliers() {
        let target = KdTarget::new(scattered_points());
        let truth = Rigid2::from_xy_yaw(0.05, 0.05, -0.03);
        let mut source = truth.inverse().transform_points(target.points());
        // 25 % outliers: points 0.2 m from a true point (inside the 0.5 m gate).
        for i in 0..100 {
            let p = source[i * 4];
            let a = i as f64 * 2.4;
            source.push(p + Point::<2>::new(0.2 * a.cos(), 0.2 * a.sin()));
        }
        let res = align(&source, &target, &Rigid2::identity(), &IcpParams::default());
        assert!(
            (res.transform.translation - truth.translation).norm() < 5e-3,
            "{:?}",
            res.transform
        );
        assert!((res.transform.yaw() - truth.yaw()).abs() < 2e-3);
    }
}
