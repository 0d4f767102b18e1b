//! The pose groups SE(2) and SE(3) as types ([`Se2`], [`Se3`]), with the two edge costs the
//! optimiser can minimise and their analytic Jacobians.
//!
//! Tangent convention (both groups): δ = (ρ, φ) with ρ ∈ ℝᴰ the translation part and φ the
//! rotation part (1 angle in 2D, a rotation vector in 3D), applied on the right:
//! `x ⊕ δ = (R·Exp(φ), t + R ρ)`. All Jacobians below are with respect to this perturbation.
//!
//! Costs per edge i→j with measurement z = T_i_j (the pose of j in i's frame):
//! - g2o: e = [t; rot](z⁻¹ xᵢ⁻¹ xⱼ), rot = θ (2D) or the quaternion vector part normalised to
//!   w ≥ 0 (3D, as g2o's `EdgeSE3`), cost eᵀΩe.
//! - SE-Sync (Rosen et al. 2019, Problem 1): κ‖Rⱼ − Rᵢ R̃‖²_F + τ‖tⱼ − tᵢ − Rᵢ t̃‖², with κ, τ
//!   derived from Ω as in SE-Sync's `read_g2o_file`. Its global optimum is the published f*.

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use crate::geometry::{Rigid, Rigid2, Rigid3};
use nalgebra::{Matrix3, Matrix6, Rotation3, SMatrix, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Largest tangent dimension (SE(3)).
pub const MAX_DOF: usize = 6;
/// Largest residual length (the SE-Sync cost in 3D: 9 rotation + 3 translation entries).
pub const MAX_RESIDUAL: usize = 12;

/// Which objective the optimiser minimises.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Cost {
    /// g2o's χ² = Σ eᵀΩe with the full information matrices (what g2o and gtsam minimise).
    #[default]
    G2o,
    /// SE-Sync's objective F (chordal rotation residual, isotropic weights κ, τ).
    Sesync,
}

/// One edge's residual and its Jacobians with respect to the two poses (row-major, `rows` ×
/// DOF used, at most R rows: [`MAX_DOF`] for the g2o cost, [`MAX_RESIDUAL`] for SE-Sync's).
/// Fixed-capacity arrays so that the per-edge work allocates nothing.
#[derive(Clone, Copy, Debug)]
pub struct Linearized<const R: usize> {
    pub rows: usize,
    pub residual: [f64; R],
    pub jac_from: [[f64; MAX_DOF]; R],
    pub jac_to: [[f64; MAX_DOF]; R],
}

impl<const R: usize> Linearized<R> {
    fn zeros(rows: usize) -> Self {
        Self {
            rows,
            residual: [0.0; R],
            jac_from: [[0.0; MAX_DOF]; R],
            jac_to: [[0.0; MAX_DOF]; R],
        }
    }
}

