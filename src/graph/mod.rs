//! Pose-graph back-end: plain-data graphs over SE(2) or SE(3), a sparse Gauss-Newton /
//! Levenberg-Marquardt optimiser, chordal initialisation, g2o file I/O and loop-closure
//! candidate search.
//!
//! Frames: `poses[k]` is `T_world_k` (pose k in the world frame); an edge's `measurement` is
//! `T_from_to` (pose `to` in the frame of pose `from`), as in g2o files.
//!
//! Two objectives (see [`group`]): g2o's χ² (default) and SE-Sync's F. Minimising χ² does not
//! minimise F (intel: F at the χ² optimum is 54.50 vs SE-Sync's f* = 52.35), so the published
//! SE-Sync optima are reached with `Cost::Sesync`, whose global minimum is f*.

pub mod chordal;

#[cfg(feature = "faer")]
pub mod faer_solver;
pub mod g2o;
pub mod group;
pub mod linear;

pub mod optimizer;
pub mod problem;
pub mod solver;
pub mod sparse;
#[cfg(feature = "faer")]
pub mod supernodal;

pub use group::{Cost, PoseGroup, Se2, Se3};
pub use linear::LinearSolverKind;
pub use optimizer::{Method, OptimizeReport, OptimizerConfig, optimize};

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// A robust kernel ρ(s) on an edge's squared whitened error s = eᵀΩe, so that a wrong loop
/// closure cannot pull the whole map. Parameters are on the whitened (unit-free) scale.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Kernel {
    /// Quadratic up to √s = delta, linear beyond.
    Huber { delta: f64 },
    /// ρ(s) = c² ln(1 + s/c²).
    Cauchy { scale: f64 },
    /// Dynamic covariance scaling (Agarwal et al. 2013): weight min(1, 2φ/(φ+s))².
    Dcs { phi: f64 },
}

impl Kernel {
    /// (ρ(s), weight for iteratively reweighted least squares).
    pub fn evaluate(self, s: f64) -> (f64, f64) {
        match self {
            Kernel::Huber { delta } => {
                let d2 = delta * delta;
                if s <= d2 {
                    (s, 1.0)
                } else {
                    let r = s.sqrt();
                    (2.0 * delta * r - d2, delta / r)
                }
            }
            Kernel::Cauchy { scale } => {
                let c2 = scale * scale;
                (c2 * (s / c2).ln_1p(), 1.0 / (1.0 + s / c2))
            }
            Kernel::Dcs { phi } => {
                // IRLS weight min(1, 2φ/(φ+s))²; its integral ρ(s) = φ(3s − φ)/(φ + s) for
                // s > φ (as g2o's RobustKernelDCS), bounded by 3φ.
                if s <= phi {
                    (s, 1.0)
                } else {
                    let scale = 2.0 * phi / (phi + s);
                    (phi * (3.0 * s - phi) / (phi + s), scale * scale)
                }
            }
        }
    }

    /// Parses `huber:1.5`, `cauchy:1`, `dcs:10`.
    pub fn parse(text: &str) -> Result<Self> {
        let (name, value) = text
            .split_once(':')
            .ok_or_else(|| Error::msg(format!("kernel {text:?}: expected NAME:VALUE")))?;
        let v: f64 = value
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite() && *v > 0.0)
            .ok_or_else(|| Error::msg(format!("kernel {text:?}: bad parameter")))?;
        match name {
            "huber" => Ok(Kernel::Huber { delta: v }),
            "cauchy" => Ok(Kernel::Cauchy { scale: v }),
            "dcs" => Ok(Kernel::Dcs { phi: v }),
            _ => Err(Error::msg(format!(
                "kernel {text:?}: unknown kernel (huber, cauchy, dcs)"
            ))),
        }
    }
}

/// One relative-pose measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge<G: PoseGroup> {
    /// Index of the pose the measurement is expressed in.
    pub from: usize,
    /// Index of the measured pose.
    pub to: usize,
    /// `T_from_to`.
    pub measurement: G::Pose,
    /// Information matrix (inverse covariance) over G's g2o error coordinates.
    pub information: G::Information,
    /// Robust kernel; None = plain least squares.
    pub kernel: Option<Kernel>,
}

