//! The fixed structure of one pose-graph optimisation: each edge's variable slots and
//! whitening, the linearisation of every edge, and the normal equations H δ = −g assembled
//! straight into the block pattern; [`super::optimizer`] loops over its steps.

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use crate::error::{Error, Result};
use crate::graph::group::{Cost, Linearized, MAX_DOF, MAX_RESIDUAL, PoseGroup};
use crate::graph::linear::{LinearSolverKind, VariableNumbering, number_variables};
use crate::graph::sparse::{BlockPattern, BlockSlot, Triangle};
use crate::graph::{Kernel, PoseGraph};

/// How one edge enters the system: variable slots and whitening.
pub(crate) struct EdgeTerm {
    from: usize,
    to: usize,
    var_from: Option<usize>,
    var_to: Option<usize>,
    slot_from: Option<BlockSlot>,
    slot_to: Option<BlockSlot>,
    slot_between: Option<BlockSlot>,
    whitening: Whitening,
    kernel: Option<Kernel>,
}

pub(crate) enum Whitening {
    /// g2o cost: r = U e with Ω = UᵀU (row-major DOF×DOF in a MAX_DOF² array), the k-th of
    /// [`Problem::information_sqrt`].
    Sqrt(usize),
    /// SE-Sync cost: rotation rows × √κ, translation rows × √τ.
    Sesync { sqrt_kappa: f64, sqrt_tau: f64 },
}

/// The fixed structure of the problem.
pub(crate) struct Problem {
    /// Variable index of each pose (None for anchors).
    var_of_pose: Vec<Option<usize>>,
    pub(crate) pattern: BlockPattern,
    terms: Vec<EdgeTerm>,
    pub(crate) diagonal: Vec<usize>,
    /// Upper Cholesky factor of each edge's information matrix (g2o cost).
    information_sqrt: Vec<[f64; MAX_DOF * MAX_DOF]>,
}

impl Problem {
    /// `information_sqrt`: from [`PoseGraph::validated_information_sqrt`].
    pub(crate) fn new<G: PoseGroup>(
        graph: &PoseGraph<G>,
        cost: Cost,
        solver: LinearSolverKind,
        information_sqrt: Vec<[f64; MAX_DOF * MAX_DOF]>,
    ) -> Result<Self> {
        let anchors = graph.anchors();
        let VariableNumbering {
            var_of_pose,
            pairs,
            n_vars,
        } = number_variables(
            solver,
            graph.poses.len(),
            &anchors,
            graph.edges.iter().map(|e| (e.from, e.to)),
        )?;
        let pattern = BlockPattern::with_triangle(G::DOF, n_vars, &pairs, solver.triangle());
        if information_sqrt.len() != graph.edges.len() {
            return Err(Error::msg("one information square root per edge expected"));
        }
        let mut terms = Vec::with_capacity(graph.edges.len());
        for (k, e) in graph.edges.iter().enumerate() {
            let var_from = var_of_pose[e.from];
            let var_to = var_of_pose[e.to];
            let whitening = match cost {
                Cost::G2o => Whitening::Sqrt(k),
                Cost::Sesync => {
                    let (kappa, tau) = G::sesync_weights(&e.information);
                    Whitening::Sesync {
                        sqrt_kappa: kappa.max(0.0).sqrt(),
                        sqrt_tau: tau.max(0.0).sqrt(),
                    }
                }
            };
            terms.push(EdgeTerm {
                from: e.from,
                to: e.to,
                var_from,
                var_to,
                slot_from: var_from.and_then(|v| pattern.slot(v, v)),
                slot_to: var_to.and_then(|v| pattern.slot(v, v)),
                // H[from, to] = J_fromᵀ J_to.
                slot_between: match (var_from, var_to) {
                    (Some(a), Some(b)) => pattern.slot(a, b),
                    _ => None,
                },
                whitening,
                kernel: e.kernel,
            });
        }
        let diagonal = pattern.diagonal_indices();
        Ok(Self {
            var_of_pose,
            pattern,
            terms,
            diagonal,
            information_sqrt,
        })
    }

