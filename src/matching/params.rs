//! Parameters of [`crate::matching::ScanToMap`] (the `[matching]` section, and
//! `[kitti.registration]` for 3D), one struct per concern so each sub-section of the TOML
//! holds the keys of one decision. Defaults suit a 2D indoor laser (see
//! `pipeline::kitti::config` for the 3D ones).

use crate::matching::correlative::CorrelativeParams;
use crate::matching::icp::IcpParams;
use crate::matching::voxel::NeighbourSearch;
use serde::{Deserialize, Serialize};

/// Parameters of [`crate::matching::ScanToMap`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct ScanToMapParams {
    /// How correspondences are found in the map.
    pub neighbour_search: NeighbourSearch,
    /// The local map's voxels and the scan's downsampling.
    pub voxels: VoxelParams,
    /// When a scan joins the local map.
    pub keyframes: KeyframeParams,
    /// When and how a scan is registered.
    pub registration: RegistrationParams,
    /// The adaptive correspondence gate.
    pub gate: GateParams,
    /// When a registration is rejected in favour of the prediction.
    pub plausibility: PlausibilityParams,
    /// ICP retried from seeds turned about the vertical axis.
    pub retry: RetryParams,
    /// The correlative seed search (2D), which replaces the yaw retries when enabled.
    pub correlative: CorrelativeParams,
    /// ICP settings (its gate is replaced by the adaptive threshold each scan).
    pub icp: IcpParams,
}

impl Default for ScanToMapParams {
    fn default() -> Self {
        Self {
            neighbour_search: NeighbourSearch::DenseGrid,
            voxels: VoxelParams::default(),
            keyframes: KeyframeParams::default(),
            registration: RegistrationParams::default(),
            gate: GateParams::default(),
            plausibility: PlausibilityParams::default(),
            retry: RetryParams::default(),
            correlative: CorrelativeParams::default(),
            icp: IcpParams {
                reuse_correspondences: true,
                ..IcpParams::default()
            },
        }
    }
}

/// The local map's voxels and the scan's downsampling (`[matching.voxels]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct VoxelParams {
    /// Voxel size (m) of the local map.
    pub map_voxel_m: f64,
    /// Voxel size (m) the scan is downsampled to before it is registered.
    pub scan_voxel_m: f64,
    /// Points kept per map voxel.
    pub max_points_per_voxel: usize,
    /// Map voxels farther than this from the sensor are dropped (m).
    pub local_map_radius_m: f64,
    /// Scans join the map downsampled to this fraction of `map_voxel_m` (KISS-ICP: 0.5, so a
    /// map voxel can hold several points; 1 = one point per map voxel per scan).
    pub insert_voxel_fraction: f64,
    /// Downsample the registration source from the map-insert points instead of the raw scan
    /// (KISS-ICP's two-stage voxelisation: cheaper on 120k-point scans, same voxel size).
    pub two_stage_downsampling: bool,
    /// A point closer than this (m) to one already in its map voxel is not added; 0 = off
    /// (KISS-ICP uses √(map_voxel_m² / max_points_per_voxel)).
    pub map_min_point_spacing_m: f64,
    /// Map voxels first filled more than this many keyframes ago are dropped at the next
    /// upkeep (0 = never; a place seen again refills them). Back in a place mapped long ago,
    /// a scan is then registered to the recent pass only, and the loop closing ties the two
    /// passes together: with both in the map, 0.1 rad apart, single scans were registered to
    /// one or the other (MIT CSAIL, scans 1888-1922). Off by default: at 200, measured with
    /// scripts/bench_perturbed.sh (session 13), MIT CSAIL 0.206 → 0.159 m, Intel 0.074 →
    /// 0.060 m, ACES relations 0.0440 → 0.0431 m, simulations 0.184 → 0.189 m (belgioioso
    /// worse), but on the Intel ROS 1 bag (the same log written as a bag) 2.07 m where the
    /// CARMEN log gave 0.058 m, and at 100 the CARMEN log 0.438 m: the front-end then rests
    /// on the loop closing alone.
    pub max_age_keyframes: usize,
    /// Map voxels first filled more than this far back along the path (m) are dropped at
    /// the next upkeep (0 = never): the same forgetting as `max_age_keyframes`, in metres
    /// travelled, so that it means the same on logs whose keyframes are 7 cm apart (Intel:
    /// 200 keyframes are 14 m) and on logs whose keyframes are a metre apart (200 are
    /// 110-190 m). Off by default: measured with scripts/bench_perturbed.sh (session 19)
    /// at 30 / 45 / 60 / 80 / 100 m, the raw logs gain (at 60: ACES relations 0.0435 →
    /// 0.0423 m, MIT CSAIL 0.193 → 0.177 m, Intel 0.070 → 0.069 m), but acapulco, which
    /// ends where it began, loses the front-end's own closing of that loop: the old map is
    /// gone when the robot returns, its last scans drift metres off, and the loop closing
    /// found 5 closures instead of 20 (held-out seeds 4-9 at 45 m: worse on all six; at 60
    /// m, acapulco-s9 0.138 → 0.320 m).
    pub max_age_m: f64,
}