impl<G: PoseGroup> Edge<G> {
    pub fn new(from: usize, to: usize, measurement: G::Pose, information: G::Information) -> Self {
        Self {
            from,
            to,
            measurement,
            information,
            kernel: None,
        }
    }

    /// Odometry edges link consecutive poses; everything else is a loop closure.
    pub fn is_odometry(&self) -> bool {
        self.to == self.from + 1 || self.from == self.to + 1
    }
}

/// A pose graph as plain data: the values (poses) and the factors (edges).
#[derive(Clone, Debug, PartialEq)]
pub struct PoseGraph<G: PoseGroup> {
    /// `T_world_k` for every pose k.
    pub poses: Vec<G::Pose>,
    pub edges: Vec<Edge<G>>,
    /// Poses held constant. Empty = the first pose anchors the gauge.
    pub fixed: Vec<usize>,
}

impl<G: PoseGroup> Default for PoseGraph<G> {
    fn default() -> Self {
        Self {
            poses: Vec::new(),
            edges: Vec::new(),
            fixed: Vec::new(),
        }
    }
}

impl<G: PoseGroup> PoseGraph<G> {
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a pose (`T_world_k`) and returns its index k.
    pub fn add_pose(&mut self, pose: G::Pose) -> usize {
        self.poses.push(pose);
        self.poses.len() - 1
    }

    /// Appends an edge and returns its index.
    pub fn add_edge(&mut self, edge: Edge<G>) -> usize {
        self.edges.push(edge);
        self.edges.len() - 1
    }

    /// The poses that anchor the gauge: `fixed`, or pose 0 when none is fixed.
    pub fn anchors(&self) -> Vec<usize> {
        if self.fixed.is_empty() {
            if self.poses.is_empty() {
                Vec::new()
            } else {
                vec![0]
            }
        } else {
            let mut f = self.fixed.clone();
            f.sort_unstable();
            f.dedup();
            f
        }
    }

    /// Sets the kernel of every edge by class (odometry = consecutive poses, loop closure =
    /// the rest).
    pub fn set_kernels(&mut self, odometry: Option<Kernel>, loop_closure: Option<Kernel>) {
        for e in &mut self.edges {
            e.kernel = if e.is_odometry() {
                odometry
            } else {
                loop_closure
            };
        }
    }

    /// Checks indices, finiteness and that every information matrix is symmetric positive
    /// definite. The error lists the offending edge ids (index in `edges`, and from→to).
    pub fn validate(&self) -> Result<()> {
        self.validated_information_sqrt().map(|_| ())
    }

    /// [`PoseGraph::validate`], returning the upper Cholesky factor of every edge's
    /// information matrix (see [`PoseGroup::information_sqrt`]) that the check computes.
    pub(crate) fn validated_information_sqrt(
        &self,
    ) -> Result<Vec<[f64; group::MAX_DOF * group::MAX_DOF]>> {
        let n = self.poses.len();
        if let Some(k) = self.poses.iter().position(|p| !G::pose_is_finite(p)) {
            return Err(Error::msg(format!("pose {k} is not finite")));
        }
        if let Some(&f) = self.fixed.iter().find(|&&f| f >= n) {
            return Err(Error::msg(format!(
                "fixed pose {f} does not exist ({n} poses)"
            )));
        }
        let mut bad_index = Vec::new();
        let mut bad_info = Vec::new();
        let mut sqrt = Vec::with_capacity(self.edges.len());
        for (k, e) in self.edges.iter().enumerate() {
            if e.from >= n || e.to >= n || e.from == e.to || !G::pose_is_finite(&e.measurement) {
                bad_index.push(format!("{k} ({}->{})", e.from, e.to));
            } else if let Some(u) = G::information_sqrt(&e.information) {
                sqrt.push(u);
            } else {
                bad_info.push(format!("{k} ({}->{})", e.from, e.to));
            }
        }
        if !bad_index.is_empty() {
            return Err(Error::msg(format!(
                "{} edge(s) with a missing or repeated pose or a non-finite measurement: {}",
                bad_index.len(),
                list_some(&bad_index)
            )));
        }
        if !bad_info.is_empty() {
            return Err(Error::msg(format!(
                "{} edge(s) whose information matrix is not symmetric positive definite: {}",
                bad_info.len(),
                list_some(&bad_info)
            )));
        }
        Ok(sqrt)
    }

