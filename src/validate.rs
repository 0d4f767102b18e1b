//! Range checks of every configuration value, run when a configuration is loaded (and in a
//! unit test for the defaults): a value outside its range would otherwise hang a run (a zero
//! voxel), silently degrade it (a NaN gate) or panic deep inside a stage (a zero stride).
//!
//! Each section struct implements [`Validate`]; the section's name is passed in because the
//! same struct serves several sections (`[matching.voxels]` and `[kitti.registration.voxels]`,
//! `[loop_closure]` and `[kitti.loop_closure]`).

use crate::dataset::DatasetConfig;
use crate::loop_closing::LoopClosureConfig;
use crate::maps::MappingConfig;
use crate::maps::bev::BevParams;
use crate::maps::texture::{KinectCalibration, TextureConfig};
use crate::matching::correlative::CorrelativeParams;
use crate::matching::motion::PredictionConfig;
use crate::matching::{
    GateParams, IcpParams, KeyframeParams, PlausibilityParams, RegistrationParams, RetryParams,
    ScanToMapParams, VoxelParams,
};
use crate::odometry::OdometryConfig;
use crate::pipeline::kitti::KittiConfig;
use std::f64::consts::PI;
use std::fmt::Display;

/// One value out of its range: `[section] key = value: must be ...`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("[{section}] {key} = {value}: must be {allowed}")]
pub struct ConfigError {
    pub section: String,
    pub key: String,
    pub value: String,
    pub allowed: String,
}

pub type Checked = Result<(), ConfigError>;

/// Checks of the values of one section, named in the errors.
#[derive(Clone, Copy, Debug)]
pub struct Section<'a>(pub &'a str);

impl Section<'_> {
    /// `ok`, or an error saying `key = value` must be `allowed`.
    pub fn require(
        &self,
        ok: bool,
        key: &str,
        value: impl Display,
        allowed: impl Display,
    ) -> Checked {
        if ok {
            return Ok(());
        }
        Err(ConfigError {
            section: self.0.to_string(),
            key: key.to_string(),
            value: value.to_string(),
            allowed: allowed.to_string(),
        })
    }

    /// A finite number in [lo, hi].
    pub fn within(&self, key: &str, v: f64, lo: f64, hi: f64) -> Checked {
        let allowed = format!("a finite number in [{lo}, {hi}]");
        self.require(v.is_finite() && (lo..=hi).contains(&v), key, v, allowed)
    }

    pub fn finite(&self, key: &str, v: f64) -> Checked {
        self.require(v.is_finite(), key, v, "a finite number")
    }

    pub fn positive(&self, key: &str, v: f64) -> Checked {
        self.require(v.is_finite() && v > 0.0, key, v, "a finite number > 0")
    }

    pub fn non_negative(&self, key: &str, v: f64) -> Checked {
        self.require(v.is_finite() && v >= 0.0, key, v, "a finite number >= 0")
    }

    /// A finite factor >= 1 (`note` follows the range, e.g. "(1 = off)").
    pub fn factor_at_least_one(&self, key: &str, v: f64, note: &str) -> Checked {
        let allowed = format!("a finite number >= 1{note}");
        self.require(v.is_finite() && v >= 1.0, key, v, allowed)
    }

    pub fn negative(&self, key: &str, v: f64) -> Checked {
        self.require(v.is_finite() && v < 0.0, key, v, "a finite number < 0")
    }

    /// A fraction in [0, 1].
    pub fn fraction(&self, key: &str, v: f64) -> Checked {
        self.within(key, v, 0.0, 1.0)
    }

    /// An angle in [0, π] (a larger bound on a rotation angle means the same as π).
    pub fn angle(&self, key: &str, v: f64) -> Checked {
        self.within(key, v, 0.0, PI)
    }

    /// A count in [lo, hi].
    pub fn count(&self, key: &str, n: usize, lo: usize, hi: usize) -> Checked {
        self.require(
            (lo..=hi).contains(&n),
            key,
            n,
            format!("an integer in [{lo}, {hi}]"),
        )
    }

    /// A sub-section's name.
    pub fn sub(&self, name: &str) -> String {
        format!("{}.{name}", self.0)
    }
}