impl Default for VoxelParams {
    fn default() -> Self {
        Self {
            map_voxel_m: 0.05,
            scan_voxel_m: 0.1,
            max_points_per_voxel: 1,
            local_map_radius_m: 50.0,
            insert_voxel_fraction: 1.0,
            two_stage_downsampling: false,
            map_min_point_spacing_m: 0.0,
            max_age_keyframes: 0,
            max_age_m: 0.0,
        }
    }
}

impl VoxelParams {
    /// The voxel size (m) a scan is downsampled to before it joins the map.
    pub fn insert_voxel_m(&self) -> f64 {
        self.map_voxel_m * self.insert_voxel_fraction
    }
}

/// When a scan joins the local map (`[matching.keyframes]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct KeyframeParams {
    /// A scan joins the map once the robot moved this far since the last one that did (m) ...
    pub translation_m: f64,
    /// ... or turned this much (rad).
    pub rotation_rad: f64,
    /// The kd-tree over the whole local map is rebuilt every this many keyframes; keyframes in
    /// between go to a small kd-tree of recent points searched alongside it (1 = rebuild at
    /// every keyframe). Rebuilding a large map at every keyframe dominates the 2D run time.
    pub full_rebuild_keyframes: usize,
}

impl Default for KeyframeParams {
    fn default() -> Self {
        Self {
            translation_m: 0.1,
            rotation_rad: 0.05,
            full_rebuild_keyframes: 10,
        }
    }
}

/// When and how a scan is registered (`[matching.registration]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct RegistrationParams {
    /// A scan is registered only once the prediction moved this far (m) from the last
    /// registered scan ...; in between, the prediction (odometry) is trusted: over a few
    /// centimetres it is accurate to millimetres, and ICP is the pipeline's main cost.
    pub min_translation_m: f64,
    /// ... or turned this much (rad). Both 0: register every scan.
    pub min_rotation_rad: f64,
    /// Weight of the prediction's position as one more ICP pair, in perfectly fitting pairs
    /// (0 = off; see [`crate::matching::icp::align_with_prior`]). The 2D robot's odometry
    /// measures distance well, and a corridor gives point-to-point ICP nothing to hold on to
    /// along it.
    pub translation_prior_weight: f64,
    /// The step (m, from the last registered scan to the prediction) at which the
    /// prediction's weight is half `translation_prior_weight`; it falls as 1 / (1 + (d /
    /// this)²), as odometry's error grows with the distance it covers (0 = constant weight).
    /// With a constant weight, scans 0.5-1 m apart were registered 0.4-1.4 % short of the
    /// truth along the robot's path (the simulated logs' odometry is 2 % short, and the
    /// prediction held the fit back wherever only a few features measure that direction);
    /// at 5 cm (most of Intel's and ACES's steps) it is 97 % of the configured weight.
    pub translation_prior_half_weight_m: f64,
    /// After the adaptive-gate ICP, refine once more with the gate capped at this (m), so
    /// the final fit uses only close pairs (0 = off). The wide first stage captures large
    /// prediction errors; the narrow one removes the pull of far, wrong pairs.
    pub refine_threshold_m: f64,
    /// Between the adaptive-gate ICP and the refinement, ICP runs again under gates this
    /// many times narrower each (gate / r, gate / r², … while wider than 1.5 ×
    /// `refine_threshold_m`), each stage from the last one's result (≤ 1 = straight to the
    /// refinement). The adaptive gate grows with the prediction's error, to 3.1 m at the
    /// median on MIT CSAIL (yaw-jittery odometry), and ICP's kernel is a third of its gate:
    /// a fit that far pairs have pulled a few hundredths of a radian off is then out of the
    /// 0.1 m refinement's reach (its kernel 3.3 cm), which keeps it. Off by default: at 3,
    /// measured with scripts/bench_perturbed.sh (session 14), MIT CSAIL 0.206 → 0.177 m and
    /// the simulations 0.184 → 0.187 m, but ACES broke in one of four runs (2.57 m: a turn
    /// registered 0.17 rad off, a corridor's second pass 2 m beside its first) and Intel
    /// 0.074 → 0.127 m (0.300 in one run); stages only above 0.3 m: the simulations 0.225 m.
    pub refine_gate_ratio: f64,
    /// Before ICP on the whole (downsampled) scan, run it on every this-many-th point
    /// (1 = off; only for scans of at least 64 × this many points).
    pub sparse_stage_stride: usize,
}

