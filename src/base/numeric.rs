//! Whitespace-separated numeric text files (TUM trajectories, benchmark relations): blank lines
//! and `#` comments are skipped, every other line must hold exactly N finite numbers.

use crate::error::{Error, Result};
use std::path::Path;

/// Parses `text` (read from `path`) into rows of `N` finite numbers, each with its 1-based
/// line number. `columns` names the expected columns for the error message, e.g.
/// `"t x y z qx qy qz qw"`.
pub fn parse_rows<const N: usize>(
    path: &Path,
    text: &str,
    columns: &str,
) -> Result<Vec<(usize, [f64; N])>> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let line_no = i + 1;
        let values: Vec<f64> = line
            .split_whitespace()
            .map(str::parse::<f64>)
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| Error::file(path, format!("line {line_no}: {e}")))?;
        let Ok(row) = <[f64; N]>::try_from(values.as_slice()) else {
            return Err(Error::file(
                path,
                format!(
                    "line {line_no}: expected {N} values ({columns}), found {}",
                    values.len()
                ),
            ));
        };
        if row.iter().any(|v| !v.is_finite()) {
            return Err(Error::file(
                path,
                format!("line {line_no}: non-finite value"),
            ));
        }
        rows.push((line_no, row));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skips_comments_and_checks_counts() {
        let p = Path::new("f.txt");
        let rows = parse_rows::<2>(p, "# head\n\n1 2\n 3 4 \n", "a b").unwrap();
        assert_eq!(rows, vec![(3, [1.0, 2.0]), (4, [3.0, 4.0])]);
        let e = parse_rows::<2>(p, "1 2 3\n", "a b")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "f.txt: line 1: expected 2 values (a b), found 3");
        let e = parse_rows::<2>(p, "1 nan\n", "a b")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "f.txt: line 1: non-finite value");
    }
}
