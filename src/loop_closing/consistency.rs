//! Pairwise consistency of loop closures (after Olson 2009's single-cluster test and
//! Mangelson et al. 2018's pairwise consistency maximisation): ICP verifies each closure on
//! its own, so a closure that is locally convincing but wrong (perceptual aliasing: two
//! identical doors, a corridor whose walls match at any offset) passes its gate. Two closures
//! of the same loop must agree with each other through the trajectory between them; an aliased
//! one disagrees with the correct ones by its offset.
//!
//! For closures a = (i → j, `Z_a` = `T_i_j`) and b = (k → l, `Z_b`), with the current
//! estimate `X`, the cycle i → j → l → k → i
//!
//! `E = Z_a · (X_j⁻¹ X_l) · Z_b⁻¹ · (X_k⁻¹ X_i)`
//!
//! is the identity when both closures are right. The estimate's segments j → l and k → i carry
//! the front-end's drift, which grows with the distance travelled along them, so the tolerance
//! is a constant (the closures' own error) plus a fraction of that distance. Closures of
//! different loops are joined by long segments and never conflict; closures of one loop, a few
//! keyframes apart, are checked tightly.
//!
//! Per round, the closures that passed the gate are reduced to a maximal mutually consistent set
//! (greedy: most consistent partners first); the rest are rejected.

use crate::geometry::Rigid;
use serde::{Deserialize, Serialize};

/// The pairwise consistency check of each round's gated closures.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct ConsistencyConfig {
    /// Reject closures that disagree with the round's other closures.
    pub enabled: bool,
    /// Translation (m) the cycle of two correct closures may leave, before drift: the
    /// closures' own error (gated at a few centimetres of inlier residual) with margin.
    pub tolerance_m: f64,
    /// ... plus this fraction of the distance travelled (m/m) along the two trajectory
    /// segments of the cycle: the front-end's drift over them.
    pub tolerance_per_m: f64,
    /// Rotation (rad) the cycle may leave, before drift ...
    pub tolerance_rad: f64,
    /// ... plus this much per metre travelled along the segments (rad/m).
    pub tolerance_rad_per_m: f64,
    /// A wide closure (found by the grown candidate radius, seeded by a correlative search)
    /// is kept only when another kept closure agrees with it through cycle segments shorter
    /// than this (m): a second, independent view of the same loop (0 = no support needed). A
    /// wide window invites aliasing, which one closure alone cannot rule out.
    pub wide_support_m: f64,
}

impl Default for ConsistencyConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            tolerance_m: 0.3,
            tolerance_per_m: 0.05,
            tolerance_rad: 0.1,
            tolerance_rad_per_m: 0.01,
            wide_support_m: 10.0,
        }
    }
}

/// A closure as the check sees it: graph nodes `older < newer` and the measured
/// `T_older_newer`.
#[derive(Clone, Copy, Debug)]
pub struct ClosureMeasurement<const D: usize> {
    pub older: usize,
    pub newer: usize,
    pub t_older_newer: Rigid<D>,
    /// Found by the grown candidate radius (needs support, see
    /// [`ConsistencyConfig::wide_support_m`]).
    pub wide: bool,
}

/// Distance travelled (m) from node 0 to each node of `nodes_world` (in node order: the
/// trajectory), so the distance between two nodes is a difference.
pub fn distance_along<const D: usize>(nodes_world: &[Rigid<D>]) -> Vec<f64> {
    crate::geometry::cumulative_distance_m(nodes_world.iter().map(|n| n.translation))
}

/// Whether closures `a` and `b` agree through the estimate `nodes_world` (`travelled_m` from
/// [`distance_along`] over the same nodes).
pub fn consistent_pair<const D: usize>(
    a: &ClosureMeasurement<D>,
    b: &ClosureMeasurement<D>,
    nodes_world: &[Rigid<D>],
    travelled_m: &[f64],
    config: &ConsistencyConfig,
) -> bool {
    let x = |n: usize| &nodes_world[n];
    let t_newer_a_newer_b = x(a.newer).between(x(b.newer));
    let t_older_b_older_a = x(b.older).between(x(a.older));
    let segments_m = cycle_segments_m(a, b, travelled_m);
    let cycle = a
        .t_older_newer
        .compose(&t_newer_a_newer_b)
        .compose(&b.t_older_newer.inverse())
        .compose(&t_older_b_older_a);
    cycle.translation.norm() <= config.tolerance_m + config.tolerance_per_m * segments_m
        && cycle.rotation_angle() <= config.tolerance_rad + config.tolerance_rad_per_m * segments_m
}

/// Distance travelled (m) along the two trajectory segments of the cycle through `a` and `b`.
fn cycle_segments_m<const D: usize>(
    a: &ClosureMeasurement<D>,
    b: &ClosureMeasurement<D>,
    travelled_m: &[f64],
) -> f64 {
    (travelled_m[a.newer] - travelled_m[b.newer]).abs()
        + (travelled_m[a.older] - travelled_m[b.older]).abs()
}

