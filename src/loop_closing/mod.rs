//! Loop closing, generic over the dimension (`const D` with its pose group): the one
//! implementation the 2D run and KITTI share.
//!
//! The caller builds the pose graph's nodes and odometry chain ([`odometry_chain`]) and says
//! which nodes are *places* with scans ([`Places`]). Each round then proposes candidates
//! between places (fixed-interval and proximity, [`candidates`]), verifies each by ICP
//! ([`verify`]: an optional coarse stage, a fine stage, the acceptance gate), keeps the gated
//! ones that agree with each other ([`consistency`]), adds them as Cauchy-kernel edges, and
//! optimises (first with a widened kernel, then the
//! configured one). The result is plain data: the graph, every attempt, one report.

pub mod ahead;
pub mod candidates;
pub mod config;
pub mod consistency;
pub mod keyframe_graph;
pub mod places;
pub mod verify;
pub mod wide;

pub use ahead::VerifyAhead;
pub use candidates::{Candidate, CandidateKind};
pub use config::{
    CandidateConfig, ConsistencyConfig, EdgeConfig, GateConfig, KeyframeConfig, LoopClosureConfig,
    VerificationConfig,
};
pub use keyframe_graph::{LoopClosing, close_loops_2d};
pub use places::{KeyframeScan, KeyframeScans, KeyframeSelector, Places};
pub use verify::{Verification, verify};

use crate::error::Result;
use crate::geometry::Rigid;
use crate::graph::{Edge, Kernel, OptimizeReport, PoseGraph, PoseGroup, optimize};
use crate::matching::KdTarget;
use consistency::{ClosureMeasurement, consistent_subset};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

/// Counts of one kind of loop closure.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ClosureCounts {
    pub tried: usize,
    pub accepted: usize,
    pub rejected: usize,
}

impl ClosureCounts {
    fn add(&mut self, accepted: bool) {
        self.tried += 1;
        if accepted {
            self.accepted += 1;
        } else {
            self.rejected += 1;
        }
    }
}

/// What loop closing did (`report.json`'s `loop_closures` / `loop_closure`).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LoopClosureReport {
    /// Places (keyframes) with scans.
    pub keyframes: usize,
    pub tried: usize,
    pub accepted: usize,
    pub rejected: usize,
    /// Of the rejected: passed the gate but disagreed with the round's other closures.
    pub inconsistent: usize,
    /// Of the tried: verified ahead, while matching still ran (2D, first round).
    pub verified_ahead: usize,
    pub fixed_interval: ClosureCounts,
    pub proximity: ClosureCounts,
    /// g2o χ² of the graph (all verified edges) at the input estimate, and after optimising.
    pub chi2_before: f64,
    pub chi2_after: f64,
    /// The last optimisation, when any closure was accepted.
    pub optimizer: Option<OptimizeReport>,
    pub optimization_seconds: f64,
    pub seconds: f64,
}

/// One verified candidate, accepted or not.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ClosureAttempt {
    /// The run's pose indices (2D: scans; KITTI: frames) of the older and newer place.
    pub older: usize,
    pub newer: usize,
    pub kind: CandidateKind,
    pub inlier_fraction: f64,
    pub inlier_rmse_m: f64,
    /// How far the registration moved the prior (m).
    pub correction_m: f64,
    pub accepted: bool,
    /// Passed the gate, rejected by the pairwise consistency check.
    pub inconsistent: bool,
}

/// The back-end's output.
pub struct ClosedLoops<G: PoseGroup> {
    /// The final graph (nodes optimised when any closure was accepted).
    pub graph: PoseGraph<G>,
    pub attempts: Vec<ClosureAttempt>,
    pub report: LoopClosureReport,
}

/// Verifications made before the first round (by [`VerifyAhead`], while matching still ran),
/// by (older, newer) place and whether the candidate was wide. The first round takes these
/// instead of verifying again; they were computed from the same inputs by the same code, so
/// the outcome is the same whichever of them are there.
#[derive(Clone, Debug, Default)]
pub struct Preverified<const D: usize> {
    by_candidate: BTreeMap<(usize, usize, bool), Verification<D>>,
}

