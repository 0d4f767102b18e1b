//! The course's 3D ICP warm-up (`gridslam icp MODEL CLOUD`, glue in `crate::cli::icp`):
//! aligning a canonical object model to a measured Kinect cloud with the same generic ICP the
//! 2D robot uses (instantiated for D = 3).
//!
//! Partial views only show the front of an object, so the alignment is solved in the
//! well-posed direction — every *measured* point has a counterpart on the full model — and
//! inverted: ICP finds `T_model_cloud`, the reported pose is `T_cloud_model`. From a single
//! start ICP can lock onto a mirrored pose, so starts are taken on a grid of yaw angles about
//! the vertical (z) axis and the start with the smallest median residual wins.

use crate::base::atomic::write_with;
use crate::error::{Error, Result};
use crate::geometry::{Point, Rigid3};
use crate::matching::icp::{IcpParams, KdTarget, RobustKernel, align};
use crate::matching::voxel::voxel_downsample;
use nalgebra::{Rotation3, Vector3};
use serde::Serialize;
use std::path::Path;

/// Tuning of the warm-up alignment.
#[derive(Clone, Copy, Debug)]
pub struct WarmupParams {
    /// Voxel size (m) both clouds are downsampled to for the multi-start search.
    pub coarse_voxel_m: f64,
    /// Voxel size (m) for the refinement of the best starts.
    pub voxel_m: f64,
    /// How many of the best coarse starts are refined.
    pub refined_starts: usize,
    /// Coarse gate (m) for the first ICP stage from each start.
    pub coarse_gate_m: f64,
    /// Fine gate (m) for the refinement.
    pub fine_gate_m: f64,
    /// A measured point within this distance (m) of the model counts as an inlier in the report.
    pub inlier_distance_m: f64,
}

impl Default for WarmupParams {
    fn default() -> Self {
        Self {
            coarse_voxel_m: 0.01,
            voxel_m: 0.004,
            refined_starts: 3,
            coarse_gate_m: 0.05,
            fine_gate_m: 0.015,
            inlier_distance_m: 0.01,
        }
    }
}

/// The `--json` object.
#[derive(Clone, Debug, Serialize)]
pub struct WarmupReport {
    /// Row-major 3×3 rotation of `T_cloud_model`.
    pub rotation: [[f64; 3]; 3],
    /// Translation of `T_cloud_model` (m).
    pub translation: [f64; 3],
    /// RMS distance (m) of measured points within `inlier_distance_m` of the aligned model.
    pub inlier_rmse_m: f64,
    /// Fraction of measured points within `inlier_distance_m` of the aligned model.
    pub inlier_fraction: f64,
    /// ICP iterations of the winning start (coarse + fine).
    pub iterations: usize,
    /// Whether the winning start's fine ICP converged (false: it stopped at its cap of
    /// `fine_max_iterations`).
    pub converged: bool,
    /// The fine ICP's iteration cap.
    pub fine_max_iterations: usize,
    /// Median over measured points of the distance to the nearest aligned model point (m).
    pub median_cloud_to_model_m: f64,
    /// The initial yaw (deg) of the winning start.
    pub best_start_yaw_deg: f64,
}

/// The winning alignment and its statistics.
pub struct Warmup {
    pub t_cloud_model: Rigid3,
    pub report: WarmupReport,
}

