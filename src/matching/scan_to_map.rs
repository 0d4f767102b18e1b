//! Scan-to-local-map registration (the KISS-ICP loop), generic over the dimension: predict,
//! align the downsampled scan to a voxel map of recent scans with an adaptive gate, reject
//! implausible results in favour of the prediction, and grow the map at keyframes.

use crate::geometry::{Point, Rigid};
use crate::matching::adaptive::AdaptiveThreshold;
use crate::matching::correlative::{self, CorrelativeParams, LikelihoodField, Pose2};
use crate::matching::grid::DenseGrid;
use crate::matching::icp::{
    IcpParams, IcpResult, KdTarget, NearestNeighbours, TranslationPrior, align_with_prior,
};
use crate::matching::voxel::{NeighbourSearch, VoxelDownsampler, VoxelMap};
use serde::{Deserialize, Serialize};

/// Parameters of [`ScanToMap`]; defaults suit a 2D indoor laser (see the config for 3D ones).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct ScanToMapParams {
    /// Voxel size (m) of the local map.
    pub map_voxel_m: f64,
    /// Voxel size (m) the scan is downsampled to before it is registered.
    pub scan_voxel_m: f64,
    /// Points kept per map voxel.
    pub max_points_per_voxel: usize,
    /// Map voxels farther than this from the sensor are dropped (m).
    pub local_map_radius_m: f64,
    /// A scan joins the map once the robot moved this far since the last one that did (m) ...
    pub keyframe_translation_m: f64,
    /// ... or turned this much (rad).
    pub keyframe_rotation_rad: f64,
    /// The kd-tree over the whole local map is rebuilt every this many keyframes; keyframes in
    /// between go to a small kd-tree of recent points searched alongside it (1 = rebuild at
    /// every keyframe). Rebuilding a large map at every keyframe dominates the 2D run time.
    pub full_rebuild_keyframes: usize,
    /// A scan is registered only once the prediction moved this far (m) from the last
    /// registered scan ...; in between, the prediction (odometry) is trusted: over a few
    /// centimetres it is accurate to millimetres, and ICP is the pipeline's main cost.
    pub register_min_translation_m: f64,
    /// ... or turned this much (rad). Both 0: register every scan.
    pub register_min_rotation_rad: f64,
    /// After the adaptive-gate ICP, refine once more with the gate capped at this (m), so
    /// the final fit uses only close pairs (0 = off). The wide first stage captures large
    /// prediction errors; the narrow one removes the pull of far, wrong pairs.
    pub refine_threshold_m: f64,
    /// Before ICP on the whole (downsampled) scan, run it on every this-many-th point
    /// (1 = off; only for scans of at least 64 × this many points).
    pub sparse_stage_stride: usize,
    /// When the fit keeps fewer inliers than this fraction, the seed is doubted and ICP is
    /// retried from seeds turned by ±k·`retry_yaw_step_rad` (k = 1..=`retry_yaw_steps`) about
    /// the vertical axis; the fit with the most inliers wins (0 = never retry). Fast turns make
    /// odometry yaw unreliable by several degrees, which a single seed cannot recover from.
    pub retry_inlier_fraction: f64,
    /// Yaw step (rad) between retry seeds.
    pub retry_yaw_step_rad: f64,
    /// Retry seeds on each side of the prediction.
    pub retry_yaw_steps: usize,
    /// The correlative seed search (2D), which replaces the yaw retries when enabled.
    pub correlative: CorrelativeParams,
    /// Correspondence gate (m) before the adaptive threshold has data.
    pub initial_threshold_m: f64,
    /// Smallest gate the adaptive threshold may return (m).
    pub min_threshold_m: f64,
    /// Largest gate the adaptive threshold may return (m); 0 = no bound.
    pub max_threshold_m: f64,
    /// Prediction errors below this (m) do not feed the adaptive threshold.
    pub min_motion_m: f64,
    /// Sensor range (m) used to weigh rotation errors in the adaptive threshold.
    pub max_range_m: f64,
    /// Results with fewer inliers than this fraction of the scan fall back to the prediction.
    pub min_inlier_fraction: f64,
    /// A scan that fell back only because ICP kept fewer than `min_inlier_fraction` inliers
    /// (its result stayed within `max_correction_m` / `max_correction_rad` of the prediction)
    /// still joins the map, at the prediction: it sees mostly ground the map does not hold yet
    /// (a doorway, a new hall, scans a metre apart), and the prediction is the best estimate
    /// there is. Without it the map never grows into that ground and every later scan falls
    /// back too (scripts/bench_logs.sh: edmonton 274 of 340 scans fell back, 2 with it).
    pub unmatched_scans_join_map: bool,
    /// Results farther than this (m) from the prediction fall back to it ...
    pub max_correction_m: f64,
    /// ... or turned more than this (rad) away from it.
    pub max_correction_rad: f64,
    /// Scans join the map downsampled to this fraction of `map_voxel_m` (KISS-ICP: 0.5, so a
    /// map voxel can hold several points; 1 = one point per map voxel per scan).
    pub insert_voxel_fraction: f64,
    /// Downsample the registration source from the map-insert points instead of the raw scan
    /// (KISS-ICP's two-stage voxelisation: cheaper on 120k-point scans, same voxel size).
    pub two_stage_downsampling: bool,
    /// A point closer than this (m) to one already in its map voxel is not added; 0 = off
    /// (KISS-ICP uses √(map_voxel_m² / max_points_per_voxel)).
    pub map_min_point_spacing_m: f64,
    /// How correspondences are found in the map.
    pub neighbour_search: NeighbourSearch,
    /// Weight of the prediction's position as one more ICP pair, in perfectly fitting pairs
    /// (0 = off; see [`crate::matching::icp::align_with_prior`]). The 2D robot's odometry
    /// measures distance well, and a corridor gives point-to-point ICP nothing to hold on to
    /// along it.
    pub translation_prior_weight: f64,
    /// ICP settings (its gate is replaced by the adaptive threshold each scan).
    pub icp: IcpParams,
}

