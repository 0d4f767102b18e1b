//! Rigid transforms generic over the dimension `D` (2 for the ground robot, 3 for KITTI and the
//! ICP warm-up), plus the SE(2)/SE(3) conversions the file formats need.
//!
//! Naming convention used across the crate: `T_a_b` maps coordinates in frame `b` into frame `a`
//! (`p_a = T_a_b * p_b`), so `T_world_robot * T_robot_lidar = T_world_lidar`.

use nalgebra::{DMatrix, Matrix3, Rotation3, SMatrix, SVector, UnitQuaternion, Vector3};

/// A point (or vector) in D dimensions, metres.
pub type Point<const D: usize> = SVector<f64, D>;

/// A rigid transform `p ↦ R p + t` in D dimensions (R orthonormal with det +1, t in metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid<const D: usize> {
    pub rotation: SMatrix<f64, D, D>,
    pub translation: SVector<f64, D>,
}

pub type Rigid2 = Rigid<2>;
pub type Rigid3 = Rigid<3>;

impl<const D: usize> Default for Rigid<D> {
    fn default() -> Self {
        Self::identity()
    }
}

impl<const D: usize> Rigid<D> {
    pub fn identity() -> Self {
        Self {
            rotation: SMatrix::identity(),
            translation: SVector::zeros(),
        }
    }

    pub fn new(rotation: SMatrix<f64, D, D>, translation: SVector<f64, D>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Self) -> Self {
        Self {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    pub fn inverse(&self) -> Self {
        let rotation_t = self.rotation.transpose();
        Self {
            rotation: rotation_t,
            translation: -(rotation_t * self.translation),
        }
    }

    /// The relative transform `self⁻¹ ∘ other` (other expressed in self's frame).
    pub fn between(&self, other: &Self) -> Self {
        self.inverse().compose(other)
    }

    pub fn transform_point(&self, p: &Point<D>) -> Point<D> {
        self.rotation * p + self.translation
    }

    pub fn transform_points(&self, points: &[Point<D>]) -> Vec<Point<D>> {
        points.iter().map(|p| self.transform_point(p)).collect()
    }

    /// Rotation angle of R in radians (geodesic distance to the identity), in [0, π].
    pub fn rotation_angle(&self) -> f64 {
        let trace = self.rotation.trace();
        // 2D: tr = 2 cos θ; 3D: tr = 1 + 2 cos θ.
        let cos = if D == 2 {
            trace / 2.0
        } else {
            (trace - 1.0) / 2.0
        };
        cos.clamp(-1.0, 1.0).acos()
    }

    /// Re-orthonormalises R (after many compositions) by projecting onto SO(D) with an SVD.
    pub fn renormalized(&self) -> Self {
        Self {
            rotation: project_to_rotation(&self.rotation),
            translation: self.translation,
        }
    }
}

impl<const D: usize> std::ops::Mul for Rigid<D> {
    type Output = Rigid<D>;
    fn mul(self, rhs: Self) -> Self {
        self.compose(&rhs)
    }
}

impl<const D: usize> std::ops::Mul<Point<D>> for Rigid<D> {
    type Output = Point<D>;
    fn mul(self, rhs: Point<D>) -> Point<D> {
        self.transform_point(&rhs)
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut r = a.rem_euclid(2.0 * std::f64::consts::PI);
    if r > std::f64::consts::PI {
        r -= 2.0 * std::f64::consts::PI;
    }
    r
}

impl Rigid2 {
    /// SE(2) pose from x (m), y (m), yaw (rad).
    pub fn from_xy_yaw(x: f64, y: f64, yaw: f64) -> Self {
        let (s, c) = yaw.sin_cos();
        Self {
            rotation: SMatrix::<f64, 2, 2>::new(c, -s, s, c),
            translation: SVector::<f64, 2>::new(x, y),
        }
    }

    pub fn yaw(&self) -> f64 {
        self.rotation[(1, 0)].atan2(self.rotation[(0, 0)])
    }

    pub fn x(&self) -> f64 {
        self.translation.x
    }

    pub fn y(&self) -> f64 {
        self.translation.y
    }

    /// (x, y, yaw).
    pub fn to_xy_yaw(&self) -> [f64; 3] {
        [self.translation.x, self.translation.y, self.yaw()]
    }

    /// The same motion in 3D (z = 0, rotation about z).
    pub fn to_rigid3(&self) -> Rigid3 {
        let mut rotation = Matrix3::identity();
        rotation
            .fixed_view_mut::<2, 2>(0, 0)
            .copy_from(&self.rotation);
        Rigid3::new(
            rotation,
            Vector3::new(self.translation.x, self.translation.y, 0.0),
        )
    }

    /// Interpolates between `self` (s = 0) and `other` (s = 1): linear in x, y and in the wrapped
    /// yaw difference.
    pub fn interpolate(&self, other: &Self, s: f64) -> Self {
        let d_yaw = wrap_angle(other.yaw() - self.yaw());
        let t = self.translation + (other.translation - self.translation) * s;
        Self::from_xy_yaw(t.x, t.y, self.yaw() + s * d_yaw)
    }
}

impl Rigid3 {
    /// From a translation and a unit quaternion (x, y, z, w order as in TUM / g2o files).
    pub fn from_translation_quaternion(t: [f64; 3], q_xyzw: [f64; 4]) -> Self {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2],
        ));
        Self::new(*q.to_rotation_matrix().matrix(), Vector3::from(t))
    }

