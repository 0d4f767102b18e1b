//! Scan-to-local-map registration (the KISS-ICP loop), generic over the dimension: predict,
//! align the downsampled scan to a voxel map of recent scans with an adaptive gate, reject
//! implausible results in favour of the prediction, and grow the map at keyframes.

use crate::geometry::{Point, Rigid};
use crate::matching::adaptive::AdaptiveThreshold;
use crate::matching::correlative::{self, pose2_of, yaw_rotation};
use crate::matching::degeneracy;
use crate::matching::grid::GridTooLarge;
use crate::matching::icp::{
    IcpParams, IcpResult, NearestNeighbours, TranslationPrior, align_with_prior,
    align_with_prior_normals,
};
use crate::matching::local_map::{LocalMap, LocalMapIndex};
pub use crate::matching::params::ScanToMapParams;
use crate::matching::voxel::VoxelDownsampler;

/// The outcome of registering one scan.
#[derive(Clone, Copy, Debug)]
pub struct Registered<const D: usize> {
    /// `T_world_sensor` chosen for the scan.
    pub pose: Rigid<D>,
    /// The ICP run, when one was done (not for the very first scan).
    pub icp: Option<IcpResult<D>>,
    /// True when the ICP result was implausible and the prediction was kept instead.
    pub fallback: bool,
    /// The correlative search ran for this scan ...
    pub searched: bool,
    /// ... and the fit from its pose was chosen.
    pub seeded_by_search: bool,
}

pub struct ScanToMap<const D: usize> {
    params: ScanToMapParams,
    /// The voxel map of recent keyframes and the neighbour search over it.
    local_map: LocalMap<D>,
    threshold: AdaptiveThreshold,
    last_keyframe: Option<Rigid<D>>,
    last_registered: Option<Rigid<D>>,
    /// Reused per scan so the loop does not allocate hash tables and point buffers.
    downsampler: VoxelDownsampler<D>,
    source_buffer: Vec<Point<D>>,
    /// Unit surface normals of the current ICP source, one per point (zero: none), when
    /// `[matching.icp] point_to_line` (2D).
    source_normals: Vec<nalgebra::SVector<f64, D>>,
    insert_buffer: Vec<Point<D>>,
}

impl<const D: usize> ScanToMap<D> {
    pub fn new(params: ScanToMapParams) -> Self {
        let gate = &params.gate;
        Self {
            params,
            local_map: LocalMap::new(&params),
            threshold: AdaptiveThreshold::new(
                gate.initial_threshold_m,
                gate.min_motion_m,
                gate.max_range_m,
                gate.min_threshold_m,
            )
            .with_max_threshold(gate.max_threshold_m),
            last_keyframe: None,
            last_registered: None,
            downsampler: VoxelDownsampler::default(),
            source_buffer: Vec::new(),
            source_normals: Vec::new(),
            insert_buffer: Vec::new(),
        }
    }

    /// The same matcher with its dense grid (if it uses one) bounded to `max_cells` cells.
    pub fn with_max_grid_cells(mut self, max_cells: usize) -> Self {
        self.local_map = self.local_map.with_max_grid_cells(max_cells);
        self
    }

    pub fn params(&self) -> &ScanToMapParams {
        &self.params
    }

    /// Refuses `scan_sensor` predicted at `predicted` when the local map could not hold it
    /// within its bound (only the dense grid has one); call before [`ScanToMap::register`].
    pub fn reserve_for_scan(
        &mut self,
        scan_sensor: &[Point<D>],
        predicted: &Rigid<D>,
    ) -> Result<(), GridTooLarge> {
        let max_correction_m = self.params.plausibility.max_correction_m;
        self.local_map
            .reserve_for_scan(scan_sensor, predicted, max_correction_m)
    }

