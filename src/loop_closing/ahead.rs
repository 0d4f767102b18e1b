//! Verifying the first round's candidates while matching still runs (2D): the matcher keeps
//! one core busy scan by scan, and the first round of loop closing needs nothing but the
//! keyframes' final ICP poses. A candidate is verified here once every keyframe its submaps
//! take exists, so its inputs are those [`super::close_loops`] will have; the round then takes
//! the result instead of verifying again ([`Preverified`]), and its outcome is the same with
//! or without this, whatever was verified ahead.

use super::places::{KeyframeSelector, KeyframeSubmaps};
use super::{LoopClosureConfig, Preverified, proposed_candidates, verify_candidate};
use crate::geometry::{Point, Rigid2};
use crate::matching::KdTarget;
use std::collections::BTreeMap;

/// Keyframes between two candidate searches: each search builds a kd-tree of every keyframe
/// position so far, which at every keyframe would cost time quadratic in the log's length.
const KEYFRAMES_PER_SEARCH: usize = 32;

/// Verifies first-round candidates as the track's poses arrive (see the module docs).
pub struct VerifyAhead<'a> {
    /// Valid endpoints of every scan, robot frame (m).
    scans_robot: &'a [Vec<Point<2>>],
    config: &'a LoopClosureConfig,
    selector: KeyframeSelector<2>,
    /// Scan index and `T_world_robot` of each keyframe so far.
    keyframe_scans: Vec<usize>,
    keyframe_poses: Vec<Rigid2>,
    /// Newer places below this one have had their candidates verified.
    searched_up_to: usize,
    /// Targets built so far, by older place.
    targets: BTreeMap<usize, KdTarget<2>>,
    verified: Preverified<2>,
}

impl<'a> VerifyAhead<'a> {
    pub fn new(scans_robot: &'a [Vec<Point<2>>], config: &'a LoopClosureConfig) -> Self {
        Self {
            scans_robot,
            config,
            selector: KeyframeSelector::new(&config.keyframes),
            keyframe_scans: Vec::new(),
            keyframe_poses: Vec::new(),
            searched_up_to: 0,
            targets: BTreeMap::new(),
            verified: Preverified::default(),
        }
    }

    /// Scan `index`'s final `T_world_robot` (scans in order). Verifies the candidates that have
    /// become ready, while `keep_going()` says so.
    pub fn add_pose(&mut self, index: usize, pose: &Rigid2, keep_going: impl Fn() -> bool) {
        if !self.selector.is_keyframe(index, pose) {
            return;
        }
        self.keyframe_scans.push(index);
        self.keyframe_poses.push(*pose);
        if self.ready_end() >= self.searched_up_to + KEYFRAMES_PER_SEARCH && keep_going() {
            self.verify_ready(keep_going);
        }
    }

    /// What was verified.
    pub fn finish(self) -> Preverified<2> {
        self.verified
    }

    /// Newer places below this have every keyframe their source takes.
    fn ready_end(&self) -> usize {
        let reach = self.config.verification.source_half_width;
        self.keyframe_poses.len().saturating_sub(reach)
    }

    fn verify_ready(&mut self, keep_going: impl Fn() -> bool) {
        let ready_end = self.ready_end();
        let places = KeyframeSubmaps {
            scans_robot: self.scans_robot,
            keyframe_scans: &self.keyframe_scans,
            verification: self.config.verification,
        };
        let nodes = &self.keyframe_poses;
        let positions: Vec<Point<2>> = nodes.iter().map(|p| p.translation).collect();
        let target_reach = self.config.verification.submap_half_width;
        let newer = self.searched_up_to..ready_end;
        let ready = proposed_candidates(&positions, newer, self.config)
            .filter(|c| c.older + target_reach < nodes.len());
        for candidate in ready {
            if !keep_going() {
                return;
            }
            let target = self.targets.entry(candidate.older).or_insert_with(|| {
                KdTarget::new(super::Places::target(&places, candidate.older, nodes))
            });
            let verification = verify_candidate(&places, nodes, &candidate, target, self.config);
            self.verified.insert(&candidate, self.config, verification);
        }
        self.searched_up_to = ready_end;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::l_shaped_room;
    use crate::loop_closing::close_loops_2d;

    /// Three laps of a 1.5 m circle in the L-shaped room, a scan every 10 cm (the room's points
    /// within 8 m, robot frame), and the track as a drifting estimate saw it (5 mm per scan
    /// along x, so the closures have something to correct).
    fn three_laps() -> (Vec<Vec<Point<2>>>, Vec<Rigid2>) {
        let room = l_shaped_room();
        let scans_per_lap = 94;
        let (mut scans, mut estimate) = (Vec::new(), Vec::new());
        for i in 0..3 * scans_per_lap {
            let angle = i as f64 * std::f64::consts::TAU / scans_per_lap as f64;
            let (x, y) = (-1.0 + 1.5 * angle.cos(), 2.5 + 1.5 * angle.sin());
            let truth = Rigid2::from_xy_yaw(x, y, angle + std::f64::consts::FRAC_PI_2);
            let t_robot_world = truth.inverse();
            scans.push(
                room.iter()
                    .map(|p| t_robot_world.transform_point(p))
                    .filter(|p| p.norm() < 8.0)
                    .collect(),
            );
            estimate.push(Rigid2::from_xy_yaw(x + 0.005 * i as f64, y, truth.yaw()));
        }
        (scans, estimate)
    }

    /// What [`VerifyAhead`] verified of `estimate`'s track, `keep_going` answering throughout.
    fn verified_ahead(
        scans: &[Vec<Point<2>>],
        estimate: &[Rigid2],
        config: &LoopClosureConfig,
        keep_going: bool,
    ) -> Preverified<2> {
        let mut ahead = VerifyAhead::new(scans, config);
        for (i, pose) in estimate.iter().enumerate() {
            ahead.add_pose(i, pose, || keep_going);
        }
        ahead.finish()
    }

    #[test]
    fn verifying_ahead_changes_nothing_but_the_work_left() {
        let (scans, estimate) = three_laps();
        let config = LoopClosureConfig::default();
        let preverified = verified_ahead(&scans, &estimate, &config, true);
        let with = close_loops_2d(
            &scans,
            &estimate,
            &estimate,
            &[],
            &config,
            preverified.clone(),
        );
        let without = close_loops_2d(
            &scans,
            &estimate,
            &estimate,
            &[],
            &config,
            Preverified::default(),
        );
        let (with, without) = (with.unwrap(), without.unwrap());
        // Some, not all, of the first round: the last keyframes' candidates wait for the round.
        let keyframes = super::super::places::select_keyframes(&estimate, &config.keyframes);
        let positions: Vec<Point<2>> = keyframes.iter().map(|&i| estimate[i].translation).collect();
        let first_round = proposed_candidates(&positions, 0..positions.len(), &config).count();
        assert!(
            preverified.len() >= 5,
            "{} verified ahead",
            preverified.len()
        );
        assert!(preverified.len() < first_round, "{first_round}");
        assert!(with.report.accepted >= 5, "{:?}", with.report);
        assert_eq!(with.attempts, without.attempts);
        assert_eq!(with.optimized, without.optimized);
        assert_eq!(with.graph.poses, without.graph.poses);
    }

    #[test]
    fn nothing_is_verified_once_told_to_stop() {
        let (scans, estimate) = three_laps();
        let config = LoopClosureConfig::default();
        assert!(verified_ahead(&scans, &estimate, &config, false).is_empty());
    }
}
