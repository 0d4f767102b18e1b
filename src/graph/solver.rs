//! The one trait every sparse symmetric positive-definite solver implements (analyse the
//! pattern once, then per iteration factor the new values and solve), and the permutation
//! helper the orderings share. The solvers: `linear` (qdldl, the kinds), `faer_solver`,
//! `supernodal`.

use crate::error::Result;
use crate::graph::sparse::BlockPattern;

/// A factorisation failed: the matrix is not (numerically) positive definite.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotPositiveDefinite;

/// Sparse SPD solver with a reusable symbolic analysis.
pub trait SparseSolver {
    /// Analyses the pattern (symbolic factorisation; qdldl also orders). Called once. The
    /// pattern must store [`crate::graph::LinearSolverKind::triangle`].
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

/// The inverse of a permutation given as `order[new] = old`: `position[old] = new`.
pub(crate) fn inverse_permutation(order: &[usize]) -> Vec<usize> {
    let mut position = vec![0; order.len()];
    for (new, &old) in order.iter().enumerate() {
        position[old] = new;
    }
    position
}
