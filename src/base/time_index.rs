//! Nearest-time-stamp look-ups: the one search that pairs stamps everywhere (relations and ATE
//! against a trajectory, an RGB frame with a disparity frame).

/// The position in `sorted` (stamps non-decreasing, read by `time_of`) of the stamp nearest
/// `t_s`, `None` when `sorted` is empty. Ties go to the earlier stamp, and among equal stamps
/// to the first: a repeated stamp (a log's burst of scans) pairs with the first item stamped so.
pub fn nearest_sorted<T>(sorted: &[T], time_of: impl Fn(&T) -> f64, t_s: f64) -> Option<usize> {
    let after = sorted.partition_point(|x| time_of(x) < t_s);
    // The last stamp before t_s, moved to the first of its run of equal stamps.
    let before = after.checked_sub(1).map(|i| {
        let t = time_of(&sorted[i]);
        sorted.partition_point(|x| time_of(x) < t)
    });
    let after = (after < sorted.len()).then_some(after);
    match (before, after) {
        (Some(b), Some(a)) => {
            let distance = |i: usize| (time_of(&sorted[i]) - t_s).abs();
            // Strictly nearer to win, so a tie keeps the earlier stamp.
            Some(if distance(a).total_cmp(&distance(b)).is_lt() {
                a
            } else {
                b
            })
        }
        (b, a) => b.or(a),
    }
}

/// [`nearest_sorted`], kept only when that stamp is within `tolerance_s` of `t_s`.
pub fn nearest_sorted_within<T>(
    sorted: &[T],
    time_of: impl Fn(&T) -> f64,
    t_s: f64,
    tolerance_s: f64,
) -> Option<usize> {
    nearest_sorted(sorted, &time_of, t_s)
        .filter(|&k| (time_of(&sorted[k]) - t_s).abs() <= tolerance_s)
}

/// Time stamps in any order, sorted once for nearest-stamp look-ups.
pub struct TimeIndex {
    /// (time s, original index), sorted by time (stable for equal times).
    sorted: Vec<(f64, usize)>,
}

impl TimeIndex {
    pub fn new(times_s: impl Iterator<Item = f64>) -> Self {
        let mut sorted: Vec<(f64, usize)> = times_s.enumerate().map(|(i, t)| (t, i)).collect();
        sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        Self { sorted }
    }

    /// The original index of the stamp nearest `t_s` if within `tolerance_s` (ties: the
    /// earlier stamp, then the lower index).
    pub fn nearest(&self, t_s: f64, tolerance_s: f64) -> Option<usize> {
        nearest_sorted_within(&self.sorted, |&(t, _)| t, t_s, tolerance_s).map(|k| self.sorted[k].1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_stamp_within_tolerance() {
        let index = TimeIndex::new([3.0, 1.0, 2.0, 2.0].into_iter());
        assert_eq!(index.nearest(2.00005, 1e-4), Some(2));
        assert_eq!(index.nearest(1.4, 1e-4), None);
        assert_eq!(index.nearest(1.4, 0.5), Some(1));
        assert_eq!(index.nearest(2.6, 0.5), Some(0));
        assert_eq!(index.nearest(-5.0, 0.5), None);
        assert_eq!(index.nearest(3.2, 0.5), Some(0));
        assert_eq!(index.nearest(f64::NAN, f64::INFINITY), None);
    }

    #[test]
    fn nearest_in_a_sorted_list() {
        let times = [1.0, 2.0, 2.0, 3.0];
        let nearest = |t: f64| nearest_sorted(&times, |&t| t, t);
        assert_eq!(nearest(0.0), Some(0));
        assert_eq!(nearest(1.5), Some(0));
        assert_eq!(nearest(2.4), Some(1));
        assert_eq!(nearest(2.5), Some(1));
        assert_eq!(nearest(2.6), Some(3));
        assert_eq!(nearest(9.0), Some(3));
        assert_eq!(nearest_sorted(&[] as &[f64], |&t| t, 1.0), None);
    }
}
