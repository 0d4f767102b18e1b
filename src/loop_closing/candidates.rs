//! Loop-closure candidate search over pose positions (pure functions; the SLAM pipeline
//! verifies each candidate by scan matching before adding an edge).
//!
//! Two sources:
//! - fixed interval: every `interval` poses, pose k against pose k − interval;
//! - proximity: pairs within `radius_m` of each other and more than `min_index_gap` poses
//!   apart (kd-tree over positions), at most `max_per_pose` per newer pose, nearest first.
//!
//! Output order is deterministic: by newer pose, then distance, then older pose.

use crate::geometry::{Point, Rigid};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use serde::{Deserialize, Serialize};

/// Loop-closure candidate search settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct CandidateConfig {
    /// Fixed-interval candidates every this many poses (0 = off).
    pub interval: usize,
    /// Proximity candidates: positions closer than this (m).
    pub radius_m: f64,
    /// Proximity candidates: pose indices more than this apart.
    pub min_index_gap: usize,
    /// Proximity candidates: at most this many per (newer) pose, nearest first.
    pub max_per_pose: usize,
}

impl Default for CandidateConfig {
    fn default() -> Self {
        Self {
            interval: 0,
            radius_m: 2.0,
            min_index_gap: 50,
            max_per_pose: 3,
        }
    }
}

/// Why a pair was proposed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CandidateKind {
    Interval,
    Proximity,
}

/// A pair of poses to verify: `older < newer`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    pub older: usize,
    pub newer: usize,
    /// Distance between the two positions (m).
    pub distance_m: f64,
    pub kind: CandidateKind,
}

/// The positions (translations, m) of poses, the input of the searches below.
pub fn positions<const D: usize>(poses: &[Rigid<D>]) -> Vec<Point<D>> {
    poses.iter().map(|p| p.translation).collect()
}

/// Pose k against pose k − `interval`, for k = interval, 2·interval, ...
pub fn fixed_interval_candidates<const D: usize>(
    positions: &[Point<D>],
    interval: usize,
) -> Vec<Candidate> {
    if interval == 0 {
        return Vec::new();
    }
    (interval..positions.len())
        .step_by(interval)
        .map(|k| Candidate {
            older: k - interval,
            newer: k,
            distance_m: (positions[k] - positions[k - interval]).norm(),
            kind: CandidateKind::Interval,
        })
        .collect()
}

/// Pairs (i, j), i + min_index_gap < j, with ‖p_i − p_j‖ ≤ radius_m; at most `max_per_pose`
/// per j, nearest first (ties by index).
pub fn proximity_candidates<const D: usize>(
    positions: &[Point<D>],
    radius_m: f64,
    min_index_gap: usize,
    max_per_pose: usize,
) -> Vec<Candidate> {
    if positions.is_empty() || max_per_pose == 0 || radius_m.is_nan() || radius_m <= 0.0 {
        return Vec::new();
    }
    let coords: Vec<[f64; D]> = positions.iter().map(|p| (*p).into()).collect();
    let tree: ImmutableKdTree<f64, D> = ImmutableKdTree::new_from_slice(&coords);
    let radius_sq = radius_m * radius_m;
    let mut out = Vec::new();
    for (j, q) in coords.iter().enumerate() {
        let mut near: Vec<(f64, usize)> = tree
            .within::<SquaredEuclidean>(q, radius_sq)
            .into_iter()
            .map(|nn| (nn.distance, nn.item as usize))
            .filter(|&(_, i)| i + min_index_gap < j)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        out.extend(
            near.into_iter()
                .take(max_per_pose)
                .map(|(d2, i)| Candidate {
                    older: i,
                    newer: j,
                    distance_m: d2.sqrt(),
                    kind: CandidateKind::Proximity,
                }),
        );
    }
    out
}

/// Both kinds, merged: a pair found by both is kept once (as `Interval`). Sorted by newer
/// pose, then distance, then older pose.
pub fn loop_closure_candidates<const D: usize>(
    positions: &[Point<D>],
    config: &CandidateConfig,
) -> Vec<Candidate> {
    let mut all = fixed_interval_candidates(positions, config.interval);
    let proximity = proximity_candidates(
        positions,
        config.radius_m,
        config.min_index_gap,
        config.max_per_pose,
    );
    for c in proximity {
        if !all.iter().any(|a| a.older == c.older && a.newer == c.newer) {
            all.push(c);
        }
    }
    all.sort_by(|a, b| {
        a.newer
            .cmp(&b.newer)
            .then(a.distance_m.total_cmp(&b.distance_m))
            .then(a.older.cmp(&b.older))
    });
    all
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// Two laps of a circle of radius 10 m, 100 poses per lap: pose k and k + 100 coincide.
    fn two_laps() -> Vec<Point<2>> {
        (0..200)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 100.0;
                Vector2::new(10.0 * a.cos(), 10.0 * a.sin())
            })
            .collect()
    }

    #[test]
    fn interval_candidates_pair_k_with_k_minus_interval() {
        let c = fixed_interval_candidates(&two_laps(), 50);
        let pairs: Vec<(usize, usize)> = c.iter().map(|c| (c.older, c.newer)).collect();
        assert_eq!(pairs, vec![(0, 50), (50, 100), (100, 150)]);
        // Half a lap apart: the diameter.
        assert!((c[0].distance_m - 20.0).abs() < 1e-9);
    }

    #[test]
    fn proximity_finds_the_second_lap_only() {
        let positions = two_laps();
        // Neighbouring poses are 0.628 m apart; radius 0.7 m catches k ± 1 and k ± 100 (± 1).
        let c = proximity_candidates(&positions, 0.7, 10, 1);
        // One per pose of the second lap, plus pose 99 closing the first lap onto pose 0.
        assert_eq!(c.len(), 101);
        assert_eq!((c[0].older, c[0].newer), (0, 99));
        assert!((c[0].distance_m - 20.0 * (std::f64::consts::PI / 100.0).sin()).abs() < 1e-9);
        for cand in &c[1..] {
            assert_eq!(cand.newer - cand.older, 100, "{cand:?}");
            assert!(cand.distance_m < 1e-9);
        }
        let c3 = proximity_candidates(&positions, 0.7, 10, 3);
        // Pose 100 sees 0 and 1 (199 − 100 is not older); later poses see three.
        assert_eq!(c3.iter().filter(|c| c.newer == 100).count(), 2);
        assert_eq!(c3.iter().filter(|c| c.newer == 150).count(), 3);
        assert!(proximity_candidates(&positions, 0.7, 150, 3).len() < c3.len());
    }

    #[test]
    fn merged_candidates_are_sorted_and_unique() {
        let config = CandidateConfig {
            interval: 100,
            radius_m: 0.7,
            min_index_gap: 10,
            max_per_pose: 1,
        };
        let c = loop_closure_candidates(&two_laps(), &config);
        // (0, 100) is found by both searches and kept once, as an interval candidate.
        assert_eq!(
            c.iter().filter(|c| c.older == 0 && c.newer == 100).count(),
            1
        );
        assert_eq!(c.len(), 101);
        assert!(c.windows(2).all(|w| w[0].newer <= w[1].newer));
        assert_eq!(c[0].kind, CandidateKind::Proximity);
        assert_eq!(
            (c[1].older, c[1].newer, c[1].kind),
            (0, 100, CandidateKind::Interval)
        );
    }
}