impl<const D: usize> Preverified<D> {
    /// Candidates verified.
    pub fn len(&self) -> usize {
        self.by_candidate.len()
    }

    /// True when nothing was verified ahead.
    pub fn is_empty(&self) -> bool {
        self.by_candidate.is_empty()
    }

    fn key(candidate: &Candidate, config: &LoopClosureConfig) -> (usize, usize, bool) {
        let wide = candidate.is_wide(config.candidates.radius_m);
        (candidate.older, candidate.newer, wide)
    }

    fn insert(&mut self, candidate: &Candidate, config: &LoopClosureConfig, v: Verification<D>) {
        self.by_candidate.insert(Self::key(candidate, config), v);
    }

    fn get(&self, candidate: &Candidate, config: &LoopClosureConfig) -> Option<Verification<D>> {
        self.by_candidate
            .get(&Self::key(candidate, config))
            .copied()
    }
}

/// The candidates a round proposes between places at `positions` with the newer place in
/// `newer`, before those already tried are dropped: both kinds, proximity ones only at every
/// `proximity_stride`-th newer place, wide ones only as `[candidates] wide_max_per_pose` and
/// `wide_spacing_m` allow.
fn proposed_candidates<const D: usize>(
    positions: &[crate::geometry::Point<D>],
    newer: std::ops::Range<usize>,
    config: &LoopClosureConfig,
) -> impl Iterator<Item = Candidate> {
    let stride = config.proximity_stride.max(1);
    let wide = WideAllowance::new(positions, stride, &config.candidates);
    let mut per_place = (usize::MAX, 0);
    candidates::loop_closure_candidates_of(positions, newer, &config.candidates)
        .into_iter()
        .filter(move |c| c.kind == CandidateKind::Interval || c.newer % stride == 0)
        .filter(move |c| {
            if !c.is_wide(wide.base_radius_m) {
                return true;
            }
            // Candidates come by newer place, nearest first: count each place's wide ones.
            if per_place.0 != c.newer {
                per_place = (c.newer, 0);
            }
            per_place.1 += 1;
            per_place.1 <= wide.max_per_place && wide.spaced(c.newer)
        })
}

/// Which wide candidates [`proposed_candidates`] keeps.
struct WideAllowance {
    base_radius_m: f64,
    max_per_place: usize,
    /// Distance (m) along the places to each place, with `spacing_m` > 0.
    travelled_m: Vec<f64>,
    spacing_m: f64,
    stride: usize,
}

impl WideAllowance {
    fn new<const D: usize>(
        positions: &[crate::geometry::Point<D>],
        stride: usize,
        config: &CandidateConfig,
    ) -> Self {
        let spacing_m = config.wide_spacing_m;
        Self {
            base_radius_m: config.radius_m,
            max_per_place: match config.wide_max_per_pose {
                0 => usize::MAX,
                n => n,
            },
            travelled_m: if spacing_m > 0.0 {
                crate::geometry::cumulative_distance_m(positions.iter().copied())
            } else {
                Vec::new()
            },
            spacing_m,
            stride,
        }
    }

    /// Whether `place` (a proximity place) is the first of its `spacing_m` stretch of the
    /// trajectory: the proximity place before it lies in an earlier one. Depends on the
    /// places up to `place` only, as the verification ahead needs.
    fn spaced(&self, place: usize) -> bool {
        if self.spacing_m <= 0.0 || place < self.stride {
            return true;
        }
        let stretch = |p: usize| (self.travelled_m[p] / self.spacing_m).floor();
        stretch(place) != stretch(place - self.stride)
    }
}

/// The graph over `nodes` with one edge between consecutive nodes, each measuring the
/// nodes' relative pose with the configured chain standard deviations.
pub fn odometry_chain<G: PoseGroup<Pose = Rigid<D>>, const D: usize>(
    nodes: &[Rigid<D>],
    edges: &EdgeConfig,
) -> PoseGraph<G> {
    let mut graph = PoseGraph::<G>::new();
    for pose in nodes {
        graph.add_pose(*pose);
    }
    let information = G::isotropic_information(edges.odometry_sigma_m, edges.odometry_sigma_rad);
    for k in 1..nodes.len() {
        let measurement = nodes[k - 1].between(&nodes[k]);
        graph.add_edge(Edge::new(k - 1, k, measurement, information));
    }
    graph
}