    /// g2o's χ² = Σ eᵀΩe (no kernels, no ½).
    pub fn chi2(&self) -> f64 {
        self.edges
            .iter()
            .map(|e| {
                let lin = G::g2o_linearize(
                    &e.measurement,
                    &self.poses[e.from],
                    &self.poses[e.to],
                    false,
                );
                let r = &lin.residual[..G::DOF];
                let mut s = 0.0;
                for a in 0..G::DOF {
                    for b in 0..G::DOF {
                        s += r[a] * G::information_entry(&e.information, a, b) * r[b];
                    }
                }
                s
            })
            .sum()
    }

    /// SE-Sync's objective F = Σ κ‖Rⱼ − Rᵢ R̃ᵢⱼ‖²_F + τ‖tⱼ − tᵢ − Rᵢ t̃ᵢⱼ‖² at the current poses.
    pub fn sesync_objective(&self) -> f64 {
        self.edges
            .iter()
            .map(|e| {
                let (kappa, tau) = G::sesync_weights(&e.information);
                group::sesync_value::<G>(
                    &e.measurement,
                    &self.poses[e.from],
                    &self.poses[e.to],
                    kappa,
                    tau,
                )
            })
            .sum()
    }
}

/// Replaces the free poses by the chordal initialisation (rotations by linear least squares,
/// projected onto SO(D), then translations); see [`chordal`].
pub fn chordal_initialize<G: chordal::Chordal>(graph: &mut PoseGraph<G>) -> Result<()> {
    G::chordal_initialize(graph)
}

/// "a, b, c, ... (N more)" for error messages.
fn list_some(items: &[String]) -> String {
    const SHOWN: usize = 10;
    let mut s = items[..items.len().min(SHOWN)].join(", ");
    if items.len() > SHOWN {
        s.push_str(&format!(", ... ({} more)", items.len() - SHOWN));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_are_quadratic_near_zero_and_downweight_outliers() {
        for k in [
            Kernel::Huber { delta: 1.0 },
            Kernel::Cauchy { scale: 1.0 },
            Kernel::Dcs { phi: 1.0 },
        ] {
            let (rho, w) = k.evaluate(1e-6);
            assert!((rho - 1e-6).abs() < 1e-9 && (w - 1.0).abs() < 1e-5, "{k:?}");
            let (_, w_far) = k.evaluate(100.0);
            assert!(w_far < 0.2, "{k:?}: {w_far}");
        }
        // The weight is the derivative of ρ (IRLS = Gauss-Newton on ρ).
        for k in [
            Kernel::Huber { delta: 1.5 },
            Kernel::Cauchy { scale: 2.0 },
            Kernel::Dcs { phi: 3.0 },
        ] {
            for s in [0.5, 2.0, 5.0, 40.0] {
                let h = 1e-6;
                let numeric = (k.evaluate(s + h).0 - k.evaluate(s - h).0) / (2.0 * h);
                assert!((numeric - k.evaluate(s).1).abs() < 1e-6, "{k:?} at {s}");
            }
        }
        // Huber at s = 4, delta 1: rho = 2·1·2 − 1 = 3, w = 1/2.
        assert_eq!(Kernel::Huber { delta: 1.0 }.evaluate(4.0), (3.0, 0.5));
        assert_eq!(
            Kernel::parse("cauchy:2").unwrap(),
            Kernel::Cauchy { scale: 2.0 }
        );
        assert!(Kernel::parse("tukey:1").is_err());
    }
}
