//! The 2D back-end: a pose graph over keyframes of the ICP track (optionally with
//! wheel-odometry edges beside ICP's), closures between keyframe submaps, and the optimised
//! keyframes carried to every scan.

use super::places::{KeyframeSubmaps, propagate_to_scans, select_keyframes};
use super::{
    ClosureAttempt, LoopClosureConfig, LoopClosureReport, Preverified, close_loops, odometry_chain,
};
use crate::error::Result;
use crate::geometry::{Point, Rigid2};
use crate::graph::{Edge, Kernel, PoseGraph, PoseGroup, Se2};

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
/// proximity closures, optimises, and carries the result to every scan. `preverified`: first-round
/// verifications already made on the same keyframes (by [`super::VerifyAhead`]), or none.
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
    if edges.wheel_odometry_edges {
        let information = Se2::isotropic_information(edges.wheel_sigma_m, edges.wheel_sigma_rad);
        for k in 1..keyframe_scans.len() {
            let (a, b) = (keyframe_scans[k - 1], keyframe_scans[k]);
            let wheel = odometry_poses[a].between(&odometry_poses[b]);
            // Robust: where the wheels slip (Intel's odometry turns badly) ICP's edge wins.
            let mut edge = Edge::new(k - 1, k, wheel, information);
            edge.kernel = Some(Kernel::Cauchy {
                scale: edges.wheel_kernel_width,
            });
            graph.add_edge(edge);
        }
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
