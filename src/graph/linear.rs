//! Sparse symmetric positive-definite solvers behind one small trait: analyse the pattern
//! once ([`SparseSolver::analyse`]), then per iteration refactor the new values and solve.
//!
//! - [`QdldlSolver`]: `clarabel::qdldl` (AMD ordering, LDLᵀ, `update_values` + `refactor`).
//! - `FaerSolver` (cargo feature `faer`): faer's supernodal sparse Cholesky with its cached
//!   symbolic factorisation. It reads the lower triangle in the caller's variable order, so
//!   callers number their block variables by [`LinearSolverKind::block_order`] (a
//!   fill-reducing order) and nothing is permuted per iteration.

use crate::error::{Error, Result};
use crate::graph::solver::{NotPositiveDefinite, SparseSolver, inverse_permutation};
use crate::graph::sparse::{BlockPattern, Triangle};
use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettings};
use serde::{Deserialize, Serialize};

/// Which sparse solver to use. The default is the block supernodal solver when the `faer`
/// feature is on (it is the fastest on every benchmark graph), else qdldl.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LinearSolverKind {
    /// clarabel's QDLDL (AMD + LDLᵀ), always available.
    Qdldl,
    /// faer's sparse supernodal Cholesky (needs the `faer` cargo feature).
    Faer,
    /// Our block supernodal Cholesky (`graph::supernodal`: symbolic analysis on
    /// the block graph, faer's dense kernels for large products; needs `faer`).
    Supernodal,
}

impl Default for LinearSolverKind {
    fn default() -> Self {
        if cfg!(feature = "faer") {
            LinearSolverKind::Supernodal
        } else {
            LinearSolverKind::Qdldl
        }
    }
}

impl LinearSolverKind {
    pub fn name(self) -> &'static str {
        match self {
            LinearSolverKind::Qdldl => "qdldl",
            LinearSolverKind::Faer => "faer",
            LinearSolverKind::Supernodal => "supernodal",
        }
    }

    /// The triangle this solver reads.
    pub fn triangle(self) -> Triangle {
        match self {
            LinearSolverKind::Qdldl => Triangle::Upper,
            LinearSolverKind::Faer | LinearSolverKind::Supernodal => Triangle::Lower,
        }
    }

    /// A fill-reducing elimination order of the `n_blocks` block variables coupled by
    /// `pairs`: `order[k]` is the block eliminated k-th. Callers number variable
    /// `order[k]` as k. faer: AMD on the block graph (36× fewer entries than the scalar
    /// pattern in 3D; keeps each block's entries together, which makes good supernodes);
    /// supernodal: the same, postordered. qdldl orders internally: the identity.
    pub fn block_order(self, n_blocks: usize, pairs: &[(usize, usize)]) -> Result<Vec<usize>> {
        match self {
            #[cfg(feature = "faer")]
            LinearSolverKind::Faer => crate::graph::faer_solver::block_amd_order(n_blocks, pairs),
            #[cfg(feature = "faer")]
            LinearSolverKind::Supernodal => {
                crate::graph::supernodal::postordered_amd(n_blocks, pairs)
            }
            _ => Ok((0..n_blocks).collect()),
        }
    }

    /// A fresh solver of this kind.
    pub fn make(self) -> Result<Box<dyn SparseSolver>> {
        match self {
            LinearSolverKind::Qdldl => Ok(Box::new(QdldlSolver::default())),
            #[cfg(feature = "faer")]
            LinearSolverKind::Faer => {
                Ok(Box::new(crate::graph::faer_solver::FaerSolver::default()))
            }
            #[cfg(feature = "faer")]
            LinearSolverKind::Supernodal => Ok(Box::new(
                crate::graph::supernodal::BlockSupernodalSolver::default(),
            )),
            #[cfg(not(feature = "faer"))]
            LinearSolverKind::Faer | LinearSolverKind::Supernodal => Err(Error::msg(format!(
                "linear solver {} is not compiled in: build with --features faer",
                self.name()
            ))),
        }
    }
}

/// The block variables of a pose graph (see [`number_variables`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VariableNumbering {
    /// Variable of each pose (None for anchors).
    pub var_of_pose: Vec<Option<usize>>,
    /// Variable pairs of the edges that join two variables.
    pub pairs: Vec<(usize, usize)>,
    /// Number of variables.
    pub n_vars: usize,
}

