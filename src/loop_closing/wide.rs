//! Wide candidates (2D): two views of a place that the estimate has drifted metres apart, or
//! turned by tens of degrees, lie outside ICP's basin from the prior. A correlative search
//! (branch and bound over the older place's likelihood field, [`crate::matching::correlative`])
//! over the candidate's whole search radius and `wide_window_rad` finds the seed; ICP and the
//! usual gate then decide. A wide window invites aliasing: a seed is kept only when no pose a
//! metre or more away fits nearly as well (`wide_max_runner_up_ratio`, the ratio test), and
//! the pairwise consistency check guards the rest.

use super::candidates::Candidate;
use super::config::VerificationConfig;
use crate::geometry::{Point, Rigid};
use crate::matching::correlative::{self, CorrelativeParams};

/// Scan points beyond this range (m) from the newer place are not scored: they bound the
/// field, and far points of a submap carry its drift.
const MAX_RANGE_M: f64 = 15.0;

/// Bound levels of the search: blocks of 4, 8, 16 and 32 cells (0.4-3.2 m at 0.1 m), so a
/// window of up to ±4 m starts from 3 × 3 blocks per angle rather than 21 × 21.
const WIDE_BOUND_LEVELS: usize = 4;

/// The search's parameters for `candidate`: its radius in translation, the configured
/// rotation window and cell, no preference for the prior (the prior is what drifted).
fn search_params(candidate: &Candidate, verification: &VerificationConfig) -> CorrelativeParams {
    CorrelativeParams {
        window_m: candidate.radius_m,
        window_rad: verification.wide_window_rad,
        angular_step_rad: verification.wide_angular_step_rad,
        cell_m: verification.wide_cell_m,
        coarse_cells: 4,
        bound_levels: WIDE_BOUND_LEVELS,
        sigma_m: verification.wide_cell_m,
        max_range_m: MAX_RANGE_M,
        prior_penalty: 0.0,
        ..CorrelativeParams::default()
    }
}

/// A wide candidate's search: the best pose of the newer place's points on the older place's
/// field, kept to test later whether another pose fits nearly as well.
pub struct WideSearch {
    field: correlative::LikelihoodField,
    source_points: Vec<[f64; 2]>,
    centre: correlative::Pose2,
    params: CorrelativeParams,
    best: correlative::CorrelativeMatch,
}

impl WideSearch {
    /// The seed `T_older_newer` for ICP.
    pub fn seed<const D: usize>(&self) -> Rigid<D> {
        correlative::rigid_of(&self.best.pose)
    }

    /// The ratio test: false when some pose of the window a metre or more from the best one
    /// scores at least `max_ratio` of the best score (always true at `max_ratio` ≥ 1).
    pub fn is_unique(&self, max_ratio: f64) -> bool {
        max_ratio >= 1.0
            || !correlative::scores_elsewhere(
                &self.field,
                &self.source_points,
                &self.centre,
                &self.params,
                ([self.best.pose.x, self.best.pose.y], RUNNER_UP_EXCLUSION_M),
                max_ratio * self.best.score,
            )
    }
}

/// The search for the seed of `source` (newer place, its frame) on the field of `target`
/// (older place, its frame) within the candidate's window around `prior`. None in 3D or
/// without points in range.
pub fn wide_search<const D: usize>(
    source: &[Point<D>],
    target: &[Point<D>],
    prior: &Rigid<D>,
    candidate: &Candidate,
    verification: &VerificationConfig,
) -> Option<WideSearch> {
    if D != 2 {
        return None;
    }
    let params = search_params(candidate, verification);
    let source_points = correlative::planar_points(source);
    let floor = verification.wide_min_score;
    let (field, best) = correlative::search_around(target, &source_points, prior, &params, floor);
    Some(WideSearch {
        field,
        centre: correlative::pose2_of(prior),
        best: best?,
        source_points,
        params,
    })
}

/// The seed alone ([`wide_search`]), for the tests.
#[cfg(test)]
fn wide_seed<const D: usize>(
    source: &[Point<D>],
    target: &[Point<D>],
    prior: &Rigid<D>,
    candidate: &Candidate,
    verification: &VerificationConfig,
) -> Option<Rigid<D>> {
    let search = wide_search(source, target, prior, candidate, verification)?;
    search
        .is_unique(verification.wide_max_runner_up_ratio)
        .then(|| search.seed())
}