impl RegistrationParams {
    /// The prediction's weight as an ICP pair after a step of `step_m` from the last
    /// registered scan. Odometry's error grows with the distance it covers, σ² ∝ 1 + (d /
    /// d½)², so its information, the weight, is `translation_prior_weight` / (1 + (d / d½)²)
    /// with d½ = `translation_prior_half_weight_m` (0: the weight is constant).
    pub fn translation_prior_weight_at(&self, step_m: f64) -> f64 {
        let half_m = self.translation_prior_half_weight_m;
        match half_m > 0.0 {
            true => self.translation_prior_weight / (1.0 + (step_m / half_m).powi(2)),
            false => self.translation_prior_weight,
        }
    }

    /// The gates (m) of the stages between an ICP under `adaptive_gate_m` and the refinement
    /// (see `refine_gate_ratio`), widest first; none without a refinement.
    pub fn intermediate_gates_m(&self, adaptive_gate_m: f64) -> impl Iterator<Item = f64> {
        let ratio = self.refine_gate_ratio;
        let narrowest_m = 1.5 * self.refine_threshold_m;
        let first = (ratio > 1.0 && self.refine_threshold_m > 0.0).then(|| adaptive_gate_m / ratio);
        std::iter::successors(first, move |gate_m| Some(gate_m / ratio))
            .take_while(move |&gate_m| gate_m > narrowest_m)
    }
}

impl Default for RegistrationParams {
    fn default() -> Self {
        Self {
            min_translation_m: 0.05,
            min_rotation_rad: 0.02,
            translation_prior_weight: 5.0,
            translation_prior_half_weight_m: 0.3,
            refine_threshold_m: 0.1,
            refine_gate_ratio: 0.0,
            sparse_stage_stride: 1,
        }
    }
}

/// The adaptive correspondence gate (`[matching.gate]`, see
/// [`crate::matching::AdaptiveThreshold`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct GateParams {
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
}

impl Default for GateParams {
    fn default() -> Self {
        Self {
            initial_threshold_m: 0.5,
            min_threshold_m: 0.1,
            max_threshold_m: 0.0,
            min_motion_m: 0.01,
            max_range_m: 20.0,
        }
    }
}

/// When a registration is rejected in favour of the prediction (`[matching.plausibility]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct PlausibilityParams {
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
}

impl Default for PlausibilityParams {
    fn default() -> Self {
        Self {
            min_inlier_fraction: 0.3,
            unmatched_scans_join_map: true,
            max_correction_m: 0.5,
            max_correction_rad: 0.35,
        }
    }
}