/// A pose group the optimiser is generic over. Implemented by [`Se2`] (poses [`Rigid2`],
/// information 3×3 over (x, y, θ)) and [`Se3`] (poses [`Rigid3`], information 6×6 over
/// (x, y, z, qx, qy, qz) as in g2o files).
pub trait PoseGroup: Copy + Clone + std::fmt::Debug + Default + Send + Sync + 'static {
    type Pose: Copy + Clone + std::fmt::Debug + PartialEq + Default + Send + Sync;
    type Information: Copy + Clone + std::fmt::Debug + PartialEq + Send + Sync;
    /// Space dimension D (2 or 3).
    const DIM: usize;
    /// Tangent dimension (3 or 6).
    const DOF: usize;
    /// g2o tags and field counts.
    const VERTEX_TAG: &'static str;
    const EDGE_TAG: &'static str;
    const POSE_FIELDS: usize;

    fn identity() -> Self::Pose;
    fn compose(a: &Self::Pose, b: &Self::Pose) -> Self::Pose;
    fn inverse(a: &Self::Pose) -> Self::Pose;
    /// `pose ⊕ delta` (see the module doc); `delta.len() == DOF`.
    fn retract(pose: &Self::Pose, delta: &[f64]) -> Self::Pose;
    /// Position (m); z = 0 in 2D.
    fn position(pose: &Self::Pose) -> [f64; 3];
    /// True when every number in the pose is finite.
    fn pose_is_finite(pose: &Self::Pose) -> bool;

    fn information_entry(info: &Self::Information, row: usize, col: usize) -> f64;
    fn information_from_fn(f: impl FnMut(usize, usize) -> f64) -> Self::Information;
    /// The diagonal information of a measurement with translation standard deviation
    /// `sigma_m` on every axis and rotation standard deviation `sigma_rad`, in this group's
    /// g2o error order.
    fn isotropic_information(sigma_m: f64, sigma_rad: f64) -> Self::Information;
    /// Identity information (unit weights).
    fn information_identity() -> Self::Information {
        Self::information_from_fn(|r, c| if r == c { 1.0 } else { 0.0 })
    }
    /// Upper Cholesky factor U (Ω = UᵀU, so eᵀΩe = ‖U e‖²) row-major in a DOF×DOF block, or
    /// None when Ω is not symmetric positive definite (or not finite).
    fn information_sqrt(info: &Self::Information) -> Option<[f64; MAX_DOF * MAX_DOF]>;
    /// SE-Sync's (κ, τ) for this information matrix.
    fn sesync_weights(info: &Self::Information) -> (f64, f64);

    /// g2o error e (first DOF entries) and, when `jacobians`, its Jacobians.
    fn g2o_linearize(
        z: &Self::Pose,
        x_from: &Self::Pose,
        x_to: &Self::Pose,
        jacobians: bool,
    ) -> Linearized<MAX_DOF>;
    /// Unweighted SE-Sync residual (first D² rotation entries, then D translation entries).
    fn sesync_linearize(
        z: &Self::Pose,
        x_from: &Self::Pose,
        x_to: &Self::Pose,
        jacobians: bool,
    ) -> Linearized<MAX_RESIDUAL>;

    /// Pose from its g2o fields (`x y θ`, or `x y z qx qy qz qw`).
    fn pose_from_fields(fields: &[f64]) -> Self::Pose;
    /// The g2o fields of a pose (quaternion with w ≥ 0).
    fn pose_to_fields(pose: &Self::Pose) -> Vec<f64>;
}

/// SE(2): planar poses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Se2;

/// SE(3): spatial poses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Se3;

/// Number of rotation coordinates φ in D dimensions (1 or 3).
const fn rotation_dof(dim: usize) -> usize {
    if dim == 2 { 1 } else { 3 }
}

/// The k-th so(D) generator for the rotation coordinates φ (k < 1 in 2D, k < 3 in 3D).
fn generator<const D: usize>(k: usize) -> SMatrix<f64, D, D> {
    let mut g = SMatrix::<f64, D, D>::zeros();
    let (a, b) = if D == 2 {
        (1, 0)
    } else {
        [(2, 1), (0, 2), (1, 0)][k]
    };
    g[(a, b)] = 1.0;
    g[(b, a)] = -1.0;
    g
}

/// The SE-Sync residual and Jacobians, generic over D (see the module doc).
fn sesync_linearize_generic<const D: usize>(
    z: &Rigid<D>,
    x_from: &Rigid<D>,
    x_to: &Rigid<D>,
    jacobians: bool,
) -> Linearized<MAX_RESIDUAL> {
    let rot_rows = D * D;
    let mut out = Linearized::zeros(rot_rows + D);
    let rot_err = x_to.rotation - x_from.rotation * z.rotation;
    let t_err = x_to.translation - x_from.translation - x_from.rotation * z.translation;
    out.residual[..rot_rows].copy_from_slice(rot_err.as_slice());
    out.residual[rot_rows..rot_rows + D].copy_from_slice(t_err.as_slice());
    if !jacobians {
        return out;
    }
    for a in 0..D {
        for b in 0..D {
            out.jac_from[rot_rows + a][b] = -x_from.rotation[(a, b)];
            out.jac_to[rot_rows + a][b] = x_to.rotation[(a, b)];
        }
    }
    for k in 0..rotation_dof(D) {
        let g = generator::<D>(k);
        let col = D + k;
        let d_t_from = -(x_from.rotation * g * z.translation);
        for a in 0..D {
            out.jac_from[rot_rows + a][col] = d_t_from[a];
        }
        let d_rot_from = -(x_from.rotation * g * z.rotation);
        let d_rot_to = x_to.rotation * g;
        for idx in 0..rot_rows {
            out.jac_from[idx][col] = d_rot_from.as_slice()[idx];
            out.jac_to[idx][col] = d_rot_to.as_slice()[idx];
        }
    }
    out
}