    /// Whitened g2o residual (and Jacobians) of edge `edge` at `poses`, U the upper
    /// Cholesky factor of its information matrix.
    pub(crate) fn linearize_g2o<G: PoseGroup>(
        &self,
        term: &EdgeTerm,
        u: &[f64; MAX_DOF * MAX_DOF],
        graph: &PoseGraph<G>,
        poses: &[G::Pose],
        edge: usize,
        jacobians: bool,
    ) -> Linearized<MAX_DOF> {
        let e = &graph.edges[edge];
        let (x_from, x_to) = (&poses[term.from], &poses[term.to]);
        let mut out = G::g2o_linearize(&e.measurement, x_from, x_to, jacobians);
        let dof = G::DOF;
        // In place: U is upper triangular, so row r of U·x reads rows ≥ r of x only, which
        // are still unchanged when rows are done in ascending order.
        for r in 0..dof {
            let row = &u[r * MAX_DOF..r * MAX_DOF + dof];
            out.residual[r] = (r..dof).map(|m| row[m] * out.residual[m]).sum();
            if jacobians {
                for c in 0..dof {
                    out.jac_from[r][c] = (r..dof).map(|m| row[m] * out.jac_from[m][c]).sum();
                    out.jac_to[r][c] = (r..dof).map(|m| row[m] * out.jac_to[m][c]).sum();
                }
            }
        }
        out
    }

    /// Weighted SE-Sync residual (and Jacobians) of edge `edge` at `poses`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn linearize_sesync<G: PoseGroup>(
        &self,
        term: &EdgeTerm,
        sqrt_kappa: f64,
        sqrt_tau: f64,
        graph: &PoseGraph<G>,
        poses: &[G::Pose],
        edge: usize,
        jacobians: bool,
    ) -> Linearized<MAX_RESIDUAL> {
        let e = &graph.edges[edge];
        let (x_from, x_to) = (&poses[term.from], &poses[term.to]);
        let mut out = G::sesync_linearize(&e.measurement, x_from, x_to, jacobians);
        let rot_rows = G::DIM * G::DIM;
        for r in 0..out.rows {
            let s = if r < rot_rows { sqrt_kappa } else { sqrt_tau };
            out.residual[r] *= s;
            if jacobians {
                for c in 0..G::DOF {
                    out.jac_from[r][c] *= s;
                    out.jac_to[r][c] *= s;
                }
            }
        }
        out
    }

    /// ρ(‖r‖²) of edge `edge` at `poses`.
    pub(crate) fn edge_cost<G: PoseGroup>(
        &self,
        term: &EdgeTerm,
        graph: &PoseGraph<G>,
        poses: &[G::Pose],
        edge: usize,
    ) -> f64 {
        let s = match term.whitening {
            Whitening::Sqrt(k) => {
                let u = &self.information_sqrt[k];
                squared_norm(&self.linearize_g2o(term, u, graph, poses, edge, false))
            }
            Whitening::Sesync {
                sqrt_kappa,
                sqrt_tau,
            } => squared_norm(
                &self.linearize_sesync(term, sqrt_kappa, sqrt_tau, graph, poses, edge, false),
            ),
        };
        term.kernel.map_or(s, |kernel| kernel.evaluate(s).0)
    }

    /// The objective Σ ρ(‖r‖²) at `poses`.
    pub(crate) fn cost_at<G: PoseGroup>(&self, graph: &PoseGraph<G>, poses: &[G::Pose]) -> f64 {
        self.terms
            .iter()
            .enumerate()
            .map(|(k, t)| self.edge_cost(t, graph, poses, k))
            .sum()
    }

    /// Fills `values` (H, in the pattern's triangle) and `gradient` (g = Jᵀ W r) at `poses`.
    pub(crate) fn build<G: PoseGroup>(
        &self,
        graph: &PoseGraph<G>,
        poses: &[G::Pose],
        values: &mut [f64],
        gradient: &mut [f64],
    ) {
        values.fill(0.0);
        gradient.fill(0.0);
        for (k, t) in self.terms.iter().enumerate() {
            if t.var_from.is_none() && t.var_to.is_none() {
                continue;
            }
            match t.whitening {
                Whitening::Sqrt(i) => {
                    let u = &self.information_sqrt[i];
                    let lin = self.linearize_g2o(t, u, graph, poses, k, true);
                    self.accumulate(t, &lin, G::DOF, values, gradient);
                }
                Whitening::Sesync {
                    sqrt_kappa,
                    sqrt_tau,
                } => {
                    let lin = self.linearize_sesync(t, sqrt_kappa, sqrt_tau, graph, poses, k, true);
                    self.accumulate(t, &lin, G::DOF, values, gradient);
                }
            }
        }
    }

    /// Adds one edge's w JᵀJ blocks and w Jᵀr to H and g (w the kernel's IRLS weight).
    #[inline]
    pub(crate) fn accumulate<const R: usize>(
        &self,
        t: &EdgeTerm,
        lin: &Linearized<R>,
        dof: usize,
        values: &mut [f64],
        gradient: &mut [f64],
    ) {
        let rows = lin.rows;
        let w = t
            .kernel
            .map_or(1.0, |kernel| kernel.evaluate(squared_norm(lin)).1);
        let mut block = [0.0; MAX_DOF * MAX_DOF];
        let sides = [
            (t.var_from, t.slot_from, &lin.jac_from),
            (t.var_to, t.slot_to, &lin.jac_to),
        ];
        for (var, slot, jac) in sides {
            let (Some(var), Some(slot)) = (var, slot) else {
                continue;
            };
            // Only the stored triangle of a diagonal block is read.
            jtj_triangle(jac, rows, dof, w, self.pattern.triangle, &mut block);
            self.pattern.add_block(values, slot, &block, MAX_DOF);
            for c in 0..dof {
                let g: f64 = (0..rows).map(|r| jac[r][c] * lin.residual[r]).sum();
                gradient[var * dof + c] += w * g;
            }
        }
        if let Some(slot) = t.slot_between {
            // H[from, to] = w J_fromᵀ J_to.
            jtj(&lin.jac_from, &lin.jac_to, rows, dof, w, &mut block);
            self.pattern.add_block(values, slot, &block, MAX_DOF);
        }
    }
}