/// Aligns `model` to `cloud` from `yaw_grid` starts and returns the best.
pub fn align_model_to_cloud(
    model: &[Point<3>],
    cloud: &[Point<3>],
    yaw_grid: usize,
    params: &WarmupParams,
) -> Warmup {
    let coarse_model = KdTarget::new(voxel_downsample(model, params.coarse_voxel_m));
    let coarse_cloud = voxel_downsample(cloud, params.coarse_voxel_m);
    let model_target = KdTarget::new(voxel_downsample(model, params.voxel_m));
    let cloud_sample = voxel_downsample(cloud, params.voxel_m);
    let centroid = |pts: &[Point<3>]| pts.iter().sum::<Point<3>>() / pts.len() as f64;
    let (model_centroid, cloud_centroid) = (centroid(model), centroid(cloud));
    let coarse = IcpParams {
        max_iterations: 40,
        max_correspondence_m: params.coarse_gate_m,
        kernel: RobustKernel::GemanMcClure,
        ..IcpParams::default()
    };
    let fine = IcpParams {
        max_iterations: 60,
        max_correspondence_m: params.fine_gate_m,
        ..coarse
    };
    // Coarse stage from every start: (score, T_model_cloud, iterations, start yaw).
    let mut starts: Vec<(f64, Rigid3, usize, f64)> = (0..yaw_grid.max(1))
        .map(|k| {
            let yaw = k as f64 * std::f64::consts::TAU / yaw_grid.max(1) as f64;
            // Model rotated by yaw about its centroid and moved onto the cloud centroid; ICP
            // solves the inverse direction (cloud → model).
            let rotation = *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix();
            let t_cloud_model_0 = Rigid3::new(rotation, cloud_centroid - rotation * model_centroid);
            let r = align(
                &coarse_cloud,
                &coarse_model,
                &t_cloud_model_0.inverse(),
                &coarse,
            );
            (
                median_distance(&coarse_cloud, &coarse_model, &r.transform),
                r.transform,
                r.iterations,
                yaw,
            )
        })
        .collect();
    // Stable sort on the score (ties keep grid order), so the choice is deterministic.
    starts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let best = starts
        .iter()
        .take(params.refined_starts.max(1))
        .map(|(_, t, iterations, yaw)| {
            let r = align(&cloud_sample, &model_target, t, &fine);
            let score = median_distance(&cloud_sample, &model_target, &r.transform);
            (
                score,
                r.transform,
                iterations + r.iterations,
                *yaw,
                r.converged,
            )
        })
        .min_by(|a, b| a.0.total_cmp(&b.0));
    let (_, t_model_cloud, iterations, yaw, converged) = best.expect("at least one start");
    // Final statistics on the full-resolution clouds.
    let t_cloud_model = t_model_cloud.inverse();
    let aligned_model = KdTarget::new(t_cloud_model.transform_points(model));
    let distances: Vec<f64> = cloud
        .iter()
        .map(|p| {
            aligned_model
                .nearest(p)
                .map_or(f64::INFINITY, |(_, d2)| d2.sqrt())
        })
        .collect();
    let inliers: Vec<f64> = distances
        .iter()
        .copied()
        .filter(|d| *d <= params.inlier_distance_m)
        .collect();
    let r = &t_cloud_model.rotation;
    Warmup {
        t_cloud_model,
        report: WarmupReport {
            rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
            translation: t_cloud_model.translation.into(),
            inlier_rmse_m: if inliers.is_empty() {
                f64::NAN
            } else {
                (inliers.iter().map(|d| d * d).sum::<f64>() / inliers.len() as f64).sqrt()
            },
            inlier_fraction: inliers.len() as f64 / cloud.len() as f64,
            iterations,
            converged,
            fine_max_iterations: fine.max_iterations,
            median_cloud_to_model_m: median(distances),
            best_start_yaw_deg: yaw.to_degrees(),
        },
    }
}

fn median_distance(source: &[Point<3>], target: &KdTarget<3>, t: &Rigid3) -> f64 {
    median(
        source
            .iter()
            .map(|p| {
                target
                    .nearest(&t.transform_point(p))
                    .map_or(f64::INFINITY, |(_, d2)| d2.sqrt())
            })
            .collect(),
    )
}

fn median(mut values: Vec<f64>) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Three orthographic views side by side — top (x-y), front (y-z), side (x-z) — of the aligned
/// model (red) drawn over the measured cloud (blue), on a shared metric scale.
pub fn write_views_png(path: &Path, model: &[Point<3>], cloud: &[Point<3>]) -> Result<()> {
    const PANEL: u32 = 400;
    const PAD: f64 = 0.1;
    let all = || model.iter().chain(cloud);
    let lo = all().fold(Point::<3>::repeat(f64::INFINITY), |a, p| a.inf(p));
    let hi = all().fold(Point::<3>::repeat(f64::NEG_INFINITY), |a, p| a.sup(p));
    let span = (hi - lo).max() * (1.0 + 2.0 * PAD);
    let center = (hi + lo) / 2.0;
    let mut img = image::RgbImage::from_pixel(PANEL * 3, PANEL, image::Rgb([255, 255, 255]));
    let views: [(usize, usize); 3] = [(0, 1), (1, 2), (0, 2)];
    for (panel, (a, b)) in views.iter().enumerate() {
        for (points, colour) in [(cloud, [40, 90, 220]), (model, [220, 40, 40])] {
            for p in points {
                let u = ((p[*a] - center[*a]) / span + 0.5) * PANEL as f64;
                let v = (0.5 - (p[*b] - center[*b]) / span) * PANEL as f64;
                if u >= 0.0 && v >= 0.0 && (u as u32) < PANEL && (v as u32) < PANEL {
                    img.put_pixel(
                        panel as u32 * PANEL + u as u32,
                        v as u32,
                        image::Rgb(colour),
                    );
                }
            }
        }
        for y in 0..PANEL {
            img.put_pixel(panel as u32 * PANEL, y, image::Rgb([0, 0, 0]));
        }
    }
    write_with(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png)
            .map_err(|e| Error::file(path, e))
    })
}
