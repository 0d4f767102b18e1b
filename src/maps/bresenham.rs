//! Bresenham's line algorithm on integer cells.

/// Calls `visit(col, row)` for every cell on the line from `(c0, r0)` to `(c1, r1)`, both ends
/// included, in order from the start.
pub fn for_each_cell(c0: i64, r0: i64, c1: i64, r1: i64, mut visit: impl FnMut(i64, i64)) {
    let dc = (c1 - c0).abs();
    let dr = -(r1 - r0).abs();
    let step_c = if c0 < c1 { 1 } else { -1 };
    let step_r = if r0 < r1 { 1 } else { -1 };
    let mut err = dc + dr;
    let (mut c, mut r) = (c0, r0);
    loop {
        visit(c, r);
        if c == c1 && r == r1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dr {
            err += dr;
            c += step_c;
        }
        if e2 <= dc {
            err += dc;
            r += step_r;
        }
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