impl Default for ScanToMapParams {
    fn default() -> Self {
        Self {
            map_voxel_m: 0.05,
            scan_voxel_m: 0.1,
            max_points_per_voxel: 1,
            local_map_radius_m: 50.0,
            keyframe_translation_m: 0.1,
            keyframe_rotation_rad: 0.05,
            full_rebuild_keyframes: 10,
            register_min_translation_m: 0.05,
            register_min_rotation_rad: 0.02,
            refine_threshold_m: 0.1,
            sparse_stage_stride: 1,
            retry_inlier_fraction: 0.9,
            retry_yaw_step_rad: 0.04,
            retry_yaw_steps: 3,
            correlative: CorrelativeParams::default(),
            initial_threshold_m: 0.5,
            min_threshold_m: 0.1,
            max_threshold_m: 0.0,
            min_motion_m: 0.01,
            max_range_m: 20.0,
            min_inlier_fraction: 0.3,
            unmatched_scans_join_map: true,
            max_correction_m: 0.5,
            max_correction_rad: 0.35,
            insert_voxel_fraction: 1.0,
            two_stage_downsampling: false,
            map_min_point_spacing_m: 0.0,
            neighbour_search: NeighbourSearch::DenseGrid,
            translation_prior_weight: 5.0,
            icp: IcpParams {
                reuse_correspondences: true,
                ..IcpParams::default()
            },
        }
    }
}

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
    map: VoxelMap<D>,
    target: Option<TwoTierTarget<D>>,
    /// The map again, for [`NeighbourSearch::DenseGrid`] (empty otherwise).
    grid: DenseGrid<D>,
    /// Points (world frame) of the keyframes added since the last full rebuild.
    recent_points: Vec<Point<D>>,
    keyframes_since_rebuild: usize,
    threshold: AdaptiveThreshold,
    last_keyframe: Option<Rigid<D>>,
    last_registered: Option<Rigid<D>>,
    /// Reused per scan so the loop does not allocate hash tables and point buffers.
    downsampler: VoxelDownsampler<D>,
    source_buffer: Vec<Point<D>>,
    insert_buffer: Vec<Point<D>>,
}

