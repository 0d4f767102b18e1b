//! The 2D back-end: a pose graph over keyframes of the ICP track (optionally with
//! wheel-odometry edges beside ICP's), closures between keyframe submaps, and the optimised
//! keyframes carried to every scan.

use super::config::EdgeConfig;
use super::places::{KeyframeSubmaps, propagate_to_scans, select_keyframes};
use super::{
    ClosureAttempt, LoopClosureConfig, LoopClosureReport, Preverified, close_loops, odometry_chain,
    shaped_information,
};
use crate::base::stats::percentile;
use crate::error::Result;
use crate::geometry::{Point, Rigid2};
use crate::graph::{Edge, Kernel, PoseGraph, PoseGroup, Se2};
use crate::matching::degeneracy::scan_normal_directions;

/// The 2D back-end's output.
pub struct LoopClosing {
    /// `T_world_robot` of every scan after optimisation.
    pub optimized: Vec<Rigid2>,
    /// The final graph over keyframes (for `posegraph.g2o`).
    pub graph: PoseGraph<Se2>,
    /// Every verified candidate (`older`, `newer`: scan indices).
    pub attempts: Vec<ClosureAttempt>,
    pub report: LoopClosureReport,
}

/// Builds the keyframe pose graph from the ICP track, adds ICP-verified fixed-interval and
/// proximity closures, optimises, and carries the result to every scan. `odometry_poses`: the
/// wheel odometry per scan as the front-end predicted with it (through its online
/// calibration), for the wheel-odometry edges. `fit_rmse_m`: per scan, the front-end's inlier
/// RMS residual (NaN where it kept the prediction), for `chain_rotation_fit_spread`; empty
/// leaves the chain as configured. `preverified`: first-round verifications
/// already made on the same keyframes (by [`super::VerifyAhead`]), or none.
pub fn close_loops_2d(
    scans_robot: &[Vec<Point<2>>],
    icp_poses: &[Rigid2],
    odometry_poses: &[Rigid2],
    fit_rmse_m: &[f64],
    config: &LoopClosureConfig,
    preverified: Preverified<2>,
) -> Result<LoopClosing> {
    let started = std::time::Instant::now();
    let keyframe_scans = select_keyframes(icp_poses, &config.keyframes);
    let icp_keyframes: Vec<Rigid2> = keyframe_scans.iter().map(|&i| icp_poses[i]).collect();
    let mut graph = odometry_chain::<Se2, 2>(&icp_keyframes, &config.edges);
    let edges = &config.edges;
    if edges.chain_information_from_normals {
        shape_chain_by_normals(&mut graph, scans_robot, &keyframe_scans, edges);
    }
    if edges.chain_rotation_fit_spread > 1.0 {
        scale_chain_rotation_by_fit(&mut graph, fit_rmse_m, &keyframe_scans, edges);
    }
    if edges.wheel_odometry_edges {
        add_wheel_edges(&mut graph, odometry_poses, &keyframe_scans, edges);
    }
    let places = KeyframeSubmaps {
        scans_robot,
        keyframe_scans: &keyframe_scans,
        verification: config.verification,
    };
    let closed = close_loops(graph, &places, config, preverified)?;
    let track = if edges.wheel_offsets_between_keyframes {
        odometry_poses
    } else {
        icp_poses
    };
    let optimized = propagate_to_scans(track, &keyframe_scans, &closed.graph.poses);
    let mut report = closed.report;
    report.seconds = started.elapsed().as_secs_f64();
    Ok(LoopClosing {
        optimized,
        graph: closed.graph,
        attempts: closed.attempts,
        report,
    })
}

/// Shapes each chain edge's translation information by the newer keyframe's own walls
/// ([`crate::matching::degeneracy::scan_normal_directions`]), as closures are by theirs:
/// point-to-point ICP slides along a corridor's walls, so along its length the front-end's
/// step repeats its seed and must not outweigh what the closures and the wheels say there.
/// Edge k − 1 holds keyframes k − 1 → k (the chain is built first, in order).
fn shape_chain_by_normals(
    graph: &mut PoseGraph<Se2>,
    scans_robot: &[Vec<Point<2>>],
    keyframe_scans: &[usize],
    edges: &EdgeConfig,
) {
    for k in 1..keyframe_scans.len() {
        let directions = scan_normal_directions(&scans_robot[keyframe_scans[k]]);
        graph.edges[k - 1].information = shaped_information::<Se2, 2>(
            directions.as_ref(),
            edges.odometry_sigma_m,
            edges.odometry_sigma_rad,
        );
    }
}

