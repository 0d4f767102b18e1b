//! The fixed sparsity pattern of block normal equations, as the upper triangle of a CSC
//! matrix. Built once per graph; each iteration only refills the value array, so the linear
//! solver can keep its symbolic analysis (ordering, elimination tree) across iterations.

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

/// Upper-triangular CSC pattern of a symmetric matrix made of `block`×`block` blocks.
#[derive(Clone, Debug)]
pub struct BlockPattern {
    /// Block size (the tangent dimension, or D for the chordal linear problems).
    pub block: usize,
    /// Number of block rows/columns.
    pub n_blocks: usize,
    /// CSC column pointers (length `n + 1`, n = block · n_blocks).
    pub colptr: Vec<usize>,
    /// CSC row indices, sorted within each column.
    pub rowval: Vec<usize>,
    /// For each block column: the block rows present (ascending, the diagonal last).
    col_blocks: Vec<Vec<usize>>,
}

/// Where one block sits in the pattern: block column and position within it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockSlot {
    pub col: usize,
    pub pos: usize,
    pub diagonal: bool,
}

impl BlockPattern {
    /// Pattern with all diagonal blocks plus the off-diagonal blocks of `pairs` (unordered,
    /// duplicates allowed, a == b ignored).
    pub fn new(block: usize, n_blocks: usize, pairs: &[(usize, usize)]) -> Self {
        let mut col_blocks: Vec<Vec<usize>> = vec![Vec::new(); n_blocks];
        for &(a, b) in pairs {
            if a != b {
                col_blocks[a.max(b)].push(a.min(b));
            }
        }
        for (col, rows) in col_blocks.iter_mut().enumerate() {
            rows.sort_unstable();
            rows.dedup();
            rows.push(col);
        }
        let n = block * n_blocks;
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        colptr.push(0);
        for (bj, rows) in col_blocks.iter().enumerate() {
            for cc in 0..block {
                for &bi in rows {
                    let count = if bi == bj { cc + 1 } else { block };
                    rowval.extend((0..count).map(|rr| bi * block + rr));
                }
                colptr.push(rowval.len());
            }
        }
        Self {
            block,
            n_blocks,
            colptr,
            rowval,
            col_blocks,
        }
    }

    /// The block-level pattern (one entry per block, upper triangle incl. the diagonal) as
    /// CSC (colptr, rowval): for orderings computed on the block graph.
    pub fn block_csc(&self) -> (Vec<usize>, Vec<usize>) {
        let mut colptr = Vec::with_capacity(self.n_blocks + 1);
        let mut rowval = Vec::new();
        colptr.push(0);
        for rows in &self.col_blocks {
            rowval.extend_from_slice(rows);
            colptr.push(rowval.len());
        }
        (colptr, rowval)
    }

    /// Scalar dimension.
    pub fn dim(&self) -> usize {
        self.block * self.n_blocks
    }

    pub fn nnz(&self) -> usize {
        self.rowval.len()
    }

    /// The slot of block (a, b) (either order); None when it is not in the pattern.
    pub fn slot(&self, a: usize, b: usize) -> Option<BlockSlot> {
        let (row, col) = (a.min(b), a.max(b));
        let pos = self.col_blocks.get(col)?.binary_search(&row).ok()?;
        Some(BlockSlot {
            col,
            pos,
            diagonal: row == col,
        })
    }

    /// Index into the value array of entry (rr, cc) of the block at `slot` (upper part only
    /// for diagonal blocks: rr ≤ cc).
    #[inline]
    pub fn value_index(&self, slot: BlockSlot, rr: usize, cc: usize) -> usize {
        self.colptr[slot.col * self.block + cc] + slot.pos * self.block + rr
    }

    /// Adds the block `m` (row-major, `stride` columns per row) as H[row-block, col-block] of
    /// the slot. Off-diagonal slots store the block with the smaller index as the row, so a
    /// block given for (larger, smaller) must be passed transposed (`transposed = true`).
    #[inline]
    pub fn add_block(
        &self,
        values: &mut [f64],
        slot: BlockSlot,
        m: &[f64],
        stride: usize,
        transposed: bool,
    ) {
        let b = self.block;
        for cc in 0..b {
            let base = self.colptr[slot.col * b + cc] + slot.pos * b;
            let rows = if slot.diagonal { cc + 1 } else { b };
            for rr in 0..rows {
                let v = if transposed {
                    m[cc * stride + rr]
                } else {
                    m[rr * stride + cc]
                };
                values[base + rr] += v;
            }
        }
    }

    /// Indices in the value array of the diagonal entries (for Levenberg-Marquardt damping).
    pub fn diagonal_indices(&self) -> Vec<usize> {
        (0..self.dim()).map(|c| self.colptr[c + 1] - 1).collect()
    }

    /// y = H x using the upper triangle (for tests and residual checks).
    pub fn multiply(&self, values: &[f64], x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.dim()];
        for c in 0..self.dim() {
            for k in self.colptr[c]..self.colptr[c + 1] {
                let r = self.rowval[k];
                y[r] += values[k] * x[c];
                if r != c {
                    y[c] += values[k] * x[r];
                }
            }
        }
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_is_upper_sorted_and_diagonal_last() {
        let p = BlockPattern::new(2, 3, &[(2, 0), (0, 1), (1, 0)]);
        for c in 0..p.dim() {
            let rows = &p.rowval[p.colptr[c]..p.colptr[c + 1]];
            assert!(rows.windows(2).all(|w| w[0] < w[1]));
            assert_eq!(*rows.last().unwrap(), c);
        }
        assert!(p.slot(1, 2).is_none());
        let s = p.slot(2, 0).unwrap();
        assert_eq!((s.col, s.pos, s.diagonal), (2, 0, false));
    }

    #[test]
    fn add_block_and_multiply_match_dense() {
        // 2 blocks of size 2: H = [[A, B], [Bᵀ, C]].
        let p = BlockPattern::new(2, 2, &[(0, 1)]);
        let mut values = vec![0.0; p.nnz()];
        let a = [4.0, 1.0, 1.0, 3.0];
        let b = [0.5, -1.0, 2.0, 0.25];
        let c = [5.0, 0.0, 0.0, 6.0];
        p.add_block(&mut values, p.slot(0, 0).unwrap(), &a, 2, false);
        p.add_block(&mut values, p.slot(1, 1).unwrap(), &c, 2, false);
        p.add_block(&mut values, p.slot(0, 1).unwrap(), &b, 2, false);
        let x = [1.0, 2.0, 3.0, 4.0];
        let y = p.multiply(&values, &x);
        let dense = [
            [4.0, 1.0, 0.5, -1.0],
            [1.0, 3.0, 2.0, 0.25],
            [0.5, 2.0, 5.0, 0.0],
            [-1.0, 0.25, 0.0, 6.0],
        ];
        for r in 0..4 {
            let expect: f64 = (0..4).map(|k| dense[r][k] * x[k]).sum();
            assert!((y[r] - expect).abs() < 1e-12);
        }
    }
}
