//! Sparse symmetric positive-definite solvers behind one small trait: analyse the pattern
//! once ([`SparseSolver::analyse`]), then per iteration refactor the new values and solve.
//!
//! - [`QdldlSolver`]: `clarabel::qdldl` (AMD ordering, LDLᵀ, `update_values` + `refactor`).
//! - `FaerSolver` (cargo feature `faer`): faer's sparse Cholesky with its cached symbolic
//!   factorisation (simplicial or supernodal, chosen by faer).

use crate::error::{Error, Result};
use crate::graph::sparse::BlockPattern;
use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettings};
use serde::{Deserialize, Serialize};

/// Which sparse solver to use. The default is faer when the `faer` feature is on (it is
/// faster on every benchmark graph), else qdldl.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LinearSolverKind {
    /// clarabel's QDLDL (AMD + LDLᵀ), always available.
    Qdldl,
    /// faer's sparse Cholesky (needs the `faer` cargo feature).
    Faer,
}

impl Default for LinearSolverKind {
    fn default() -> Self {
        if cfg!(feature = "faer") {
            LinearSolverKind::Faer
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
        }
    }

    /// A fresh solver of this kind.
    pub fn make(self) -> Result<Box<dyn SparseSolver>> {
        match self {
            LinearSolverKind::Qdldl => Ok(Box::new(QdldlSolver::default())),
            #[cfg(feature = "faer")]
            LinearSolverKind::Faer => Ok(Box::new(faer_solver::FaerSolver::default())),
            #[cfg(not(feature = "faer"))]
            LinearSolverKind::Faer => Err(Error::msg(
                "linear solver faer is not compiled in: build with --features faer",
            )),
        }
    }
}

/// A factorisation failed: the matrix is not (numerically) positive definite.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotPositiveDefinite;

/// Sparse SPD solver with a reusable symbolic analysis.
pub trait SparseSolver {
    /// Analyses the pattern (ordering, symbolic factorisation). Called once.
    fn analyse(&mut self, pattern: &BlockPattern) -> Result<()>;
    /// Numeric factorisation of the matrix with the analysed pattern and these values
    /// (upper triangle, in the pattern's order).
    fn factor(&mut self, values: &[f64]) -> Result<(), NotPositiveDefinite>;
    /// Solves A x = rhs in place with the last factorisation.
    fn solve(&mut self, rhs: &mut [f64]);
}

/// clarabel's QDLDL.
#[derive(Default)]
pub struct QdldlSolver {
    factorisation: Option<QDLDLFactorisation<f64>>,
    all_indices: Vec<usize>,
}

