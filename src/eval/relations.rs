//! The relative-pose metric of Kümmerle et al., "On measuring the accuracy of SLAM
//! algorithms" (Autonomous Robots 27(4), 2009), as used by the Freiburg SLAM benchmark
//! (`*.relations` files).
//!
//! For each reference relation (t1, t2, δ*), with δ* the motion from the pose at t1 to the pose
//! at t2 expressed in t1's frame: δ = x_t1⁻¹ ⊕ x_t2 of the estimate, error = δ ⊖ δ* = δ*⁻¹ ⊕ δ;
//! translational error ‖trans(error)‖ (m), rotational error = |rotation angle of error| (deg;
//! the |wrapped yaw difference| for planar motion). Reported: mean and population standard
//! deviation (divide by N) of both, and the means of their squares (m², deg²).

use crate::base::time_index::TimeIndex;
use crate::base::tum::StampedPose;
use crate::error::{Error, Result, WithPath};
use crate::geometry::Rigid3;
use nalgebra::{Rotation3, Vector3};
use std::path::Path;

/// Relation timestamps match trajectory stamps within this (s): TUM files carry 6 decimals.
pub const STAMP_TOLERANCE_S: f64 = 1e-4;

/// One reference relation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Relation {
    /// Time of the first pose (s).
    pub t1_s: f64,
    /// Time of the second pose (s).
    pub t2_s: f64,
    /// `T_pose1_pose2`: the reference motion from the pose at t1 to the pose at t2, in t1's
    /// frame.
    pub delta: Rigid3,
}

impl Relation {
    /// From the file's fields: translation (m) and roll, pitch, yaw (rad), rotation
    /// R = Rz(yaw) · Ry(pitch) · Rx(roll).
    pub fn from_xyz_rpy(t1_s: f64, t2_s: f64, xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        let rotation = Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        Self {
            t1_s,
            t2_s,
            delta: Rigid3::new(*rotation.matrix(), Vector3::from(xyz)),
        }
    }
}

/// The errors of one matched relation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelationError {
    /// Index of the relation in the input slice.
    pub index: usize,
    /// Translational error (m).
    pub trans_m: f64,
    /// Rotational error (deg), in [0, 180].
    pub rot_deg: f64,
}

/// The metric over all matched relations. JSON keys: `matched`, `unmatched`, `trans_mean_m`,
/// `trans_std_m`, `rot_mean_deg`, `rot_std_deg`, `trans_sq_mean` (m²), `rot_sq_mean` (deg²).
/// With no matched relation the statistics are NaN (JSON `null`).
#[derive(Clone, Debug, serde::Serialize)]
pub struct RelationsReport {
    pub matched: usize,
    pub unmatched: usize,
    pub trans_mean_m: f64,
    pub trans_std_m: f64,
    pub rot_mean_deg: f64,
    pub rot_std_deg: f64,
    pub trans_sq_mean: f64,
    pub rot_sq_mean: f64,
    /// Per matched relation, in input order.
    #[serde(skip)]
    pub errors: Vec<RelationError>,
    /// Indices of the relations with a timestamp missing from the trajectory.
    #[serde(skip)]
    pub unmatched_indices: Vec<usize>,
}

/// Reads a relations file: one relation per line, `t1 t2 x y z roll pitch yaw` (s, s, m, m, m,
/// rad, rad, rad). Blank lines and lines starting with `#` are skipped.
pub fn read_relations(path: &Path) -> Result<Vec<Relation>> {
    let text = std::fs::read_to_string(path).with_path(path)?;
    parse_relations(path, &text)
}

/// [`read_relations`] on text already in memory (`path` only names the file in errors).
pub fn parse_relations(path: &Path, text: &str) -> Result<Vec<Relation>> {
    let mut relations = Vec::new();
    for (_, values) in
        crate::base::numeric::parse_rows::<8>(path, text, "t1 t2 x y z roll pitch yaw")?
    {
        relations.push(Relation::from_xyz_rpy(
            values[0],
            values[1],
            [values[2], values[3], values[4]],
            [values[5], values[6], values[7]],
        ));
    }
    if relations.is_empty() {
        return Err(Error::file(path, "no relations"));
    }
    Ok(relations)
}

/// The error of one relation given the estimated poses at t1 and t2 (`T_world_pose`).
pub fn relation_error(pose1: &Rigid3, pose2: &Rigid3, reference: &Rigid3) -> (f64, f64) {
    let delta = pose1.between(pose2);
    let error = reference.between(&delta);
    (
        error.translation.norm(),
        error.rotation_angle().to_degrees(),
    )
}

/// Scores `trajectory` against `relations`: timestamps are matched to trajectory stamps
/// within [`STAMP_TOLERANCE_S`] (nearest stamp); relations with an unmatched timestamp are
/// counted in `unmatched` (and listed in `unmatched_indices`), never silently dropped.
pub fn evaluate(trajectory: &[StampedPose], relations: &[Relation]) -> RelationsReport {
    let index = TimeIndex::new(trajectory.iter().map(|p| p.time_s));
    let mut errors = Vec::with_capacity(relations.len());
    let mut unmatched_indices = Vec::new();
    for (i, relation) in relations.iter().enumerate() {
        let first = index.nearest(relation.t1_s, STAMP_TOLERANCE_S);
        let second = index.nearest(relation.t2_s, STAMP_TOLERANCE_S);
        match (first, second) {
            (Some(a), Some(b)) => {
                let (trans_m, rot_deg) =
                    relation_error(&trajectory[a].pose, &trajectory[b].pose, &relation.delta);
                errors.push(RelationError {
                    index: i,
                    trans_m,
                    rot_deg,
                });
            }
            _ => unmatched_indices.push(i),
        }
    }
    let trans: Vec<f64> = errors.iter().map(|e| e.trans_m).collect();
    let rot: Vec<f64> = errors.iter().map(|e| e.rot_deg).collect();
    let (trans_mean_m, trans_std_m, trans_sq_mean) = mean_std_sq(&trans);
    let (rot_mean_deg, rot_std_deg, rot_sq_mean) = mean_std_sq(&rot);
    RelationsReport {
        matched: errors.len(),
        unmatched: unmatched_indices.len(),
        trans_mean_m,
        trans_std_m,
        rot_mean_deg,
        rot_std_deg,
        trans_sq_mean,
        rot_sq_mean,
        errors,
        unmatched_indices,
    }
}

/// Mean, population standard deviation and mean of squares (NaN for no values).
fn mean_std_sq(values: &[f64]) -> (f64, f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let sq_mean = values.iter().map(|v| v * v).sum::<f64>() / n;
    (mean, variance.sqrt(), sq_mean)
}

/// The human-readable summary printed by `gridslam eval relations` without `--json`.
pub fn format_table(report: &RelationsReport) -> String {
    format!(
        "relations: {} matched, {} unmatched\n\
         {:<10} {:>10} {:>10} {:>12}\n\
         {:<10} {:>10.4} {:>10.4} {:>12.6}\n\
         {:<10} {:>10.4} {:>10.4} {:>12.6}\n",
        report.matched,
        report.unmatched,
        "",
        "mean",
        "std",
        "mean sq",
        "trans [m]",
        report.trans_mean_m,
        report.trans_std_m,
        report.trans_sq_mean,
        "rot [deg]",
        report.rot_mean_deg,
        report.rot_std_deg,
        report.rot_sq_mean,
    )
}
