//! The fixed sparsity pattern of block normal equations, as one triangle of a CSC matrix.
//! Built once per graph; each iteration only refills the value array, so the linear solver
//! can keep its symbolic analysis (ordering, elimination tree) across iterations.

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

/// Which triangle of the symmetric matrix the CSC arrays hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Triangle {
    /// Row ≤ column (qdldl's input).
    #[default]
    Upper,
    /// Row ≥ column (faer's supernodal factorisation reads the lower triangle).
    Lower,
}

/// One triangle (incl. the diagonal) of a symmetric CSC matrix made of `block`×`block`
/// blocks.
#[derive(Clone, Debug)]
pub struct BlockPattern {
    /// Block size (the tangent dimension, or D for the chordal linear problems).
    pub block: usize,
    /// Number of block rows/columns.
    pub n_blocks: usize,
    /// Which triangle is stored.
    pub triangle: Triangle,
    /// CSC column pointers (length `n + 1`, n = block · n_blocks).
    pub colptr: Vec<usize>,
    /// CSC row indices, sorted within each column.
    pub rowval: Vec<usize>,
    /// For each block column: the block rows present, ascending (the diagonal is last for
    /// [`Triangle::Upper`], first for [`Triangle::Lower`]).
    col_blocks: Vec<Vec<usize>>,
}

/// Where one block H[a, b] sits in the pattern: block column, position within it, and
/// whether the stored block is H[a, b]ᵀ (when (a, b) lies in the other triangle).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockSlot {
    pub col: usize,
    pub pos: usize,
    pub diagonal: bool,
    pub transposed: bool,
    /// Index of the block column's first stored entry, and its number of blocks (so that
    /// entry indices are plain arithmetic, see [`BlockPattern::value_index`]).
    start: usize,
    col_len: usize,
}

impl BlockPattern {
    /// Upper-triangular pattern with all diagonal blocks plus the off-diagonal blocks of
    /// `pairs` (unordered, duplicates allowed, a == b ignored).
    pub fn new(block: usize, n_blocks: usize, pairs: &[(usize, usize)]) -> Self {
        Self::with_triangle(block, n_blocks, pairs, Triangle::Upper)
    }

    /// As [`BlockPattern::new`], storing `triangle`.
    pub fn with_triangle(
        block: usize,
        n_blocks: usize,
        pairs: &[(usize, usize)],
        triangle: Triangle,
    ) -> Self {
        let mut col_blocks: Vec<Vec<usize>> = vec![Vec::new(); n_blocks];
        for &(a, b) in pairs {
            if a != b {
                match triangle {
                    Triangle::Upper => col_blocks[a.max(b)].push(a.min(b)),
                    Triangle::Lower => col_blocks[a.min(b)].push(a.max(b)),
                }
            }
        }
        for (col, rows) in col_blocks.iter_mut().enumerate() {
            rows.push(col);
            rows.sort_unstable();
            rows.dedup();
        }
        let n = block * n_blocks;
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        colptr.push(0);
        for (bj, rows) in col_blocks.iter().enumerate() {
            for cc in 0..block {
                for &bi in rows {
                    let range = match (bi == bj, triangle) {
                        (false, _) => 0..block,
                        (true, Triangle::Upper) => 0..cc + 1,
                        (true, Triangle::Lower) => cc..block,
                    };
                    rowval.extend(range.map(|rr| bi * block + rr));
                }
                colptr.push(rowval.len());
            }
        }
        Self {
            block,
            n_blocks,
            triangle,
            colptr,
            rowval,
            col_blocks,
        }
    }

    /// The block-level pattern (one entry per block, the stored triangle incl. the
    /// diagonal) as CSC (colptr, rowval).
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

    /// The slot of block H[a, b]; None when it is not in the pattern.
    pub fn slot(&self, a: usize, b: usize) -> Option<BlockSlot> {
        let (row, col) = match self.triangle {
            Triangle::Upper => (a.min(b), a.max(b)),
            Triangle::Lower => (a.max(b), a.min(b)),
        };
        let blocks = self.col_blocks.get(col)?;
        let pos = blocks.binary_search(&row).ok()?;
        Some(BlockSlot {
            col,
            pos,
            diagonal: row == col,
            transposed: row != a,
            start: self.colptr[col * self.block],
            col_len: blocks.len(),
        })
    }

    /// Start of scalar column `cc` of the slot's block column: every column holds
    /// `col_len − 1` full blocks plus its part of the diagonal block (cc + 1 rows for upper,
    /// b − cc for lower).
    #[inline]
    fn column_start(&self, slot: BlockSlot, cc: usize) -> usize {
        let b = self.block;
        let full = cc * b * (slot.col_len - 1);
        match self.triangle {
            Triangle::Upper => slot.start + full + cc * (cc + 1) / 2,
            Triangle::Lower => slot.start + full + cc * b - (cc * cc - cc) / 2,
        }
    }

    /// Offset of entry (rr, ·) of the slot's block within scalar column `cc` of its block
    /// column, relative to that column's start (diagonal blocks: stored triangle only).
    #[inline]
    fn offset_in_column(&self, slot: BlockSlot, rr: usize, cc: usize) -> usize {
        let b = self.block;
        match self.triangle {
            // Full blocks above, the diagonal block (rows 0..=cc) last.
            Triangle::Upper => slot.pos * b + rr,
            // The diagonal block (rows cc..b) first, then full blocks.
            Triangle::Lower if slot.diagonal => rr - cc,
            Triangle::Lower => (b - cc) + (slot.pos - 1) * b + rr,
        }
    }