/// Scales each chain edge's rotation deviation by its registrations' fit
/// (`chain_rotation_fit_spread`): `odometry_sigma_rad` × the worst inlier RMS residual of the
/// scans after keyframe k − 1 up to keyframe k over the run's median residual, clamped to
/// [1 / spread, spread]. `fit_rmse_m`: per scan, NaN where the scan kept its prediction (the
/// worst fit). Nothing changes when no scan was registered (no median to compare with).
fn scale_chain_rotation_by_fit(
    graph: &mut PoseGraph<Se2>,
    fit_rmse_m: &[f64],
    keyframe_scans: &[usize],
    edges: &EdgeConfig,
) {
    let mut registered: Vec<f64> = fit_rmse_m
        .iter()
        .copied()
        .filter(|r| r.is_finite())
        .collect();
    if registered.is_empty() {
        return;
    }
    // Guards an exact fit (simulated scans of a perfect map) against a zero divisor.
    let median_rmse_m = percentile(&mut registered, 50.0).max(1e-9);
    let spread = edges.chain_rotation_fit_spread;
    for k in 1..keyframe_scans.len() {
        let scans_of_edge = keyframe_scans[k - 1] + 1..=keyframe_scans[k];
        let worst_rmse_m = fit_rmse_m[scans_of_edge]
            .iter()
            .map(|&r| if r.is_finite() { r } else { f64::INFINITY })
            .fold(0.0, f64::max);
        let ratio = (worst_rmse_m / median_rmse_m).clamp(1.0 / spread, spread);
        let sigma_rad = edges.odometry_sigma_rad * ratio;
        // Edge k − 1 holds keyframes k − 1 → k (the chain is built first, in order); its
        // information is diagonal in (x, y, θ) unless shaped by normals, which leaves θ alone.
        graph.edges[k - 1].information[(2, 2)] = 1.0 / (sigma_rad * sigma_rad);
    }
}

