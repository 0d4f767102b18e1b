//! The 2D back-end: a pose graph over keyframes of the ICP track (optionally with
//! wheel-odometry edges beside ICP's), closures between keyframe submaps, and the optimised
//! keyframes carried to every scan.

use super::config::EdgeConfig;
use super::places::{KeyframeSubmaps, propagate_to_scans, select_keyframes};
use super::{
    ClosureAttempt, LoopClosureConfig, LoopClosureReport, Preverified, close_loops, odometry_chain,
    shaped_information,
};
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
/// calibration), for the wheel-odometry edges. `preverified`: first-round verifications
/// already made on the same keyframes (by [`super::VerifyAhead`]), or none.
pub fn close_loops_2d(
    scans_robot: &[Vec<Point<2>>],
    icp_poses: &[Rigid2],
    odometry_poses: &[Rigid2],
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
}