/// SE-Sync's term κ‖Rⱼ − Rᵢ R̃‖²_F + τ‖tⱼ − tᵢ − Rᵢ t̃‖² for one edge.
pub fn sesync_term<const D: usize>(
    z: &Rigid<D>,
    x_from: &Rigid<D>,
    x_to: &Rigid<D>,
    kappa: f64,
    tau: f64,
) -> f64 {
    let rot_err = x_to.rotation - x_from.rotation * z.rotation;
    let t_err = x_to.translation - x_from.translation - x_from.rotation * z.translation;
    kappa * rot_err.norm_squared() + tau * t_err.norm_squared()
}

/// The g2o error of E = z⁻¹ xᵢ⁻¹ xⱼ and its Jacobians, generic over D. `rot_param` gives the
/// rotational error coordinates of R_E and their derivative with respect to a right
/// perturbation of R_E (rows × nrot).
fn g2o_linearize_generic<const D: usize>(
    z: &Rigid<D>,
    x_from: &Rigid<D>,
    x_to: &Rigid<D>,
    jacobians: bool,
    rot_param: impl Fn(&SMatrix<f64, D, D>) -> ([f64; 3], [[f64; 3]; 3]),
) -> Linearized<MAX_DOF> {
    let nrot = rotation_dof(D);
    let dof = D + nrot;
    let mut out = Linearized::zeros(dof);
    let error_pose = z.inverse().compose(&x_from.between(x_to));
    let (rot, d_rot) = rot_param(&error_pose.rotation);
    out.residual[..D].copy_from_slice(error_pose.translation.as_slice());
    out.residual[D..dof].copy_from_slice(&rot[..nrot]);
    if !jacobians {
        return out;
    }
    // d e / d(right perturbation of E): blockdiag(R_E, d_rot).
    let mut d_error = [[0.0; MAX_DOF]; MAX_DOF];
    for a in 0..D {
        for b in 0..D {
            d_error[a][b] = error_pose.rotation[(a, b)];
        }
    }
    for a in 0..nrot {
        for b in 0..nrot {
            d_error[D + a][D + b] = d_rot[a][b];
        }
    }
    // Perturbing x_to on the right perturbs E on the right by the same δ.
    for (row, d_row) in out.jac_to.iter_mut().zip(d_error.iter()).take(dof) {
        row[..dof].copy_from_slice(&d_row[..dof]);
    }
    // Perturbing x_from by δ perturbs E on the right by −Ad(T) δ, T = xⱼ⁻¹ xᵢ, with the
    // adjoint Ad(T) = [[R, A], [0, B]]: per rotation coordinate k, column k of A is
    // −(R Gₖ Rᵀ) t and column k of B holds the rotation coordinates of R Gₖ Rᵀ. In 3D R Gₖ Rᵀ = [R eₖ]×, so
    // A = [t]× R and B = R; in 2D R G Rᵀ = G, so A = (t_y, −t_x)ᵀ and B = 1.
    let t_to_from = x_to.between(x_from);
    let (r, t) = (&t_to_from.rotation, &t_to_from.translation);
    let mut a = [[0.0; 3]; 3];
    let mut b = [[0.0; 3]; 3];
    if D == 3 {
        for k in 0..3 {
            let c = [r[(0, k)], r[(1, k)], r[(2, k)]];
            a[0][k] = t[1] * c[2] - t[2] * c[1];
            a[1][k] = t[2] * c[0] - t[0] * c[2];
            a[2][k] = t[0] * c[1] - t[1] * c[0];
            for m in 0..3 {
                b[m][k] = c[m];
            }
        }
    } else {
        a[0][0] = t[1];
        a[1][0] = -t[0];
        b[0][0] = 1.0;
    }
    // jac_from = −blockdiag(R_E, d_rot) Ad(T).
    for row in 0..D {
        for c in 0..D {
            let s: f64 = (0..D)
                .map(|m| error_pose.rotation[(row, m)] * r[(m, c)])
                .sum();
            out.jac_from[row][c] = -s;
        }
        for k in 0..nrot {
            let s: f64 = (0..D)
                .map(|m| error_pose.rotation[(row, m)] * a[m][k])
                .sum();
            out.jac_from[row][D + k] = -s;
        }
    }
    for row in 0..nrot {
        for k in 0..nrot {
            let s: f64 = (0..nrot).map(|m| d_rot[row][m] * b[m][k]).sum();
            out.jac_from[D + row][D + k] = -s;
        }
    }
    out
}

