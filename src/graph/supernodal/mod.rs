//! Block supernodal Cholesky (LLᵀ) for the pose-graph normal equations.
//!
//! The matrices here are made of `b`×`b` blocks (b = the tangent dimension), so the whole
//! symbolic analysis runs on the block graph (b² times smaller than the scalar pattern):
//! block elimination tree, block column structures, fundamental supernodes, then relaxed
//! amalgamation (faer's thresholds). The variables must already be numbered in a
//! fill-reducing order; [`postordered_amd`] gives one (AMD, then an elimination-tree
//! postorder, so that every subtree is a contiguous range of supernodes).
//!
//! Numeric factorisation is left-looking: each supernode is a dense column-major panel
//! (its columns, then the rows of its pattern); it receives the lower triangle of H, then
//! the updates of exactly the descendants whose pattern meets its columns (lists built once
//! in the analysis, with the row maps precomputed), then is factored in place. Small
//! products use plain loops (no per-call overhead: most panels are a few blocks wide); large
//! ones faer's dense kernels. Every sum is taken in a fixed order, so the result does not
//! depend on anything but the input.

// Index loops over dense panels read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use crate::error::{Error, Result};
use crate::graph::solver::{NotPositiveDefinite, SparseSolver};
use crate::graph::sparse::{BlockPattern, Triangle};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{LltRegularization, cholesky_in_place};
use faer::linalg::matmul::triangular::BlockStructure;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, MatMut, MatRef, Par};

const NONE: usize = usize::MAX;

/// Products with at least this many multiply-adds go to faer's dense kernels.
const DENSE_KERNEL_FLOPS: usize = 1 << 16;
/// Panels at least this wide are factored by faer's dense Cholesky.
const DENSE_PANEL_WIDTH: usize = 64;

mod symbolic;
pub use symbolic::postordered_amd;

/// One descendant's update of a supernode: the rows `d_first..d_mid` of the descendant's
/// pattern fall in the target's columns, rows `d_first..` all in the target's rows, whose
/// local block rows are `map[map_start..]`.
#[derive(Clone, Copy, Debug)]
struct Update {
    source: usize,
    d_first: usize,
    d_mid: usize,
    map_start: usize,
}

/// The analysed structure and the numeric factor.
pub struct BlockSupernodalSolver {
    /// Products with at least this many multiply-adds use faer's dense kernels.
    pub dense_flops: usize,
    /// Panels at least this wide are factored by faer's dense Cholesky.
    pub dense_width: usize,
    /// Block size b.
    b: usize,
    n_blocks: usize,
    /// Supernode s spans block columns `first[s]..first[s + 1]`.
    first: Vec<usize>,
    /// Its pattern (block rows below its columns) is `pattern[pattern_ptr[s]..pattern_ptr[s + 1]]`.
    pattern_ptr: Vec<usize>,
    pattern: Vec<usize>,
    /// Panel s (column-major, `rows(s)` × `cols(s)` scalars) is `l[panel_ptr[s]..panel_ptr[s + 1]]`.
    panel_ptr: Vec<usize>,
    /// Updates of supernode s: `updates[update_ptr[s]..update_ptr[s + 1]]`, sources ascending.
    update_ptr: Vec<usize>,
    updates: Vec<Update>,
    map: Vec<usize>,
    /// Where each stored entry of H (the analysed lower CSC pattern) goes in `l`.
    destination: Vec<usize>,
    /// CSC values of supernode s's columns: `values[value_ptr[s]..value_ptr[s + 1]]`.
    value_ptr: Vec<usize>,
    l: Vec<f64>,
    work: Vec<f64>,
    cholesky_buffer: Option<MemBuffer>,
    factored: bool,
}

impl Default for BlockSupernodalSolver {
    fn default() -> Self {
        Self {
            dense_flops: DENSE_KERNEL_FLOPS,
            dense_width: DENSE_PANEL_WIDTH,
            b: 0,
            n_blocks: 0,
            first: Vec::new(),
            pattern_ptr: Vec::new(),
            pattern: Vec::new(),
            panel_ptr: Vec::new(),
            update_ptr: Vec::new(),
            updates: Vec::new(),
            map: Vec::new(),
            destination: Vec::new(),
            value_ptr: Vec::new(),
            l: Vec::new(),
            work: Vec::new(),
            cholesky_buffer: None,
            factored: false,
        }
    }
}