/// Adds ICP-verified closures between `places` to `graph` (its nodes and chain built by the
/// caller; every edge added from here on is a closure) and optimises, round by round. The
/// first round takes what `preverified` holds for its candidates (computed at the graph's
/// input poses).
pub fn close_loops<G, P, const D: usize>(
    mut graph: PoseGraph<G>,
    places: &P,
    config: &LoopClosureConfig,
    mut preverified: Preverified<D>,
) -> Result<ClosedLoops<G>>
where
    G: PoseGroup<Pose = Rigid<D>>,
    P: Places<D>,
{
    let started = Instant::now();
    let first_closure_edge = graph.edges.len();
    let edges = &config.edges;
    let kernel = Kernel::Cauchy {
        scale: edges.closure_kernel_width,
    };
    let mut report = LoopClosureReport {
        keyframes: places.len(),
        ..LoopClosureReport::default()
    };
    let mut attempts = Vec::new();
    let mut tried: BTreeSet<(usize, usize)> = BTreeSet::new();
    let mut chi2_before = None;
    for _ in 0..config.rounds.max(1) {
        let positions: Vec<_> = (0..places.len())
            .map(|p| graph.poses[places.node(p)].translation)
            .collect();
        let candidates: Vec<Candidate> =
            proposed_candidates(&positions, 0..positions.len(), config)
                .filter(|c| tried.insert((c.older, c.newer)))
                .collect();
        if candidates.is_empty() {
            break;
        }
        // Later rounds start from optimised poses: what was verified ahead no longer applies.
        let known = std::mem::take(&mut preverified);
        report.verified_ahead += candidates
            .iter()
            .filter(|c| known.get(c, config).is_some())
            .count();
        let verified = verify_all(places, &graph.poses, &candidates, config, &known);
        let consistent =
            consistent_among_gated(places, &graph.poses, &candidates, &verified, config);
        for ((candidate, result), consistent) in candidates.iter().zip(&verified).zip(consistent) {
            let accepted = result.accepted && consistent;
            let inconsistent = result.accepted && !consistent;
            match candidate.kind {
                CandidateKind::Interval => report.fixed_interval.add(accepted),
                CandidateKind::Proximity => report.proximity.add(accepted),
            }
            report.inconsistent += usize::from(inconsistent);
            attempts.push(ClosureAttempt {
                older: places.pose_index(candidate.older),
                newer: places.pose_index(candidate.newer),
                kind: candidate.kind,
                inlier_fraction: result.inlier_fraction,
                inlier_rmse_m: result.inlier_rmse_m,
                correction_m: result.correction_m,
                accepted,
                inconsistent,
            });
            if accepted {
                let (from, to) = (places.node(candidate.older), places.node(candidate.newer));
                let information =
                    closure_information::<G, D>(result.measured_directions.as_ref(), edges);
                let mut edge = Edge::new(from, to, result.t_older_newer, information);
                edge.kernel = Some(kernel);
                graph.add_edge(edge);
            }
        }
        if chi2_before.is_none() {
            // χ² at the input estimate, over the graph as first verified.
            chi2_before = Some(graph.chi2());
        }
        if graph.edges.len() == first_closure_edge {
            // Nothing accepted: the chain alone is already at its optimum.
            continue;
        }
        let t0 = Instant::now();
        if edges.closure_kernel_widening > 1.0 {
            let wide = edges.closure_kernel_width * edges.closure_kernel_widening;
            set_cauchy_width(&mut graph.edges[first_closure_edge..], wide);
            optimize(&mut graph, &config.optimizer)?;
            set_cauchy_width(
                &mut graph.edges[first_closure_edge..],
                edges.closure_kernel_width,
            );
        }
        report.optimizer = Some(optimize(&mut graph, &config.optimizer)?);
        report.optimization_seconds += t0.elapsed().as_secs_f64();
    }
    let all = [report.fixed_interval, report.proximity];
    report.tried = all.iter().map(|c| c.tried).sum();
    report.accepted = all.iter().map(|c| c.accepted).sum();
    report.rejected = all.iter().map(|c| c.rejected).sum();
    report.chi2_before = chi2_before.unwrap_or(0.0);
    report.chi2_after = graph.chi2();
    report.seconds = started.elapsed().as_secs_f64();
    Ok(ClosedLoops {
        graph,
        attempts,
        report,
    })
}

