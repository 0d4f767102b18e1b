//! Order statistics of plain samples.

/// The `pct` percentile (0–100) by rank: the value at rank round(pct / 100 · (n − 1)) in
/// `f64::total_cmp` order, 0 for no values (reorders `values`). At 50 it is the upper median,
/// `values[n / 2]` once sorted.
pub fn percentile(values: &mut [f64], pct: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let rank = ((pct / 100.0).clamp(0.0, 1.0) * (values.len() - 1) as f64).round() as usize;
    *values.select_nth_unstable_by(rank, f64::total_cmp).1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_50th_percentile_is_the_upper_median() {
        for n in 1..9 {
            let mut values: Vec<f64> = (0..n).rev().map(f64::from).collect();
            assert_eq!(percentile(&mut values, 50.0), f64::from(n / 2), "n = {n}");
        }
        assert_eq!(percentile(&mut [3.0, 1.0, 2.0], 0.0), 1.0);
        assert_eq!(percentile(&mut [3.0, 1.0, 2.0], 100.0), 3.0);
        assert_eq!(percentile(&mut [], 50.0), 0.0);
    }
}