impl BlockSupernodalSolver {
    fn n_supernodes(&self) -> usize {
        self.first.len().saturating_sub(1)
    }

    /// Scalar columns of supernode s.
    fn cols(&self, s: usize) -> usize {
        self.b * (self.first[s + 1] - self.first[s])
    }

    /// Scalar rows of supernode s's panel (its columns, then its pattern).
    fn rows(&self, s: usize) -> usize {
        self.cols(s) + self.b * (self.pattern_ptr[s + 1] - self.pattern_ptr[s])
    }

    fn pattern_of(&self, s: usize) -> &[usize] {
        &self.pattern[self.pattern_ptr[s]..self.pattern_ptr[s + 1]]
    }
}

impl SparseSolver for BlockSupernodalSolver {
    fn analyse(&mut self, pattern: &BlockPattern) -> Result<()> {
        symbolic::analyse(self, pattern)
    }

    fn factor(&mut self, values: &[f64]) -> Result<(), NotPositiveDefinite> {
        self.factor_impl(values, None)
    }

    fn factor_solve(&mut self, values: &[f64], rhs: &mut [f64]) -> Result<(), NotPositiveDefinite> {
        self.factor_impl(values, Some(rhs))
    }

    fn solve(&mut self, rhs: &mut [f64]) {
        if !self.factored {
            rhs.fill(f64::NAN);
            return;
        }
        let mut gathered = std::mem::take(&mut self.work);
        pulp::Arch::new().dispatch(SolveAll {
            solver: self,
            rhs,
            gathered: &mut gathered,
        });
        self.work = gathered;
    }
}

impl BlockSupernodalSolver {
    /// Numeric factorisation, and the solve of `rhs` in place when given.
    fn factor_impl(
        &mut self,
        values: &[f64],
        rhs: Option<&mut [f64]>,
    ) -> Result<(), NotPositiveDefinite> {
        self.factored = false;
        if values.len() != self.destination.len() {
            return Err(NotPositiveDefinite);
        }
        let mut l = std::mem::take(&mut self.l);
        let mut work = std::mem::take(&mut self.work);
        let mut buffer = self.cholesky_buffer.take();
        // The loops below are inlined into a function compiled for the best instruction set
        // the CPU has (AVX2 + FMA where available).
        let result = pulp::Arch::new().dispatch(FactorAll {
            solver: self,
            values,
            l: &mut l,
            work: &mut work,
            buffer: buffer.as_mut(),
            rhs,
        });
        self.l = l;
        self.work = work;
        self.cholesky_buffer = buffer;
        self.factored = result.is_ok();
        result
    }

    /// Forward and backward substitution with the factor (see [`SparseSolver::solve`]).
    #[inline(always)]
    fn solve_in_place(&self, rhs: &mut [f64], gathered: &mut [f64]) {
        for s in 0..self.n_supernodes() {
            let panel = &self.l[self.panel_ptr[s]..self.panel_ptr[s + 1]];
            self.forward_supernode(s, panel, rhs, gathered);
        }
        self.backward(&self.l, rhs, gathered);
    }

    /// Supernode s's part of the forward substitution L y = rhs (in order of s).
    #[inline(always)]
    fn forward_supernode(&self, s: usize, panel: &[f64], rhs: &mut [f64], gathered: &mut [f64]) {
        let b = self.b;
        let (w, ld) = (self.cols(s), self.rows(s));
        let x0 = self.first[s] * b;
        // The supernode's entries, then (accumulated) its pattern's.
        let local = &mut gathered[..ld];
        local[..w].copy_from_slice(&rhs[x0..x0 + w]);
        local[w..].fill(0.0);
        for j in 0..w {
            let col = &panel[j * ld..(j + 1) * ld];
            let y = local[j] / col[j];
            local[j] = y;
            for (x, l) in local[j + 1..].iter_mut().zip(&col[j + 1..]) {
                *x = (-l).mul_add(y, *x);
            }
        }
        rhs[x0..x0 + w].copy_from_slice(&local[..w]);
        for (k, &blk) in self.pattern_of(s).iter().enumerate() {
            for rr in 0..b {
                rhs[blk * b + rr] += local[w + k * b + rr];
            }
        }
    }