impl<const D: usize> ScanToMap<D> {
    pub fn new(params: ScanToMapParams) -> Self {
        Self {
            params,
            map: VoxelMap::new(params.map_voxel_m, params.max_points_per_voxel)
                .with_min_point_spacing(params.map_min_point_spacing_m),
            target: None,
            grid: DenseGrid::new(params.map_voxel_m, params.initial_threshold_m),
            recent_points: Vec::new(),
            keyframes_since_rebuild: 0,
            threshold: AdaptiveThreshold::new(
                params.initial_threshold_m,
                params.min_motion_m,
                params.max_range_m,
                params.min_threshold_m,
            )
            .with_max_threshold(params.max_threshold_m),
            last_keyframe: None,
            last_registered: None,
            downsampler: VoxelDownsampler::default(),
            source_buffer: Vec::new(),
            insert_buffer: Vec::new(),
        }
    }

    pub fn params(&self) -> &ScanToMapParams {
        &self.params
    }

    /// Registers `scan_sensor` (points in the sensor frame) given the predicted
    /// `T_world_sensor`; returns the chosen pose and updates the map.
    pub fn register(&mut self, scan_sensor: &[Point<D>], predicted: &Rigid<D>) -> Registered<D> {
        if let Some(last) = &self.last_registered {
            let moved = last.between(predicted);
            if moved.translation.norm() < self.params.register_min_translation_m
                && moved.rotation_angle() < self.params.register_min_rotation_rad
            {
                return Registered {
                    pose: *predicted,
                    icp: None,
                    fallback: false,
                    searched: false,
                    seeded_by_search: false,
                };
            }
        }
        let mut source = std::mem::take(&mut self.source_buffer);
        let mut insert = std::mem::take(&mut self.insert_buffer);
        let insert_voxel_m = self.params.map_voxel_m * self.params.insert_voxel_fraction;
        if self.params.two_stage_downsampling {
            self.downsampler
                .downsample_into(scan_sensor, insert_voxel_m, &mut insert);
            self.downsampler
                .downsample_into(&insert, self.params.scan_voxel_m, &mut source);
        } else {
            self.downsampler
                .downsample_into(scan_sensor, self.params.scan_voxel_m, &mut source);
        }
        let first_scan = Registered {
            pose: *predicted,
            icp: None,
            fallback: false,
            searched: false,
            seeded_by_search: false,
        };
        let registered = match (self.params.neighbour_search, &self.target) {
            (NeighbourSearch::KdTree, Some(target)) => {
                self.align_to_map(&source, target, predicted)
            }
            (NeighbourSearch::VoxelNeighbourhood, _) if !self.map.is_empty() => {
                self.align_to_map(&source, &self.map, predicted)
            }
            (NeighbourSearch::DenseGrid, _) if !self.grid.is_empty() => {
                // The grid answers within the gate only, exactly what ICP keeps.
                self.grid.search_radius_m = self.threshold.threshold_m();
                self.align_to_map(&source, &self.grid, predicted)
            }
            _ => first_scan,
        };
        // A scan that fell back to the prediction is not trusted enough to shape the map,
        // unless it fell back only for want of map under it (see `unmatched_scans_join_map`).
        let joins = !registered.fallback
            || (self.params.unmatched_scans_join_map
                && self.sees_new_ground(&registered, predicted));
        if joins && self.is_keyframe(&registered.pose) {
            if !self.params.two_stage_downsampling {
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
        registered.icp.as_ref().is_some_and(|r| {
            let c = predicted.between(&r.transform);
            r.inlier_fraction < self.params.min_inlier_fraction
                && c.translation.norm() <= self.params.max_correction_m
                && c.rotation_angle() <= self.params.max_correction_rad
        })
    }

    /// How many points the last registered scan had after downsampling (the ICP source).
    pub fn last_source_len(&self) -> usize {
        self.source_buffer.len()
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
            weight: self.params.translation_prior_weight,
        };
        let mut result = self.align_from(source, target, predicted, &prior, &icp_params);
        if result.inlier_fraction < self.params.retry_inlier_fraction {
            result = self.retry_yaw_seeds(source, target, predicted, &prior, &icp_params, result);
        }
        let (max_m, max_rad) = (self.params.max_correction_m, self.params.max_correction_rad);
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
        let correction = predicted.between(&result.transform);
        result.inlier_fraction >= self.params.min_inlier_fraction
            && correction.translation.norm() <= allowed_m
            && correction.rotation_angle() <= allowed_rad
    }

    /// True when the prediction moved at least the correlative trigger since the last
    /// registered scan.
    fn moved_far(&self, predicted: &Rigid<D>) -> bool {
        let c = &self.params.correlative;
        self.last_registered.as_ref().is_some_and(|last| {
            let moved = last.between(predicted);
            moved.translation.norm() >= c.trigger_translation_m
                || moved.rotation_angle() >= c.trigger_rotation_rad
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
        let points: Vec<[f64; 2]> = source.iter().map(|p| [p[0], p[1]]).collect();
        let centre = pose2_of(predicted);
        let field = self.likelihood_field(&points, &centre);
        let found = correlative::search(&field, &points, &centre, c)?;
        let seed = rigid_of(&found.pose);
        let prior = TranslationPrior {
            position: seed.translation,
            weight: self.params.translation_prior_weight,
        };
        let candidate = self.align_from(source, target, &seed, &prior, icp_params);
        let (max_m, max_rad) = (self.params.max_correction_m, self.params.max_correction_rad);
        if !self.is_plausible(&seed, &candidate, max_m, max_rad) {
            return None;
        }
        let score = |r: &IcpResult<D>| field.score(&points, &pose2_of(&r.transform));
        let gain = score(&candidate) - score(current);
        (score(&candidate) >= c.min_score && (!current_plausible || gain > c.min_score_gain))
            .then_some(candidate)
    }

    /// The likelihood field of the local map around `centre` for a search of `points`.
    fn likelihood_field(&self, points: &[[f64; 2]], centre: &Pose2) -> LikelihoodField {
        let c = &self.params.correlative;
        if self.params.neighbour_search == NeighbourSearch::DenseGrid {
            let map = self.grid.points().iter().map(|p| [p[0], p[1]]);
            correlative::field_for_search(map, points, centre, c)
        } else {
            let map = self.map.points();
            correlative::field_for_search(map.iter().map(|p| [p[0], p[1]]), points, centre, c)
        }
    }

    /// ICP again from seeds turned by ±k·`retry_yaw_step_rad`; the fit with the most inliers.
    fn retry_yaw_seeds<T: NearestNeighbours<D> + Sync>(
        &self,
        source: &[Point<D>],
        target: &T,
        predicted: &Rigid<D>,
        prior: &TranslationPrior<D>,
        icp_params: &IcpParams,
        mut result: IcpResult<D>,
    ) -> IcpResult<D> {
        for k in 1..=self.params.retry_yaw_steps {
            for sign in [-1.0, 1.0] {
                let yaw = sign * k as f64 * self.params.retry_yaw_step_rad;
                let seed = predicted.compose(&yaw_rotation(yaw));
                let candidate = self.align_from(source, target, &seed, prior, icp_params);
                if candidate.inlier_fraction > result.inlier_fraction {
                    result = candidate;
                }
            }
        }
        result
    }

    /// ICP from `seed` with the adaptive gate, then the optional narrow refinement.
    fn align_from<T: NearestNeighbours<D> + Sync>(
        &self,
        source: &[Point<D>],
        target: &T,
        seed: &Rigid<D>,
        prior: &TranslationPrior<D>,
        icp_params: &IcpParams,
    ) -> IcpResult<D> {
        let result = self.align_sparse_first(source, target, seed, prior, icp_params);
        if self.params.refine_threshold_m <= 0.0
            || self.params.refine_threshold_m >= icp_params.max_correspondence_m
        {
            return result;
        }
        let refine_params = IcpParams {
            max_correspondence_m: self.params.refine_threshold_m,
            ..*icp_params
        };
        let refined = align_with_prior(
            source,
            target,
            &result.transform,
            Some(prior),
            &refine_params,
        );
        IcpResult {
            iterations: result.iterations + refined.iterations,
            ..refined
        }
    }

    /// ICP on every `sparse_stage_stride`-th source point first, then on all of them from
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
        let stride = self.params.sparse_stage_stride;
        if stride <= 1 || source.len() < 64 * stride {
            return align_with_prior(source, target, seed, Some(prior), icp_params);
        }
        let sparse: Vec<Point<D>> = source.iter().step_by(stride).copied().collect();
        let coarse = align_with_prior(&sparse, target, seed, Some(prior), icp_params);
        let full = align_with_prior(source, target, &coarse.transform, Some(prior), icp_params);
        IcpResult {
            iterations: coarse.iterations + full.iterations,
            ..full
        }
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
                moved.translation.norm() >= self.params.keyframe_translation_m
                    || moved.rotation_angle() >= self.params.keyframe_rotation_rad
            }
        }
    }