/// Upper Cholesky factor of a symmetric N×N matrix, row-major into a MAX_DOF² block.
fn upper_cholesky<const N: usize>(info: &SMatrix<f64, N, N>) -> Option<[f64; MAX_DOF * MAX_DOF]> {
    if !info.iter().all(|v| v.is_finite()) {
        return None;
    }
    let asym = (info - info.transpose()).abs().max();
    if asym > 1e-9 * info.abs().max().max(1.0) {
        return None;
    }
    let chol = nalgebra::Cholesky::new(*info)?;
    let lower = chol.l();
    let mut out = [0.0; MAX_DOF * MAX_DOF];
    for r in 0..N {
        for c in 0..N {
            // U = Lᵀ.
            out[r * MAX_DOF + c] = lower[(c, r)];
        }
    }
    if lower.diagonal().iter().all(|d| *d > 0.0 && d.is_finite()) {
        Some(out)
    } else {
        None
    }
}

impl PoseGroup for Se2 {
    type Pose = Rigid2;
    type Information = SMatrix<f64, 3, 3>;
    const DIM: usize = 2;
    const DOF: usize = 3;
    const VERTEX_TAG: &'static str = "VERTEX_SE2";
    const EDGE_TAG: &'static str = "EDGE_SE2";
    const POSE_FIELDS: usize = 3;

    fn isotropic_information(sigma_m: f64, sigma_rad: f64) -> Self::Information {
        SMatrix::<f64, 3, 3>::from_diagonal(&Vector3::new(
            1.0 / (sigma_m * sigma_m),
            1.0 / (sigma_m * sigma_m),
            1.0 / (sigma_rad * sigma_rad),
        ))
    }

    fn identity() -> Rigid2 {
        Rigid2::identity()
    }
    fn compose(a: &Rigid2, b: &Rigid2) -> Rigid2 {
        a.compose(b)
    }
    fn inverse(a: &Rigid2) -> Rigid2 {
        a.inverse()
    }
    fn retract(pose: &Rigid2, delta: &[f64]) -> Rigid2 {
        let step = Rigid2::from_xy_yaw(0.0, 0.0, delta[2]);
        Rigid2::new(
            pose.rotation * step.rotation,
            pose.translation + pose.rotation * nalgebra::Vector2::new(delta[0], delta[1]),
        )
    }
    fn position(pose: &Rigid2) -> [f64; 3] {
        [pose.translation.x, pose.translation.y, 0.0]
    }
    fn pose_is_finite(pose: &Rigid2) -> bool {
        pose.rotation
            .iter()
            .chain(pose.translation.iter())
            .all(|v| v.is_finite())
    }
    fn information_entry(info: &Self::Information, row: usize, col: usize) -> f64 {
        info[(row, col)]
    }
    fn information_from_fn(f: impl FnMut(usize, usize) -> f64) -> Self::Information {
        SMatrix::<f64, 3, 3>::from_fn(f)
    }
    fn information_sqrt(info: &Self::Information) -> Option<[f64; MAX_DOF * MAX_DOF]> {
        upper_cholesky(info)
    }
    fn sesync_weights(info: &Self::Information) -> (f64, f64) {
        // SESync_utils.cpp: kappa = I33, tau = 2 / tr(inv(I_tt)).
        let i_tt = info.fixed_view::<2, 2>(0, 0).into_owned();
        let tau = i_tt
            .try_inverse()
            .map(|inv| 2.0 / inv.trace())
            .unwrap_or(0.0);
        (info[(2, 2)], tau)
    }
    fn g2o_linearize(
        z: &Rigid2,
        x_from: &Rigid2,
        x_to: &Rigid2,
        jacobians: bool,
    ) -> Linearized<MAX_DOF> {
        g2o_linearize_generic(z, x_from, x_to, jacobians, |r| {
            let theta = r[(1, 0)].atan2(r[(0, 0)]);
            ([theta, 0.0, 0.0], [[1.0, 0.0, 0.0], [0.0; 3], [0.0; 3]])
        })
    }
    fn sesync_linearize(
        z: &Rigid2,
        x_from: &Rigid2,
        x_to: &Rigid2,
        jacobians: bool,
    ) -> Linearized<MAX_RESIDUAL> {
        sesync_linearize_generic(z, x_from, x_to, jacobians)
    }
    fn pose_from_fields(f: &[f64]) -> Rigid2 {
        Rigid2::from_xy_yaw(f[0], f[1], f[2])
    }
    fn pose_to_fields(pose: &Rigid2) -> Vec<f64> {
        pose.to_xy_yaw().to_vec()
    }
}