    /// The backward substitution Lᵀ x = y with the factor `l`.
    #[inline(always)]
    fn backward(&self, l: &[f64], rhs: &mut [f64], gathered: &mut [f64]) {
        let b = self.b;
        for s in (0..self.n_supernodes()).rev() {
            let (w, ld) = (self.cols(s), self.rows(s));
            let panel = &l[self.panel_ptr[s]..self.panel_ptr[s + 1]];
            let x0 = self.first[s] * b;
            let local = &mut gathered[..ld];
            local[..w].copy_from_slice(&rhs[x0..x0 + w]);
            for (k, &blk) in self.pattern_of(s).iter().enumerate() {
                local[w + k * b..w + (k + 1) * b].copy_from_slice(&rhs[blk * b..(blk + 1) * b]);
            }
            for j in (0..w).rev() {
                let col = &panel[j * ld..(j + 1) * ld];
                local[j] = (local[j] - dot(&col[j + 1..], &local[j + 1..])) / col[j];
            }
            rhs[x0..x0 + w].copy_from_slice(&local[..w]);
        }
    }

    /// Assembles, updates and factors supernode s in `l` (all earlier ones are factored).
    #[inline(always)]
    fn factor_supernode(
        &self,
        s: usize,
        values: &[f64],
        l: &mut [f64],
        work: &mut [f64],
        buffer: Option<&mut MemBuffer>,
    ) -> Result<(), NotPositiveDefinite> {
        let b = self.b;
        let (head, tail) = l.split_at_mut(self.panel_ptr[s]);
        let panel = &mut tail[..self.panel_ptr[s + 1] - self.panel_ptr[s]];
        let (w, ld) = (self.cols(s), self.rows(s));
        panel.fill(0.0);
        let base = self.panel_ptr[s];
        for k in self.value_ptr[s]..self.value_ptr[s + 1] {
            panel[self.destination[k] - base] += values[k];
        }
        let first = self.first[s];
        for u in &self.updates[self.update_ptr[s]..self.update_ptr[s + 1]] {
            let d = u.source;
            let source = &head[self.panel_ptr[d]..self.panel_ptr[d + 1]];
            let (k, ld_d) = (self.cols(d), self.rows(d));
            let row0 = k + u.d_first * b;
            let m = ld_d - row0;
            let n = (u.d_mid - u.d_first) * b;
            let pat_d = &self.pattern_of(d)[u.d_first..];
            let map = &self.map[u.map_start..u.map_start + pat_d.len()];
            if m * n * k >= self.dense_flops {
                // C = A A_midᵀ (m × n, lower trapezoid) by faer, then scattered.
                let c = &mut work[..m * n];
                let a = MatRef::from_column_major_slice_with_stride(&source[row0..], m, k, ld_d);
                let (a_mid, a_bot) = a.split_at_row(n);
                let c_mat = MatMut::from_column_major_slice_mut(c, m, n);
                let (c_top, c_bot) = c_mat.split_at_row_mut(n);
                faer::linalg::matmul::triangular::matmul(
                    c_top,
                    BlockStructure::TriangularLower,
                    Accum::Replace,
                    a_mid,
                    BlockStructure::Rectangular,
                    a_mid.transpose(),
                    BlockStructure::Rectangular,
                    1.0,
                    Par::Seq,
                );
                faer::linalg::matmul::matmul(
                    c_bot,
                    Accum::Replace,
                    a_bot,
                    a_mid.transpose(),
                    1.0,
                    Par::Seq,
                );
                for cb in 0..n / b {
                    let local_col = (pat_d[cb] - first) * b;
                    for rb in cb..m / b {
                        let local_row = map[rb] * b;
                        for cc in 0..b {
                            let dst = (local_col + cc) * ld + local_row;
                            let src = (cb * b + cc) * m + rb * b;
                            let r0 = if rb == cb { cc } else { 0 };
                            for rr in r0..b {
                                panel[dst + rr] -= c[src + rr];
                            }
                        }
                    }
                }
            } else {
                // One block column of the update at a time: t = A_rest A_cbᵀ (rows from cb).
                for cb in 0..n / b {
                    let r_start = row0 + cb * b;
                    let rows = ld_d - r_start;
                    let t = &mut work[..rows * b];
                    t.fill(0.0);
                    for p in 0..k {
                        let col = &source[p * ld_d + r_start..(p + 1) * ld_d];
                        for cc in 0..b {
                            let scale = col[cc];
                            let dst = &mut t[cc * rows..(cc + 1) * rows];
                            for (acc, v) in dst.iter_mut().zip(col) {
                                *acc = v.mul_add(scale, *acc);
                            }
                        }
                    }
                    let local_col = (pat_d[cb] - first) * b;
                    for rb in cb..m / b {
                        let local_row = map[rb] * b;
                        for cc in 0..b {
                            let dst = (local_col + cc) * ld + local_row;
                            let src = cc * rows + (rb - cb) * b;
                            let r0 = if rb == cb { cc } else { 0 };
                            for rr in r0..b {
                                panel[dst + rr] -= t[src + rr];
                            }
                        }
                    }
                }
            }
        }
        factor_panel(panel, w, ld, buffer, self.dense_width)
    }
}