/// Which of `closures` to keep: a maximal set of mutually consistent ones, built greedily from
/// the closure with the most consistent partners (ties: the earlier one), so one aliased
/// closure among correct ones is dropped, and of two disagreeing groups the larger stays.
/// Deterministic; all kept when the check is off.
pub fn consistent_subset<const D: usize>(
    closures: &[ClosureMeasurement<D>],
    nodes_world: &[Rigid<D>],
    config: &ConsistencyConfig,
) -> Vec<bool> {
    let n = closures.len();
    if !config.enabled || n < 2 {
        return vec![true; n];
    }
    let travelled_m = distance_along(nodes_world);
    let mut agrees = vec![vec![true; n]; n];
    for a in 0..n {
        for b in a + 1..n {
            let ok = consistent_pair(
                &closures[a],
                &closures[b],
                nodes_world,
                &travelled_m,
                config,
            );
            agrees[a][b] = ok;
            agrees[b][a] = ok;
        }
    }
    let partners: Vec<usize> = agrees
        .iter()
        .map(|row| row.iter().filter(|&&ok| ok).count())
        .collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| partners[b].cmp(&partners[a]).then(a.cmp(&b)));
    let mut kept = vec![false; n];
    let mut chosen: Vec<usize> = Vec::with_capacity(n);
    for c in order {
        if chosen.iter().all(|&k| agrees[c][k]) {
            kept[c] = true;
            chosen.push(c);
        }
    }
    if config.wide_support_m > 0.0 {
        let supported: Vec<bool> = (0..n)
            .map(|c| {
                !closures[c].wide
                    || chosen.iter().any(|&k| {
                        k != c
                            && cycle_segments_m(&closures[c], &closures[k], &travelled_m)
                                <= config.wide_support_m
                    })
            })
            .collect();
        for c in 0..n {
            kept[c] &= supported[c];
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Rigid2;

    /// Two passes along a straight 20 m corridor (x axis), keyframes 1 m apart: nodes 0..=20
    /// go out along y = 0, nodes 21..=41 come back along y = 0.5 facing the other way. The
    /// estimate is exact, so a correct closure measures the nodes' true relative pose.
    fn corridor_two_passes() -> Vec<Rigid2> {
        let out = (0..=20).map(|k| Rigid2::from_xy_yaw(k as f64, 0.0, 0.0));
        let back =
            (0..=20).map(|k| Rigid2::from_xy_yaw(20.0 - k as f64, 0.5, std::f64::consts::PI));
        out.chain(back).collect()
    }

    fn closure(
        nodes: &[Rigid2],
        older: usize,
        newer: usize,
        error: Rigid2,
    ) -> ClosureMeasurement<2> {
        ClosureMeasurement {
            older,
            newer,
            t_older_newer: nodes[older].between(&nodes[newer]).compose(&error),
            wide: false,
        }
    }

    #[test]
    fn a_cycle_of_two_correct_closures_is_the_identity() {
        let nodes = corridor_two_passes();
        let travelled = distance_along(&nodes);
        assert!((travelled[20] - 20.0).abs() < 1e-12);
        assert!((travelled[21] - 20.5).abs() < 1e-12);
        // Node 5 (out) and node 36 (back, x = 5); node 7 and node 34 (x = 7).
        let a = closure(&nodes, 5, 36, Rigid2::identity());
        let b = closure(&nodes, 7, 34, Rigid2::identity());
        let tight = ConsistencyConfig {
            tolerance_m: 1e-9,
            tolerance_per_m: 0.0,
            tolerance_rad: 1e-9,
            tolerance_rad_per_m: 0.0,
            ..ConsistencyConfig::default()
        };
        assert!(consistent_pair(&a, &b, &nodes, &travelled, &tight));
    }

    #[test]
    fn an_aliased_closure_is_rejected_and_the_correct_ones_kept() {
        let nodes = corridor_two_passes();
        // Three correct closures (2 cm, 0.5° of measurement error) and one aliased by a door
        // spacing: node 10's scan matched to the place 2 m further along the corridor.
        let small = Rigid2::from_xy_yaw(0.02, -0.01, 0.01);
        let closures = [
            closure(&nodes, 5, 36, small),
            closure(&nodes, 7, 34, small.inverse()),
            closure(&nodes, 10, 31, Rigid2::from_xy_yaw(2.0, 0.0, 0.0)),
            closure(&nodes, 12, 29, small),
        ];
        let kept = consistent_subset(&closures, &nodes, &ConsistencyConfig::default());
        assert_eq!(kept, vec![true, true, false, true]);
        // The same closures with the check off: all kept.
        let off = ConsistencyConfig {
            enabled: false,
            ..ConsistencyConfig::default()
        };
        assert_eq!(consistent_subset(&closures, &nodes, &off), vec![true; 4]);
    }

    #[test]
    fn closures_of_different_loops_do_not_conflict() {
        // Two closures 15 m apart along the trajectory, one of them 0.6 m off: the drift the
        // tolerance allows over 2 × 15 m (1.8 m) covers it, so neither is rejected for the other.
        let nodes = corridor_two_passes();
        let closures = [
            closure(&nodes, 2, 39, Rigid2::identity()),
            closure(&nodes, 17, 24, Rigid2::from_xy_yaw(0.6, 0.0, 0.0)),
        ];
        let kept = consistent_subset(&closures, &nodes, &ConsistencyConfig::default());
        assert_eq!(kept, vec![true, true]);
    }

    #[test]
    fn a_wide_closure_needs_a_second_view_of_its_loop() {
        let nodes = corridor_two_passes();
        let wide = |older, newer| ClosureMeasurement {
            wide: true,
            ..closure(&nodes, older, newer, Rigid2::identity())
        };
        let config = ConsistencyConfig::default();
        // Alone (the other closure 30 m of segments away): dropped.
        let lonely = [wide(5, 36), closure(&nodes, 20, 21, Rigid2::identity())];
        assert_eq!(
            consistent_subset(&lonely, &nodes, &config),
            vec![false, true]
        );
        // With a second closure 4 m of segments away that agrees: kept.
        let supported = [wide(5, 36), closure(&nodes, 7, 34, Rigid2::identity())];
        assert_eq!(
            consistent_subset(&supported, &nodes, &config),
            vec![true, true]
        );
    }
}
