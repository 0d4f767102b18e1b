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
    /// Proximity candidates: the radius also grows by this fraction (m/m) of the distance
    /// travelled between the two poses, the drift the estimate may have gathered since
    /// (0 = `radius_m` only). A pair beyond `radius_m` is *wide*: 2D verifies it from a
    /// correlative search over that radius (`[loop_closure.verification] wide_*`), and keeps
    /// it only with a second view of its loop (`[loop_closure.consistency] wide_support_m`).
    /// 2D: 0.03 up to `max_radius_m = 4`, with `wide_spacing_m = 1` and the verification's
    /// `wide_max_runner_up_ratio = 0.87`, `wide_min_score = 0.5` (session 16, measured with
    /// scripts/bench_perturbed.sh against 0 = off: ACES 0.099 → 0.092 m, MIT CSAIL 0.200 →
    /// 0.191 m, seattle and belgioioso 0.6-2.8 cm better on every seed, the simulations' mean
    /// 0.183 → 0.179 m, no log more than 7 mm worse, Intel unchanged at 0.069 m and 3.00 →
    /// 3.15 s). Without the ratio test edmonton-s1 was 0.52 → 1.33 m (docs/EXPERIMENTS.md,
    /// "wide candidates": closures aliased along corridors that agree with each other).
    pub radius_per_m: f64,
    /// Proximity candidates: the grown radius is at most this (m).
    pub max_radius_m: f64,
    /// Wide candidates: at most this many per (newer) pose, nearest first (0 =
    /// `max_per_pose`). Each costs a correlative search, and the nearest is the likeliest.
    pub wide_max_per_pose: usize,
    /// Wide candidates: only from a place at least this far (m, along the trajectory) from
    /// the last place that proposed some, so their searches come every so many metres
    /// whatever the keyframe spacing (0 = from every proximity place). Keyframes 10 cm
    /// apart would otherwise search the same lost place over and over: on Intel, 1 m cut
    /// the wide candidates from 336 to 143 and the run from 3.53 to 3.15 s, while the
    /// whole table kept the gains of searching from every place to within 1 cm (belgioioso;
    /// the others within 3 mm).
    pub wide_spacing_m: f64,
}

impl Default for CandidateConfig {
    fn default() -> Self {
        Self {
            interval: 0,
            radius_m: 2.0,
            min_index_gap: 50,
            max_per_pose: 3,
            radius_per_m: 0.0,
            max_radius_m: 2.0,
            wide_max_per_pose: 0,
            wide_spacing_m: 0.0,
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
    /// The radius (m) the pair was searched within (its grown radius; 0 for fixed-interval
    /// pairs).
    pub radius_m: f64,
    pub kind: CandidateKind,
}

impl Candidate {
    /// Found only thanks to the radius growth: farther apart than the base radius.
    pub fn is_wide(&self, base_radius_m: f64) -> bool {
        self.kind == CandidateKind::Proximity && self.distance_m > base_radius_m
    }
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
            radius_m: 0.0,
            kind: CandidateKind::Interval,
        })
        .collect()
}

/// How far proximity candidates reach: `radius_m`, grown by `radius_per_m` of the distance
/// travelled between the two poses up to `max_radius_m`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reach {
    pub radius_m: f64,
    pub radius_per_m: f64,
    pub max_radius_m: f64,
}

impl Reach {
    /// A fixed radius.
    pub fn fixed(radius_m: f64) -> Self {
        Self {
            radius_m,
            radius_per_m: 0.0,
            max_radius_m: radius_m,
        }
    }

    /// The radius (m) for two poses `travelled_m` apart along the trajectory.
    pub fn radius_for(&self, travelled_m: f64) -> f64 {
        let grown = self.radius_m + self.radius_per_m * travelled_m;
        grown.min(self.max_radius_m.max(self.radius_m))
    }

    /// The largest radius any pair can get.
    fn largest(&self) -> f64 {
        if self.radius_per_m > 0.0 {
            self.max_radius_m.max(self.radius_m)
        } else {
            self.radius_m
        }
    }
}

/// Pairs (i, j), i + min_index_gap < j, with ‖p_i − p_j‖ within the pair's radius
/// ([`Reach::radius_for`] of the distance travelled from i to j along `positions`); at most
/// `max_per_pose` per j, nearest first (ties by index), and pairs beyond the base radius only
/// for a j with none within it.
pub fn proximity_candidates<const D: usize>(
    positions: &[Point<D>],
    reach: Reach,
    min_index_gap: usize,
    max_per_pose: usize,
) -> Vec<Candidate> {
    let all = 0..positions.len();
    proximity_candidates_of(positions, all, reach, min_index_gap, max_per_pose)
}