    /// Adds the (already downsampled) scan at `pose` and refreshes the search structure.
    /// With the kd-tree search, the map is pruned and its full tree rebuilt only every
    /// `full_rebuild_keyframes` keyframes (both walk the whole map); the keyframes in between
    /// go to the small tree of recent points.
    fn add_to_map(&mut self, insert_sensor: &[Point<D>], pose: &Rigid<D>) {
        let points_world = pose.transform_points(insert_sensor);
        self.last_keyframe = Some(*pose);
        if self.params.neighbour_search == NeighbourSearch::DenseGrid {
            self.add_to_grid(&points_world, pose);
            return;
        }
        self.map.add_points(&points_world);
        if self.params.neighbour_search != NeighbourSearch::KdTree {
            self.map
                .remove_far(&pose.translation, self.params.local_map_radius_m);
            return;
        }
        self.keyframes_since_rebuild += 1;
        match self.target.take() {
            Some(target)
                if self.keyframes_since_rebuild < self.params.full_rebuild_keyframes.max(1) =>
            {
                self.recent_points.extend_from_slice(&points_world);
                self.target = Some(TwoTierTarget {
                    full: target.full,
                    recent: Some(KdTarget::new(self.recent_points.clone())),
                });
            }
            _ => {
                self.map
                    .remove_far(&pose.translation, self.params.local_map_radius_m);
                self.keyframes_since_rebuild = 0;
                self.recent_points.clear();
                self.target = Some(TwoTierTarget {
                    full: KdTarget::new(self.map.points()),
                    recent: None,
                });
            }
        }
    }

