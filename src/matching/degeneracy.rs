//! How well a 2D scan constrains each direction of translation. Point-to-point ICP finds a
//! correspondence for every point, but along a featureless corridor those correspondences
//! slide with the scan, so the fit in that direction only repeats its seed (or is pulled
//! short by the nearest-neighbour pairing). The walls' normals tell which directions the scan
//! measures: a direction no normal points along is not measured at all.

use crate::geometry::Point;
use crate::matching::icp::KdTarget;
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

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
    scan_normals(scan_points)
        .map(|normal| normal * normal.transpose())
        .fold(Matrix2::zeros(), |sum, nn| sum + nn)
}

fn scan_normals(scan_points: &[Point<2>]) -> impl Iterator<Item = Vector2<f64>> + '_ {
    scan_points
        .windows(3)
        .filter_map(|w| chord_normal(&w[0], &w[2]))
}

/// The translation directions a scan's own walls measure, in its frame: the mean of n nᵀ
/// over its beam normals (trace 1, as [`matched_normal_tensor`]'s); None with fewer than
/// [`MIN_NORMALS`] normals. Read from the scan alone, so it is what scan matching against
/// a map of the same walls can measure (the map may see more).
pub fn scan_normal_directions(scan_points: &[Point<2>]) -> Option<Matrix2<f64>> {
    let (sum, count) = scan_normals(scan_points).fold((Matrix2::zeros(), 0usize), |(s, n), v| {
        (s + v * v.transpose(), n + 1)
    });
    (count >= MIN_NORMALS).then(|| sum / count as f64)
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

/// Target points around a match that its surface normal is fitted to.
const NORMAL_NEIGHBOURS: usize = 8;
/// A fitted normal counts only where the neighbours' spread along it is under this fraction
/// of their next-smallest spread (a wall or a plane, not a corner or a cluster).
const MAX_NORMAL_SPREAD_RATIO: f64 = 0.25;
/// Fewer surface normals than this tell nothing about the directions measured.
const MIN_NORMALS: usize = 10;

/// Which directions a registration measured: Σ n nᵀ / count over the target's unit surface
/// normals n at every point of `source_in_target` (source points already placed in the
/// target's frame) that lies within `max_distance_m` of the target. Each normal is the axis of
/// least spread of the [`NORMAL_NEIGHBOURS`] target points nearest to the match, kept only
/// where they lie on a surface. Trace 1: I/D when surfaces face every way, n nᵀ for one wall.
/// None with fewer than [`MIN_NORMALS`] normals.
///
/// Why: point-to-point ICP in a corridor pairs every point, but those pairs slide along the
/// walls, so its result along the corridor repeats its seed; a closure so measured must not
/// claim that direction.
pub fn matched_normal_tensor<const D: usize>(
    source_in_target: &[Point<D>],
    target: &KdTarget<D>,
    max_distance_m: f64,
) -> Option<SMatrix<f64, D, D>> {
    let max_d2 = max_distance_m * max_distance_m;
    let mut tensor = SMatrix::<f64, D, D>::zeros();
    let mut count = 0usize;
    for point in source_in_target {
        let (nearest, d2) = target.nearest(point)?;
        if d2 > max_d2 {
            continue;
        }
        if let Some(normal) = surface_normal(&target.nearest_k(nearest, NORMAL_NEIGHBOURS)) {
            tensor += normal * normal.transpose();
            count += 1;
        }
    }
    (count >= MIN_NORMALS).then(|| tensor / count as f64)
}

/// The unit axis of least spread of `points` when they lie on a surface (see
/// [`MAX_NORMAL_SPREAD_RATIO`]); None for fewer than D + 1 points or no surface.
fn surface_normal<const D: usize>(points: &[&Point<D>]) -> Option<SVector<f64, D>> {
    if points.len() <= D {
        return None;
    }
    let mean = points
        .iter()
        .fold(SVector::<f64, D>::zeros(), |s, p| s + **p)
        / points.len() as f64;
    let covariance = points.iter().fold(SMatrix::<f64, D, D>::zeros(), |s, p| {
        let d = **p - mean;
        s + d * d.transpose()
    });
    // A D×D eigen-decomposition on a dynamic matrix keeps this free of nalgebra's dimension
    // bounds (as geometry::project_to_rotation does for its SVD).
    let eigen = nalgebra::DMatrix::from_column_slice(D, D, covariance.as_slice()).symmetric_eigen();
    let mut order: Vec<usize> = (0..D).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let (least, next) = (eigen.eigenvalues[order[0]], eigen.eigenvalues[order[1]]);
    (next > 0.0 && least.max(0.0) <= MAX_NORMAL_SPREAD_RATIO * next).then(|| {
        SVector::<f64, D>::from_iterator(eigen.eigenvectors.column(order[0]).iter().copied())
            .normalize()
    })
}

/// Scans of simple scenes in beam order, for tests here and of the graph's use of normals.
#[cfg(test)]
pub(crate) mod scenes {
    use crate::geometry::Point;
    use nalgebra::Vector2;

    /// Points every `step_m` along the segment a → b.
    pub fn wall(a: [f64; 2], b: [f64; 2], step_m: f64) -> Vec<Point<2>> {
        let (a, b) = (Vector2::new(a[0], a[1]), Vector2::new(b[0], b[1]));
        let n = ((b - a).norm() / step_m) as usize;
        (0..=n)
            .map(|k| a + (b - a) * (k as f64 / n as f64))
            .collect()
    }

    /// Two walls along x, 1 m either side, sampled every 5 cm in beam order.
    pub fn corridor() -> Vec<Point<2>> {
        let mut scan = wall([-10.0, 1.0], [10.0, 1.0], 0.05);
        scan.extend(wall([10.0, -1.0], [-10.0, -1.0], 0.05));
        scan
    }

    /// A 4 m square room around the origin, sampled every 5 cm in beam order.
    pub fn square_room() -> Vec<Point<2>> {
        let corners = [
            [-2.0, -2.0],
            [2.0, -2.0],
            [2.0, 2.0],
            [-2.0, 2.0],
            [-2.0, -2.0],
        ];
        corners
            .windows(2)
            .flat_map(|c| wall(c[0], c[1], 0.05))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::scenes::{corridor, square_room, wall};
    use super::*;

    /// [`corridor`] with every point moved by (dx, dy) m.
    fn corridor_moved_by(dx: f64, dy: f64) -> Vec<Point<2>> {
        corridor()
            .iter()
            .map(|p| p + Vector2::new(dx, dy))
            .collect()
    }

    #[test]
    fn a_corridor_measures_across_it_only() {
        // Every normal is ±y.
        let scan = corridor();
        let along = information_fraction_along(&scan, &Vector2::x());
        let across = information_fraction_along(&scan, &Vector2::y());
        assert!(along < 1e-9, "{along}");
        assert!((across - 1.0).abs() < 1e-9, "{across}");
    }

    #[test]
    fn a_square_room_measures_both_ways_equally() {
        let scan = square_room();
        let along = information_fraction_along(&scan, &Vector2::x());
        // Each wall's two end samples pair with the next wall's: a few diagonal normals.
        assert!((along - 0.5).abs() < 0.01, "{along}");
        let diagonal = Vector2::new(1.0, 1.0).normalize();
        assert!((information_fraction_along(&scan, &diagonal) - 0.5).abs() < 0.01);
    }

    #[test]
    fn a_scans_own_directions_are_its_normals_mean_tensor() {
        let corridor = scan_normal_directions(&corridor()).unwrap();
        assert!(
            (corridor - Matrix2::new(0.0, 0.0, 0.0, 1.0)).norm() < 1e-9,
            "{corridor}"
        );
        let room = scan_normal_directions(&square_room()).unwrap();
        assert!((room.trace() - 1.0).abs() < 1e-9);
        assert!((room - Matrix2::identity() / 2.0).norm() < 0.01, "{room}");
        let isolated: Vec<Point<2>> = (0..30).map(|k| Vector2::new(k as f64, 0.0)).collect();
        assert_eq!(scan_normal_directions(&isolated), None);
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

    #[test]
    fn matches_in_a_corridor_measure_only_across_it() {
        let target = KdTarget::new(corridor());
        // The source: the same walls sampled in between the target's points.
        let source = corridor_moved_by(0.025, 0.0);
        let tensor = matched_normal_tensor(&source, &target, 0.15).expect("normals");
        assert!((tensor.trace() - 1.0).abs() < 1e-9, "{tensor}");
        assert!(tensor[(0, 0)] < 1e-6, "along the corridor: {tensor}");
        assert!((tensor[(1, 1)] - 1.0).abs() < 1e-6, "across it: {tensor}");
    }

    #[test]
    fn matches_in_a_room_measure_both_ways_and_corners_are_no_surface() {
        let target = KdTarget::new(square_room());
        let tensor = matched_normal_tensor(&square_room(), &target, 0.15).expect("normals");
        // Every wall alike (up to how ties among equidistant neighbours near the corners
        // fall); the points right at a corner fit no line and are left out.
        assert!((tensor[(0, 0)] - 0.5).abs() < 0.02, "{tensor}");
        assert!((tensor[(1, 1)] - 0.5).abs() < 0.02, "{tensor}");
        assert!(tensor[(0, 1)].abs() < 0.02, "{tensor}");
        let corner = KdTarget::new(vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(0.05, 0.0),
            Vector2::new(0.0, 0.05),
        ]);
        assert_eq!(
            surface_normal(&corner.nearest_k(&Vector2::zeros(), 3)),
            None
        );
    }

    #[test]
    fn sources_away_from_the_target_or_too_few_measure_nothing() {
        let target = KdTarget::new(corridor());
        let far = corridor_moved_by(0.0, 0.5);
        assert_eq!(matched_normal_tensor(&far, &target, 0.15), None);
        let few = &corridor()[..MIN_NORMALS - 1];
        assert_eq!(matched_normal_tensor(few, &target, 0.15), None);
    }

    #[test]
    fn a_plane_in_3d_has_its_normal() {
        let plane: Vec<Point<3>> = (0..10)
            .flat_map(|i| {
                (0..10).map(move |j| nalgebra::Vector3::new(i as f64 * 0.1, j as f64 * 0.1, 2.0))
            })
            .collect();
        let target = KdTarget::new(plane.clone());
        let tensor = matched_normal_tensor(&plane, &target, 0.15).expect("normals");
        assert!((tensor[(2, 2)] - 1.0).abs() < 1e-6, "{tensor}");
    }
}