/// ‖r‖² of a linearisation.
#[inline]
pub(crate) fn squared_norm<const R: usize>(lin: &Linearized<R>) -> f64 {
    lin.residual[..lin.rows].iter().map(|v| v * v).sum()
}

/// out = w Aᵀ B (rows × dof each), row-major with stride MAX_DOF.
#[inline]
pub(crate) fn jtj(
    a: &[[f64; MAX_DOF]],
    b: &[[f64; MAX_DOF]],
    rows: usize,
    dof: usize,
    w: f64,
    out: &mut [f64; MAX_DOF * MAX_DOF],
) {
    for i in 0..dof {
        for j in 0..dof {
            let mut s = 0.0;
            for r in 0..rows {
                s += a[r][i] * b[r][j];
            }
            out[i * MAX_DOF + j] = w * s;
        }
    }
}

/// The `triangle` (incl. the diagonal) of out = w Aᵀ A (rows × dof), row-major with stride
/// MAX_DOF; the other entries are left as they are.
#[inline]
pub(crate) fn jtj_triangle(
    a: &[[f64; MAX_DOF]],
    rows: usize,
    dof: usize,
    w: f64,
    triangle: Triangle,
    out: &mut [f64; MAX_DOF * MAX_DOF],
) {
    for i in 0..dof {
        let (lo, hi) = match triangle {
            Triangle::Upper => (i, dof),
            Triangle::Lower => (0, i + 1),
        };
        for j in lo..hi {
            let mut s = 0.0;
            for r in 0..rows {
                s += a[r][i] * a[r][j];
            }
            out[i * MAX_DOF + j] = w * s;
        }
    }
}

/// Poses after the step δ (variables only).
pub(crate) fn apply_step<G: PoseGroup>(
    problem: &Problem,
    poses: &[G::Pose],
    step: &[f64],
) -> Vec<G::Pose> {
    let dof = G::DOF;
    poses
        .iter()
        .zip(&problem.var_of_pose)
        .map(|(p, var)| match var {
            Some(v) => G::retract(p, &step[v * dof..(v + 1) * dof]),
            None => *p,
        })
        .collect()
}