/// For each verified candidate, whether it survives the pairwise consistency check among the
/// round's gated ones (candidates that failed the gate count as consistent: they are rejected
/// anyway).
fn consistent_among_gated<P: Places<D>, const D: usize>(
    places: &P,
    nodes: &[Rigid<D>],
    candidates: &[Candidate],
    verified: &[Verification<D>],
    config: &LoopClosureConfig,
) -> Vec<bool> {
    let gated: Vec<usize> = (0..verified.len())
        .filter(|&k| verified[k].accepted)
        .collect();
    let closures: Vec<ClosureMeasurement<D>> = gated
        .iter()
        .map(|&k| ClosureMeasurement {
            older: places.node(candidates[k].older),
            newer: places.node(candidates[k].newer),
            t_older_newer: verified[k].t_older_newer,
            wide: candidates[k].is_wide(config.candidates.radius_m),
        })
        .collect();
    let kept = consistent_subset(&closures, nodes, &config.consistency);
    let mut consistent = vec![true; verified.len()];
    for (&k, keep) in gated.iter().zip(kept) {
        consistent[k] = keep;
    }
    consistent
}

/// Gives every edge in `edges` a Cauchy kernel of this width.
fn set_cauchy_width<G: PoseGroup>(edges: &mut [Edge<G>], width: f64) {
    for edge in edges {
        edge.kernel = Some(Kernel::Cauchy { scale: width });
    }
}

/// Verifies the candidates `known` does not hold on two threads; results keep the candidates'
/// order, so the outcome does not depend on scheduling. Each target is built once per round,
/// however many candidates share it.
fn verify_all<P: Places<D>, const D: usize>(
    places: &P,
    nodes: &[Rigid<D>],
    candidates: &[Candidate],
    config: &LoopClosureConfig,
    known: &Preverified<D>,
) -> Vec<Verification<D>> {
    let pending: Vec<Candidate> = candidates
        .iter()
        .filter(|c| known.get(c, config).is_none())
        .copied()
        .collect();
    let centers: Vec<usize> = pending
        .iter()
        .map(|c| c.older)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let targets: Vec<KdTarget<D>> =
        in_two_halves(&centers, |&c| KdTarget::new(places.target(c, nodes)));
    let verify_one = |c: &Candidate| {
        let target = &targets[centers
            .binary_search(&c.older)
            .expect("every centre has a target")];
        verify_candidate(places, nodes, c, target, config)
    };
    let mut fresh = in_two_halves(&pending, verify_one).into_iter();
    candidates
        .iter()
        .map(|c| match known.get(c, config) {
            Some(v) => v,
            None => fresh
                .next()
                .expect("one verification per pending candidate"),
        })
        .collect()
}

/// Registers `candidate`'s newer place to `target` (its older place's) from their relative
/// pose in `nodes`: from a correlative search's seed when the candidate is wide.
fn verify_candidate<P: Places<D>, const D: usize>(
    places: &P,
    nodes: &[Rigid<D>],
    candidate: &Candidate,
    target: &KdTarget<D>,
    config: &LoopClosureConfig,
) -> Verification<D> {
    let source = places.source(candidate.newer, nodes);
    let (older, newer) = (places.node(candidate.older), places.node(candidate.newer));
    let prior = nodes[older].between(&nodes[newer]);
    let mut verified = if candidate.is_wide(config.candidates.radius_m) {
        verify_wide(&source, target, &prior, candidate, config)
    } else {
        verify(&source, target, &prior, &config.verification, &config.gate)
    };
    if verified.accepted && config.edges.closure_information_from_normals {
        verified.measured_directions = measured_directions(&source, target, &verified, config);
    }
    verified
}