impl SparseSolver for QdldlSolver {
    fn analyse(&mut self, pattern: &BlockPattern) -> Result<()> {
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
mod faer_solver {
    use super::*;
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::sparse::linalg::cholesky::{
        SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
    };
    use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
    use faer::{Conj, MatMut, Par, Side};

    /// faer's sparse Cholesky (LLᵀ) with cached symbolic analysis.
    #[derive(Default)]
    pub struct FaerSolver {
        colptr: Vec<usize>,
        rowval: Vec<usize>,
        symbolic: Option<SymbolicCholesky<usize>>,
        l_values: Vec<f64>,
        factor_buffer: Option<MemBuffer>,
        solve_buffer: Option<MemBuffer>,
    }

    /// AMD on the block graph (36× fewer entries than the scalar pattern in 3D), expanded to
    /// a scalar permutation that keeps each block's entries together (good supernodes).
    fn block_amd_ordering(pattern: &BlockPattern) -> Result<(Vec<usize>, Vec<usize>)> {
        let nb = pattern.n_blocks;
        let (colptr, rowval) = pattern.block_csc();
        let sym = SymbolicSparseColMatRef::new_checked(nb, nb, &colptr, None, &rowval);
        let mut block_fwd = vec![0usize; nb];
        let mut block_inv = vec![0usize; nb];
        let mut buffer = MemBuffer::new(faer::sparse::linalg::amd::order_scratch::<usize>(
            nb,
            rowval.len(),
        ));
        faer::sparse::linalg::amd::order(
            &mut block_fwd,
            &mut block_inv,
            sym,
            Default::default(),
            MemStack::new(&mut buffer),
        )
        .map_err(|e| Error::msg(format!("faer AMD ordering failed: {e:?}")))?;
        let b = pattern.block;
        let mut forward = vec![0usize; nb * b];
        let mut inverse = vec![0usize; nb * b];
        for (new_block, &old_block) in block_fwd.iter().enumerate() {
            for k in 0..b {
                forward[new_block * b + k] = old_block * b + k;
                inverse[old_block * b + k] = new_block * b + k;
            }
        }
        Ok((forward, inverse))
    }

    impl SparseSolver for FaerSolver {
        fn analyse(&mut self, pattern: &BlockPattern) -> Result<()> {
            let n = pattern.dim();
            self.colptr = pattern.colptr.clone();
            self.rowval = pattern.rowval.clone();
            let (forward, inverse) = block_amd_ordering(pattern)?;
            let perm = faer::perm::PermRef::new_checked(&forward, &inverse, n);
            let sym = SymbolicSparseColMatRef::new_checked(n, n, &self.colptr, None, &self.rowval);
            let symbolic = factorize_symbolic_cholesky(
                sym,
                Side::Upper,
                SymmetricOrdering::Custom(perm),
                Default::default(),
            )
            .map_err(|e| Error::msg(format!("faer analysis failed: {e:?}")))?;
            self.l_values = vec![0.0; symbolic.len_val()];
            self.factor_buffer = Some(MemBuffer::new(
                symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            ));
            self.solve_buffer = Some(MemBuffer::new(
                symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
            ));
            self.symbolic = Some(symbolic);
            Ok(())
        }

        fn factor(&mut self, values: &[f64]) -> Result<(), NotPositiveDefinite> {
            let symbolic = self.symbolic.as_ref().ok_or(NotPositiveDefinite)?;
            let n = symbolic.nrows();
            let sym = SymbolicSparseColMatRef::new_checked(n, n, &self.colptr, None, &self.rowval);
            let matrix = SparseColMatRef::new(sym, values);
            let buffer = self.factor_buffer.as_mut().ok_or(NotPositiveDefinite)?;
            symbolic
                .factorize_numeric_llt::<f64>(
                    &mut self.l_values,
                    matrix,
                    Side::Upper,
                    Default::default(),
                    Par::Seq,
                    MemStack::new(buffer),
                    Default::default(),
                )
                .map(|_| ())
                .map_err(|_| NotPositiveDefinite)
        }

        fn solve(&mut self, rhs: &mut [f64]) {
            let (Some(symbolic), Some(buffer)) =
                (self.symbolic.as_ref(), self.solve_buffer.as_mut())
            else {
                return;
            };
            let n = rhs.len();
            let llt = faer::sparse::linalg::cholesky::LltRef::new(symbolic, &self.l_values);
            let rhs_mat = MatMut::from_column_major_slice_mut(rhs, n, 1);
            llt.solve_in_place_with_conj(Conj::No, rhs_mat, Par::Seq, MemStack::new(buffer));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_solver(kind: LinearSolverKind) {
        // Tridiagonal SPD 2×2-block matrix.
        let p = BlockPattern::new(2, 3, &[(0, 1), (1, 2)]);
        let mut values = vec![0.0; p.nnz()];
        let diag = [4.0, 1.0, 1.0, 4.0];
        let off = [-1.0, 0.0, 0.5, -1.0];
        for b in 0..3 {
            p.add_block(&mut values, p.slot(b, b).unwrap(), &diag, 2, false);
        }
        p.add_block(&mut values, p.slot(0, 1).unwrap(), &off, 2, false);
        p.add_block(&mut values, p.slot(1, 2).unwrap(), &off, 2, false);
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
    }
}