    /// The rotation as a unit quaternion (x, y, z, w), w ≥ 0.
    pub fn quaternion_xyzw(&self) -> [f64; 4] {
        let q =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rotation));
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        [s * q.i, s * q.j, s * q.k, s * q.w]
    }

    /// From a row-major 3×4 matrix `[R | t]` (KITTI poses and calibration).
    pub fn from_row_major_3x4(m: &[f64; 12]) -> Self {
        let rotation = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
        Self::new(rotation, Vector3::new(m[3], m[7], m[11]))
    }

    pub fn to_row_major_3x4(&self) -> [f64; 12] {
        let r = &self.rotation;
        let t = &self.translation;
        [
            r[(0, 0)],
            r[(0, 1)],
            r[(0, 2)],
            t.x,
            r[(1, 0)],
            r[(1, 1)],
            r[(1, 2)],
            t.y,
            r[(2, 0)],
            r[(2, 1)],
            r[(2, 2)],
            t.z,
        ]
    }

    /// Rotation about the z axis (yaw, rad) and translation.
    pub fn from_yaw_translation(yaw: f64, t: Vector3<f64>) -> Self {
        Self::new(
            *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix(),
            t,
        )
    }

    /// Projects the motion onto the plane (x, y, yaw about z).
    pub fn to_rigid2(&self) -> Rigid2 {
        let yaw = self.rotation[(1, 0)].atan2(self.rotation[(0, 0)]);
        Rigid2::from_xy_yaw(self.translation.x, self.translation.y, yaw)
    }
}

/// The rotation closest (Frobenius) to `m`, with det = +1.
///
/// A D×D SVD is done on a dynamic matrix: it costs one tiny allocation per call (once per ICP
/// iteration, never per point) and keeps this function free of nalgebra's dimension bounds.
pub fn project_to_rotation<const D: usize>(m: &SMatrix<f64, D, D>) -> SMatrix<f64, D, D> {
    let svd = DMatrix::from_column_slice(D, D, m.as_slice()).svd(true, true);
    let (Some(mut u), Some(v_t)) = (svd.u, svd.v_t) else {
        return SMatrix::identity();
    };
    if (&u * &v_t).determinant() < 0.0 {
        // Reflection: flip the axis of the smallest singular value (nalgebra sorts them
        // in descending order, so it is the last column).
        let mut last = u.column_mut(D - 1);
        last.neg_mut();
    }
    SMatrix::<f64, D, D>::from_column_slice((&u * &v_t).as_slice())
}

/// Distance travelled (m) from the first position to each one, in order: the path length
/// up to every pose of a trajectory.
pub fn cumulative_distance_m<const D: usize>(
    positions: impl IntoIterator<Item = Point<D>>,
) -> Vec<f64> {
    let mut travelled_m = Vec::new();
    let mut total_m = 0.0;
    let mut previous: Option<Point<D>> = None;
    for p in positions {
        if let Some(q) = previous {
            total_m += (p - q).norm();
        }
        travelled_m.push(total_m);
        previous = Some(p);
    }
    travelled_m
}

/// Test scenes: points every `step_m` (or a little less) from `a` to `b`, both ends included.
#[cfg(test)]
pub fn points_along(a: [f64; 2], b: [f64; 2], step_m: f64) -> Vec<Point<2>> {
    let n = ((b[0] - a[0]).hypot(b[1] - a[1]) / step_m) as usize;
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            Point::<2>::new(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
        })
        .collect()
}

/// Test scenes: an L-shaped room (x −4…6 m, y −3…5 m, the corner x > 2, y > 1 cut off) with
/// a pillar and an alcove, every 2 cm: no symmetry, so one pose fits a view of it.
#[cfg(test)]
pub fn l_shaped_room() -> Vec<Point<2>> {
    [
        ([-4.0, -3.0], [6.0, -3.0]),
        ([6.0, -3.0], [6.0, 1.0]),
        ([6.0, 1.0], [2.0, 1.0]),
        ([2.0, 1.0], [2.0, 5.0]),
        ([2.0, 5.0], [-4.0, 5.0]),
        ([-4.0, 5.0], [-4.0, -3.0]),
        ([-1.0, 0.0], [-0.5, 0.0]),
        ([-0.5, 0.0], [-0.5, 0.6]),
        ([-4.0, 2.0], [-3.2, 2.0]),
    ]
    .into_iter()
    .flat_map(|(a, b)| points_along(a, b, 0.02))
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compose_inverse_is_identity() {
        let a = Rigid2::from_xy_yaw(1.0, -2.0, 0.7);
        let id = a.compose(&a.inverse());
        assert!((id.translation.norm()) < 1e-12);
        assert!(id.yaw().abs() < 1e-12);
    }

    #[test]
    fn between_recovers_relative_motion() {
        let a = Rigid2::from_xy_yaw(1.0, 1.0, std::f64::consts::FRAC_PI_2);
        let b = Rigid2::from_xy_yaw(1.0, 2.0, std::f64::consts::PI);
        let d = a.between(&b);
        // In a's frame (facing +y), b is 1 m ahead and turned another 90°.
        assert!((d.x() - 1.0).abs() < 1e-12 && d.y().abs() < 1e-12);
        assert!((d.yaw() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn quaternion_round_trip() {
        let t = Rigid3::from_translation_quaternion([1.0, 2.0, 3.0], [0.1, -0.2, 0.3, 0.9]);
        let q = t.quaternion_xyzw();
        let n = (0.01f64 + 0.04 + 0.09 + 0.81).sqrt();
        assert!((q[0] - 0.1 / n).abs() < 1e-12 && (q[3] - 0.9 / n).abs() < 1e-12);
    }

    #[test]
    fn wrap_angle_range() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
    }
}