/// The translation directions `verified`'s registration of `source` onto `target` measured,
/// in the newer place's frame (the frame of a closure edge's translation error).
fn measured_directions<const D: usize>(
    source: &[crate::geometry::Point<D>],
    target: &KdTarget<D>,
    verified: &Verification<D>,
    config: &LoopClosureConfig,
) -> Option<nalgebra::SMatrix<f64, D, D>> {
    let t_older_newer = &verified.t_older_newer;
    let source_in_older = t_older_newer.transform_points(source);
    let in_older = crate::matching::degeneracy::matched_normal_tensor(
        &source_in_older,
        target,
        config.verification.fine_gate_m,
    )?;
    let rotation = t_older_newer.rotation;
    Some(rotation.transpose() * in_older * rotation)
}

/// The share of the isotropic translation information every direction of an edge keeps
/// however little its registration measured it (1 %: σ at most ×10), so the information stays
/// positive definite (a perfect corridor would otherwise leave a zero eigenvalue).
const MIN_DIRECTION_SHARE: f64 = 0.01;

/// A closure's information: [`shaped_information`] with `closure_sigma_m` / `closure_sigma_rad`.
fn closure_information<G: PoseGroup, const D: usize>(
    measured_directions: Option<&nalgebra::SMatrix<f64, D, D>>,
    edges: &EdgeConfig,
) -> G::Information {
    shaped_information::<G, D>(
        measured_directions,
        edges.closure_sigma_m,
        edges.closure_sigma_rad,
    )
}

/// An edge's information: `sigma_m` / `sigma_rad` on the diagonal, its translation block
/// shaped by the directions measured M (trace 1) when known: D · M' / σ² with M' =
/// (1 − s) M + s I/D ([`MIN_DIRECTION_SHARE`] s), so surfaces facing every way, M = I/D, give
/// the isotropic information.
pub(super) fn shaped_information<G: PoseGroup, const D: usize>(
    measured_directions: Option<&nalgebra::SMatrix<f64, D, D>>,
    sigma_m: f64,
    sigma_rad: f64,
) -> G::Information {
    let isotropic = G::isotropic_information(sigma_m, sigma_rad);
    let Some(directions) = measured_directions else {
        return isotropic;
    };
    let translation_scale = D as f64 / (sigma_m * sigma_m);
    G::information_from_fn(|r, c| {
        if r < D && c < D {
            let floor = if r == c {
                MIN_DIRECTION_SHARE / D as f64
            } else {
                0.0
            };
            translation_scale * ((1.0 - MIN_DIRECTION_SHARE) * directions[(r, c)] + floor)
        } else {
            G::information_entry(&isotropic, r, c)
        }
    })
}

/// [`verify`] from the seed of a correlative search over the wide candidate's window
/// ([`wide::wide_search`]), accepted only when it also passes the search's ratio test; the
/// correction is reported against the prior.
fn verify_wide<const D: usize>(
    source: &[crate::geometry::Point<D>],
    target: &KdTarget<D>,
    prior: &Rigid<D>,
    candidate: &Candidate,
    config: &LoopClosureConfig,
) -> Verification<D> {
    let Some(search) = wide::wide_search(
        source,
        target.points(),
        prior,
        candidate,
        &config.verification,
    ) else {
        return Verification::rejected(prior);
    };
    let mut verified = verify(
        source,
        target,
        &search.seed(),
        &config.verification,
        &config.gate,
    );
    verified.correction_m = prior.between(&verified.t_older_newer).translation.norm();
    // The ratio test costs a second search: only for what the gate accepted.
    if verified.accepted && !search.is_unique(config.verification.wide_max_runner_up_ratio) {
        verified.accepted = false;
    }
    verified
}

