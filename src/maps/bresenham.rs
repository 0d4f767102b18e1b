//! Bresenham's line algorithm on integer cells.

/// Bresenham's walk from one cell to another, a cell at a time: [`for_each_cell`] and the
/// occupancy grid's tile-by-tile ray walk take the same steps from it.
pub struct Line {
    cell: [i64; 2],
    end: [i64; 2],
    /// |Δcol| and −|Δrow|.
    delta: [i64; 2],
    /// +1 or −1 per axis, towards the end.
    step: [i64; 2],
    err: i64,
}

impl Line {
    pub fn new(from: [i64; 2], to: [i64; 2]) -> Self {
        let delta = [(to[0] - from[0]).abs(), -(to[1] - from[1]).abs()];
        Self {
            cell: from,
            end: to,
            delta,
            step: [0, 1].map(|a| if from[a] < to[a] { 1 } else { -1 }),
            err: delta[0] + delta[1],
        }
    }

    /// The current cell (col, row).
    pub fn cell(&self) -> [i64; 2] {
        self.cell
    }

    /// Whether the current cell is the end.
    pub fn is_last(&self) -> bool {
        self.cell == self.end
    }

    /// Moves to the next cell; returns the move per axis (each −1, 0 or +1).
    pub fn advance(&mut self) -> [i64; 2] {
        let [dc, dr] = self.delta;
        let e2 = 2 * self.err;
        let mut moved = [0, 0];
        if e2 >= dr {
            self.err += dr;
            moved[0] = self.step[0];
        }
        if e2 <= dc {
            self.err += dc;
            moved[1] = self.step[1];
        }
        self.cell = [self.cell[0] + moved[0], self.cell[1] + moved[1]];
        moved
    }
}

/// Calls `visit(col, row)` for every cell on the line from `(c0, r0)` to `(c1, r1)`, both ends
/// included, in order from the start.
pub fn for_each_cell(c0: i64, r0: i64, c1: i64, r1: i64, mut visit: impl FnMut(i64, i64)) {
    let mut line = Line::new([c0, r0], [c1, r1]);
    loop {
        let [c, r] = line.cell();
        visit(c, r);
        if line.is_last() {
            break;
        }
        line.advance();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(c0: i64, r0: i64, c1: i64, r1: i64) -> Vec<(i64, i64)> {
        let mut v = Vec::new();
        for_each_cell(c0, r0, c1, r1, |c, r| v.push((c, r)));
        v
    }

    #[test]
    fn horizontal_diagonal_and_steep() {
        assert_eq!(cells(0, 0, 3, 0), vec![(0, 0), (1, 0), (2, 0), (3, 0)]);
        assert_eq!(cells(0, 0, -2, -2), vec![(0, 0), (-1, -1), (-2, -2)]);
        let steep = cells(0, 0, 1, 5);
        assert_eq!(steep.len(), 6);
        assert_eq!(steep.first(), Some(&(0, 0)));
        assert_eq!(steep.last(), Some(&(1, 5)));
        // 8-connected: each step moves at most one cell in each axis.
        for w in steep.windows(2) {
            assert!((w[1].0 - w[0].0).abs() <= 1 && (w[1].1 - w[0].1).abs() == 1);
        }
    }
}