/// Most iterations any iterative stage may be configured for: beyond this a run only looks
/// hung.
const MAX_ITERATIONS: usize = 100_000;

/// A configuration section whose values can be range-checked.
pub trait Validate {
    /// Checks every value; `section` names the section in the error.
    fn check(&self, section: &str) -> Checked;
}

impl Validate for DatasetConfig {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        if let Some(r) = self.carmen_max_range_m {
            s.positive("carmen_max_range_m", r)?;
        }
        s.finite("ece276a_lidar_forward_m", self.ece276a_lidar_forward_m)?;
        s.positive("max_speed_m_per_s", self.max_speed_m_per_s)
    }
}

impl Validate for OdometryConfig {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.positive("m_per_tick", self.m_per_tick)?;
        s.positive("track_width_m", self.track_width_m)?;
        if let Some(b) = self.gyro_bias_rad_s {
            s.finite("gyro_bias_rad_s", b)?;
        }
        if let Some(w) = self.gyro_bias_window_max_s {
            s.positive("gyro_bias_window_max_s", w)?;
        }
        Ok(())
    }
}

impl Validate for IcpParams {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.count("max_iterations", self.max_iterations, 1, MAX_ITERATIONS)?;
        s.positive("max_correspondence_m", self.max_correspondence_m)?;
        s.positive("kernel_scale_fraction", self.kernel_scale_fraction)?;
        s.non_negative("convergence_translation_m", self.convergence_translation_m)?;
        s.non_negative("convergence_rotation_rad", self.convergence_rotation_rad)?;
        s.fraction("line_along_fraction", self.line_along_fraction)?;
        s.count("threads", self.threads, 0, 1024)
    }
}

impl Validate for ScanToMapParams {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        self.voxels.check(&s.sub("voxels"))?;
        self.keyframes.check(&s.sub("keyframes"))?;
        self.registration.check(&s.sub("registration"))?;
        self.retry.check(&s.sub("retry"))?;
        self.gate.check(&s.sub("gate"))?;
        self.plausibility.check(&s.sub("plausibility"))?;
        self.correlative.check(&s.sub("correlative"))?;
        self.icp.check(&s.sub("icp"))
    }
}

impl Validate for VoxelParams {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        // A zero voxel puts every point into one voxel key (division by zero), a negative one
        // mirrors the keys: both break the map and the dense grid.
        s.positive("map_voxel_m", self.map_voxel_m)?;
        s.positive("scan_voxel_m", self.scan_voxel_m)?;
        s.count(
            "max_points_per_voxel",
            self.max_points_per_voxel,
            1,
            1_000_000,
        )?;
        s.positive("local_map_radius_m", self.local_map_radius_m)?;
        s.require(
            self.insert_voxel_fraction > 0.0 && self.insert_voxel_fraction <= 1.0,
            "insert_voxel_fraction",
            self.insert_voxel_fraction,
            "a number in (0, 1]",
        )?;
        // Two-stage downsampling draws the registration source from the map-insert points:
        // a scan voxel below the insert voxel would silently register at the insert voxel.
        let insert_voxel_m = self.insert_voxel_m();
        s.require(
            !self.two_stage_downsampling || self.scan_voxel_m >= insert_voxel_m,
            "scan_voxel_m",
            self.scan_voxel_m,
            format!(
                ">= map_voxel_m × insert_voxel_fraction = {insert_voxel_m} with \
                 two_stage_downsampling = true"
            ),
        )?;
        s.non_negative("map_min_point_spacing_m", self.map_min_point_spacing_m)
    }
}

impl Validate for KeyframeParams {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.non_negative("translation_m", self.translation_m)?;
        s.non_negative("rotation_rad", self.rotation_rad)
    }
}

