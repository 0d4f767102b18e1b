//! The symbolic analysis of the block supernodal Cholesky: the fill-reducing postordered AMD,
//! the block elimination tree, column structures, fundamental supernodes and their relaxed
//! amalgamation, and the update lists and row maps the numeric factorisation follows.

use super::*;

/// A fill-reducing order of the `n_blocks` block variables coupled by `pairs` (see
/// [`crate::graph::linear::LinearSolverKind::block_order`]): faer's AMD on the block graph,
/// then a postorder of the elimination tree of the reordered graph.
pub fn postordered_amd(n_blocks: usize, pairs: &[(usize, usize)]) -> Result<Vec<usize>> {
    let amd = crate::graph::faer_solver::block_amd_order(n_blocks, pairs)?;
    let position = crate::graph::solver::inverse_permutation(&amd);
    let renumbered: Vec<(usize, usize)> = pairs
        .iter()
        .map(|&(a, b)| (position[a], position[b]))
        .collect();
    let parent = elimination_tree(n_blocks, &lower_adjacency(n_blocks, &renumbered));
    Ok(postorder(&parent).into_iter().map(|k| amd[k]).collect())
}

/// For each column j, the rows i > j coupled to it (sorted, deduplicated).
pub(super) fn lower_adjacency(n: usize, pairs: &[(usize, usize)]) -> Vec<Vec<usize>> {
    let mut below = vec![Vec::new(); n];
    for &(a, b) in pairs {
        if a != b {
            below[a.min(b)].push(a.max(b));
        }
    }
    for rows in &mut below {
        rows.sort_unstable();
        rows.dedup();
    }
    below
}

/// Elimination tree (parent of each column, NONE for roots) from the rows below each column
/// (Liu's algorithm with path compression, run over the rows of the upper triangle).
pub(super) fn elimination_tree(n: usize, below: &[Vec<usize>]) -> Vec<usize> {
    // above[i]: the columns j < i with A[i, j] ≠ 0.
    let mut above = vec![Vec::new(); n];
    for (j, rows) in below.iter().enumerate() {
        for &i in rows {
            above[i].push(j);
        }
    }
    let mut parent = vec![NONE; n];
    let mut ancestor = vec![NONE; n];
    for i in 0..n {
        for &j in &above[i] {
            let mut r = j;
            while ancestor[r] != NONE && ancestor[r] != i {
                let next = ancestor[r];
                ancestor[r] = i;
                r = next;
            }
            if ancestor[r] == NONE {
                ancestor[r] = i;
                parent[r] = i;
            }
        }
    }
    parent
}

/// A postorder of the forest `parent` (children in increasing order): `post[k]` is the
/// k-th node.
pub(super) fn postorder(parent: &[usize]) -> Vec<usize> {
    let n = parent.len();
    let mut children = vec![Vec::new(); n];
    let mut roots = Vec::new();
    for (k, &p) in parent.iter().enumerate() {
        if p == NONE {
            roots.push(k);
        } else {
            children[p].push(k);
        }
    }
    let mut post = Vec::with_capacity(n);
    let mut stack: Vec<(usize, usize)> = Vec::new();
    for &root in &roots {
        stack.push((root, 0));
        while let Some(&mut (node, ref mut next)) = stack.last_mut() {
            if let Some(&child) = children[node].get(*next) {
                *next += 1;
                stack.push((child, 0));
            } else {
                post.push(node);
                stack.pop();
            }
        }
    }
    post
}

/// Column structures of L at block level (rows below the diagonal), from the rows below
/// each column of A and the elimination tree.
pub(super) fn column_structures(below: &[Vec<usize>], parent: &[usize]) -> Vec<Vec<usize>> {
    let n = below.len();
    let mut children = vec![Vec::new(); n];
    for (k, &p) in parent.iter().enumerate() {
        if p != NONE {
            children[p].push(k);
        }
    }
    let mut mark = vec![NONE; n];
    let mut structs: Vec<Vec<usize>> = Vec::with_capacity(n);
    for j in 0..n {
        let mut rows: Vec<usize> = Vec::new();
        mark[j] = j;
        for &i in &below[j] {
            if mark[i] != j {
                mark[i] = j;
                rows.push(i);
            }
        }
        for &c in &children[j] {
            for &i in &structs[c] {
                if mark[i] != j {
                    mark[i] = j;
                    rows.push(i);
                }
            }
        }
        rows.sort_unstable();
        structs.push(rows);
    }
    structs
}

/// faer's default relaxation: merging two supernodes into one of `n` scalar columns with a
/// fraction `z` of explicit zeros is allowed when this holds.
pub(super) fn relaxed_merge_allowed(n: usize, z: f64) -> bool {
    (n <= 4 && z < 1.0) || (n <= 16 && z < 0.8) || (n <= 48 && z < 0.1) || z < 0.05
}

