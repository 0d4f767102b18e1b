//! faer's supernodal sparse Cholesky behind [`SparseSolver`] (cargo feature `faer`), and
//! faer's AMD on the block graph, which the block supernodal solver orders by too.

use crate::error::{Error, Result};
use crate::graph::solver::{NotPositiveDefinite, SparseSolver};
use crate::graph::sparse::{BlockPattern, Triangle};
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
        let symbolic =
            factorize_symbolic_cholesky(sym, Side::Lower, SymmetricOrdering::Custom(perm), params)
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
            llt.solve_in_place_with_conj(Conj::No, rhs_mat, Par::Seq, MemStack::new(&mut buffer));
        }
        self.solve_buffer = Some(buffer);
    }
}