impl Validate for RegistrationParams {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.non_negative("min_translation_m", self.min_translation_m)?;
        s.non_negative("min_rotation_rad", self.min_rotation_rad)?;
        s.non_negative("refine_threshold_m", self.refine_threshold_m)?;
        s.non_negative("refine_gate_ratio", self.refine_gate_ratio)?;
        s.non_negative("translation_prior_weight", self.translation_prior_weight)?;
        s.non_negative(
            "translation_prior_half_weight_m",
            self.translation_prior_half_weight_m,
        )
    }
}

impl Validate for RetryParams {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.fraction("inlier_fraction", self.inlier_fraction)?;
        s.angle("yaw_step_rad", self.yaw_step_rad)?;
        // Each step costs two more ICP runs per doubted scan.
        s.count("yaw_steps", self.yaw_steps, 0, 100)?;
        s.non_negative("gate_m", self.gate_m)
    }
}

impl Validate for GateParams {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.positive("initial_threshold_m", self.initial_threshold_m)?;
        s.non_negative("min_threshold_m", self.min_threshold_m)?;
        s.non_negative("max_threshold_m", self.max_threshold_m)?;
        s.require(
            self.max_threshold_m == 0.0 || self.max_threshold_m >= self.min_threshold_m,
            "max_threshold_m",
            self.max_threshold_m,
            format!(
                "0 (no bound) or >= min_threshold_m = {}",
                self.min_threshold_m
            ),
        )?;
        s.non_negative("min_motion_m", self.min_motion_m)?;
        s.positive("max_range_m", self.max_range_m)
    }
}

impl Validate for PlausibilityParams {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.fraction("min_inlier_fraction", self.min_inlier_fraction)?;
        s.non_negative("max_correction_m", self.max_correction_m)?;
        s.angle("max_correction_rad", self.max_correction_rad)
    }
}

impl Validate for CorrelativeParams {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.within(
            "trigger_inlier_fraction",
            self.trigger_inlier_fraction,
            0.0,
            1.0,
        )?;
        s.non_negative("trigger_translation_m", self.trigger_translation_m)?;
        s.non_negative("trigger_rotation_rad", self.trigger_rotation_rad)?;
        s.within("min_score_gain", self.min_score_gain, 0.0, 1.0)?;
        s.within("min_score", self.min_score, 0.0, 1.0)?;
        s.within("window_m", self.window_m, 0.0, 100.0)?;
        s.within("window_rad", self.window_rad, 0.0, std::f64::consts::PI)?;
        s.within("angular_step_rad", self.angular_step_rad, 1e-4, 1.0)?;
        s.within("cell_m", self.cell_m, 1e-3, 10.0)?;
        s.count("coarse_cells", self.coarse_cells, 1, 64)?;
        s.count("bound_levels", self.bound_levels, 1, 8)?;
        s.positive("sigma_m", self.sigma_m)?;
        s.within("max_range_m", self.max_range_m, 0.1, 1000.0)?;
        s.within("prior_penalty", self.prior_penalty, 0.0, 1.0)
    }
}

impl Validate for PredictionConfig {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.factor_at_least_one(
            "calibration_window_scans",
            self.calibration_window_scans,
            "",
        )?;
        s.non_negative(
            "calibration_max_yaw_error_rad",
            self.calibration_max_yaw_error_rad,
        )?;
        s.non_negative(
            "calibration_max_forward_error_m",
            self.calibration_max_forward_error_m,
        )?;
        s.non_negative(
            "calibration_max_coefficient",
            self.calibration_max_coefficient,
        )?;
        s.fraction(
            "calibration_min_forward_information",
            self.calibration_min_forward_information,
        )?;
        s.positive(
            "calibration_forward_prior_m",
            self.calibration_forward_prior_m,
        )
    }
}