/// ICP retried from seeds turned about the vertical axis (`[matching.retry]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct RetryParams {
    /// When the fit keeps fewer inliers than this fraction, the seed is doubted and ICP is
    /// retried from seeds turned by ±k·`yaw_step_rad` (k = 1..=`yaw_steps`) about the vertical
    /// axis; the fit with the most inliers wins (0 = never retry). Fast turns make odometry
    /// yaw unreliable by several degrees, which a single seed cannot recover from.
    pub inlier_fraction: f64,
    /// Yaw step (rad) between retry seeds.
    pub yaw_step_rad: f64,
    /// Retry seeds on each side of the prediction.
    pub yaw_steps: usize,
    /// Try ±1 step first and go on, one step at a time, only along the side that improved
    /// the fit and only while it keeps improving (false: every seed on both sides). Most
    /// doubted seeds are not off in yaw at all (a scan of new ground keeps few inliers from
    /// any seed), and those pay two ICP runs instead of 2 · `yaw_steps`. Off by default,
    /// measured with scripts/bench_logs.sh: on, acapulco took 16.5 ms per scan against 20.7
    /// exhaustive (runs minutes apart on the shared machine) and the other corrupted-odometry
    /// logs kept their accuracy or gained, but MIT CSAIL broke (ATE 0.44 → 5.3 m).
    pub greedy: bool,
    /// The retries' correspondence gate is capped at this (m), and a capped fit from the
    /// prediction itself is tried too (0 = retry with the adaptive gate). The adaptive gate
    /// grows with the prediction's error (MIT CSAIL: 3-4 m, its odometry's yaw errors seen
    /// at 20 m range), and ICP's kernel is a third of it, so far pairs of the wrong wall
    /// keep nearly full weight: at a doorway they pull the fit into a wrong basin, from
    /// every yaw seed alike (MIT CSAIL scan 384: 0.09 rad short of where the scan fits its
    /// predecessor). The capped fits see only nearby walls; the fit with the most inliers
    /// still wins. 1 m by default (session 12, scripts/bench_perturbed.sh, per-log means
    /// over four runs of the raw logs and three of each simulation, seeds 1-6): MIT CSAIL
    /// 0.52 → 0.21 m, Intel and ACES unchanged (ACES relations 0.0439 → 0.0440 m), the
    /// simulations' mean 0.188 → 0.187 m (orebro 0.151 → 0.160, edmonton 0.480 → 0.469 m
    /// over its six seeds); 1.5 m: MIT CSAIL 0.22 m, simulations 0.192 m.
    pub gate_m: f64,
}

impl Default for RetryParams {
    fn default() -> Self {
        Self {
            inlier_fraction: 0.9,
            yaw_step_rad: 0.04,
            greedy: false,
            yaw_steps: 3,
            gate_m: 1.0,
        }
    }
}

/// Keys of the flat `[matching]` layout before the sub-sections, with the sub-section and
/// key each moved to: a config written for the old layout gets told where a key went.
pub const MOVED_KEYS: &[(&str, &str, &str)] = &[
    ("map_voxel_m", "voxels", "map_voxel_m"),
    ("scan_voxel_m", "voxels", "scan_voxel_m"),
    ("max_points_per_voxel", "voxels", "max_points_per_voxel"),
    ("local_map_radius_m", "voxels", "local_map_radius_m"),
    ("insert_voxel_fraction", "voxels", "insert_voxel_fraction"),
    ("two_stage_downsampling", "voxels", "two_stage_downsampling"),
    (
        "map_min_point_spacing_m",
        "voxels",
        "map_min_point_spacing_m",
    ),
    ("keyframe_translation_m", "keyframes", "translation_m"),
    ("keyframe_rotation_rad", "keyframes", "rotation_rad"),
    (
        "full_rebuild_keyframes",
        "keyframes",
        "full_rebuild_keyframes",
    ),
    (
        "register_min_translation_m",
        "registration",
        "min_translation_m",
    ),
    (
        "register_min_rotation_rad",
        "registration",
        "min_rotation_rad",
    ),
    (
        "translation_prior_weight",
        "registration",
        "translation_prior_weight",
    ),
    ("refine_threshold_m", "registration", "refine_threshold_m"),
    ("sparse_stage_stride", "registration", "sparse_stage_stride"),
    ("initial_threshold_m", "gate", "initial_threshold_m"),
    ("min_threshold_m", "gate", "min_threshold_m"),
    ("max_threshold_m", "gate", "max_threshold_m"),
    ("min_motion_m", "gate", "min_motion_m"),
    ("max_range_m", "gate", "max_range_m"),
    ("min_inlier_fraction", "plausibility", "min_inlier_fraction"),
    ("max_correction_m", "plausibility", "max_correction_m"),
    ("max_correction_rad", "plausibility", "max_correction_rad"),
    ("retry_inlier_fraction", "retry", "inlier_fraction"),
    ("retry_yaw_step_rad", "retry", "yaw_step_rad"),
    ("retry_yaw_steps", "retry", "yaw_steps"),
];