/// `items.iter().map(f)` with the second half on another thread, results in input order.
fn in_two_halves<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let (first, second) = items.split_at(items.len().div_ceil(2));
    std::thread::scope(|s| {
        let other = s.spawn(|| second.iter().map(&f).collect::<Vec<_>>());
        let mut out: Vec<R> = first.iter().map(&f).collect();
        out.extend(other.join().expect("worker thread panicked"));
        out
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Point, Rigid2};
    use crate::graph::{OptimizerConfig, Se2};
    use nalgebra::{Matrix2, Vector2};

    /// Two walls along the older place's x axis, 1 m either side, a point every 5 cm.
    fn corridor_in_older() -> Vec<Point<2>> {
        (0..=400)
            .flat_map(|k| {
                let x = -10.0 + 0.05 * k as f64;
                [Vector2::new(x, 1.0), Vector2::new(x, -1.0)]
            })
            .collect()
    }

    fn shaped_config() -> LoopClosureConfig {
        let mut config = LoopClosureConfig::default();
        config.edges.closure_information_from_normals = true;
        config
    }

    #[test]
    fn closure_information_is_isotropic_without_directions_and_shaped_with_them() {
        let edges = EdgeConfig::default();
        let isotropic = closure_information::<Se2, 2>(None, &edges);
        assert_eq!(
            isotropic,
            Se2::isotropic_information(edges.closure_sigma_m, edges.closure_sigma_rad)
        );
        let per_m2 = 1.0 / (edges.closure_sigma_m * edges.closure_sigma_m);
        let room = closure_information::<Se2, 2>(Some(&(Matrix2::identity() / 2.0)), &edges);
        for (r, c) in [(0, 0), (1, 1), (2, 2), (0, 1), (1, 2)] {
            let (got, want) = (
                Se2::information_entry(&room, r, c),
                Se2::information_entry(&isotropic, r, c),
            );
            assert!((got - want).abs() < 1e-9 * want.abs().max(1.0), "{r},{c}");
        }
        let across_y = Matrix2::new(0.0, 0.0, 0.0, 1.0);
        let corridor = closure_information::<Se2, 2>(Some(&across_y), &edges);
        let along = Se2::information_entry(&corridor, 0, 0);
        assert!(
            (along - MIN_DIRECTION_SHARE * per_m2).abs() < 1e-9,
            "{along}"
        );
        let across = Se2::information_entry(&corridor, 1, 1);
        assert!((across - (2.0 - MIN_DIRECTION_SHARE) * per_m2).abs() < 1e-9);
        assert_eq!(
            Se2::information_entry(&corridor, 2, 2),
            Se2::information_entry(&isotropic, 2, 2)
        );
        assert!(Se2::information_sqrt(&corridor).is_some());
    }

    #[test]
    fn a_corridor_closure_measures_across_the_corridor_in_the_newer_places_frame() {
        let target = KdTarget::new(corridor_in_older());
        // The newer place 3 m down the corridor, turned 90°: the corridor runs along its y axis.
        let t_older_newer = Rigid2::from_xy_yaw(3.0, 0.0, std::f64::consts::FRAC_PI_2);
        let source = t_older_newer
            .inverse()
            .transform_points(&corridor_in_older());
        let verified = verify(
            &source,
            &target,
            &t_older_newer,
            &shaped_config().verification,
            &shaped_config().gate,
        );
        assert!(verified.accepted);
        let m = measured_directions(&source, &target, &verified, &shaped_config()).unwrap();
        assert!((m[(0, 0)] - 1.0).abs() < 1e-6, "across, the newer x: {m}");
        assert!(m[(1, 1)].abs() < 1e-6, "along, the newer y: {m}");
    }

    /// Node 1 (turned 90°) after optimising a chain edge that puts it 5 m along x from node 0
    /// and a closure that claims 6 m and 0.1 m to the side, with the closure's information
    /// from `directions` (in node 1's frame).
    fn pulled_by_a_closure(directions: Option<&Matrix2<f64>>) -> Rigid2 {
        let edges = EdgeConfig::default();
        let node_1 = Rigid2::from_xy_yaw(5.0, 0.0, std::f64::consts::FRAC_PI_2);
        let claimed = Rigid2::from_xy_yaw(6.0, 0.1, std::f64::consts::FRAC_PI_2);
        let mut graph = odometry_chain::<Se2, 2>(&[Rigid2::identity(), node_1], &edges);
        let information = closure_information::<Se2, 2>(directions, &edges);
        graph.add_edge(Edge::new(0, 1, claimed, information));
        optimize(&mut graph, &OptimizerConfig::default()).unwrap();
        graph.poses[1]
    }

    #[test]
    fn a_closure_that_measured_across_a_corridor_does_not_pull_along_it() {
        // A corridor along the world's x axis is node 1's y axis: measured, its x.
        let measured_x = Matrix2::new(1.0, 0.0, 0.0, 0.0);
        let shaped = pulled_by_a_closure(Some(&measured_x));
        let isotropic = pulled_by_a_closure(None);
        // σ 2 cm (chain) against 3 cm (closure): the isotropic closure wins 31 % of the metre.
        assert!(
            (isotropic.translation.x - 5.31).abs() < 0.01,
            "{isotropic:?}"
        );
        assert!((shaped.translation.x - 5.0).abs() < 0.01, "{shaped:?}");
        // Across the corridor both pull alike (the shaped one twice as strongly).
        assert!(
            (isotropic.translation.y - 0.031).abs() < 0.002,
            "{isotropic:?}"
        );
        assert!((shaped.translation.y - 0.047).abs() < 0.002, "{shaped:?}");
    }

    /// Two laps of a 20 m straight track, places 10 cm apart, the second lap 3 m to the side:
    /// every place of the second lap has only wide pairs (3 m > the 2 m base radius).
    fn second_lap_three_metres_aside() -> Vec<Point<2>> {
        let lap = |y: f64| (0..200).map(move |k| Vector2::new(0.1 * k as f64, y));
        lap(0.0).chain(lap(3.0).rev()).collect()
    }

    fn wide_config(wide_max_per_pose: usize, wide_spacing_m: f64) -> LoopClosureConfig {
        let mut config = LoopClosureConfig::default();
        config.candidates.radius_per_m = 0.1;
        config.candidates.max_radius_m = 4.0;
        config.candidates.wide_max_per_pose = wide_max_per_pose;
        config.candidates.wide_spacing_m = wide_spacing_m;
        config
    }

    #[test]
    fn wide_candidates_are_capped_per_place_and_spaced_along_the_trajectory() {
        let positions = second_lap_three_metres_aside();
        let all = 0..positions.len();
        let proposed = |config: &LoopClosureConfig| -> Vec<Candidate> {
            proposed_candidates(&positions, all.clone(), config)
                .filter(|c| c.kind == CandidateKind::Proximity)
                .collect()
        };
        let unlimited = proposed(&wide_config(0, 0.0));
        let base = LoopClosureConfig::default().candidates.radius_m;
        assert!(unlimited.iter().all(|c| c.is_wide(base)));
        let per_place = |c: &[Candidate]| {
            let mut counts = BTreeMap::<usize, usize>::new();
            for c in c {
                *counts.entry(c.newer).or_default() += 1;
            }
            counts
        };
        let stride = LoopClosureConfig::default().proximity_stride;
        let counts = per_place(&unlimited);
        let most = LoopClosureConfig::default().candidates.max_per_pose;
        assert!(most > 1);
        assert!(counts.values().all(|&n| n == most), "{counts:?}");
        // One per place: the nearest.
        let capped = proposed(&wide_config(1, 0.0));
        assert_eq!(per_place(&capped).len(), per_place(&unlimited).len());
        for c in &capped {
            let nearest = unlimited.iter().find(|u| u.newer == c.newer).unwrap();
            assert_eq!(c, nearest);
        }
        // Every metre: places 0.3 m apart (the proximity stride) propose one each time the
        // trajectory passes a whole metre, so consecutive ones lie 0.9-1.2 m apart.
        let spaced = proposed(&wide_config(1, 1.0));
        let places: Vec<usize> = per_place(&spaced).into_keys().collect();
        assert!(
            places.len() * 3 < per_place(&capped).len(),
            "{}",
            places.len()
        );
        for pair in places.windows(2) {
            let apart_m = 0.1 * (pair[1] - pair[0]) as f64;
            assert!((0.9 - 1e-9..=1.2 + 1e-9).contains(&apart_m), "{pair:?}");
            assert_eq!(pair[0] % stride, 0);
        }
    }
}
