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

/// A point set answering nearest-neighbour queries: the target (map) side of ICP.
pub trait NearestNeighbours<const D: usize> {
    /// The nearest target point to `query` and the squared distance to it (m²), if any.
    fn nearest(&self, query: &Point<D>) -> Option<(&Point<D>, f64)>;

    /// [`NearestNeighbours::nearest`] plus a lower bound (m²) on the squared distance from
    /// `query` to every *other* target point: the exact second-nearest distance where the
    /// structure can give it (∞ if there is none). The default gives no margin (the nearest
    /// distance itself), which turns correspondence reuse off for that structure.
    fn nearest_with_margin(&self, query: &Point<D>) -> Option<(&Point<D>, f64, f64)> {
        self.nearest(query).map(|(p, d2)| (p, d2, d2))
    }
}

impl<const D: usize> NearestNeighbours<D> for KdTarget<D> {
    fn nearest(&self, query: &Point<D>) -> Option<(&Point<D>, f64)> {
        KdTarget::nearest(self, query)
    }

    fn nearest_with_margin(&self, query: &Point<D>) -> Option<(&Point<D>, f64, f64)> {
        KdTarget::nearest_two(self, query)
    }
}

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

    /// The nearest target point, the squared distance to it and the squared distance to the
    /// second-nearest one (∞ with a single point), m².
    pub fn nearest_two(&self, query: &Point<D>) -> Option<(&Point<D>, f64, f64)> {
        let q: [f64; D] = (*query).into();
        let two = std::num::NonZero::new(2).expect("2 is not zero");
        let nn = self.tree.nearest_n::<SquaredEuclidean>(&q, two);
        let first = nn.first()?;
        let second = nn.get(1).map_or(f64::INFINITY, |n| n.distance);
        Some((&self.points[first.item as usize], first.distance, second))
    }

    /// The `k` target points nearest to `query`, nearest first (fewer when the target has
    /// fewer).
    pub fn nearest_k(&self, query: &Point<D>, k: usize) -> Vec<&Point<D>> {
        let Some(k) = std::num::NonZero::new(k.min(self.points.len())) else {
            return Vec::new();
        };
        let q: [f64; D] = (*query).into();
        self.tree
            .nearest_n::<SquaredEuclidean>(&q, k)
            .into_iter()
            .map(|nn| &self.points[nn.item as usize])
            .collect()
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
    /// Source points per chunk for a parallel correspondence search; 0 = one sequential pass.
    /// Chunk sums are merged in chunk order, so a result depends on this value but never on
    /// the number of threads.
    pub parallel_chunk_points: usize,
    /// Threads for the parallel search (0 = all available); used only with
    /// `parallel_chunk_points > 0`.
    pub threads: usize,
    /// Skip the nearest-neighbour search for a source point that provably keeps its nearest
    /// target point: it moved less than half the gap between its nearest and second-nearest
    /// target distances since its last search. Same correspondences, far fewer searches once
    /// the updates get small (needs a target with [`NearestNeighbours::nearest_with_margin`]).
    pub reuse_correspondences: bool,
    /// 2D: each pair pulls only across the scan's surface at its source point (normal from
    /// the point's beam neighbours): the Kabsch target is the nearest map point slid along
    /// that wall to the source point, so Kabsch converges to the point-to-line optimum and
    /// a wall no longer drags the scan along itself onto its 5 cm map samples. Points
    /// without a normal (isolated returns) pair point-to-point. Off by default: measured
    /// with scripts/bench_perturbed.sh (session 11), the raw logs gain (ACES relations
    /// 0.0439 → 0.0425 m on average, MIT CSAIL 0.52 → 0.43 m) but the simulations do not
    /// (seeds 4-6: mean 0.172 → 0.227 m, edmonton worse on every seed, belgioioso-s4 0.11 →
    /// 0.76 m).
    pub point_to_line: bool,
    /// With `point_to_line`, the fraction of a pair's offset along the wall that still
    /// pulls (0 = pure point-to-line, 1 = point-to-point). Measured at 0.1 and 0.3 (two
    /// runs each, the first version of the normals): neither gains on the whole table (at
    /// 0.3 the simulations' mean 0.189 m against 0.193, but MIT CSAIL 0.83 m against 0.59).
    pub line_along_fraction: f64,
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
            parallel_chunk_points: 0,
            threads: 0,
            reuse_correspondences: false,
            point_to_line: false,
            line_along_fraction: 0.0,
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

/// What is remembered of a source point's last nearest-neighbour search.
#[derive(Clone, Copy, Debug)]
struct CachedMatch<const D: usize> {
    /// Where the (transformed) source point was searched from.
    searched_at: Point<D>,
    /// The nearest target point found.
    nearest: Point<D>,
    /// Second-nearest minus nearest distance at `searched_at` (m); negative = nothing cached.
    gap_m: f64,
    /// Where the point was in the previous iteration (NaN before the first).
    previous: Point<D>,
}

impl<const D: usize> CachedMatch<D> {
    const NONE: Self = Self {
        searched_at: Point::<D>::from_array_storage(nalgebra::ArrayStorage([[0.0; D]; 1])),
        nearest: Point::<D>::from_array_storage(nalgebra::ArrayStorage([[0.0; D]; 1])),
        gap_m: -1.0,
        previous: Point::<D>::from_array_storage(nalgebra::ArrayStorage([[f64::NAN; D]; 1])),
    };
}

/// A point whose last step was longer than this fraction of the correspondence gate is still
/// moving too fast for a cached match to survive: it gets a plain (cheaper) nearest search
/// instead of the nearest-plus-margin one. Only speed depends on it, never the result.
const REUSE_FILL_STEP_FRACTION: f64 = 0.01;

/// The correspondence of `p`: a plain search without a cache entry, else the cached nearest
/// point when it provably still is the nearest (for any other target point q,
/// |p − q| ≥ |s − q| − |p − s| ≥ d₂ − |p − s| > d₁ + |p − s| ≥ |p − nearest|, s = searched_at),
/// else a fresh search that refills the entry. Returns the target point and the squared
/// distance (m²).
fn correspondence<const D: usize, T: NearestNeighbours<D> + ?Sized>(
    target: &T,
    p: &Point<D>,
    cache: Option<&mut CachedMatch<D>>,
    fill_step_m: f64,
) -> Option<(Point<D>, f64)> {
    let Some(entry) = cache else {
        return target.nearest(p).map(|(q, d2)| (*q, d2));
    };
    let step_m = (p - entry.previous).norm();
    entry.previous = *p;
    if entry.gap_m > 0.0 && 2.0 * (p - entry.searched_at).norm() < entry.gap_m {
        return Some((entry.nearest, (p - entry.nearest).norm_squared()));
    }
    // NaN = first iteration: plain search.
    if step_m.is_nan() || step_m >= fill_step_m {
        entry.gap_m = -1.0;
        return target.nearest(p).map(|(q, _)| (*q, (p - q).norm_squared()));
    }
    let Some((q, d2, d2_other)) = target.nearest_with_margin(p) else {
        entry.gap_m = -1.0;
        return None;
    };
    *entry = CachedMatch {
        searched_at: *p,
        nearest: *q,
        gap_m: d2_other.sqrt() - d2.sqrt(),
        previous: *p,
    };
    // Recomputed here so a cached and a fresh match give bit-identical distances.
    Some((*q, (p - q).norm_squared()))
}

/// Aligns `source` to `target`, starting at `initial` (maps source coordinates into the
/// target frame).
pub fn align<const D: usize, T: NearestNeighbours<D> + Sync + ?Sized>(
    source: &[Point<D>],
    target: &T,
    initial: &Rigid<D>,
    params: &IcpParams,
) -> IcpResult<D> {
    align_with_prior(source, target, initial, None, params)
}

/// A prior on where the source frame's origin lands in the target frame (the predicted sensor
/// position), weighted like this many perfectly fitting correspondences.
#[derive(Clone, Copy, Debug)]
pub struct TranslationPrior<const D: usize> {
    pub position: Point<D>,
    pub weight: f64,
}

/// [`align`] with an optional [`TranslationPrior`]: one more Kabsch pair, from the source
/// origin to the prior position. Where the scan constrains the translation (hundreds of
/// pairs) the prior barely moves it; along a featureless corridor, where point-to-point pairs
/// only add noise, it keeps the prediction's (odometry's) translation. Rotation about the
/// sensor is untouched: the pair's residual does not depend on it.
pub fn align_with_prior<const D: usize, T: NearestNeighbours<D> + Sync + ?Sized>(
    source: &[Point<D>],
    target: &T,
    initial: &Rigid<D>,
    prior: Option<&TranslationPrior<D>>,
    params: &IcpParams,
) -> IcpResult<D> {
    align_with_prior_normals(source, None, target, initial, prior, params)
}

/// [`align_with_prior`] with the source points' unit normals (a zero vector: no normal,
/// that point pairs point-to-point), used when `params.point_to_line`.
pub fn align_with_prior_normals<const D: usize, T: NearestNeighbours<D> + Sync + ?Sized>(
    source: &[Point<D>],
    source_normals: Option<&[nalgebra::SVector<f64, D>]>,
    target: &T,
    initial: &Rigid<D>,
    prior: Option<&TranslationPrior<D>>,
    params: &IcpParams,
) -> IcpResult<D> {
    let normals = source_normals.filter(|n| params.point_to_line && n.len() == source.len());
    let max_d2 = params.max_correspondence_m * params.max_correspondence_m;
    let kernel_scale = params.max_correspondence_m * params.kernel_scale_fraction;
    let fill_step_m = REUSE_FILL_STEP_FRACTION * params.max_correspondence_m;
    let mut cache: Vec<CachedMatch<D>> = if params.reuse_correspondences {
        vec![CachedMatch::NONE; source.len()]
    } else {
        Vec::new()
    };
    let mut transform = *initial;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < params.max_iterations {
        iterations += 1;
        let sums = for_chunks(
            source,
            &mut cache,
            params,
            KabschSums::<D>::merge,
            |start, chunk, cache| {
                let mut sums = KabschSums::<D>::default();
                let mut cache = cache.iter_mut();
                for (k, s) in chunk.iter().enumerate() {
                    let p = transform.transform_point(s);
                    if let Some((t, d2)) = correspondence(target, &p, cache.next(), fill_step_m)
                        && d2 <= max_d2
                    {
                        let normal = normals
                            .map(|n| n[start + k])
                            .filter(|n| n.norm_squared() > 0.0)
                            .map(|n| transform.rotation * n);
                        let (paired, residual_m) =
                            pair_target(&p, &t, normal.as_ref(), d2, params.line_along_fraction);
                        sums.add(&p, &paired, params.kernel.weight(residual_m, kernel_scale));
                    }
                }
                sums
            },
        );
        // Kabsch needs at least D pairs to fix a rotation.
        let scan_weight = sums.total_weight();
        let mut sums = sums;
        if let Some(prior) = prior.filter(|p| p.weight > 0.0) {
            sums.add(&transform.translation, &prior.position, prior.weight);
        }
        let Some(update) = sums.solve().filter(|_| scan_weight > 0.0) else {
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
    let (inliers, sse) = for_chunks(
        source,
        &mut cache,
        params,
        |a: &mut (usize, f64), b: &(usize, f64)| {
            a.0 += b.0;
            a.1 += b.1;
        },
        |_, chunk, cache| {
            let (mut inliers, mut sse) = (0, 0.0);
            let mut cache = cache.iter_mut();
            for s in chunk {
                let p = transform.transform_point(s);
                if let Some((_, d2)) = correspondence(target, &p, cache.next(), fill_step_m)
                    && d2 <= max_d2
                {
                    inliers += 1;
                    sse += d2;
                }
            }
            (inliers, sse)
        },
    );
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

/// The Kabsch target for source point `p` (in the target frame) and its nearest target point
/// `nearest` at squared distance `d2` (m²), and the residual (m) its weight is taken from.
/// With the source surface's unit `normal` (in the target frame) the target is `nearest`
/// slid along that surface to `p`, so the pair pulls only across it (the point-to-line
/// residual): Kabsch's fixed point is then the point-to-line optimum (the pairs' forces
/// and torques cancel exactly where the point-to-line normal equations hold).
#[inline]
fn pair_target<const D: usize>(
    p: &Point<D>,
    nearest: &Point<D>,
    normal: Option<&nalgebra::SVector<f64, D>>,
    d2: f64,
    along_fraction: f64,
) -> (Point<D>, f64) {
    match normal {
        Some(n) => {
            let offset = p - nearest;
            let across = n * offset.dot(n);
            let residual = across + (offset - across) * along_fraction;
            (p - residual, residual.norm())
        }
        None => (*nearest, d2.sqrt()),
    }
}

/// One chunk of work: its index, its source points and their per-point state.
type Chunk<'a, const D: usize, S> = (usize, &'a [Point<D>], &'a mut [S]);

/// Runs `work` over `source` and its per-point `state` (empty, or one entry per point) — in one
/// piece, or (with `params.parallel_chunk_points > 0`) over fixed-size chunks spread on scoped
/// threads — and folds the chunk results with `merge` in chunk order, so the result does not
/// depend on the thread count.
fn for_chunks<const D: usize, S: Send, R: Send>(
    source: &[Point<D>],
    state: &mut [S],
    params: &IcpParams,
    merge: impl Fn(&mut R, &R),
    work: impl Fn(usize, &[Point<D>], &mut [S]) -> R + Sync,
) -> R {
    let chunk_points = params.parallel_chunk_points;
    if chunk_points == 0 || source.len() <= chunk_points {
        return work(0, source, state);
    }
    let source_chunks = source.chunks(chunk_points);
    let n_chunks = source_chunks.len();
    let state_chunks: Vec<&mut [S]> = if state.is_empty() {
        (0..n_chunks).map(|_| &mut [][..]).collect()
    } else {
        state.chunks_mut(chunk_points).collect()
    };
    let threads = match params.threads {
        0 => crate::base::cores::available_cores(),
        n => n,
    }
    .clamp(1, n_chunks);
    // Thread k takes the chunks k, k + threads, ...; the calling thread does k = 0.
    let mut shares: Vec<Vec<Chunk<'_, D, S>>> = (0..threads).map(|_| Vec::new()).collect();
    for (i, (points, state)) in source_chunks.zip(state_chunks).enumerate() {
        shares[i % threads].push((i, points, state));
    }
    let work = &work;
    let run = move |share: Vec<Chunk<'_, D, S>>| -> Vec<(usize, R)> {
        share
            .into_iter()
            .map(|(i, points, state)| (i, work(i * chunk_points, points, state)))
            .collect()
    };
    let mut results: Vec<Option<R>> = (0..n_chunks).map(|_| None).collect();
    std::thread::scope(|scope| {
        let mut shares = shares.into_iter();
        let own = shares.next().unwrap_or_default();
        let handles: Vec<_> = shares
            .map(|share| scope.spawn(move || run(share)))
            .collect();
        for (i, r) in run(own) {
            results[i] = Some(r);
        }
        for handle in handles {
            let share = handle
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            for (i, r) in share {
                results[i] = Some(r);
            }
        }
    });
    let mut results = results
        .into_iter()
        .map(|r| r.expect("every chunk is computed"));
    let mut total = results.next().expect("at least one chunk");
    for r in results {
        merge(&mut total, &r);
    }
    total
}

/// Number of source points within `max_d2` (m²) of the target after `transform`, and the sum
/// of their squared distances.
pub fn fit_statistics<const D: usize, T: NearestNeighbours<D> + ?Sized>(
    source: &[Point<D>],
    target: &T,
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

    #[test]
    fn parallel_result_does_not_depend_on_thread_count() {
        let target = KdTarget::new(scattered_points());
        let truth = Rigid2::from_xy_yaw(0.12, -0.07, 0.05);
        let source = truth.inverse().transform_points(target.points());
        let run = |threads| {
            let params = IcpParams {
                parallel_chunk_points: 37,
                threads,
                ..IcpParams::default()
            };
            align(&source, &target, &Rigid2::identity(), &params)
        };
        let one = run(1);
        for threads in [2, 3, 16] {
            let many = run(threads);
            assert_eq!(one.transform, many.transform);
            assert_eq!(
                (one.iterations, one.inliers),
                (many.iterations, many.inliers)
            );
        }
        assert!((one.transform.translation - truth.translation).norm() < 1e-6);
    }

    #[test]
    fn reused_correspondences_give_the_same_alignment() {
        let target = KdTarget::new(scattered_points());
        let truth = Rigid2::from_xy_yaw(0.2, 0.1, -0.06);
        let mut source = truth.inverse().transform_points(target.points());
        // Perturb so the residuals are not all zero and correspondences stay non-trivial.
        for (i, p) in source.iter_mut().enumerate() {
            p.x += 0.01 * ((i as f64) * 1.3).sin();
        }
        let plain = IcpParams::default();
        let reuse = IcpParams {
            reuse_correspondences: true,
            parallel_chunk_points: 64,
            threads: 2,
            ..plain
        };
        let a = align(&source, &target, &Rigid2::identity(), &plain);
        let b = align(&source, &target, &Rigid2::identity(), &reuse);
        assert_eq!((a.iterations, a.inliers), (b.iterations, b.inliers));
        assert!((a.transform.translation - b.transform.translation).norm() < 1e-12);
        assert!((a.transform.yaw() - b.transform.yaw()).abs() < 1e-12);
    }

    /// Points every `step_m` from a to b.
    fn along(a: [f64; 2], b: [f64; 2], step_m: f64) -> Vec<Point<2>> {
        crate::geometry::points_along(a, b, step_m)
    }

    fn point_to_line() -> IcpParams {
        IcpParams {
            point_to_line: true,
            ..IcpParams::default()
        }
    }

    #[test]
    fn a_lines_pairs_pull_across_it_only() {
        // One straight wall along x sampled every 10 cm; the source sees it 3 cm off across
        // it and 7 cm off along it, more than half the sample spacing.
        let wall = along([-5.0, 1.0], [5.0, 1.0], 0.1);
        let target = KdTarget::new(wall.clone());
        let offset = Rigid2::from_xy_yaw(0.07, 0.03, 0.0);
        let source = offset.inverse().transform_points(&wall);
        let normals = vec![nalgebra::Vector2::new(0.0, 1.0); source.len()];
        let fit = align_with_prior_normals(
            &source,
            Some(&normals),
            &target,
            &Rigid2::identity(),
            None,
            &point_to_line(),
        );
        // Across: recovered exactly. Along: a line does not measure it, so the fit stays at
        // the seed.
        let t = fit.transform.translation;
        assert!((t.y - 0.03).abs() < 1e-9, "{t:?}");
        assert!(t.x.abs() < 1e-9, "{t:?}");
        assert!(fit.transform.yaw().abs() < 1e-9);
        // Point-to-point pairs each source point with its nearest sample, 3 cm the other
        // way, and slides the scan there: 10 cm from the truth, from the sampling alone.
        let slid = align(&source, &target, &Rigid2::identity(), &IcpParams::default());
        assert!(
            (slid.transform.translation.x + 0.03).abs() < 0.005,
            "{slid:?}"
        );
    }

    #[test]
    fn point_to_line_is_not_held_back_by_the_wall_samples() {
        // A 6 m × 4 m room walked around counter-clockwise every 5 cm (scan order: each
        // point's neighbours lie on its wall), seen from a pose 15 cm, 10 cm and 3° off.
        let corners = [[0.0, 0.0], [6.0, 0.0], [6.0, 4.0], [0.0, 4.0], [0.0, 0.0]];
        let room: Vec<Point<2>> = corners
            .windows(2)
            .flat_map(|w| along(w[0], w[1], 0.05))
            .collect();
        let target = KdTarget::new(room.clone());
        let truth = Rigid2::from_xy_yaw(0.15, -0.1, 0.05);
        let source = truth.inverse().transform_points(&room);
        let normals: Vec<_> = crate::matching::degeneracy::beam_normals(&source).collect();
        let params = IcpParams {
            max_iterations: 200,
            convergence_translation_m: 1e-7,
            convergence_rotation_rad: 1e-7,
            ..point_to_line()
        };
        let line = align_with_prior_normals(
            &source,
            Some(&normals),
            &target,
            &Rigid2::identity(),
            None,
            &params,
        );
        let error = truth.between(&line.transform);
        assert!(error.translation.norm() < 1e-5, "{line:?}");
        assert!(error.rotation_angle() < 1e-6, "{line:?}");
        // Point-to-point stops where the pull of the walls across is balanced by the pairs
        // along them, each point held by the nearest 5 cm sample: centimetres short.
        let point = align(&source, &target, &Rigid2::identity(), &params);
        let error = truth.between(&point.transform);
        assert!(error.translation.norm() > 0.01, "{point:?}");
    }
}