/// Analyses `pattern` into `solver` (see [`SparseSolver::analyse`]).
pub(super) fn analyse(solver: &mut BlockSupernodalSolver, pattern: &BlockPattern) -> Result<()> {
    if pattern.triangle != Triangle::Lower {
        return Err(Error::msg(
            "the block supernodal solver reads the lower triangle",
        ));
    }
    let b = pattern.block;
    let nb = pattern.n_blocks;
    let (block_colptr, block_rowval) = pattern.block_csc();
    let below: Vec<Vec<usize>> = (0..nb)
        .map(|j| {
            block_rowval[block_colptr[j]..block_colptr[j + 1]]
                .iter()
                .copied()
                .filter(|&i| i > j)
                .collect()
        })
        .collect();
    let parent = elimination_tree(nb, &below);
    let structs = column_structures(&below, &parent);
    let mut n_children = vec![0usize; nb];
    for &p in &parent {
        if p != NONE {
            n_children[p] += 1;
        }
    }

    // Fundamental supernodes: j joins j − 1's when it is its only child's parent and
    // the structures nest exactly.
    let mut fundamental: Vec<usize> = Vec::new();
    for j in 0..nb {
        let joins = j > 0
            && parent[j - 1] == j
            && n_children[j] == 1
            && structs[j - 1].len() == structs[j].len() + 1;
        if !joins {
            fundamental.push(j);
        }
    }
    fundamental.push(nb);

    // Relaxed amalgamation of a supernode into the next one when that is its parent.
    // (first block, end block, true scalar nonzeros); the pattern is that of the last
    // block column.
    let true_nnz = |j: usize| b * (b + 1) / 2 + b * b * structs[j].len();
    let mut groups: Vec<(usize, usize, usize)> = Vec::new();
    for w in fundamental.windows(2) {
        let (start, end) = (w[0], w[1]);
        let nnz: usize = (start..end).map(true_nnz).sum();
        if let Some(last) = groups.last_mut() {
            let child_parent = structs[last.1 - 1].first().copied().unwrap_or(NONE);
            if last.1 == start && (start..end).contains(&child_parent) {
                let n = b * (end - last.0);
                let h = b * structs[end - 1].len();
                let stored = n * (n + 1) / 2 + n * h;
                let z = 1.0 - (last.2 + nnz) as f64 / stored as f64;
                if relaxed_merge_allowed(n, z) {
                    last.1 = end;
                    last.2 += nnz;
                    continue;
                }
            }
        }
        groups.push((start, end, nnz));
    }

    let ns = groups.len();
    solver.b = b;
    solver.n_blocks = nb;
    solver.first = groups
        .iter()
        .map(|g| g.0)
        .chain(std::iter::once(nb))
        .collect();
    solver.pattern_ptr = vec![0];
    solver.pattern.clear();
    for g in &groups {
        solver.pattern.extend_from_slice(&structs[g.1 - 1]);
        solver.pattern_ptr.push(solver.pattern.len());
    }
    let mut supernode_of = vec![0usize; nb];
    for s in 0..ns {
        for j in solver.first[s]..solver.first[s + 1] {
            supernode_of[j] = s;
        }
    }
    solver.panel_ptr = vec![0];
    for s in 0..ns {
        let size = solver.rows(s) * solver.cols(s);
        solver.panel_ptr.push(solver.panel_ptr[s] + size);
    }

    // Local block row of each block row of supernode s (its columns, then its pattern).
    let local_rows = |solver: &BlockSupernodalSolver, s: usize, local: &mut [usize]| {
        let (f, e) = (solver.first[s], solver.first[s + 1]);
        for j in f..e {
            local[j] = j - f;
        }
        for (k, &i) in solver.pattern_of(s).iter().enumerate() {
            local[i] = e - f + k;
        }
    };

    // Updates: each run of a descendant's pattern inside one supernode's columns.
    let mut per_target: Vec<Vec<(usize, usize, usize)>> = vec![Vec::new(); ns];
    for d in 0..ns {
        let pat = solver.pattern_of(d);
        let mut k = 0;
        while k < pat.len() {
            let target = supernode_of[pat[k]];
            let mut end = k + 1;
            while end < pat.len() && supernode_of[pat[end]] == target {
                end += 1;
            }
            per_target[target].push((d, k, end));
            k = end;
        }
    }
    let mut local = vec![NONE; nb];
    solver.update_ptr = vec![0];
    solver.updates.clear();
    solver.map.clear();
    for (s, list) in per_target.iter().enumerate() {
        local_rows(solver, s, &mut local);
        for &(d, d_first, d_mid) in list {
            let map_start = solver.map.len();
            let rows = &solver.pattern[solver.pattern_ptr[d] + d_first..solver.pattern_ptr[d + 1]];
            for &i in rows {
                debug_assert_ne!(local[i], NONE);
                solver.map.push(local[i]);
            }
            solver.updates.push(Update {
                source: d,
                d_first,
                d_mid,
                map_start,
            });
        }
        solver.update_ptr.push(solver.updates.len());
        for &i in solver.pattern_of(s) {
            local[i] = NONE;
        }
    }

    // Destinations of H's stored entries.
    solver.destination = vec![0; pattern.nnz()];
    solver.value_ptr = vec![0];
    for s in 0..ns {
        local_rows(solver, s, &mut local);
        let ld = solver.rows(s);
        for bj in solver.first[s]..solver.first[s + 1] {
            for cc in 0..b {
                let col = bj * b + cc;
                let local_col = (bj - solver.first[s]) * b + cc;
                for k in pattern.colptr[col]..pattern.colptr[col + 1] {
                    let row = pattern.rowval[k];
                    let local_row = local[row / b] * b + row % b;
                    solver.destination[k] = solver.panel_ptr[s] + local_col * ld + local_row;
                }
            }
        }
        solver
            .value_ptr
            .push(pattern.colptr[solver.first[s + 1] * b]);
    }

    solver.l = vec![0.0; solver.panel_ptr[ns]];
    let max_rows = (0..ns).map(|s| solver.rows(s)).max().unwrap_or(0);
    solver.work = vec![0.0; max_rows * max_rows];
    let max_cols = (0..ns).map(|s| solver.cols(s)).max().unwrap_or(0);
    solver.cholesky_buffer = Some(MemBuffer::new(
        faer::linalg::cholesky::llt::factor::cholesky_in_place_scratch::<f64>(
            max_cols,
            Par::Seq,
            Default::default(),
        ),
    ));
    solver.factored = false;
    Ok(())
}
