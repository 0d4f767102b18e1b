//! How well a 2D scan constrains each direction of translation. Point-to-point ICP finds a
//! correspondence for every point, but along a featureless corridor those correspondences
//! slide with the scan, so the fit in that direction only repeats its seed (or is pulled
//! short by the nearest-neighbour pairing). The walls' normals tell which directions the scan
//! measures: a direction no normal points along is not measured at all.

use crate::geometry::Point;
use nalgebra::{Matrix2, SVector, Vector2};

/// Beam neighbours farther apart than this (m) do not lie on one surface: no normal there.
const MAX_NEIGHBOUR_GAP_M: f64 = 0.5;

/// The fraction (0..=1) of the scan's translation information that lies along the unit
/// vector `direction` (in the scan's frame): dᵀ N d / tr N for N = Σ n nᵀ over the surface
/// normals n of `scan_points` (ordered by beam, as a laser returns them). 0.5 for a scan whose
/// walls face every way equally (a room), near 0 along a corridor, near 1 across it; 0 when
/// the scan has no surface at all.
pub fn information_fraction_along(scan_points: &[Point<2>], direction: &Vector2<f64>) -> f64 {
    let tensor = normal_tensor(scan_points);
    let trace = tensor.trace();
    if trace <= 0.0 {
        return 0.0;
    }
    (direction.dot(&(tensor * direction)) / trace).clamp(0.0, 1.0)
}

/// Σ n nᵀ over the unit normals of the scan, each from the chord between its two beam
/// neighbours (skipped where they are more than [`MAX_NEIGHBOUR_GAP_M`] apart).
fn normal_tensor(scan_points: &[Point<2>]) -> Matrix2<f64> {
    scan_points
        .windows(3)
        .filter_map(|w| chord_normal(&w[0], &w[2]))
        .map(|normal| normal * normal.transpose())
        .fold(Matrix2::zeros(), |sum, nn| sum + nn)
}

/// The unit normal of the surface through a point whose beam neighbours are `before` and
/// `after`: perpendicular to the chord between them (None when they coincide or are more
/// than [`MAX_NEIGHBOUR_GAP_M`] apart, so not on one surface).
pub fn chord_normal(before: &Point<2>, after: &Point<2>) -> Option<Vector2<f64>> {
    let chord = after - before;
    let length = chord.norm();
    (length > 0.0 && length <= MAX_NEIGHBOUR_GAP_M)
        .then(|| Vector2::new(-chord.y, chord.x) / length)
}

/// [`chord_normal`] of every point of a scan ordered along its beams, in the points'
/// dimension (the first two axes; zero where there is none, and at both ends).
pub fn beam_normals<const D: usize>(
    scan_points: &[Point<D>],
) -> impl Iterator<Item = SVector<f64, D>> + '_ {
    let planar = |p: &Point<D>| Vector2::new(p[0], p[1]);
    (0..scan_points.len()).map(move |i| {
        let mut normal = SVector::<f64, D>::zeros();
        if i > 0
            && let Some(next) = scan_points.get(i + 1)
            && let Some(n) = chord_normal(&planar(&scan_points[i - 1]), &planar(next))
        {
            normal[0] = n.x;
            normal[1] = n.y;
        }
        normal
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points every `step_m` along the segment a → b.
    fn wall(a: [f64; 2], b: [f64; 2], step_m: f64) -> Vec<Point<2>> {
        let (a, b) = (Vector2::new(a[0], a[1]), Vector2::new(b[0], b[1]));
        let n = ((b - a).norm() / step_m) as usize;
        (0..=n)
            .map(|k| a + (b - a) * (k as f64 / n as f64))
            .collect()
    }

    #[test]
    fn a_corridor_measures_across_it_only() {
        // Two walls along x, 1 m either side: every normal is ±y.
        let mut scan = wall([-10.0, 1.0], [10.0, 1.0], 0.05);
        scan.extend(wall([10.0, -1.0], [-10.0, -1.0], 0.05));
        let along = information_fraction_along(&scan, &Vector2::x());
        let across = information_fraction_along(&scan, &Vector2::y());
        assert!(along < 1e-9, "{along}");
        assert!((across - 1.0).abs() < 1e-9, "{across}");
    }

    #[test]
    fn a_square_room_measures_both_ways_equally() {
        let corners = [
            [-2.0, -2.0],
            [2.0, -2.0],
            [2.0, 2.0],
            [-2.0, 2.0],
            [-2.0, -2.0],
        ];
        let scan: Vec<Point<2>> = corners
            .windows(2)
            .flat_map(|c| wall(c[0], c[1], 0.05))
            .collect();
        let along = information_fraction_along(&scan, &Vector2::x());
        // Each wall's two end samples pair with the next wall's: a few diagonal normals.
        assert!((along - 0.5).abs() < 0.01, "{along}");
        let diagonal = Vector2::new(1.0, 1.0).normalize();
        assert!((information_fraction_along(&scan, &diagonal) - 0.5).abs() < 0.01);
    }

    #[test]
    fn isolated_points_carry_no_information() {
        let scan: Vec<Point<2>> = (0..10).map(|k| Vector2::new(k as f64, 0.0)).collect();
        assert_eq!(information_fraction_along(&scan, &Vector2::x()), 0.0);
        assert_eq!(information_fraction_along(&[], &Vector2::x()), 0.0);
    }

    #[test]
    fn beam_normals_are_unit_and_perpendicular_to_the_wall_and_absent_across_gaps() {
        // A wall along x, then a 2 m gap, then a wall along y.
        let mut scan = wall([0.0, 1.0], [1.0, 1.0], 0.05);
        scan.extend(wall([3.0, 1.0], [3.0, 2.0], 0.05));
        let normals: Vec<Vector2<f64>> = beam_normals(&scan).collect();
        let first_wall = 21;
        for (i, n) in normals.iter().enumerate() {
            let ends = i == 0 || i == scan.len() - 1;
            let at_gap = i == first_wall - 1 || i == first_wall;
            if ends || at_gap {
                assert_eq!(*n, Vector2::zeros(), "point {i}");
            } else if i < first_wall {
                assert!(
                    (n.x.abs(), (n.y.abs() - 1.0).abs()) < (1e-12, 1e-12),
                    "{i}: {n}"
                );
            } else {
                assert!(
                    (n.y.abs(), (n.x.abs() - 1.0).abs()) < (1e-12, 1e-12),
                    "{i}: {n}"
                );
            }
        }
    }
}
