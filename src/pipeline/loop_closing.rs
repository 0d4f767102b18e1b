//! Loop closing for the 2D pipeline: pick keyframes, propose candidates (fixed-interval and
//! proximity, from `graph::loop_closure`), verify each by ICP against a local submap, and keep
//! only those that pass as robust-kernel edges of the pose graph.

use crate::error::Result;
use crate::geometry::{Point, Rigid2};
use crate::graph::loop_closure::{
    CandidateKind, LoopClosureConfig as CandidateConfig, loop_closure_candidates, positions,
};
use crate::graph::{Edge, Kernel, OptimizerConfig, PoseGraph, Se2, optimize};
use crate::matching::icp::{IcpParams, KdTarget, RobustKernel, align};
use crate::matching::voxel::voxel_downsample;
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::time::Instant;

/// Loop-closure parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct LoopClosureConfig {
    /// Build and optimise the pose graph at all.
    pub enabled: bool,
    /// Graph nodes are keyframes at least this far apart along the ICP track (m) ...
    pub keyframe_translation_m: f64,
    /// ... or this much turned (rad); scans in between follow their keyframe rigidly.
    pub keyframe_rotation_rad: f64,
    /// The submap a candidate is matched against: this many keyframes either side of the target.
    pub submap_half_width: usize,
    /// Voxel size (m) of submaps and sources.
    pub voxel_m: f64,
    /// Coarse ICP gate (m), then the fine one.
    pub coarse_gate_m: f64,
    /// The candidate's side too is a submap: keyframes `to ± source_half_width` (0 = its scan
    /// alone). More of the place seen from the second pass overlaps the first pass's submap.
    pub source_half_width: usize,
    /// The coarse ICP uses every this-many-th source point (1 = all).
    pub coarse_source_stride: usize,
    /// Most iterations of the coarse ICP. From a metre off, point-to-point ICP can need 60–90
    /// to slide into place, but allowing 100 also let wrong corridor slides pass (measured:
    /// ACES optimised 0.050 m instead of 0.045, Intel worse), so a slow slide is rejected.
    pub coarse_max_iterations: usize,
    /// Fine ICP gate (m); the acceptance tests use it.
    pub fine_gate_m: f64,
    /// Accept only when at least this fraction of the scan lies within the fine gate ...
    pub min_inlier_fraction: f64,
    /// ... with at most this inlier RMS residual (m) ...
    pub max_inlier_rmse_m: f64,
    /// ... and the result agrees with the prior to within this distance (m) ...
    pub max_prior_deviation_m: f64,
    /// ... and this angle (rad).
    pub max_prior_deviation_rad: f64,
    /// Standard deviation (m) of odometry (consecutive keyframe) edges' translation.
    pub odometry_sigma_m: f64,
    /// Standard deviation (rad) of odometry edges' rotation.
    pub odometry_sigma_rad: f64,
    /// Also constrain consecutive keyframes by the wheel odometry (a second edge beside ICP's).
    pub wheel_odometry_edges: bool,
    /// Standard deviation (m) of wheel-odometry edges' translation.
    pub wheel_sigma_m: f64,
    /// Standard deviation (rad) of wheel-odometry edges' rotation.
    pub wheel_sigma_rad: f64,
    /// Cauchy kernel width on wheel-odometry edges, in units of their standard deviation.
    pub wheel_kernel_width: f64,
    /// Place the scans between keyframes by wheel odometry rather than by ICP: over a few
    /// decimetres odometry is the smoother of the two (on ACES's short relations: 3.7 cm vs
    /// 4.5 cm mean error).
    pub wheel_offsets_between_keyframes: bool,
    /// Standard deviation (m) of loop-closure edges' translation.
    pub closure_sigma_m: f64,
    /// Standard deviation (rad) of loop-closure edges' rotation.
    pub closure_sigma_rad: f64,
    /// Cauchy kernel width on loop-closure edges, in units of their standard deviation.
    pub closure_kernel_width: f64,
    /// Each round first optimises with the closures' kernel this many times wider (1 = off),
    /// then with `closure_kernel_width`: from the drifted ICP track a correct closure can be
    /// a metre (30σ) off, where the narrow kernel alone would treat it as an outlier and
    /// let the odometry chain win.
    pub closure_kernel_widening: f64,
    /// Candidate search + verification + optimisation rounds (poses improve each round).
    pub rounds: usize,
    /// Only every this-many-th keyframe looks for proximity closures: neighbouring keyframes
    /// see the same place, so denser checks add run time, not information.
    pub proximity_stride: usize,
    /// Where candidates come from (indices count keyframes).
    pub candidates: CandidateConfig,
    /// The optimiser.
    pub optimizer: OptimizerConfig,
}