/// The numeric factorisation as a [`pulp::WithSimd`] operation: `with_simd` and everything
/// it calls are inlined into a function compiled for the dispatched instruction set.
struct FactorAll<'a> {
    solver: &'a BlockSupernodalSolver,
    values: &'a [f64],
    l: &'a mut [f64],
    work: &'a mut [f64],
    buffer: Option<&'a mut MemBuffer>,
    /// When given, the forward substitution runs along, each panel right after it is
    /// factored (while it is in cache).
    rhs: Option<&'a mut [f64]>,
}

impl pulp::WithSimd for FactorAll<'_> {
    type Output = Result<(), NotPositiveDefinite>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> Self::Output {
        let (mut buffer, mut rhs) = (self.buffer, self.rhs);
        let solver = self.solver;
        for s in 0..solver.n_supernodes() {
            solver.factor_supernode(s, self.values, self.l, self.work, buffer.as_deref_mut())?;
            if let Some(rhs) = rhs.as_deref_mut() {
                let panel = &self.l[solver.panel_ptr[s]..solver.panel_ptr[s + 1]];
                solver.forward_supernode(s, panel, rhs, self.work);
            }
        }
        if let Some(rhs) = rhs {
            solver.backward(self.l, rhs, self.work);
        }
        Ok(())
    }
}

/// The substitutions as a [`pulp::WithSimd`] operation (see [`FactorAll`]).
struct SolveAll<'a> {
    solver: &'a BlockSupernodalSolver,
    rhs: &'a mut [f64],
    gathered: &'a mut [f64],
}

impl pulp::WithSimd for SolveAll<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.solver.solve_in_place(self.rhs, self.gathered);
    }
}