/// [`proximity_candidates`] of the newer poses `newer` only (a pose's pairs depend on the
/// poses before it alone).
fn proximity_candidates_of<const D: usize>(
    positions: &[Point<D>],
    newer: std::ops::Range<usize>,
    reach: Reach,
    min_index_gap: usize,
    max_per_pose: usize,
) -> Vec<Candidate> {
    let largest_m = reach.largest();
    if positions.is_empty() || max_per_pose == 0 || largest_m.is_nan() || largest_m <= 0.0 {
        return Vec::new();
    }
    let travelled_m = crate::geometry::cumulative_distance_m(positions.iter().copied());
    let coords: Vec<[f64; D]> = positions.iter().map(|p| (*p).into()).collect();
    let tree: ImmutableKdTree<f64, D> = ImmutableKdTree::new_from_slice(&coords);
    let mut out = Vec::new();
    for (j, q) in coords.iter().enumerate().take(newer.end).skip(newer.start) {
        let mut near: Vec<(f64, usize, f64)> = tree
            .within::<SquaredEuclidean>(q, largest_m * largest_m)
            .into_iter()
            .map(|nn| (nn.distance, nn.item as usize))
            .filter(|&(_, i)| i + min_index_gap < j)
            .map(|(d2, i)| (d2, i, reach.radius_for(travelled_m[j] - travelled_m[i])))
            .filter(|&(d2, _, radius_m)| d2 <= radius_m * radius_m)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // A pose with a pair within the base radius gets no wide one: the grown radius is for
        // places the estimate has lost, and every wide pair costs a correlative search.
        let base_sq = reach.radius_m * reach.radius_m;
        if near.first().is_some_and(|n| n.0 <= base_sq) {
            near.retain(|n| n.0 <= base_sq);
        }
        out.extend(
            near.into_iter()
                .take(max_per_pose)
                .map(|(d2, i, radius_m)| Candidate {
                    older: i,
                    newer: j,
                    distance_m: d2.sqrt(),
                    radius_m,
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
    loop_closure_candidates_of(positions, 0..positions.len(), config)
}

/// [`loop_closure_candidates`] whose newer pose is in `newer`: the same pairs, found without
/// searching for the others.
pub fn loop_closure_candidates_of<const D: usize>(
    positions: &[Point<D>],
    newer: std::ops::Range<usize>,
    config: &CandidateConfig,
) -> Vec<Candidate> {
    let mut all = fixed_interval_candidates(positions, config.interval);
    all.retain(|c| newer.contains(&c.newer));
    let reach = Reach {
        radius_m: config.radius_m,
        radius_per_m: config.radius_per_m,
        max_radius_m: config.max_radius_m,
    };
    let (gap, most) = (config.min_index_gap, config.max_per_pose);
    let proximity = proximity_candidates_of(positions, newer, reach, gap, most);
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
    fn candidates_of_a_range_of_newer_poses_are_those_of_all() {
        let config = CandidateConfig {
            interval: 7,
            radius_per_m: 0.01,
            max_radius_m: 3.0,
            ..CandidateConfig::default()
        };
        let all = loop_closure_candidates(&two_laps(), &config);
        let of = |newer: std::ops::Range<usize>| {
            loop_closure_candidates_of(&two_laps(), newer.clone(), &config)
        };
        let joined: Vec<Candidate> = [0..60, 60..61, 61..150, 150..200]
            .into_iter()
            .flat_map(of)
            .collect();
        assert!(all.len() > 100, "{}", all.len());
        assert_eq!(joined, all);
        assert!(of(0..0).is_empty());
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
        let c = proximity_candidates(&positions, Reach::fixed(0.7), 10, 1);
        // One per pose of the second lap, plus pose 99 closing the first lap onto pose 0.
        assert_eq!(c.len(), 101);
        assert_eq!((c[0].older, c[0].newer), (0, 99));
        assert!((c[0].distance_m - 20.0 * (std::f64::consts::PI / 100.0).sin()).abs() < 1e-9);
        for cand in &c[1..] {
            assert_eq!(cand.newer - cand.older, 100, "{cand:?}");
            assert!(cand.distance_m < 1e-9);
        }
        let c3 = proximity_candidates(&positions, Reach::fixed(0.7), 10, 3);
        // Pose 100 sees 0 and 1 (199 − 100 is not older); later poses see three.
        assert_eq!(c3.iter().filter(|c| c.newer == 100).count(), 2);
        assert_eq!(c3.iter().filter(|c| c.newer == 150).count(), 3);
        assert!(proximity_candidates(&positions, Reach::fixed(0.7), 150, 3).len() < c3.len());
    }

    #[test]
    fn merged_candidates_are_sorted_and_unique() {
        let config = CandidateConfig {
            interval: 100,
            radius_m: 0.7,
            min_index_gap: 10,
            max_per_pose: 1,
            radius_per_m: 0.0,
            max_radius_m: 0.7,
            ..CandidateConfig::default()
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

    #[test]
    fn the_radius_grows_with_the_distance_travelled() {
        // The second lap drifted 3 m sideways: pose k + 100 lies 3 m from pose k.
        let mut positions = two_laps();
        for p in &mut positions[100..] {
            p.x += 3.0;
        }
        // A fixed radius finds only where the two circles cross, never the revisit k + 100.
        let fixed = proximity_candidates(&positions, Reach::fixed(0.7), 10, 1);
        assert!(fixed.iter().all(|c| c.newer - c.older != 100), "{fixed:?}");
        // One lap is 62.8 m: 0.7 m + 5 % of it is 3.8 m, capped at 4 m.
        let reach = Reach {
            radius_m: 0.7,
            radius_per_m: 0.05,
            max_radius_m: 4.0,
        };
        assert!((reach.radius_for(20.0) - 1.7).abs() < 1e-12);
        assert_eq!(reach.radius_for(1000.0), 4.0);
        let grown = proximity_candidates(&positions, reach, 10, 1);
        let wide: Vec<&Candidate> = grown.iter().filter(|c| c.is_wide(0.7)).collect();
        assert!(!wide.is_empty());
        for c in &wide {
            assert!(c.distance_m <= c.radius_m && c.radius_m <= 4.0, "{c:?}");
        }
        // Pose 150 pairs with pose 50, 3 m away, one lap travelled between them.
        let at_150 = grown
            .iter()
            .find(|c| c.newer == 150)
            .expect("a candidate at 150");
        assert_eq!(at_150.older, 50);
        assert!((at_150.distance_m - 3.0).abs() < 1e-9, "{at_150:?}");
    }
}