    /// Registers `scan_sensor` (points in the sensor frame) given the predicted
    /// `T_world_sensor`; returns the chosen pose and updates the map.
    pub fn register(&mut self, scan_sensor: &[Point<D>], predicted: &Rigid<D>) -> Registered<D> {
        let registration = &self.params.registration;
        if let Some(moved) = self.moved_since_last(predicted)
            && moved.translation.norm() < registration.min_translation_m
            && moved.rotation_angle() < registration.min_rotation_rad
        {
            return Registered {
                pose: *predicted,
                icp: None,
                fallback: false,
                searched: false,
                seeded_by_search: false,
            };
        }
        let mut source = std::mem::take(&mut self.source_buffer);
        let mut insert = std::mem::take(&mut self.insert_buffer);
        let voxels = self.params.voxels;
        let insert_voxel_m = voxels.insert_voxel_m();
        if voxels.two_stage_downsampling {
            self.downsampler
                .downsample_into(scan_sensor, insert_voxel_m, &mut insert);
            self.downsampler
                .downsample_into(&insert, voxels.scan_voxel_m, &mut source);
        } else {
            self.downsampler
                .downsample_into(scan_sensor, voxels.scan_voxel_m, &mut source);
        }
        self.source_normals.clear();
        if D == 2 && self.params.icp.point_to_line {
            self.source_normals
                .extend(degeneracy::beam_normals(&source));
        }
        let first_scan = Registered {
            pose: *predicted,
            icp: None,
            fallback: false,
            searched: false,
            seeded_by_search: false,
        };
        // The dense grid answers within the gate only, exactly what ICP keeps.
        self.local_map.set_gate_m(self.threshold.threshold_m());
        let registered = self
            .align_to_local_map(&source, predicted)
            .unwrap_or(first_scan);
        // A scan that fell back to the prediction is not trusted enough to shape the map,
        // unless it fell back only for want of map under it (see `unmatched_scans_join_map`).
        let joins = !registered.fallback
            || (self.params.plausibility.unmatched_scans_join_map
                && self.sees_new_ground(&registered, predicted));
        if joins && self.is_keyframe(&registered.pose) {
            if !voxels.two_stage_downsampling {
                self.downsampler
                    .downsample_into(scan_sensor, insert_voxel_m, &mut insert);
            }
            self.add_to_map(&insert, &registered.pose);
        }
        self.source_buffer = source;
        self.insert_buffer = insert;
        self.last_registered = Some(registered.pose);
        registered
    }

    /// A fallback for want of inliers alone: ICP found too little of the map to hold on to,
    /// yet did not pull the scan beyond the plausibility bounds of the prediction.
    fn sees_new_ground(&self, registered: &Registered<D>, predicted: &Rigid<D>) -> bool {
        let bounds = &self.params.plausibility;
        registered.icp.as_ref().is_some_and(|r| {
            r.inlier_fraction < bounds.min_inlier_fraction
                && corrects_within(
                    predicted,
                    r,
                    bounds.max_correction_m,
                    bounds.max_correction_rad,
                )
        })
    }

    /// How many points the last registered scan had after downsampling (the ICP source).
    pub fn last_source_len(&self) -> usize {
        self.source_buffer.len()
    }

    /// [`ScanToMap::align_to_map`] against the local map's target; None while it is empty.
    fn align_to_local_map(
        &self,
        source: &[Point<D>],
        predicted: &Rigid<D>,
    ) -> Option<Registered<D>> {
        match &self.local_map {
            LocalMap::KdTree(index) => self.align_to_index(source, index, predicted),
            LocalMap::VoxelNeighbourhood(index) => self.align_to_index(source, index, predicted),
            LocalMap::DenseGrid(index) => self.align_to_index(source, index, predicted),
        }
    }

    fn align_to_index<I: LocalMapIndex<D>>(
        &self,
        source: &[Point<D>],
        index: &I,
        predicted: &Rigid<D>,
    ) -> Option<Registered<D>> {
        let target = index.target()?;
        Some(self.align_to_map(source, target, predicted))
    }