    /// The dense-grid variant of [`ScanToMap::add_to_map`]: the points the voxel map keeps go
    /// straight into the grid; pruning (and then a re-fill) only every
    /// `full_rebuild_keyframes` keyframes, as it walks the whole map.
    fn add_to_grid(&mut self, points_world: &[Point<D>], pose: &Rigid<D>) {
        let mut kept = Vec::with_capacity(points_world.len());
        self.map.add_points_into(points_world, Some(&mut kept));
        self.grid.extend(&kept);
        self.keyframes_since_rebuild += 1;
        if self.keyframes_since_rebuild >= self.params.full_rebuild_keyframes.max(1) {
            self.keyframes_since_rebuild = 0;
            if self
                .map
                .remove_far(&pose.translation, self.params.local_map_radius_m)
            {
                self.grid.clear();
                self.grid.extend(&self.map.points());
            }
        }
    }

    /// The current gate (m).
    pub fn threshold_m(&self) -> f64 {
        self.threshold.threshold_m()
    }

    pub fn map_points(&self) -> Vec<Point<D>> {
        self.map.points()
    }
}

/// The planar part of a pose (x, y and the yaw in the plane of the first two axes).
fn pose2_of<const D: usize>(t: &Rigid<D>) -> Pose2 {
    Pose2 {
        x: t.translation[0],
        y: t.translation[1],
        yaw: t.rotation[(1, 0)].atan2(t.rotation[(0, 0)]),
    }
}