impl Validate for LoopClosureConfig {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.count("rounds", self.rounds, 0, 100)?;
        let k = s.sub("keyframes");
        let k = Section(&k);
        k.non_negative("translation_m", self.keyframes.translation_m)?;
        k.non_negative("rotation_rad", self.keyframes.rotation_rad)?;
        let c = s.sub("candidates");
        let c = Section(&c);
        c.non_negative("radius_m", self.candidates.radius_m)?;
        c.within("radius_per_m", self.candidates.radius_per_m, 0.0, 1.0)?;
        // The correlative search of a wide candidate covers its radius: bounded work.
        c.within("max_radius_m", self.candidates.max_radius_m, 0.0, 50.0)?;
        c.within(
            "wide_spacing_m",
            self.candidates.wide_spacing_m,
            0.0,
            1000.0,
        )?;
        let v = s.sub("verification");
        let v = Section(&v);
        let ver = &self.verification;
        v.non_negative("voxel_m", ver.voxel_m)?;
        v.non_negative("coarse_gate_m", ver.coarse_gate_m)?;
        v.count(
            "coarse_max_iterations",
            ver.coarse_max_iterations,
            0,
            MAX_ITERATIONS,
        )?;
        v.positive("fine_gate_m", ver.fine_gate_m)?;
        v.angle("wide_window_rad", ver.wide_window_rad)?;
        v.within(
            "wide_angular_step_rad",
            ver.wide_angular_step_rad,
            0.001,
            0.2,
        )?;
        v.within("wide_cell_m", ver.wide_cell_m, 0.01, 1.0)?;
        v.fraction("wide_max_runner_up_ratio", ver.wide_max_runner_up_ratio)?;
        v.fraction("wide_min_score", ver.wide_min_score)?;
        v.count(
            "fine_max_iterations",
            ver.fine_max_iterations,
            1,
            MAX_ITERATIONS,
        )?;
        let g = s.sub("gate");
        let g = Section(&g);
        g.fraction("min_inlier_fraction", self.gate.min_inlier_fraction)?;
        g.non_negative("max_inlier_rmse_m", self.gate.max_inlier_rmse_m)?;
        g.non_negative("max_correction_m", self.gate.max_correction_m)?;
        g.angle("max_correction_rad", self.gate.max_correction_rad)?;
        let c = s.sub("consistency");
        let c = Section(&c);
        let consistency = &self.consistency;
        c.non_negative("tolerance_m", consistency.tolerance_m)?;
        c.non_negative("tolerance_per_m", consistency.tolerance_per_m)?;
        c.angle("tolerance_rad", consistency.tolerance_rad)?;
        c.non_negative("tolerance_rad_per_m", consistency.tolerance_rad_per_m)?;
        c.non_negative("wide_support_m", consistency.wide_support_m)?;
        let e = s.sub("edges");
        let e = Section(&e);
        let edges = &self.edges;
        for (key, v) in [
            ("odometry_sigma_m", edges.odometry_sigma_m),
            ("odometry_sigma_rad", edges.odometry_sigma_rad),
            ("closure_sigma_m", edges.closure_sigma_m),
            ("closure_sigma_rad", edges.closure_sigma_rad),
            ("closure_kernel_width", edges.closure_kernel_width),
            ("wheel_sigma_m", edges.wheel_sigma_m),
            ("wheel_sigma_rad", edges.wheel_sigma_rad),
            ("wheel_kernel_width", edges.wheel_kernel_width),
        ] {
            e.positive(key, v)?;
        }
        for (key, v) in [
            ("closure_kernel_widening", edges.closure_kernel_widening),
            ("chain_rotation_fit_spread", edges.chain_rotation_fit_spread),
        ] {
            e.factor_at_least_one(key, v, " (1 = off)")?;
        }
        let o = s.sub("optimizer");
        let o = Section(&o);
        let opt = &self.optimizer;
        o.count("max_iterations", opt.max_iterations, 0, MAX_ITERATIONS)?;
        o.non_negative("relative_tolerance", opt.relative_tolerance)?;
        o.non_negative("absolute_tolerance", opt.absolute_tolerance)?;
        o.positive("lm_initial_lambda", opt.lm_initial_lambda)
    }
}