    fn align_to_map<T: NearestNeighbours<D> + Sync>(
        &self,
        source: &[Point<D>],
        target: &T,
        predicted: &Rigid<D>,
    ) -> Registered<D> {
        let icp_params = IcpParams {
            max_correspondence_m: self.threshold.threshold_m(),
            ..self.params.icp
        };
        let prior = TranslationPrior {
            position: predicted.translation,
            weight: self.translation_prior_weight(predicted),
        };
        let mut result = self.align_from(source, target, predicted, &prior, &icp_params);
        if result.inlier_fraction < self.params.retry.inlier_fraction {
            result = self.retry_yaw_seeds(source, target, predicted, &prior, &icp_params, result);
        }
        let limits = &self.params.plausibility;
        let (max_m, max_rad) = (limits.max_correction_m, limits.max_correction_rad);
        let mut plausible = self.is_plausible(predicted, &result, max_m, max_rad);
        let c = &self.params.correlative;
        let (mut searched, mut seeded_by_search) = (false, false);
        if D == 2 && c.enabled {
            let doubted = !plausible
                || result.inlier_fraction < c.trigger_inlier_fraction
                || self.moved_far(predicted);
            searched = doubted;
            if doubted
                && let Some(better) = self.correlative_candidate(
                    source,
                    target,
                    predicted,
                    &icp_params,
                    &result,
                    plausible,
                )
            {
                result = better;
                // Checked against the search's pose, which lies in the window.
                plausible = true;
                seeded_by_search = true;
            }
        }
        Registered {
            pose: if plausible {
                result.transform
            } else {
                *predicted
            },
            icp: Some(result),
            fallback: !plausible,
            searched,
            seeded_by_search,
        }
    }

    /// Enough inliers, and no farther from the prediction than allowed.
    fn is_plausible(
        &self,
        predicted: &Rigid<D>,
        result: &IcpResult<D>,
        allowed_m: f64,
        allowed_rad: f64,
    ) -> bool {
        result.inlier_fraction >= self.params.plausibility.min_inlier_fraction
            && corrects_within(predicted, result, allowed_m, allowed_rad)
    }

    /// The motion from the last registered scan to `predicted` (None before the first).
    fn moved_since_last(&self, predicted: &Rigid<D>) -> Option<Rigid<D>> {
        self.last_registered.map(|last| last.between(predicted))
    }

    /// The prediction's weight as an ICP pair, for the step from the last registered scan.
    fn translation_prior_weight(&self, predicted: &Rigid<D>) -> f64 {
        let step_m = self
            .moved_since_last(predicted)
            .map_or(0.0, |moved| moved.translation.norm());
        self.params.registration.translation_prior_weight_at(step_m)
    }

    /// True when the prediction moved at least the correlative trigger since the last
    /// registered scan (a trigger of 0 is off).
    fn moved_far(&self, predicted: &Rigid<D>) -> bool {
        let c = &self.params.correlative;
        self.moved_since_last(predicted).is_some_and(|moved| {
            (c.trigger_translation_m > 0.0 && moved.translation.norm() >= c.trigger_translation_m)
                || (c.trigger_rotation_rad > 0.0
                    && moved.rotation_angle() >= c.trigger_rotation_rad)
        })
    }

    /// ICP from the correlative search's best pose, with the translation prior moved there:
    /// the search found the odometry off, so the prediction no longer anchors the fit. The
    /// result replaces `current` (the fit from the prediction) when it is plausible about the
    /// search's pose and `current` is not, or when it fits the likelihood field better by
    /// `min_score_gain`; None otherwise.
    fn correlative_candidate<T: NearestNeighbours<D> + Sync>(
        &self,
        source: &[Point<D>],
        target: &T,
        predicted: &Rigid<D>,
        icp_params: &IcpParams,
        current: &IcpResult<D>,
        current_plausible: bool,
    ) -> Option<IcpResult<D>> {
        let c = &self.params.correlative;
        let points = correlative::planar_points(source);
        let map = self.local_map.field_points();
        // No floor: `min_score` applies to the ICP result from the seed, not to the seed.
        let (field, seed) =
            correlative::search_around(&map, &points, predicted, c, f64::NEG_INFINITY);
        let seed: Rigid<D> = correlative::rigid_of(&seed?.pose);
        let prior = TranslationPrior {
            position: seed.translation,
            weight: self.translation_prior_weight(predicted),
        };
        let candidate = self.align_from(source, target, &seed, &prior, icp_params);
        let limits = &self.params.plausibility;
        let (max_m, max_rad) = (limits.max_correction_m, limits.max_correction_rad);
        if !self.is_plausible(&seed, &candidate, max_m, max_rad) {
            return None;
        }
        let score = |r: &IcpResult<D>| field.score(&points, &pose2_of(&r.transform));
        let gain = score(&candidate) - score(current);
        (score(&candidate) >= c.min_score && (!current_plausible || gain > c.min_score_gain))
            .then_some(candidate)
    }