/// Quaternion vector part of R (normalised to w ≥ 0) and its derivative with respect to a
/// right perturbation of R: ½ (w I + [q_v]×).
fn quaternion_vector_param(r: &Matrix3<f64>) -> ([f64; 3], [[f64; 3]; 3]) {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    let (w, x, y, z) = (s * q.w, s * q.i, s * q.j, s * q.k);
    let d = [
        [0.5 * w, -0.5 * z, 0.5 * y],
        [0.5 * z, 0.5 * w, -0.5 * x],
        [-0.5 * y, 0.5 * x, 0.5 * w],
    ];
    ([x, y, z], d)
}

impl PoseGroup for Se3 {
    type Pose = Rigid3;
    type Information = Matrix6<f64>;
    const DIM: usize = 3;
    const DOF: usize = 6;
    const VERTEX_TAG: &'static str = "VERTEX_SE3:QUAT";
    const EDGE_TAG: &'static str = "EDGE_SE3:QUAT";
    const POSE_FIELDS: usize = 7;

    /// The rotation rows carry the quaternion's vector part ≈ θ/2, hence the factor 4.
    fn isotropic_information(sigma_m: f64, sigma_rad: f64) -> Self::Information {
        let (it, ir) = (1.0 / (sigma_m * sigma_m), 4.0 / (sigma_rad * sigma_rad));
        Self::information_from_fn(|r, c| match (r == c, r < 3) {
            (true, true) => it,
            (true, false) => ir,
            _ => 0.0,
        })
    }

    fn identity() -> Rigid3 {
        Rigid3::identity()
    }
    fn compose(a: &Rigid3, b: &Rigid3) -> Rigid3 {
        a.compose(b)
    }
    fn inverse(a: &Rigid3) -> Rigid3 {
        a.inverse()
    }
    fn retract(pose: &Rigid3, delta: &[f64]) -> Rigid3 {
        let step = Rotation3::new(Vector3::new(delta[3], delta[4], delta[5]));
        Rigid3::new(
            pose.rotation * step.matrix(),
            pose.translation + pose.rotation * Vector3::new(delta[0], delta[1], delta[2]),
        )
    }
    fn position(pose: &Rigid3) -> [f64; 3] {
        [pose.translation.x, pose.translation.y, pose.translation.z]
    }
    fn pose_is_finite(pose: &Rigid3) -> bool {
        pose.rotation
            .iter()
            .chain(pose.translation.iter())
            .all(|v| v.is_finite())
    }
    fn information_entry(info: &Self::Information, row: usize, col: usize) -> f64 {
        info[(row, col)]
    }
    fn information_from_fn(f: impl FnMut(usize, usize) -> f64) -> Self::Information {
        Matrix6::from_fn(f)
    }
    fn information_sqrt(info: &Self::Information) -> Option<[f64; MAX_DOF * MAX_DOF]> {
        upper_cholesky(info)
    }
    fn sesync_weights(info: &Self::Information) -> (f64, f64) {
        // SESync_utils.cpp: tau = 3 / tr(inv(I_tt)), kappa = 3 / (2 tr(inv(I_RR))).
        let i_tt = info.fixed_view::<3, 3>(0, 0).into_owned();
        let i_rr = info.fixed_view::<3, 3>(3, 3).into_owned();
        let tau = i_tt
            .try_inverse()
            .map(|inv| 3.0 / inv.trace())
            .unwrap_or(0.0);
        let kappa = i_rr
            .try_inverse()
            .map(|inv| 3.0 / (2.0 * inv.trace()))
            .unwrap_or(0.0);
        (kappa, tau)
    }
    fn g2o_linearize(
        z: &Rigid3,
        x_from: &Rigid3,
        x_to: &Rigid3,
        jacobians: bool,
    ) -> Linearized<MAX_DOF> {
        g2o_linearize_generic(z, x_from, x_to, jacobians, quaternion_vector_param)
    }
    fn sesync_linearize(
        z: &Rigid3,
        x_from: &Rigid3,
        x_to: &Rigid3,
        jacobians: bool,
    ) -> Linearized<MAX_RESIDUAL> {
        sesync_linearize_generic(z, x_from, x_to, jacobians)
    }
    fn pose_from_fields(f: &[f64]) -> Rigid3 {
        Rigid3::from_translation_quaternion([f[0], f[1], f[2]], [f[3], f[4], f[5], f[6]])
    }
    fn pose_to_fields(pose: &Rigid3) -> Vec<f64> {
        let q = pose.quaternion_xyzw();
        let t = pose.translation;
        vec![t.x, t.y, t.z, q[0], q[1], q[2], q[3]]
    }
}