impl Validate for MappingConfig {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.positive("resolution_m", self.resolution_m)?;
        // Hits must add evidence of occupancy and misses of free space, and the clamps must
        // keep both reachable, or every cell ends the same.
        s.positive("log_odds_hit", self.log_odds_hit)?;
        s.negative("log_odds_miss", self.log_odds_miss)?;
        s.negative("log_odds_min", self.log_odds_min)?;
        s.positive("log_odds_max", self.log_odds_max)?;
        s.non_negative("unknown_band", self.unknown_band)?;
        s.non_negative("min_translation_m", self.min_translation_m)?;
        s.non_negative("min_rotation_rad", self.min_rotation_rad)?;
        s.non_negative("growth_margin_m", self.growth_margin_m)?;
        s.fraction("spill_min_hit_fraction", self.spill_min_hit_fraction)?;
        s.count("max_map_cells", self.max_map_cells, 1, usize::MAX)
    }
}

impl Validate for KinectCalibration {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        for (i, v) in self.position_body_m.iter().enumerate() {
            s.finite(&format!("position_body_m[{i}]"), *v)?;
        }
        for (key, v) in [
            ("roll_rad", self.roll_rad),
            ("pitch_rad", self.pitch_rad),
            ("yaw_rad", self.yaw_rad),
            ("cu_px", self.cu_px),
            ("cv_px", self.cv_px),
            ("disparity_scale", self.disparity_scale),
            ("disparity_offset", self.disparity_offset),
            ("depth_numerator_m", self.depth_numerator_m),
            ("rgb_a", self.rgb_a),
            ("rgb_b_i", self.rgb_b_i),
            ("rgb_c", self.rgb_c),
            ("rgb_b_j", self.rgb_b_j),
        ] {
            s.finite(key, v)?;
        }
        s.positive("fx_px", self.fx_px)?;
        s.positive("fy_px", self.fy_px)?;
        // The RGB pixel is divided by it.
        s.require(
            self.rgb_s.is_finite() && self.rgb_s != 0.0,
            "rgb_s",
            self.rgb_s,
            "a finite number other than 0",
        )
    }
}

impl Validate for TextureConfig {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.finite("floor_height_m", self.floor_height_m)?;
        s.non_negative("floor_tolerance_m", self.floor_tolerance_m)?;
        s.non_negative("min_depth_m", self.min_depth_m)?;
        s.require(
            self.max_depth_m.is_finite() && self.max_depth_m > self.min_depth_m,
            "max_depth_m",
            self.max_depth_m,
            format!("a finite number > min_depth_m = {}", self.min_depth_m),
        )?;
        // Strides step through frames and pixels: 0 would never advance.
        s.count("frame_stride", self.frame_stride, 1, usize::MAX)?;
        s.count("pixel_stride", self.pixel_stride, 1, usize::MAX)?;
        s.non_negative("max_pair_dt_s", self.max_pair_dt_s)?;
        self.calibration.check(&s.sub("calibration"))
    }
}

impl Validate for BevParams {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.positive("metres_per_pixel", self.metres_per_pixel)?;
        s.count("max_side_px", self.max_side_px, 1, 65_535)?;
        s.non_negative("margin_m", self.margin_m)?;
        s.within("low_percentile", self.low_percentile, 0.0, 100.0)?;
        s.within(
            "high_percentile",
            self.high_percentile,
            self.low_percentile,
            100.0,
        )
    }
}