impl Default for LoopClosureConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            keyframe_translation_m: 0.3,
            keyframe_rotation_rad: 0.2,
            submap_half_width: 4,
            voxel_m: 0.05,
            coarse_gate_m: 1.0,
            coarse_max_iterations: 30,
            source_half_width: 1,
            coarse_source_stride: 3,
            fine_gate_m: 0.15,
            min_inlier_fraction: 0.6,
            max_inlier_rmse_m: 0.06,
            max_prior_deviation_m: 1.5,
            max_prior_deviation_rad: 0.4,
            odometry_sigma_m: 0.02,
            odometry_sigma_rad: 0.005,
            wheel_odometry_edges: false,
            wheel_sigma_m: 0.05,
            wheel_sigma_rad: 0.02,
            wheel_kernel_width: 1.0,
            wheel_offsets_between_keyframes: false,
            closure_sigma_m: 0.03,
            closure_sigma_rad: 0.01,
            closure_kernel_width: 3.0,
            closure_kernel_widening: 10.0,
            rounds: 2,
            proximity_stride: 3,
            candidates: CandidateConfig {
                interval: 10,
                radius_m: 2.0,
                min_index_gap: 30,
                max_per_pose: 2,
            },
            optimizer: OptimizerConfig::default(),
        }
    }
}

/// Indices of keyframe scans: the first scan, then every scan that moved far enough from the
/// previous keyframe.
pub fn select_keyframes(poses: &[Rigid2], config: &LoopClosureConfig) -> Vec<usize> {
    let mut keyframes = Vec::new();
    for (i, pose) in poses.iter().enumerate() {
        let keep = keyframes.last().is_none_or(|&k: &usize| {
            let moved = poses[k].between(pose);
            moved.translation.norm() >= config.keyframe_translation_m
                || moved.rotation_angle() >= config.keyframe_rotation_rad
        });
        if keep {
            keyframes.push(i);
        }
    }
    keyframes
}

/// A verified relative pose between two keyframes.
#[derive(Clone, Copy, Debug)]
pub struct VerifiedClosure {
    /// Keyframe positions (indices into the keyframe list).
    pub from: usize,
    pub to: usize,
    /// `T_from_to` measured by ICP.
    pub t_from_to: Rigid2,
    pub inlier_fraction: f64,
    pub inlier_rmse_m: f64,
}

/// Verifies the candidate "keyframe `to` seen from keyframe `from`" by ICP: the scan of `to`
/// (source) is aligned to a submap around `from` (target, in `from`'s frame), starting from the
/// current relative estimate. Returns the closure if every acceptance test passes.
pub fn verify_candidate(
    scans_robot: &[Vec<Point<2>>],
    keyframe_scans: &[usize],
    keyframe_poses: &[Rigid2],
    target: &KdTarget<2>,
    from: usize,
    to: usize,
    config: &LoopClosureConfig,
) -> Option<VerifiedClosure> {
    if target.len() < 10 {
        return None;
    }
    let source = match config.source_half_width {
        0 => voxel_downsample(&scans_robot[keyframe_scans[to]], config.voxel_m),
        half_width => submap_points(
            scans_robot,
            keyframe_scans,
            keyframe_poses,
            to,
            half_width,
            config.voxel_m,
        ),
    };
    if source.len() < 10 {
        return None;
    }
    let prior = keyframe_poses[from].between(&keyframe_poses[to]);
    let coarse = IcpParams {
        max_iterations: config.coarse_max_iterations,
        max_correspondence_m: config.coarse_gate_m,
        kernel: RobustKernel::GemanMcClure,
        ..IcpParams::default()
    };
    let fine = IcpParams {
        max_correspondence_m: config.fine_gate_m,
        ..coarse
    };
    // The coarse slide on a fraction of the points (it is most of the verification time);
    // the fine stage and the acceptance tests use them all.
    let stride = config.coarse_source_stride.max(1);
    let coarse_source: Vec<Point<2>> = source.iter().step_by(stride).copied().collect();
    let r1 = align(&coarse_source, target, &prior, &coarse);
    let r2 = align(&source, target, &r1.transform, &fine);
    let deviation = prior.between(&r2.transform);
    let accepted = r2.inlier_fraction >= config.min_inlier_fraction
        && r2.inlier_rmse_m <= config.max_inlier_rmse_m
        && deviation.translation.norm() <= config.max_prior_deviation_m
        && deviation.rotation_angle() <= config.max_prior_deviation_rad;
    accepted.then_some(VerifiedClosure {
        from,
        to,
        t_from_to: r2.transform,
        inlier_fraction: r2.inlier_fraction,
        inlier_rmse_m: r2.inlier_rmse_m,
    })
}