    /// ICP again from seeds turned by ±k·`retry.yaw_step_rad` (and, with `retry.gate_m`
    /// below the adaptive gate, from the prediction), all under the retry gate; the fit
    /// with the most inliers.
    fn retry_yaw_seeds<T: NearestNeighbours<D> + Sync>(
        &self,
        source: &[Point<D>],
        target: &T,
        predicted: &Rigid<D>,
        prior: &TranslationPrior<D>,
        icp_params: &IcpParams,
        mut result: IcpResult<D>,
    ) -> IcpResult<D> {
        let retry = &self.params.retry;
        let adaptive_gate_m = icp_params.max_correspondence_m;
        let retry_params = IcpParams {
            max_correspondence_m: if retry.gate_m > 0.0 {
                adaptive_gate_m.min(retry.gate_m)
            } else {
                adaptive_gate_m
            },
            ..*icp_params
        };
        // Where the cap binds, the prediction itself is fitted again under it.
        if retry_params.max_correspondence_m < adaptive_gate_m {
            let candidate = self.align_from(source, target, predicted, prior, &retry_params);
            if candidate.inlier_fraction > result.inlier_fraction {
                result = candidate;
            }
        }
        let from_yaw = |k: usize, sign: f64| {
            let seed = predicted.compose(&yaw_rotation(sign * k as f64 * retry.yaw_step_rad));
            self.align_from(source, target, &seed, prior, &retry_params)
        };
        // Greedy: ±1 step first; exhaustive: every step on both sides.
        let both_sides_steps = if retry.greedy { 1 } else { retry.yaw_steps };
        let mut improving_sign = None;
        for k in 1..=both_sides_steps.min(retry.yaw_steps) {
            for sign in [-1.0, 1.0] {
                let candidate = from_yaw(k, sign);
                if candidate.inlier_fraction > result.inlier_fraction {
                    result = candidate;
                    improving_sign = Some(sign);
                }
            }
        }
        let Some(sign) = improving_sign.filter(|_| retry.greedy) else {
            return result;
        };
        // Greedy: on along the side that improved, while it keeps improving.
        for k in 2..=retry.yaw_steps {
            let candidate = from_yaw(k, sign);
            if candidate.inlier_fraction <= result.inlier_fraction {
                break;
            }
            result = candidate;
        }
        result
    }

    /// ICP from `seed` with the adaptive gate, then under the narrower gates of
    /// `refine_gate_ratio` and the optional narrow refinement.
    fn align_from<T: NearestNeighbours<D> + Sync>(
        &self,
        source: &[Point<D>],
        target: &T,
        seed: &Rigid<D>,
        prior: &TranslationPrior<D>,
        icp_params: &IcpParams,
    ) -> IcpResult<D> {
        let result = self.align_sparse_first(source, target, seed, prior, icp_params);
        let registration = &self.params.registration;
        let refine_threshold_m = registration.refine_threshold_m;
        if refine_threshold_m <= 0.0 || refine_threshold_m >= icp_params.max_correspondence_m {
            return result;
        }
        let narrower = registration
            .intermediate_gates_m(icp_params.max_correspondence_m)
            .chain(std::iter::once(refine_threshold_m));
        narrower.fold(result, |result, gate_m| {
            let params = IcpParams {
                max_correspondence_m: gate_m,
                ..*icp_params
            };
            let refined = align_with_prior_normals(
                source,
                self.normals(),
                target,
                &result.transform,
                Some(prior),
                &params,
            );
            IcpResult {
                iterations: result.iterations + refined.iterations,
                ..refined
            }
        })
    }