/// The SE-Sync objective term of one edge for either group (dispatch helper).
pub(crate) fn sesync_value<G: PoseGroup>(
    z: &G::Pose,
    x_from: &G::Pose,
    x_to: &G::Pose,
    kappa: f64,
    tau: f64,
) -> f64 {
    let lin = G::sesync_linearize(z, x_from, x_to, false);
    let rot_rows = G::DIM * G::DIM;
    let rot: f64 = lin.residual[..rot_rows].iter().map(|v| v * v).sum();
    let tr: f64 = lin.residual[rot_rows..lin.rows].iter().map(|v| v * v).sum();
    kappa * rot + tau * tr
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central-difference Jacobian check of the analytic ones.
    fn check_jacobians<G: PoseGroup, const R: usize>(
        z: G::Pose,
        a: G::Pose,
        b: G::Pose,
        lin: fn(&G::Pose, &G::Pose, &G::Pose, bool) -> Linearized<R>,
    ) {
        let analytic = lin(&z, &a, &b, true);
        let h = 1e-6;
        for k in 0..G::DOF {
            let mut d = vec![0.0; G::DOF];
            d[k] = h;
            let mut m = vec![0.0; G::DOF];
            m[k] = -h;
            let fa_p = lin(&z, &G::retract(&a, &d), &b, false);
            let fa_m = lin(&z, &G::retract(&a, &m), &b, false);
            let fb_p = lin(&z, &a, &G::retract(&b, &d), false);
            let fb_m = lin(&z, &a, &G::retract(&b, &m), false);
            for r in 0..analytic.rows {
                let na = (fa_p.residual[r] - fa_m.residual[r]) / (2.0 * h);
                let nb = (fb_p.residual[r] - fb_m.residual[r]) / (2.0 * h);
                assert!(
                    (na - analytic.jac_from[r][k]).abs() < 1e-6,
                    "from r{r} k{k}: {na} vs {}",
                    analytic.jac_from[r][k]
                );
                assert!(
                    (nb - analytic.jac_to[r][k]).abs() < 1e-6,
                    "to r{r} k{k}: {nb} vs {}",
                    analytic.jac_to[r][k]
                );
            }
        }
    }

    #[test]
    fn se2_jacobians_match_finite_differences() {
        let z = Rigid2::from_xy_yaw(1.0, 0.2, 0.3);
        let a = Rigid2::from_xy_yaw(0.5, -1.0, 1.2);
        let b = Rigid2::from_xy_yaw(1.7, 0.1, 1.9);
        check_jacobians::<Se2, _>(z, a, b, Se2::g2o_linearize);
        check_jacobians::<Se2, _>(z, a, b, Se2::sesync_linearize);
    }

    #[test]
    fn se3_jacobians_match_finite_differences() {
        let z = Rigid3::from_translation_quaternion([1.0, 0.2, -0.3], [0.1, 0.2, -0.1, 0.95]);
        let a = Rigid3::from_translation_quaternion([0.5, -1.0, 0.2], [-0.3, 0.1, 0.4, 0.8]);
        let b = Rigid3::from_translation_quaternion([1.7, 0.1, 0.6], [0.2, 0.3, 0.1, 0.9]);
        check_jacobians::<Se3, _>(z, a, b, Se3::g2o_linearize);
        check_jacobians::<Se3, _>(z, a, b, Se3::sesync_linearize);
    }

    #[test]
    fn sesync_weights_follow_sesync_utils() {
        let info = SMatrix::<f64, 3, 3>::new(4.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 9.0);
        let (kappa, tau) = Se2::sesync_weights(&info);
        assert_eq!(kappa, 9.0);
        // tr(inv) = 0.25 + 1 = 1.25 → tau = 1.6.
        assert!((tau - 1.6).abs() < 1e-12);
    }

    #[test]
    fn indefinite_information_has_no_sqrt() {
        let info = SMatrix::<f64, 3, 3>::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(Se2::information_sqrt(&info).is_none());
        let good = Se2::information_identity();
        assert!(Se2::information_sqrt(&good).is_some());
    }
}