/// Σ aᵢbᵢ with four interleaved partial sums (vectorisable; a fixed summation order).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let chunks = n / 4;
    for c in 0..chunks {
        for k in 0..4 {
            acc[k] = a[4 * c + k].mul_add(b[4 * c + k], acc[k]);
        }
    }
    let mut tail = 0.0;
    for k in 4 * chunks..n {
        tail = a[k].mul_add(b[k], tail);
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Cholesky of the panel's top w×w block and L_bot = A_bot L_top⁻ᵀ, in place.
#[inline(always)]
fn factor_panel(
    panel: &mut [f64],
    w: usize,
    ld: usize,
    buffer: Option<&mut MemBuffer>,
    dense_width: usize,
) -> Result<(), NotPositiveDefinite> {
    if w >= dense_width
        && let Some(buffer) = buffer
    {
        let mat = MatMut::from_column_major_slice_mut(panel, ld, w);
        let (mut top, bottom) = mat.split_at_row_mut(w);
        cholesky_in_place(
            top.rb_mut(),
            LltRegularization::default(),
            Par::Seq,
            MemStack::new(buffer),
            Default::default(),
        )
        .map_err(|_| NotPositiveDefinite)?;
        for j in 0..w {
            let d = top[(j, j)];
            if !(d > 0.0 && d.is_finite()) {
                return Err(NotPositiveDefinite);
            }
        }
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            top.rb(),
            bottom.transpose_mut(),
            Par::Seq,
        );
        return Ok(());
    }
    // Left-looking over the columns of the whole panel (potrf and trsm in one sweep).
    for j in 0..w {
        let (left, right) = panel.split_at_mut(j * ld);
        let col = &mut right[j..ld];
        for p in 0..j {
            let src = &left[p * ld + j..(p + 1) * ld];
            let scale = src[0];
            if scale != 0.0 {
                for (dst, v) in col.iter_mut().zip(src) {
                    *dst = (-v).mul_add(scale, *dst);
                }
            }
        }
        let d = col[0];
        if !(d > 0.0 && d.is_finite()) {
            return Err(NotPositiveDefinite);
        }
        let d = d.sqrt();
        col[0] = d;
        let inv = 1.0 / d;
        for v in &mut col[1..] {
            *v *= inv;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::symbolic::*;
    use super::*;

    /// Dense SPD reference: a random-ish sparse block matrix, solved both ways.
    fn check(b: usize, n_blocks: usize, pairs: &[(usize, usize)]) {
        let order = postordered_amd(n_blocks, pairs).unwrap();
        let position = crate::graph::solver::inverse_permutation(&order);
        let pairs: Vec<(usize, usize)> = pairs
            .iter()
            .map(|&(a, c)| (position[a], position[c]))
            .collect();
        let p = BlockPattern::with_triangle(b, n_blocks, &pairs, Triangle::Lower);
        let mut values = vec![0.0; p.nnz()];
        let mut degree = vec![0.0; n_blocks];
        let mut seed = 1u64;
        let mut rand = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for &(a, c) in &pairs {
            if a == c {
                continue;
            }
            let m: Vec<f64> = (0..b * b).map(|_| rand()).collect();
            p.add_block(&mut values, p.slot(a, c).unwrap(), &m, b);
            degree[a] += b as f64;
            degree[c] += b as f64;
        }
        for v in 0..n_blocks {
            let mut m = vec![0.0; b * b];
            for r in 0..b {
                for c in 0..=r {
                    let x = if r == c {
                        degree[v] + 1.0
                    } else {
                        0.1 * rand()
                    };
                    m[r * b + c] = x;
                    m[c * b + r] = x;
                }
            }
            p.add_block(&mut values, p.slot(v, v).unwrap(), &m, b);
        }
        let x_true: Vec<f64> = (0..p.dim()).map(|k| (k as f64 * 0.37).sin()).collect();
        let mut rhs = p.multiply(&values, &x_true);
        let mut fused = rhs.clone();
        let mut solver = BlockSupernodalSolver::default();
        solver.analyse(&p).unwrap();
        solver.factor(&values).unwrap();
        solver.solve(&mut rhs);
        for (a, t) in rhs.iter().zip(&x_true) {
            assert!((a - t).abs() < 1e-9, "{a} vs {t}");
        }
        // The fused forward substitution does the same operations in the same order.
        solver.factor_solve(&values, &mut fused).unwrap();
        assert!(
            rhs.iter()
                .zip(&fused)
                .all(|(a, f)| a.to_bits() == f.to_bits())
        );
        let negative: Vec<f64> = values.iter().map(|v| -v).collect();
        assert_eq!(solver.factor(&negative), Err(NotPositiveDefinite));
    }

    #[test]
    fn solves_block_systems_like_dense() {
        // A chain, a grid with loop closures, and a dense clique (exercises faer's kernels).
        let chain: Vec<(usize, usize)> = (0..29).map(|k| (k, k + 1)).collect();
        check(3, 30, &chain);
        let mut grid = Vec::new();
        for r in 0..12 {
            for c in 0..12 {
                let k = r * 12 + c;
                if c + 1 < 12 {
                    grid.push((k, k + 1));
                }
                if r + 1 < 12 {
                    grid.push((k, k + 12));
                }
            }
        }
        grid.push((0, 143));
        check(6, 144, &grid);
        let clique: Vec<(usize, usize)> = (0..20)
            .flat_map(|a| (a + 1..20).map(move |c| (a, c)))
            .collect();
        check(6, 20, &clique);
        check(2, 1, &[]);
    }

    #[test]
    fn postorder_keeps_subtrees_contiguous() {
        let parent = vec![2, 2, 4, 4, NONE];
        assert_eq!(postorder(&parent), vec![0, 1, 2, 3, 4]);
        let parent = vec![NONE, 0, 0];
        assert_eq!(postorder(&parent), vec![1, 2, 0]);
    }
}