impl Validate for KittiConfig {
    fn check(&self, section: &str) -> Checked {
        let s = Section(section);
        s.finite("vertical_correction_deg", self.vertical_correction_deg)?;
        s.non_negative("min_range_m", self.min_range_m)?;
        s.require(
            self.max_range_m.is_finite() && self.max_range_m > self.min_range_m,
            "max_range_m",
            self.max_range_m,
            format!("a finite number > min_range_m = {}", self.min_range_m),
        )?;
        self.registration.check(&s.sub("registration"))?;
        // The normals come from a 2D scan's beam order; a Velodyne cloud has none.
        Section(&s.sub("registration.icp")).require(
            !self.registration.icp.point_to_line,
            "point_to_line",
            true,
            "false (point-to-line is 2D only)",
        )?;
        s.positive("output_map_voxel_m", self.output_map_voxel_m)?;
        self.bev.check(&s.sub("bev"))?;
        self.loop_closure.check(&s.sub("loop_closure"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_out_of_range_value_names_section_key_value_and_range() {
        let mut params = ScanToMapParams::default();
        params.voxels.map_voxel_m = 0.0;
        let e = params.check("matching").unwrap_err().to_string();
        assert_eq!(
            e,
            "[matching.voxels] map_voxel_m = 0: must be a finite number > 0"
        );
        let mut params = ScanToMapParams::default();
        params.voxels.scan_voxel_m = f64::NAN;
        let e = params.check("matching").unwrap_err().to_string();
        assert_eq!(
            e,
            "[matching.voxels] scan_voxel_m = NaN: must be a finite number > 0"
        );
        let mut params = ScanToMapParams::default();
        params.retry.gate_m = -1.0;
        let e = params.check("matching").unwrap_err().to_string();
        assert!(e.starts_with("[matching.retry] gate_m = -1"), "{e}");
        let mut params = ScanToMapParams::default();
        params.retry.yaw_steps = 101;
        let e = params.check("kitti.registration").unwrap_err().to_string();
        assert!(
            e.starts_with("[kitti.registration.retry] yaw_steps = 101"),
            "{e}"
        );
    }

    #[test]
    fn sub_sections_are_named() {
        let mut kitti = KittiConfig::default();
        kitti.registration.icp.max_iterations = 0;
        let e = kitti.check("kitti").unwrap_err().to_string();
        assert!(
            e.starts_with("[kitti.registration.icp] max_iterations = 0"),
            "{e}"
        );
        let mut lc = LoopClosureConfig::default();
        lc.gate.min_inlier_fraction = 1.5;
        let e = lc.check("loop_closure").unwrap_err().to_string();
        assert!(
            e.starts_with("[loop_closure.gate] min_inlier_fraction = 1.5"),
            "{e}"
        );
        let mut lc = LoopClosureConfig::default();
        lc.edges.chain_rotation_fit_spread = 0.5;
        let e = lc.check("loop_closure").unwrap_err().to_string();
        assert_eq!(
            e,
            "[loop_closure.edges] chain_rotation_fit_spread = 0.5: must be a finite number >= 1 (1 = off)"
        );
    }

    #[test]
    fn point_to_line_is_refused_in_3d_and_its_along_fraction_bounded() {
        let mut kitti = KittiConfig::default();
        kitti.registration.icp.point_to_line = true;
        let e = kitti.check("kitti").unwrap_err().to_string();
        assert!(
            e.starts_with("[kitti.registration.icp] point_to_line = true"),
            "{e}"
        );
        let mut p = ScanToMapParams::default();
        p.icp.point_to_line = true;
        assert!(p.check("matching").is_ok());
        p.icp.line_along_fraction = 1.5;
        let e = p.check("matching").unwrap_err().to_string();
        assert!(
            e.starts_with("[matching.icp] line_along_fraction = 1.5"),
            "{e}"
        );
    }

    #[test]
    fn two_stage_downsampling_needs_a_scan_voxel_at_least_the_insert_voxel() {
        let mut p = KittiConfig::default().registration;
        assert!(p.check("kitti.registration").is_ok());
        p.voxels.scan_voxel_m = 0.4 * p.voxels.map_voxel_m;
        let e = p.check("kitti.registration").unwrap_err().to_string();
        assert!(
            e.starts_with("[kitti.registration.voxels] scan_voxel_m = 0.4")
                && e.contains("two_stage"),
            "{e}"
        );
        p.voxels.two_stage_downsampling = false;
        assert!(p.check("kitti.registration").is_ok());
    }
}