/// A planar pose as a transform (only meaningful for D = 2).
fn rigid_of<const D: usize>(p: &Pose2) -> Rigid<D> {
    let mut t = yaw_rotation::<D>(p.yaw);
    t.translation[0] = p.x;
    t.translation[1] = p.y;
    t
}

/// A rotation by `yaw` (rad) in the plane of the first two axes (about z in 3D).
fn yaw_rotation<const D: usize>(yaw: f64) -> Rigid<D> {
    let mut t = Rigid::<D>::identity();
    let (s, c) = yaw.sin_cos();
    t.rotation[(0, 0)] = c;
    t.rotation[(0, 1)] = -s;
    t.rotation[(1, 0)] = s;
    t.rotation[(1, 1)] = c;
    t
}

/// The local map as a kd-tree over all of it (rebuilt now and then) plus one over the points
/// added since (rebuilt at every keyframe, small): the nearest neighbour is the nearer of the two.
pub struct TwoTierTarget<const D: usize> {
    full: KdTarget<D>,
    recent: Option<KdTarget<D>>,
}

impl<const D: usize> NearestNeighbours<D> for TwoTierTarget<D> {
    fn nearest(&self, query: &Point<D>) -> Option<(&Point<D>, f64)> {
        let a = self.full.nearest(query);
        let b = self.recent.as_ref().and_then(|r| r.nearest(query));
        match (a, b) {
            (Some(a), Some(b)) => Some(if b.1 < a.1 { b } else { a }),
            (a, b) => a.or(b),
        }
    }

    fn nearest_with_margin(&self, query: &Point<D>) -> Option<(&Point<D>, f64, f64)> {
        let a = self.full.nearest_two(query);
        let b = self.recent.as_ref().and_then(|r| r.nearest_two(query));
        match (a, b) {
            // The margin is the second-nearest over both trees.
            (Some(a), Some(b)) if b.1 < a.1 => Some((b.0, b.1, b.2.min(a.1))),
            (Some(a), Some(b)) => Some((a.0, a.1, a.2.min(b.1))),
            (a, b) => a.or(b),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6 m × 4 m room with a box in it, as points every 2 cm (world frame).
    fn room() -> Vec<Point<2>> {
        let mut pts = Vec::new();
        let mut wall = |a: [f64; 2], b: [f64; 2]| {
            let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.02) as usize;
            for i in 0..=n {
                let t = i as f64 / n as f64;
                pts.push(Point::<2>::new(
                    a[0] + t * (b[0] - a[0]),
                    a[1] + t * (b[1] - a[1]),
                ));
            }
        };
        wall([0.0, 0.0], [6.0, 0.0]);
        wall([6.0, 0.0], [6.0, 4.0]);
        wall([6.0, 4.0], [0.0, 4.0]);
        wall([0.0, 4.0], [0.0, 0.0]);
        wall([2.0, 1.0], [2.8, 1.0]);
        wall([2.8, 1.0], [2.8, 1.5]);
        pts
    }

    /// The defaults with the correlative search on.
    fn with_search() -> ScanToMapParams {
        let mut params = ScanToMapParams::default();
        params.correlative.enabled = true;
        params
    }

    fn pose(x: f64, y: f64, yaw: f64) -> Rigid<2> {
        rigid_of(&Pose2 { x, y, yaw })
    }

    /// The room in the frame of a sensor at `at`.
    fn scan_at(at: &Rigid<2>) -> Vec<Point<2>> {
        let inv = at.inverse();
        room().iter().map(|p| inv.transform_point(p)).collect()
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
        let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / 0.02) as usize;
        (0..=n)
            .map(|i| {
                let t = i as f64 / n as f64;
                Point::<2>::new(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
            })
            .collect()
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
        let params = ScanToMapParams {
            unmatched_scans_join_map: join,
            keyframe_translation_m: 0.0,
            keyframe_rotation_rad: 0.0,
            register_min_translation_m: 0.0,
            register_min_rotation_rad: 0.0,
            ..ScanToMapParams::default()
        };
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
}