/// The scans of keyframes `center ± submap_half_width`, in keyframe `center`'s frame.
pub fn submap_around(
    scans_robot: &[Vec<Point<2>>],
    keyframe_scans: &[usize],
    keyframe_poses: &[Rigid2],
    center: usize,
    config: &LoopClosureConfig,
) -> KdTarget<2> {
    KdTarget::new(submap_points(
        scans_robot,
        keyframe_scans,
        keyframe_poses,
        center,
        config.submap_half_width,
        config.voxel_m,
    ))
}

/// The scans of keyframes `center ± half_width` in keyframe `center`'s frame, downsampled.
fn submap_points(
    scans_robot: &[Vec<Point<2>>],
    keyframe_scans: &[usize],
    keyframe_poses: &[Rigid2],
    center: usize,
    half_width: usize,
    voxel_m: f64,
) -> Vec<Point<2>> {
    let lo = center.saturating_sub(half_width);
    let hi = (center + half_width).min(keyframe_scans.len() - 1);
    let t_center_world = keyframe_poses[center].inverse();
    let mut points = Vec::new();
    for k in lo..=hi {
        let t_center_k = t_center_world.compose(&keyframe_poses[k]);
        points.extend(
            scans_robot[keyframe_scans[k]]
                .iter()
                .map(|p| t_center_k.transform_point(p)),
        );
    }
    voxel_downsample(&points, voxel_m)
}

/// Poses of every scan from optimised keyframe poses: each scan keeps its ICP offset to the
/// keyframe at or before it.
pub fn propagate_to_scans(
    icp_poses: &[Rigid2],
    keyframe_scans: &[usize],
    keyframe_optimized: &[Rigid2],
) -> Vec<Rigid2> {
    let mut out = Vec::with_capacity(icp_poses.len());
    let mut k = 0;
    for (i, pose) in icp_poses.iter().enumerate() {
        while k + 1 < keyframe_scans.len() && keyframe_scans[k + 1] <= i {
            k += 1;
        }
        let offset = icp_poses[keyframe_scans[k]].between(pose);
        out.push(keyframe_optimized[k].compose(&offset));
    }
    out
}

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

/// `report.json`'s `loop_closures`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LoopClosureReport {
    pub tried: usize,
    pub accepted: usize,
    pub rejected: usize,
    pub fixed_interval: ClosureCounts,
    pub proximity: ClosureCounts,
    /// g2o χ² of the graph (all verified edges) at the ICP estimate, and after optimising.
    pub chi2_before: f64,
    pub chi2_after: f64,
    pub keyframes: usize,
    pub optimization_seconds: f64,
    pub seconds: f64,
}

/// A loop closure as drawn and recorded: keyframe scan indices and whether it was accepted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosureAttempt {
    pub older_scan: usize,
    pub newer_scan: usize,
    pub kind: CandidateKind,
    pub accepted: bool,
}

/// The back-end's output.
pub struct LoopClosing {
    /// `T_world_robot` of every scan after optimisation.
    pub optimized: Vec<Rigid2>,
    /// The final graph over keyframes (for `posegraph.g2o`).
    pub graph: PoseGraph<Se2>,
    pub attempts: Vec<ClosureAttempt>,
    pub report: LoopClosureReport,
}

fn information(sigma_m: f64, sigma_rad: f64) -> Matrix3<f64> {
    Matrix3::from_diagonal(&nalgebra::Vector3::new(
        1.0 / (sigma_m * sigma_m),
        1.0 / (sigma_m * sigma_m),
        1.0 / (sigma_rad * sigma_rad),
    ))
}