/// The block variables of a pose graph, numbered for `kind`: every pose except the sorted
/// `anchors` is a variable, numbered in [`LinearSolverKind::block_order`]. `edges` are pose
/// index pairs; edges touching an anchor are left out of the variable pairs.
pub fn number_variables(
    kind: LinearSolverKind,
    n_poses: usize,
    anchors: &[usize],
    edges: impl Iterator<Item = (usize, usize)> + Clone,
) -> Result<VariableNumbering> {
    let mut var_of_pose = vec![None; n_poses];
    let mut n_vars = 0;
    for (k, v) in var_of_pose.iter_mut().enumerate() {
        if anchors.binary_search(&k).is_err() {
            *v = Some(n_vars);
            n_vars += 1;
        }
    }
    let pairs_of = |var_of_pose: &[Option<usize>]| -> Vec<(usize, usize)> {
        edges
            .clone()
            .filter_map(|(a, b)| Some((var_of_pose[a]?, var_of_pose[b]?)))
            .collect()
    };
    let order = kind.block_order(n_vars, &pairs_of(&var_of_pose))?;
    let renumber = inverse_permutation(&order);
    for v in var_of_pose.iter_mut().flatten() {
        *v = renumber[*v];
    }
    let pairs = pairs_of(&var_of_pose);
    Ok(VariableNumbering {
        var_of_pose,
        pairs,
        n_vars,
    })
}

/// clarabel's QDLDL.
#[derive(Default)]
pub struct QdldlSolver {
    factorisation: Option<QDLDLFactorisation<f64>>,
    all_indices: Vec<usize>,
}

impl SparseSolver for QdldlSolver {
    fn analyse(&mut self, pattern: &BlockPattern) -> Result<()> {
        if pattern.triangle != Triangle::Upper {
            return Err(Error::msg("qdldl reads the upper triangle"));
        }
        let n = pattern.dim();
        // Identity values: the pattern is symbolic here, the first real factor comes later.
        let mut values = vec![0.0; pattern.nnz()];
        for idx in pattern.diagonal_indices() {
            values[idx] = 1.0;
        }
        let matrix = CscMatrix::new(n, n, pattern.colptr.clone(), pattern.rowval.clone(), values);
        // No silent regularisation: a non-positive pivot must be reported, not patched.
        let settings = QDLDLSettings {
            regularize_enable: false,
            ..QDLDLSettings::default()
        };
        let factorisation = QDLDLFactorisation::new(&matrix, Some(settings))
            .map_err(|e| Error::msg(format!("qdldl analysis failed: {e}")))?;
        self.factorisation = Some(factorisation);
        self.all_indices = (0..pattern.nnz()).collect();
        Ok(())
    }

    fn factor(&mut self, values: &[f64]) -> Result<(), NotPositiveDefinite> {
        let f = self.factorisation.as_mut().ok_or(NotPositiveDefinite)?;
        f.update_values(&self.all_indices, values);
        f.refactor().map_err(|_| NotPositiveDefinite)?;
        if f.D.iter().all(|d| *d > 0.0 && d.is_finite()) {
            Ok(())
        } else {
            Err(NotPositiveDefinite)
        }
    }

    fn solve(&mut self, rhs: &mut [f64]) {
        if let Some(f) = self.factorisation.as_mut() {
            f.solve(rhs);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_solver(kind: LinearSolverKind) {
        // Tridiagonal SPD 2×2-block matrix.
        let pairs = [(0, 1), (1, 2)];
        let p = BlockPattern::with_triangle(2, 3, &pairs, kind.triangle());
        let mut values = vec![0.0; p.nnz()];
        let diag = [4.0, 1.0, 1.0, 4.0];
        let off = [-1.0, 0.0, 0.5, -1.0];
        for b in 0..3 {
            p.add_block(&mut values, p.slot(b, b).unwrap(), &diag, 2);
        }
        p.add_block(&mut values, p.slot(0, 1).unwrap(), &off, 2);
        p.add_block(&mut values, p.slot(1, 2).unwrap(), &off, 2);
        let order = kind.block_order(3, &pairs).unwrap();
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, vec![0, 1, 2]);
        let x_true = [1.0, -2.0, 0.5, 3.0, -1.0, 2.0];
        let mut rhs = p.multiply(&values, &x_true);
        let mut solver = kind.make().unwrap();
        solver.analyse(&p).unwrap();
        solver.factor(&values).unwrap();
        solver.solve(&mut rhs);
        for (a, b) in rhs.iter().zip(x_true.iter()) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        // A negative definite matrix must be rejected, not regularised.
        let negative: Vec<f64> = values.iter().map(|v| -v).collect();
        assert_eq!(solver.factor(&negative), Err(NotPositiveDefinite));
    }

    #[test]
    fn qdldl_solves_and_rejects_indefinite() {
        check_solver(LinearSolverKind::Qdldl);
    }

    #[cfg(feature = "faer")]
    #[test]
    fn faer_solves_and_rejects_indefinite() {
        check_solver(LinearSolverKind::Faer);
        check_solver(LinearSolverKind::Supernodal);
    }
}