/// A second edge between consecutive keyframes: the wheels' motion between them, robust
/// (where the wheels slip, as Intel's turn badly, ICP's edge wins).
fn add_wheel_edges(
    graph: &mut PoseGraph<Se2>,
    odometry_poses: &[Rigid2],
    keyframe_scans: &[usize],
    edges: &EdgeConfig,
) {
    let information = Se2::isotropic_information(edges.wheel_sigma_m, edges.wheel_sigma_rad);
    for k in 1..keyframe_scans.len() {
        let (a, b) = (keyframe_scans[k - 1], keyframe_scans[k]);
        let wheel = odometry_poses[a].between(&odometry_poses[b]);
        let mut edge = Edge::new(k - 1, k, wheel, information);
        edge.kernel = Some(Kernel::Cauchy {
            scale: edges.wheel_kernel_width,
        });
        graph.add_edge(edge);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{OptimizerConfig, optimize};
    use crate::matching::degeneracy::scenes::{corridor, square_room};

    /// The last of five keyframes 0.3 m apart along x by the wheels, which ICP placed only
    /// 0.2 m apart (and 1 cm to the left each), after optimising the chain shaped by `scan`'s
    /// walls and the wheels' edges.
    fn last_keyframe_seen_in(scan: Vec<Point<2>>) -> Rigid2 {
        let edges = EdgeConfig {
            chain_information_from_normals: true,
            wheel_odometry_edges: true,
            wheel_sigma_m: 0.05,
            wheel_sigma_rad: 1.0,
            ..EdgeConfig::default()
        };
        let icp: Vec<Rigid2> = (0..5)
            .map(|k| Rigid2::from_xy_yaw(0.2 * k as f64, 0.01 * k as f64, 0.0))
            .collect();
        let wheels: Vec<Rigid2> = (0..5)
            .map(|k| Rigid2::from_xy_yaw(0.3 * k as f64, 0.0, 0.0))
            .collect();
        let scans = vec![scan; 5];
        let keyframes: Vec<usize> = (0..5).collect();
        let mut graph = odometry_chain::<Se2, 2>(&icp, &edges);
        shape_chain_by_normals(&mut graph, &scans, &keyframes, &edges);
        add_wheel_edges(&mut graph, &wheels, &keyframes, &edges);
        optimize(&mut graph, &OptimizerConfig::default()).unwrap();
        graph.poses[4]
    }

    #[test]
    fn along_a_corridor_the_wheels_set_the_step_and_across_it_the_scans_do() {
        let corridor = last_keyframe_seen_in(corridor());
        // Along: chain σ 0.2 m (10 × 2 cm, unmeasured) against the wheels' 5 cm: 16 : 1.
        let along_per_step = 0.2 + 0.1 * 16.0 / 17.0;
        assert!(
            (corridor.translation.x - 4.0 * along_per_step).abs() < 0.01,
            "{corridor:?}"
        );
        // Across: the walls measure it (σ 2 cm / √2 against 5 cm): ICP's 1 cm per step.
        assert!(
            (corridor.translation.y - 0.04).abs() < 0.005,
            "{corridor:?}"
        );
        // In a room the walls measure both ways: ICP's steps win along x as well.
        let room = last_keyframe_seen_in(square_room());
        assert!((room.translation.x - 0.8).abs() < 0.1, "{room:?}");
        assert!(
            room.translation.x < corridor.translation.x - 0.2,
            "{room:?}"
        );
    }

    /// The chain's rotation information per edge after scaling by fit, for keyframes at
    /// scans 0, 2, 4, 6 and per-scan residuals `fit_rmse_m`.
    fn chain_rotation_sigmas(fit_rmse_m: &[f64], spread: f64) -> Vec<f64> {
        let edges = EdgeConfig {
            chain_rotation_fit_spread: spread,
            ..EdgeConfig::default()
        };
        let icp: Vec<Rigid2> = (0..7)
            .map(|i| Rigid2::from_xy_yaw(0.2 * i as f64, 0.0, 0.0))
            .collect();
        let keyframes = [0, 2, 4, 6];
        let keyframe_poses: Vec<Rigid2> = keyframes.iter().map(|&i| icp[i]).collect();
        let mut graph = odometry_chain::<Se2, 2>(&keyframe_poses, &edges);
        scale_chain_rotation_by_fit(&mut graph, fit_rmse_m, &keyframes, &edges);
        graph
            .edges
            .iter()
            .map(|e| 1.0 / e.information[(2, 2)].sqrt())
            .collect()
    }

    #[test]
    fn a_chain_edge_whose_scans_fit_worse_is_less_sure_of_its_heading() {
        let sigma = EdgeConfig::default().odometry_sigma_rad;
        // Median 2 cm; edge 1's worst scan fits at 3 cm (1.5×), edge 2's scan 6 kept its
        // prediction (NaN: the clamp's worst), edge 0's scans fit at half the median.
        let fit = [f64::NAN, 0.01, 0.01, 0.02, 0.03, 0.02, f64::NAN];
        let sigmas = chain_rotation_sigmas(&fit, 2.0);
        let expected = [0.5 * sigma, 1.5 * sigma, 2.0 * sigma];
        for (got, want) in sigmas.iter().zip(expected) {
            assert!((got - want).abs() < 1e-12, "{sigmas:?} vs {expected:?}");
        }
        // Equal fits everywhere leave the configured deviation.
        let uniform = chain_rotation_sigmas(&[0.02; 7], 2.0);
        assert!(
            uniform.iter().all(|s| (s - sigma).abs() < 1e-12),
            "{uniform:?}"
        );
        // No registration at all (no median): nothing changes.
        let none = chain_rotation_sigmas(&[f64::NAN; 7], 2.0);
        assert!(none.iter().all(|s| (s - sigma).abs() < 1e-12), "{none:?}");
    }
}