#[cfg(test)]
mod tests {
    use super::*;
    use documented::DocumentedFields;

    /// The stages between the adaptive gate and the refinement: each `ratio` times narrower,
    /// none at or under 1.5 × the refinement's gate, none when off or without a refinement.
    #[test]
    fn intermediate_gates_fall_by_the_ratio_down_to_the_refinement() {
        let params = |ratio: f64, refine_m: f64| RegistrationParams {
            refine_gate_ratio: ratio,
            refine_threshold_m: refine_m,
            ..RegistrationParams::default()
        };
        let gates = |p: RegistrationParams, adaptive_m: f64| -> Vec<f64> {
            p.intermediate_gates_m(adaptive_m).collect()
        };
        let staged = gates(params(3.0, 0.1), 3.6);
        assert_eq!(staged.len(), 2, "{staged:?}");
        assert!((staged[0] - 1.2).abs() < 1e-12 && (staged[1] - 0.4).abs() < 1e-12);
        // 0.42 / 3 = 0.14 is not wider than 1.5 × 0.1: straight to the refinement.
        assert!(gates(params(3.0, 0.1), 0.42).is_empty());
        assert_eq!(gates(params(2.0, 0.1), 0.8), vec![0.4, 0.2]);
        assert!(gates(params(0.0, 0.1), 3.6).is_empty());
        assert!(gates(params(1.0, 0.1), 3.6).is_empty());
        assert!(gates(params(3.0, 0.0), 3.6).is_empty());
    }

    /// Every moved key names a key its sub-section has, and none is still a key of the
    /// section itself.
    #[test]
    fn moved_keys_point_at_real_keys() {
        for (old, sub, new) in MOVED_KEYS {
            let fields = match *sub {
                "voxels" => VoxelParams::FIELD_NAMES,
                "keyframes" => KeyframeParams::FIELD_NAMES,
                "registration" => RegistrationParams::FIELD_NAMES,
                "gate" => GateParams::FIELD_NAMES,
                "plausibility" => PlausibilityParams::FIELD_NAMES,
                "retry" => RetryParams::FIELD_NAMES,
                other => panic!("{other}"),
            };
            assert!(fields.contains(new), "{sub}.{new}");
            assert!(ScanToMapParams::FIELD_NAMES.contains(sub), "{sub}");
            assert!(!ScanToMapParams::FIELD_NAMES.contains(old), "{old}");
        }
    }

    /// The weight is the configured one for a step of 0, half of it at d½, a fifth at 2 d½
    /// (information ∝ 1 / (1 + (d / d½)²)), and constant with d½ = 0.
    #[test]
    fn the_prior_weight_falls_with_the_step_as_odometry_information() {
        let constant = RegistrationParams {
            translation_prior_weight: 5.0,
            translation_prior_half_weight_m: 0.0,
            ..RegistrationParams::default()
        };
        assert_eq!(constant.translation_prior_weight_at(3.0), 5.0);
        let falling = RegistrationParams {
            translation_prior_half_weight_m: 0.4,
            ..constant
        };
        assert_eq!(falling.translation_prior_weight_at(0.0), 5.0);
        assert!((falling.translation_prior_weight_at(0.4) - 2.5).abs() < 1e-12);
        assert!((falling.translation_prior_weight_at(0.8) - 1.0).abs() < 1e-12);
    }
}
