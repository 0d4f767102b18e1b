//! Sparse symmetric positive-definite solvers behind one small trait: analyse the pattern
//! once ([`SparseSolver::analyse`]), then per iteration refactor the new values and solve.
//!
//! - [`QdldlSolver`]: `clarabel::qdldl` (AMD ordering, LDLᵀ, `update_values` + `refactor`).
//! - `FaerSolver` (cargo feature `faer`): faer's supernodal sparse Cholesky with its cached
//!   symbolic factorisation. It reads the lower triangle in the caller's variable order, so
//!   callers number their block variables by [`LinearSolverKind::block_order`] (a
//!   fill-reducing order) and nothing is permuted per iteration.

use crate::error::{Error, Result};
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
    /// Our block supernodal Cholesky ([`crate::graph::supernodal`]; symbolic analysis on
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
            LinearSolverKind::Faer => block_amd_order(n_blocks, pairs),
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
            LinearSolverKind::Faer => Ok(Box::new(faer_solver::FaerSolver::default())),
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

/// The inverse of a permutation given as `order[new] = old`: `position[old] = new`.
pub(crate) fn inverse_permutation(order: &[usize]) -> Vec<usize> {
    let mut position = vec![0; order.len()];
    for (new, &old) in order.iter().enumerate() {
        position[old] = new;
    }
    position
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

/// A factorisation failed: the matrix is not (numerically) positive definite.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotPositiveDefinite;

/// Sparse SPD solver with a reusable symbolic analysis.
pub trait SparseSolver {
    /// Analyses the pattern (symbolic factorisation; qdldl also orders). Called once. The
    /// pattern must store [`LinearSolverKind::triangle`].
    fn analyse(&mut self, pattern: &BlockPattern) -> Result<()>;
    /// Numeric factorisation of the matrix with the analysed pattern and these values
    /// (upper triangle, in the pattern's order).
    fn factor(&mut self, values: &[f64]) -> Result<(), NotPositiveDefinite>;
    /// Solves A x = rhs in place with the last factorisation.
    fn solve(&mut self, rhs: &mut [f64]);
    /// [`SparseSolver::factor`], then [`SparseSolver::solve`] of `rhs` (solvers may fuse
    /// the two).
    fn factor_solve(&mut self, values: &[f64], rhs: &mut [f64]) -> Result<(), NotPositiveDefinite> {
        self.factor(values)?;
        self.solve(rhs);
        Ok(())
    }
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

#[cfg(feature = "faer")]
pub(crate) use faer_solver::block_amd_order;

#[cfg(feature = "faer")]
mod faer_solver {
    use super::*;
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt::factor::LltRegularization;
    use faer::sparse::linalg::SupernodalThreshold;
    use faer::sparse::linalg::cholesky::supernodal::{
        SupernodalLltRef, SymbolicSupernodalCholesky, factorize_supernodal_numeric_llt,
    };
    use faer::sparse::linalg::cholesky::{
        CholeskySymbolicParams, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
        factorize_symbolic_cholesky,
    };
    use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
    use faer::{Conj, MatMut, Par, Side};

    /// faer's supernodal Cholesky (LLᵀ) of the lower triangle, in the given variable order,
    /// with cached symbolic analysis.
    #[derive(Default)]
    pub struct FaerSolver {
        colptr: Vec<usize>,
        rowval: Vec<usize>,
        /// Always supernodal (checked in `analyse`).
        symbolic: Option<SymbolicCholesky<usize>>,
        l_values: Vec<f64>,
        factor_buffer: Option<MemBuffer>,
        solve_buffer: Option<MemBuffer>,
    }

    /// AMD on the block graph (see [`LinearSolverKind::block_order`]).
    pub fn block_amd_order(n_blocks: usize, pairs: &[(usize, usize)]) -> Result<Vec<usize>> {
        let pattern = BlockPattern::new(1, n_blocks, pairs);
        let (colptr, rowval) = pattern.block_csc();
        let sym = SymbolicSparseColMatRef::new_checked(n_blocks, n_blocks, &colptr, None, &rowval);
        let mut forward = vec![0usize; n_blocks];
        let mut inverse = vec![0usize; n_blocks];
        let mut buffer = MemBuffer::new(faer::sparse::linalg::amd::order_scratch::<usize>(
            n_blocks,
            rowval.len(),
        ));
        faer::sparse::linalg::amd::order(
            &mut forward,
            &mut inverse,
            sym,
            Default::default(),
            MemStack::new(&mut buffer),
        )
        .map_err(|e| Error::msg(format!("faer AMD ordering failed: {e:?}")))?;
        Ok(forward)
    }

    impl FaerSolver {
        fn supernodal(&self) -> Option<&SymbolicSupernodalCholesky<usize>> {
            match self.symbolic.as_ref()?.raw() {
                SymbolicCholeskyRaw::Supernodal(s) => Some(s),
                SymbolicCholeskyRaw::Simplicial(_) => None,
            }
        }
    }

    impl SparseSolver for FaerSolver {
        fn analyse(&mut self, pattern: &BlockPattern) -> Result<()> {
            if pattern.triangle != Triangle::Lower {
                return Err(Error::msg("faer's solver reads the lower triangle"));
            }
            let n = pattern.dim();
            self.colptr = pattern.colptr.clone();
            self.rowval = pattern.rowval.clone();
            // The caller already ordered the variables: an identity permutation (given as
            // Custom, so that faer reads our lower triangle) and always supernodal, so that
            // the numeric factorisation reads the matrix in place.
            let identity: Vec<usize> = (0..n).collect();
            let perm = faer::perm::PermRef::new_checked(&identity, &identity, n);
            let sym = SymbolicSparseColMatRef::new_checked(n, n, &self.colptr, None, &self.rowval);
            let params = CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                ..Default::default()
            };
            let symbolic = factorize_symbolic_cholesky(
                sym,
                Side::Lower,
                SymmetricOrdering::Custom(perm),
                params,
            )
            .map_err(|e| Error::msg(format!("faer analysis failed: {e:?}")))?;
            let SymbolicCholeskyRaw::Supernodal(supernodal) = symbolic.raw() else {
                return Err(Error::msg(
                    "faer analysis: expected a supernodal factorisation",
                ));
            };
            self.l_values = vec![0.0; supernodal.len_val()];
            self.factor_buffer = Some(MemBuffer::new(
                faer::sparse::linalg::cholesky::supernodal::factorize_supernodal_numeric_llt_scratch::<
                    usize,
                    f64,
                >(supernodal, Par::Seq, Default::default()),
            ));
            self.solve_buffer = Some(MemBuffer::new(
                supernodal.solve_in_place_scratch::<f64>(1, Par::Seq),
            ));
            self.symbolic = Some(symbolic);
            Ok(())
        }

        fn factor(&mut self, values: &[f64]) -> Result<(), NotPositiveDefinite> {
            let n = self.colptr.len() - 1;
            let sym = SymbolicSparseColMatRef::new_checked(n, n, &self.colptr, None, &self.rowval);
            let matrix = SparseColMatRef::new(sym, values);
            let mut buffer = self.factor_buffer.take().ok_or(NotPositiveDefinite)?;
            let mut l_values = std::mem::take(&mut self.l_values);
            let symbolic = self.supernodal().ok_or(NotPositiveDefinite)?;
            let result = factorize_supernodal_numeric_llt::<usize, f64>(
                &mut l_values,
                matrix,
                LltRegularization::default(),
                symbolic,
                Par::Seq,
                MemStack::new(&mut buffer),
                Default::default(),
            );
            self.l_values = l_values;
            self.factor_buffer = Some(buffer);
            result.map(|_| ()).map_err(|_| NotPositiveDefinite)
        }

        fn solve(&mut self, rhs: &mut [f64]) {
            let Some(mut buffer) = self.solve_buffer.take() else {
                return;
            };
            if let Some(symbolic) = self.supernodal() {
                let n = rhs.len();
                let llt = SupernodalLltRef::new(symbolic, &self.l_values);
                let rhs_mat = MatMut::from_column_major_slice_mut(rhs, n, 1);
                llt.solve_in_place_with_conj(
                    Conj::No,
                    rhs_mat,
                    Par::Seq,
                    MemStack::new(&mut buffer),
                );
            }
            self.solve_buffer = Some(buffer);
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