    /// ICP on every `registration.sparse_stage_stride`-th source point first, then on all of them from
    /// there: when the seed is far off (the first frames, before the velocity is known), the
    /// long slide to the basin is paid on a fraction of the points.
    fn align_sparse_first<T: NearestNeighbours<D> + Sync>(
        &self,
        source: &[Point<D>],
        target: &T,
        seed: &Rigid<D>,
        prior: &TranslationPrior<D>,
        icp_params: &IcpParams,
    ) -> IcpResult<D> {
        let stride = self.params.registration.sparse_stage_stride;
        if stride <= 1 || source.len() < 64 * stride {
            return align_with_prior_normals(
                source,
                self.normals(),
                target,
                seed,
                Some(prior),
                icp_params,
            );
        }
        let sparse: Vec<Point<D>> = source.iter().step_by(stride).copied().collect();
        let coarse = align_with_prior(&sparse, target, seed, Some(prior), icp_params);
        let full = align_with_prior_normals(
            source,
            self.normals(),
            target,
            &coarse.transform,
            Some(prior),
            icp_params,
        );
        IcpResult {
            iterations: coarse.iterations + full.iterations,
            ..full
        }
    }

    /// The current source's normals, if computed (`point_to_line`). Only the whole source
    /// (never a sparse subset) is passed with them, and [`align_with_prior_normals`] ignores
    /// normals of another length.
    fn normals(&self) -> Option<&[nalgebra::SVector<f64, D>]> {
        (!self.source_normals.is_empty()).then_some(self.source_normals.as_slice())
    }

    /// Feeds the adaptive gate with how far the prediction was off (call once per scan, after
    /// [`ScanToMap::register`], with the prediction and the chosen pose).
    pub fn update_threshold(&mut self, predicted: &Rigid<D>, chosen: &Rigid<D>) {
        self.threshold.update(&predicted.between(chosen));
    }

    fn is_keyframe(&self, pose: &Rigid<D>) -> bool {
        match &self.last_keyframe {
            None => true,
            Some(last) => {
                let moved = last.between(pose);
                moved.translation.norm() >= self.params.keyframes.translation_m
                    || moved.rotation_angle() >= self.params.keyframes.rotation_rad
            }
        }
    }

    /// Adds the (already downsampled) scan at `pose` to the local map, whose index does its
    /// own upkeep.
    fn add_to_map(&mut self, insert_sensor: &[Point<D>], pose: &Rigid<D>) {
        let points_world = pose.transform_points(insert_sensor);
        self.last_keyframe = Some(*pose);
        self.local_map
            .insert_keyframe(&points_world, &pose.translation);
    }

    /// The current gate (m).
    pub fn threshold_m(&self) -> f64 {
        self.threshold.threshold_m()
    }

    pub fn map_points(&self) -> Vec<Point<D>> {
        self.local_map.map_points()
    }
}