/// A runner-up pose must lie this far (m) from the best one: nearer, it is the same peak.
const RUNNER_UP_EXCLUSION_M: f64 = 1.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Rigid2;
    use crate::geometry::l_shaped_room;
    use crate::loop_closing::CandidateKind;
    use crate::loop_closing::config::GateConfig;
    use crate::loop_closing::verify;
    use crate::matching::KdTarget;
    use nalgebra::Vector2;

    /// A proximity candidate 3 m apart with a 3.5 m search radius (a wide one).
    fn candidate_3_5_m() -> Candidate {
        Candidate {
            older: 0,
            newer: 100,
            distance_m: 3.0,
            radius_m: 3.5,
            kind: CandidateKind::Proximity,
        }
    }

    #[test]
    fn a_place_drifted_three_metres_and_twenty_degrees_is_found_and_verified() {
        // Truth: the newer view is the older one (identity). The drifted estimate puts it
        // 2.4 m and 1.8 m off and turned by 0.35 rad: ICP from there fails the gate.
        let target_points = l_shaped_room();
        let t_true = Rigid2::identity();
        let source: Vec<Point<2>> = l_shaped_room();
        let prior = Rigid2::from_xy_yaw(2.4, -1.8, 0.35);
        let candidate = candidate_3_5_m();
        let verification = VerificationConfig::default();
        let gate = GateConfig::default();
        let target = KdTarget::new(target_points.clone());
        let from_prior = verify(&source, &target, &prior, &verification, &gate);
        assert!(!from_prior.accepted, "{from_prior:?}");
        let seed = wide_seed(&source, &target_points, &prior, &candidate, &verification)
            .expect("points in range");
        let off = t_true.between(&seed);
        assert!(off.translation.norm() <= 0.15, "{seed:?}");
        assert!(off.rotation_angle() <= 0.03, "{seed:?}");
        let refined = verify(&source, &target, &seed, &verification, &gate);
        assert!(refined.accepted, "{refined:?}");
        let error = t_true.between(&refined.t_older_newer);
        assert!(error.translation.norm() < 0.01, "{error:?}");
        assert!(error.rotation_angle() < 0.005, "{error:?}");
    }

    /// A corridor 2 m wide with a pillar every 2 m on one wall: every 2 m along it, the view
    /// is the same.
    fn corridor_with_pillars(half_length_m: f64) -> Vec<Point<2>> {
        let mut points = Vec::new();
        let n = (2.0 * half_length_m / 0.02) as usize;
        for i in 0..=n {
            let x = -half_length_m + i as f64 * 0.02;
            points.push(Vector2::new(x, -1.0));
            // The pillars stand 0.3 m out from the upper wall, 0.4 m long.
            let y = if (x.rem_euclid(2.0) - 1.0).abs() < 0.2 {
                0.7
            } else {
                1.0
            };
            points.push(Vector2::new(x, y));
        }
        points
    }

    #[test]
    fn a_unique_place_passes_the_ratio_test_and_a_periodic_one_fails_it() {
        let candidate = candidate_3_5_m();
        let ratio_test = VerificationConfig {
            wide_max_runner_up_ratio: 0.8,
            ..VerificationConfig::default()
        };
        let off = VerificationConfig {
            wide_max_runner_up_ratio: 1.0,
            ..ratio_test
        };
        let prior = Rigid2::from_xy_yaw(1.3, 0.2, 0.1);
        // The L-shaped room fits one pose only.
        let room = l_shaped_room();
        let seed = wide_seed(&room, &room, &prior, &candidate, &ratio_test).expect("unique");
        assert!(seed.translation.norm() <= 0.15, "{seed:?}");
        // The newer view is the middle 12 m of the corridor; the older place is 40 m of it.
        let corridor = corridor_with_pillars(20.0);
        let view: Vec<Point<2>> = corridor_with_pillars(6.0);
        assert!(wide_seed(&view, &corridor, &prior, &candidate, &ratio_test).is_none());
        // Without the test, the search returns one of the aliased poses, 2 m apart.
        let aliased = wide_seed(&view, &corridor, &prior, &candidate, &off).expect("a seed");
        let along = aliased.translation.x;
        assert!(
            (along / 2.0 - (along / 2.0).round()).abs() < 0.1,
            "{aliased:?}"
        );
        assert!(aliased.translation.y.abs() < 0.15, "{aliased:?}");
    }

    #[test]
    fn three_dimensional_places_get_no_seed() {
        let p = [crate::geometry::Point::<3>::zeros(); 20];
        let candidate = Candidate {
            older: 0,
            newer: 1,
            distance_m: 3.0,
            radius_m: 3.5,
            kind: CandidateKind::Proximity,
        };
        let seed = wide_seed(
            &p,
            &p,
            &Rigid::<3>::identity(),
            &candidate,
            &VerificationConfig::default(),
        );
        assert!(seed.is_none());
    }
}