    /// Index into the value array of entry (rr, cc) of the block stored at `slot` (diagonal
    /// blocks: only the stored triangle, rr ≤ cc for upper, rr ≥ cc for lower).
    #[inline]
    pub fn value_index(&self, slot: BlockSlot, rr: usize, cc: usize) -> usize {
        self.column_start(slot, cc) + self.offset_in_column(slot, rr, cc)
    }

    /// Adds the block `m` = H[a, b] (row-major, `stride` columns per row) at the slot of
    /// (a, b), transposing it when the slot says so. For diagonal slots only the stored
    /// triangle of `m` is read.
    #[inline]
    pub fn add_block(&self, values: &mut [f64], slot: BlockSlot, m: &[f64], stride: usize) {
        let b = self.block;
        for cc in 0..b {
            let start = self.column_start(slot, cc);
            let rows = match (slot.diagonal, self.triangle) {
                (false, _) => 0..b,
                (true, Triangle::Upper) => 0..cc + 1,
                (true, Triangle::Lower) => cc..b,
            };
            let base = start + self.offset_in_column(slot, rows.start, cc) - rows.start;
            for rr in rows {
                let v = if slot.transposed {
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
        (0..self.dim())
            .map(|c| match self.triangle {
                Triangle::Upper => self.colptr[c + 1] - 1,
                Triangle::Lower => self.colptr[c],
            })
            .collect()
    }

    /// y = H x from the stored triangle (for tests and residual checks).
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
        assert_eq!(
            (s.col, s.pos, s.diagonal, s.transposed),
            (2, 0, false, true)
        );
        let lower = BlockPattern::with_triangle(2, 3, &[(2, 0), (0, 1), (1, 0)], Triangle::Lower);
        for c in 0..lower.dim() {
            let rows = &lower.rowval[lower.colptr[c]..lower.colptr[c + 1]];
            assert!(rows.windows(2).all(|w| w[0] < w[1]));
            assert_eq!(rows[0], c);
        }
        let s = lower.slot(2, 0).unwrap();
        assert_eq!(
            (s.col, s.pos, s.diagonal, s.transposed),
            (0, 2, false, false)
        );
    }

    #[test]
    fn value_index_finds_every_stored_entry() {
        let pairs = [(0, 3), (1, 3), (2, 3), (0, 1), (4, 1), (2, 4)];
        for triangle in [Triangle::Upper, Triangle::Lower] {
            for b in [1, 2, 3, 6] {
                let p = BlockPattern::with_triangle(b, 5, &pairs, triangle);
                let mut seen = vec![false; p.nnz()];
                for a in 0..5 {
                    for c in 0..5 {
                        let Some(slot) = p.slot(a, c) else { continue };
                        if slot.transposed {
                            continue;
                        }
                        for rr in 0..b {
                            for cc in 0..b {
                                let stored = !slot.diagonal
                                    || (triangle == Triangle::Upper && rr <= cc)
                                    || (triangle == Triangle::Lower && rr >= cc);
                                if !stored {
                                    continue;
                                }
                                let (row, col) = (a * b + rr, c * b + cc);
                                let k = p.value_index(slot, rr, cc);
                                assert!(p.colptr[col] <= k && k < p.colptr[col + 1]);
                                assert_eq!(p.rowval[k], row);
                                seen[k] = true;
                            }
                        }
                    }
                }
                assert!(seen.iter().all(|&s| s), "{triangle:?} b={b}");
            }
        }
    }

    #[test]
    fn add_block_and_multiply_match_dense() {
        // 2 blocks of size 2: H = [[A, B], [Bᵀ, C]], B given as H[0, 1] or as H[1, 0] = Bᵀ.
        let a = [4.0, 1.0, 1.0, 3.0];
        let b = [0.5, -1.0, 2.0, 0.25];
        let b_t = [0.5, 2.0, -1.0, 0.25];
        let c = [5.0, 0.0, 0.0, 6.0];
        let dense = [
            [4.0, 1.0, 0.5, -1.0],
            [1.0, 3.0, 2.0, 0.25],
            [0.5, 2.0, 5.0, 0.0],
            [-1.0, 0.25, 0.0, 6.0],
        ];
        let x = [1.0, 2.0, 3.0, 4.0];
        for triangle in [Triangle::Upper, Triangle::Lower] {
            for off in [(0, 1, &b), (1, 0, &b_t)] {
                let p = BlockPattern::with_triangle(2, 2, &[(0, 1)], triangle);
                let mut values = vec![0.0; p.nnz()];
                p.add_block(&mut values, p.slot(0, 0).unwrap(), &a, 2);
                p.add_block(&mut values, p.slot(1, 1).unwrap(), &c, 2);
                p.add_block(&mut values, p.slot(off.0, off.1).unwrap(), off.2, 2);
                let y = p.multiply(&values, &x);
                for r in 0..4 {
                    let expect: f64 = (0..4).map(|k| dense[r][k] * x[k]).sum();
                    assert!((y[r] - expect).abs() < 1e-12, "{triangle:?} {off:?}");
                }
                for (rr, cc) in [(0, 0), (1, 1), (0, 1), (1, 0)] {
                    let s = p.slot(1, 0).unwrap();
                    let (r, c) = if s.transposed { (cc, rr) } else { (rr, cc) };
                    assert_eq!(values[p.value_index(s, rr, cc)], dense[2 + r][c]);
                }
                for d in p.diagonal_indices() {
                    assert!(values[d] >= 3.0);
                }
            }
        }
    }
}