/// Builds the keyframe pose graph from the ICP track, adds ICP-verified fixed-interval and
/// proximity closures, optimises, and carries the result to every scan.
pub fn close_loops(
    scans_robot: &[Vec<Point<2>>],
    icp_poses: &[Rigid2],
    odometry_poses: &[Rigid2],
    config: &LoopClosureConfig,
) -> Result<LoopClosing> {
    let started = Instant::now();
    let keyframe_scans = select_keyframes(icp_poses, config);
    let icp_keyframes: Vec<Rigid2> = keyframe_scans.iter().map(|&i| icp_poses[i]).collect();
    let mut graph = PoseGraph::<Se2>::new();
    for pose in &icp_keyframes {
        graph.add_pose(*pose);
    }
    let odometry_information = information(config.odometry_sigma_m, config.odometry_sigma_rad);
    let wheel_information = information(config.wheel_sigma_m, config.wheel_sigma_rad);
    for k in 1..icp_keyframes.len() {
        let measurement = icp_keyframes[k - 1].between(&icp_keyframes[k]);
        graph.add_edge(Edge::new(k - 1, k, measurement, odometry_information));
        if config.wheel_odometry_edges {
            let (a, b) = (keyframe_scans[k - 1], keyframe_scans[k]);
            let wheel = odometry_poses[a].between(&odometry_poses[b]);
            // Robust: where the wheels slip (Intel's odometry turns badly) ICP's edge wins.
            let mut edge = Edge::new(k - 1, k, wheel, wheel_information);
            edge.kernel = Some(Kernel::Cauchy {
                scale: config.wheel_kernel_width,
            });
            graph.add_edge(edge);
        }
    }
    // Every edge from here on is a loop closure.
    let first_closure_edge = graph.edges.len();
    let closure_information = information(config.closure_sigma_m, config.closure_sigma_rad);
    let kernel = Kernel::Cauchy {
        scale: config.closure_kernel_width,
    };
    let mut report = LoopClosureReport {
        keyframes: keyframe_scans.len(),
        ..LoopClosureReport::default()
    };
    let mut attempts = Vec::new();
    let mut tried: BTreeSet<(usize, usize)> = BTreeSet::new();
    let mut chi2_before = None;
    for _ in 0..config.rounds.max(1) {
        let candidates: Vec<_> =
            loop_closure_candidates(&positions(&graph.poses), &config.candidates)
                .into_iter()
                .filter(|c| {
                    c.kind == CandidateKind::Interval
                        || c.newer % config.proximity_stride.max(1) == 0
                })
                .filter(|c| tried.insert((c.older, c.newer)))
                .collect();
        if candidates.is_empty() {
            break;
        }
        let verified = verify_all(
            scans_robot,
            &keyframe_scans,
            &graph.poses,
            &candidates,
            config,
        );
        for (candidate, closure) in candidates.iter().zip(&verified) {
            match candidate.kind {
                CandidateKind::Interval => report.fixed_interval.add(closure.is_some()),
                CandidateKind::Proximity => report.proximity.add(closure.is_some()),
            }
            attempts.push(ClosureAttempt {
                older_scan: keyframe_scans[candidate.older],
                newer_scan: keyframe_scans[candidate.newer],
                kind: candidate.kind,
                accepted: closure.is_some(),
            });
            if let Some(c) = closure {
                let mut edge = Edge::new(c.from, c.to, c.t_from_to, closure_information);
                edge.kernel = Some(kernel);
                graph.add_edge(edge);
            }
        }
        if chi2_before.is_none() {
            // χ² at the ICP estimate, over the graph as first verified.
            chi2_before = Some(graph.chi2());
        }
        let t0 = Instant::now();
        if config.closure_kernel_widening > 1.0 {
            let wide = config.closure_kernel_width * config.closure_kernel_widening;
            set_cauchy_width(&mut graph.edges[first_closure_edge..], wide);
            optimize(&mut graph, &config.optimizer)?;
            set_cauchy_width(
                &mut graph.edges[first_closure_edge..],
                config.closure_kernel_width,
            );
        }
        optimize(&mut graph, &config.optimizer)?;
        report.optimization_seconds += t0.elapsed().as_secs_f64();
    }
    report.tried = report.fixed_interval.tried + report.proximity.tried;
    report.accepted = report.fixed_interval.accepted + report.proximity.accepted;
    report.rejected = report.fixed_interval.rejected + report.proximity.rejected;
    report.chi2_before = chi2_before.unwrap_or(0.0);
    report.chi2_after = graph.chi2();
    let offsets_from = if config.wheel_offsets_between_keyframes {
        odometry_poses
    } else {
        icp_poses
    };
    let optimized = propagate_to_scans(offsets_from, &keyframe_scans, &graph.poses);
    report.seconds = started.elapsed().as_secs_f64();
    Ok(LoopClosing {
        optimized,
        graph,
        attempts,
        report,
    })
}

/// Gives every edge in `edges` a Cauchy kernel of this width.
fn set_cauchy_width(edges: &mut [Edge<Se2>], width: f64) {
    for edge in edges {
        edge.kernel = Some(Kernel::Cauchy { scale: width });
    }
}

/// Verifies candidates on two threads; results keep the candidates' order, so the outcome
/// does not depend on scheduling. Each submap is built once per round, however many
/// candidates share it.
fn verify_all(
    scans_robot: &[Vec<Point<2>>],
    keyframe_scans: &[usize],
    keyframe_poses: &[Rigid2],
    candidates: &[crate::graph::loop_closure::Candidate],
    config: &LoopClosureConfig,
) -> Vec<Option<VerifiedClosure>> {
    let centers: Vec<usize> = candidates
        .iter()
        .map(|c| c.older)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let submaps: Vec<KdTarget<2>> = in_two_halves(&centers, |&c| {
        submap_around(scans_robot, keyframe_scans, keyframe_poses, c, config)
    });
    let verify = |c: &crate::graph::loop_closure::Candidate| {
        let target = &submaps[centers
            .binary_search(&c.older)
            .expect("every centre has a submap")];
        verify_candidate(
            scans_robot,
            keyframe_scans,
            keyframe_poses,
            target,
            c.older,
            c.newer,
            config,
        )
    };
    in_two_halves(candidates, verify)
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