/// The result moved the scan no farther than `allowed_m` / `allowed_rad` from `predicted`.
fn corrects_within<const D: usize>(
    predicted: &Rigid<D>,
    result: &IcpResult<D>,
    allowed_m: f64,
    allowed_rad: f64,
) -> bool {
    let correction = predicted.between(&result.transform);
    correction.translation.norm() <= allowed_m && correction.rotation_angle() <= allowed_rad
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::matching::correlative::{Pose2, rigid_of};

    /// A 6 m × 4 m room with a box in it, as points every 2 cm (world frame).
    fn room() -> Vec<Point<2>> {
        walls(&[
            ([0.0, 0.0], [6.0, 0.0]),
            ([6.0, 0.0], [6.0, 4.0]),
            ([6.0, 4.0], [0.0, 4.0]),
            ([0.0, 4.0], [0.0, 0.0]),
            ([2.0, 1.0], [2.8, 1.0]),
            ([2.8, 1.0], [2.8, 1.5]),
        ])
    }

    /// Wall points every 2 cm along each segment (a, b).
    fn walls(segments: &[([f64; 2], [f64; 2])]) -> Vec<Point<2>> {
        segments.iter().flat_map(|&(a, b)| wall(a, b)).collect()
    }

    /// The defaults with the correlative search also triggered by poor fits (under 60 %
    /// inliers), not only by implausible ones.
    fn with_search() -> ScanToMapParams {
        let mut params = ScanToMapParams::default();
        params.correlative.trigger_inlier_fraction = 0.6;
        params
    }

    fn pose(x: f64, y: f64, yaw: f64) -> Rigid<2> {
        rigid_of(&Pose2 { x, y, yaw })
    }

    /// The room in the frame of a sensor at `at`.
    fn scan_at(at: &Rigid<2>) -> Vec<Point<2>> {
        seen_from(&room(), at)
    }

    /// `world` points in the frame of a sensor at `at`.
    fn seen_from(world: &[Point<2>], at: &Rigid<2>) -> Vec<Point<2>> {
        let inv = at.inverse();
        world.iter().map(|p| inv.transform_point(p)).collect()
    }

    /// Registers the room from (3, 2, 0), then from `truth` with the prediction `predicted`.
    fn second_scan(
        params: ScanToMapParams,
        truth: &Rigid<2>,
        predicted: &Rigid<2>,
    ) -> Registered<2> {
        let mut matcher = ScanToMap::<2>::new(params);
        let first = pose(3.0, 2.0, 0.0);
        matcher.register(&scan_at(&first), &first);
        matcher.register(&scan_at(truth), predicted)
    }

    #[test]
    fn correlative_seed_recovers_a_prediction_off_by_half_a_metre_and_fifteen_degrees() {
        let truth = pose(3.4, 2.3, 0.1);
        let predicted = truth.compose(&pose(-0.45, 0.35, -0.26));
        let r = second_scan(with_search(), &truth, &predicted);
        let error = truth.between(&r.pose);
        assert!(!r.fallback, "{r:?}");
        assert!(error.translation.norm() < 0.02, "{error:?}");
        assert!(error.rotation_angle() < 0.01, "{error:?}");
    }

    #[test]
    fn by_default_the_search_rescues_a_fit_that_would_fall_back() {
        // A metre and 17° off: the fit from the prediction is implausible, so without the
        // search the scan falls back to the prediction.
        let truth = pose(3.4, 2.3, 0.1);
        let predicted = truth.compose(&pose(-0.7, 0.6, -0.3));
        let params = ScanToMapParams::default();
        let mut off = params;
        off.correlative.enabled = false;
        assert!(second_scan(off, &truth, &predicted).fallback);
        let r = second_scan(params, &truth, &predicted);
        assert!(r.searched && r.seeded_by_search && !r.fallback, "{r:?}");
        let error = truth.between(&r.pose);
        assert!(error.translation.norm() < 0.02, "{error:?}");
        assert!(error.rotation_angle() < 0.01, "{error:?}");
    }

    #[test]
    fn point_to_line_registers_a_room_scan_from_an_offset_prediction() {
        let truth = pose(3.4, 2.3, 0.1);
        let predicted = truth.compose(&pose(0.08, -0.06, 0.03));
        let mut params = ScanToMapParams::default();
        params.icp.point_to_line = true;
        let line = second_scan(params, &truth, &predicted);
        let error = truth.between(&line.pose);
        assert!(!line.fallback, "{line:?}");
        assert!(error.translation.norm() < 0.01, "{error:?}");
        assert!(error.rotation_angle() < 0.005, "{error:?}");
        // The option reaches the fit: point-to-point ends elsewhere.
        let point = second_scan(ScanToMapParams::default(), &truth, &predicted);
        assert_ne!(line.pose, point.pose);
    }

    #[test]
    fn correlative_search_leaves_a_good_prediction_alone() {
        let truth = pose(3.4, 2.3, 0.1);
        let params = with_search();
        let with = second_scan(params, &truth, &truth);
        let mut off = params;
        off.correlative.enabled = false;
        let without = second_scan(off, &truth, &truth);
        assert!(!with.fallback);
        assert_eq!(with.pose, without.pose);
        let error = truth.between(&with.pose);
        assert!(error.translation.norm() < 0.01, "{error:?}");
        assert!(error.rotation_angle() < 0.005, "{error:?}");
    }

    /// Wall points every 2 cm from a to b.
    fn wall(a: [f64; 2], b: [f64; 2]) -> Vec<Point<2>> {
        crate::geometry::points_along(a, b, 0.02)
    }

    /// A corridor 2 m wide seen from the origin up to `reach_m` ahead (sensor = world frame).
    fn corridor(reach_m: f64) -> Vec<Point<2>> {
        let mut points = wall([0.0, -1.0], [reach_m, -1.0]);
        points.extend(wall([0.0, 1.0], [reach_m, 1.0]));
        points.extend(wall([reach_m, -1.0], [reach_m, 1.0]));
        points
    }

    /// The map holds 2 m of corridor; the next scan sees 12 m (five sixths of it new ground),
    /// so ICP keeps too few inliers and that scan falls back. Whether it joins the map decides
    /// the scan after it, which sees the same 12 m: registered against it, or lost as well.
    fn after_new_ground(join: bool) -> (Registered<2>, Registered<2>) {
        let mut params = ScanToMapParams::default();
        params.plausibility.unmatched_scans_join_map = join;
        params.keyframes.translation_m = 0.0;
        params.keyframes.rotation_rad = 0.0;
        params.registration.min_translation_m = 0.0;
        params.registration.min_rotation_rad = 0.0;
        let mut matcher = ScanToMap::<2>::new(params);
        let at = Rigid::<2>::identity();
        matcher.register(&corridor(2.0), &at);
        let new_ground = matcher.register(&corridor(12.0), &at);
        (new_ground, matcher.register(&corridor(12.0), &at))
    }

    #[test]
    fn a_scan_of_new_ground_joins_the_map_so_the_next_one_registers() {
        let (new_ground, next) = after_new_ground(true);
        assert!(new_ground.fallback, "{new_ground:?}");
        let icp = new_ground.icp.expect("registered");
        assert!(icp.inlier_fraction < 0.3, "{icp:?}");
        assert!(!next.fallback, "{next:?}");
        assert!(next.icp.expect("registered").inlier_fraction > 0.9);
        let (_, lost) = after_new_ground(false);
        assert!(lost.fallback, "{lost:?}");
    }

    /// A corridor 2 m wide and 12 m long whose walls only a door recess (0.2 m deep, 1 m
    /// wide) breaks: the scan measures the position along it by the recess's two jambs alone.
    fn corridor_with_a_door() -> Vec<Point<2>> {
        walls(&[
            ([0.0, -1.0], [12.0, -1.0]),
            ([0.0, 1.0], [5.0, 1.0]),
            ([5.0, 1.0], [5.0, 1.2]),
            ([5.0, 1.2], [6.0, 1.2]),
            ([6.0, 1.2], [6.0, 1.0]),
            ([6.0, 1.0], [12.0, 1.0]),
        ])
    }

    /// The error (m) along the corridor of the second of two scans 1 m apart, predicted 2 %
    /// short (as odometry with a distance-scale error would), with the prior's weight halving
    /// at `half_weight_m`. The weight is 100 pairs so that its pull shows against the
    /// noise-free jambs' hundreds of points.
    fn along_error_after_a_short_prediction(half_weight_m: f64) -> f64 {
        let mut params = ScanToMapParams::default();
        params.registration.translation_prior_weight = 100.0;
        params.registration.translation_prior_half_weight_m = half_weight_m;
        let mut matcher = ScanToMap::<2>::new(params);
        let corridor = corridor_with_a_door();
        let (first, truth) = (pose(4.0, 0.0, 0.0), pose(5.0, 0.0, 0.0));
        matcher.register(&seen_from(&corridor, &first), &first);
        let r = matcher.register(&seen_from(&corridor, &truth), &pose(4.98, 0.0, 0.0));
        assert!(!r.fallback, "{r:?}");
        r.pose.translation.x - truth.translation.x
    }

    /// With a constant weight the prediction holds the fit short of the truth along the
    /// corridor; weighted by the step (1 m, 3.3 d½ for d½ = 0.3 m: a twelfth of the weight)
    /// the jambs place it.
    #[test]
    fn a_long_steps_short_prediction_pulls_the_fit_less() {
        let constant = along_error_after_a_short_prediction(0.0);
        let by_step = along_error_after_a_short_prediction(0.3);
        assert!(constant < -0.005, "{constant}");
        assert!(
            by_step.abs() < 0.3 * constant.abs(),
            "{by_step} vs {constant}"
        );
    }

    /// The error (m, rad) of the room's second scan from a prediction 5 cm and 0.03 rad off,
    /// the scan also seeing a wall beyond the room (through a door) that the map does not
    /// hold yet, with the first stage's gate at 4 m (the adaptive gate of a log with poor
    /// odometry) and the retries' gate capped at `retry_gate_m`.
    fn error_past_a_door(retry_gate_m: f64) -> (f64, f64) {
        let mut params = ScanToMapParams::default();
        params.retry.gate_m = retry_gate_m;
        error_past_a_door_with(params)
    }

    /// [`error_past_a_door`] with these parameters (the first stage's gate set to 4 m).
    fn error_past_a_door_with(mut params: ScanToMapParams) -> (f64, f64) {
        params.gate.initial_threshold_m = 4.0;
        let truth = pose(3.4, 2.3, 0.1);
        let predicted = truth.compose(&pose(0.05, 0.0, 0.03));
        let mut matcher = ScanToMap::<2>::new(params);
        let first = pose(3.0, 2.0, 0.0);
        matcher.register(&scan_at(&first), &first);
        let mut world = room();
        world.extend(wall([7.5, 0.0], [7.5, 4.0]));
        let r = matcher.register(&seen_from(&world, &truth), &predicted);
        assert!(!r.fallback, "{r:?}");
        let error = truth.between(&r.pose);
        (error.translation.norm(), error.rotation_angle())
    }

    /// The wall beyond's returns pair with the room's wall 1.5 m away and keep weight under
    /// the wide fit's 1.33 m kernel: that fit and its wide yaw retries settle 12 cm off the
    /// truth (half the scan within 0.1 m). Capped at 1 m, the retry from the prediction
    /// never pairs them.
    #[test]
    fn capped_retries_are_not_pulled_by_walls_the_map_lacks() {
        let (wide_m, _) = error_past_a_door(0.0);
        let (capped_m, capped_rad) = error_past_a_door(1.0);
        assert!(wide_m > 0.1, "{wide_m}");
        assert!(
            capped_m < 0.02 && capped_rad < 0.003,
            "{capped_m} {capped_rad}"
        );
    }

    /// The same door without retries: straight from the 4 m fit to the 0.1 m refinement, the
    /// scan stays where the wall beyond pulled it (the refinement's 3.3 cm kernel cannot undo
    /// it); through gates falling by 3 (1.33 m, 0.44 m) it reaches the truth, as the wall
    /// beyond drops out of the pairs before the fit narrows to the refinement.
    #[test]
    fn gates_falling_in_stages_undo_the_pull_of_walls_the_map_lacks() {
        let mut params = ScanToMapParams::default();
        params.retry.inlier_fraction = 0.0;
        let (direct_m, _) = error_past_a_door_with(params);
        params.registration.refine_gate_ratio = 3.0;
        let (staged_m, staged_rad) = error_past_a_door_with(params);
        assert!(direct_m > 0.1, "{direct_m}");
        assert!(
            staged_m < 0.02 && staged_rad < 0.003,
            "{staged_m} {staged_rad}"
        );
    }

    /// A prediction turned 0.2 rad (five retry steps) with the seed doubted at every fit
    /// (even a perfect fit is retried): greedy and exhaustive retries both land on the truth.
    #[test]
    fn greedy_and_exhaustive_yaw_retries_recover_a_turned_prediction() {
        let truth = pose(3.2, 2.1, 0.05);
        let predicted = truth.compose(&pose(0.0, 0.0, 0.2));
        let mut exhaustive = ScanToMapParams::default();
        exhaustive.retry.greedy = false;
        exhaustive.retry.inlier_fraction = 1.01;
        let mut greedy = exhaustive;
        greedy.retry.greedy = true;
        for params in [exhaustive, greedy] {
            let r = second_scan(params, &truth, &predicted);
            let error = truth.between(&r.pose);
            assert!(!r.fallback, "{r:?}");
            assert!(error.rotation_angle() < 0.005, "{error:?}");
            assert!(error.translation.norm() < 0.02, "{error:?}");
        }
    }
}
