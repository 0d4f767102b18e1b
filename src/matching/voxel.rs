//! Voxel hashing, generic over the dimension: downsampling a scan and a bounded local map of
//! recent scans (KISS-ICP's VoxelHashMap), both deterministic (fixed hasher, insertion order).

use crate::geometry::Point;
use crate::matching::icp::NearestNeighbours;
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

/// Integer voxel coordinates.
pub type VoxelKey<const D: usize> = [i64; D];

/// A fast hasher with a fixed seed for small integer keys (FxHash-style multiply-rotate, with
/// a final avalanche so the low bits hashbrown uses for buckets see every input bit). Fixed
/// keys mean iteration order depends only on the insertion sequence; nothing in this module
/// lets that order reach an output anyway (points are returned in input / insertion order).
#[derive(Clone, Copy, Debug, Default)]
pub struct VoxelHasher {
    hash: u64,
}

impl VoxelHasher {
    #[inline]
    fn add(&mut self, word: u64) {
        self.hash = (self.hash.rotate_left(5) ^ word).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

impl Hasher for VoxelHasher {
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.add(u64::from_le_bytes(word));
        }
    }

    #[inline]
    fn write_u64(&mut self, v: u64) {
        self.add(v);
    }

    #[inline]
    fn write_i64(&mut self, v: i64) {
        self.add(v as u64);
    }

    #[inline]
    fn write_usize(&mut self, v: usize) {
        self.add(v as u64);
    }

    #[inline]
    fn finish(&self) -> u64 {
        // murmur3 fmix64.
        let mut h = self.hash;
        h ^= h >> 33;
        h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
        h ^= h >> 33;
        h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
        h ^ (h >> 33)
    }
}

/// The fixed-seed hash state used by every voxel table.
pub type FixedState = BuildHasherDefault<VoxelHasher>;

pub fn voxel_key<const D: usize>(p: &Point<D>, voxel_m: f64) -> VoxelKey<D> {
    std::array::from_fn(|i| floor_to_i64(p[i] / voxel_m))
}

/// `v.floor() as i64` without the libm call (≈4 % of a KITTI frame): truncate, then step down
/// for negative non-integers. Same value for every input, NaN and saturation included.
#[inline]
fn floor_to_i64(v: f64) -> i64 {
    let truncated = v as i64;
    truncated.saturating_sub((v < truncated as f64) as i64)
}

/// Keeps the first point that falls in each voxel of size `voxel_m`, in input order.
pub fn voxel_downsample<const D: usize>(points: &[Point<D>], voxel_m: f64) -> Vec<Point<D>> {
    let mut out = Vec::new();
    VoxelDownsampler::default().downsample_into(points, voxel_m, &mut out);
    out
}

/// [`voxel_downsample`] with a reusable hash table, so a per-frame loop does not allocate
/// (KITTI scans have ~120k points: a fresh table per frame is a multi-megabyte allocation).
#[derive(Clone, Debug, Default)]
pub struct VoxelDownsampler<const D: usize> {
    seen: HashSet<VoxelKey<D>, FixedState>,
}

impl<const D: usize> VoxelDownsampler<D> {
    /// Replaces `out` with the first point of each voxel of size `voxel_m`, in input order
    /// (the same points as [`voxel_downsample`]).
    pub fn downsample_into(&mut self, points: &[Point<D>], voxel_m: f64, out: &mut Vec<Point<D>>) {
        // No reserve for `points.len()`: the table only needs one slot per occupied voxel,
        // and a table sized for every point (3 MB for a KITTI scan) misses the cache.
        self.seen.clear();
        out.clear();
        // Scans come ordered along the beams, so a point often shares the previous point's
        // voxel: that voxel is already taken, and the hash lookup can be skipped.
        let mut previous: Option<VoxelKey<D>> = None;
        for p in points {
            let key = voxel_key(p, voxel_m);
            if previous != Some(key) && self.seen.insert(key) {
                out.push(*p);
            }
            previous = Some(key);
        }
    }
}

/// A growing point set holding at most one point per voxel (the first one inserted), in
/// insertion order: a cheap global map for outputs (PLY, bird's-eye view) over long runs.
#[derive(Clone, Debug)]
pub struct VoxelFilter<const D: usize> {
    pub voxel_m: f64,
    seen: HashSet<VoxelKey<D>, FixedState>,
    points: Vec<Point<D>>,
}

impl<const D: usize> VoxelFilter<D> {
    pub fn new(voxel_m: f64) -> Self {
        Self {
            voxel_m,
            seen: HashSet::default(),
            points: Vec::new(),
        }
    }

    /// Adds the points whose voxel is still empty.
    pub fn add_points(&mut self, points: &[Point<D>]) {
        for p in points {
            if self.seen.insert(voxel_key(p, self.voxel_m)) {
                self.points.push(*p);
            }
        }
    }

    pub fn points(&self) -> &[Point<D>] {
        &self.points
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// One voxel of a [`VoxelMap`]: its key, the insertion that created it (1 = the first), and
/// its points (at least one).
#[derive(Clone, Debug)]
struct MapVoxel<const D: usize> {
    key: VoxelKey<D>,
    created_at: u64,
    /// `points[0]`, the point pruning measures, kept inline: the pruning pass over every voxel
    /// then reads no heap memory (it was a cache miss per voxel on the matcher's core).
    first_point: Point<D>,
    points: Vec<Point<D>>,
}

/// A local map: at most `max_points_per_voxel` points per voxel, pruned to a radius around the
/// sensor and, optionally, to the voxels filled by the last few insertions. Points are kept in
/// voxel-insertion order so the map is reproducible bit for bit.
#[derive(Clone, Debug)]
pub struct VoxelMap<const D: usize> {
    pub voxel_m: f64,
    pub max_points_per_voxel: usize,
    /// A point closer than this (m) to a point already in its voxel is not added (KISS-ICP ≥ 1.0
    /// uses √(voxel² / max_points_per_voxel) so a voxel's points spread over it); 0 = off.
    pub min_point_spacing_m: f64,
    /// [`VoxelMap::prune`] also drops voxels first filled more than this many insertions
    /// ([`VoxelMap::add_points`] calls, one per keyframe) before the latest; 0 = never.
    pub max_age_insertions: u64,
    /// [`VoxelMap::prune`] also drops voxels first filled more than this far (m, along the
    /// path of the sensor positions given to [`VoxelMap::add_keyframe`]) before the latest
    /// insertion; 0 = never.
    pub max_age_m: f64,
    /// The sensor's path length (m) at each insertion so far.
    odometer_m: Vec<f64>,
    last_sensor: Option<Point<D>>,
    /// Voxel key → index into `cells`.
    index: HashMap<VoxelKey<D>, usize, FixedState>,
    /// Voxels in first-insertion order, each with its points: iterating the map needs no
    /// hashing (it is flattened for every kd-tree rebuild).
    cells: Vec<MapVoxel<D>>,
    /// Insertions so far.
    insertions: u64,
}

impl<const D: usize> VoxelMap<D> {
    pub fn new(voxel_m: f64, max_points_per_voxel: usize) -> Self {
        Self {
            voxel_m,
            max_points_per_voxel,
            min_point_spacing_m: 0.0,
            max_age_insertions: 0,
            max_age_m: 0.0,
            odometer_m: Vec::new(),
            last_sensor: None,
            index: HashMap::with_hasher(FixedState::default()),
            cells: Vec::new(),
            insertions: 0,
        }
    }

    /// The same map with [`VoxelMap::min_point_spacing_m`] set.
    pub fn with_min_point_spacing(mut self, min_point_spacing_m: f64) -> Self {
        self.min_point_spacing_m = min_point_spacing_m;
        self
    }

    /// The same map with [`VoxelMap::max_age_insertions`] set.
    pub fn with_max_age(mut self, max_age_insertions: u64) -> Self {
        self.max_age_insertions = max_age_insertions;
        self
    }

    /// The same map with [`VoxelMap::max_age_m`] set.
    pub fn with_max_age_m(mut self, max_age_m: f64) -> Self {
        self.max_age_m = max_age_m;
        self
    }

    /// [`VoxelMap::add_points_into`] for a keyframe seen from `sensor_world`, whose
    /// position also advances the odometer [`VoxelMap::max_age_m`] counts in.
    pub fn add_keyframe(
        &mut self,
        points_world: &[Point<D>],
        sensor_world: &Point<D>,
        kept: Option<&mut Vec<Point<D>>>,
    ) {
        let step_m = self
            .last_sensor
            .map_or(0.0, |last| last.metric_distance(sensor_world));
        let odometer_m = self.odometer_m.last().copied().unwrap_or(0.0) + step_m;
        self.last_sensor = Some(*sensor_world);
        // Insertions that came without a sensor position count as not moving.
        self.odometer_m
            .resize(self.insertions as usize + 1, odometer_m);
        self.add_points_into(points_world, kept);
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Number of points in the map.
    pub fn len(&self) -> usize {
        self.cells.iter().map(|c| c.points.len()).sum()
    }

    /// Adds world-frame points; a voxel already full ignores further points, and so does one
    /// holding a point within `min_point_spacing_m`.
    pub fn add_points(&mut self, points_world: &[Point<D>]) {
        self.add_points_into(points_world, None);
    }

    /// [`VoxelMap::add_points`], also appending the points actually kept to `kept`.
    pub fn add_points_into(
        &mut self,
        points_world: &[Point<D>],
        mut kept: Option<&mut Vec<Point<D>>>,
    ) {
        let min_d2 = self.min_point_spacing_m * self.min_point_spacing_m;
        self.insertions += 1;
        for p in points_world {
            let key = voxel_key(p, self.voxel_m);
            let (cells, now) = (&mut self.cells, self.insertions);
            let i = *self.index.entry(key).or_insert_with(|| {
                cells.push(MapVoxel {
                    key,
                    created_at: now,
                    first_point: *p,
                    points: Vec::with_capacity(1),
                });
                cells.len() - 1
            });
            let cell = &mut self.cells[i].points;
            let crowded = min_d2 > 0.0 && cell.iter().any(|q| (q - p).norm_squared() < min_d2);
            if cell.len() < self.max_points_per_voxel && !crowded {
                cell.push(*p);
                if let Some(kept) = kept.as_deref_mut() {
                    kept.push(*p);
                }
            }
        }
    }

    /// Drops voxels whose first point is farther than `max_distance_m` from `center`, and
    /// those first filled more than [`VoxelMap::max_age_insertions`] insertions ago (when
    /// set); true when any was dropped.
    pub fn prune(&mut self, center: &Point<D>, max_distance_m: f64) -> bool {
        let max_d2 = max_distance_m * max_distance_m;
        let oldest_kept = match self.max_age_insertions {
            0 => 0,
            age => self.insertions.saturating_sub(age),
        };
        let oldest_kept = match (self.max_age_m > 0.0, self.odometer_m.last()) {
            (true, Some(&now_m)) => {
                // Insertion k (1-based) is at odometer_m[k - 1].
                let first_recent = self
                    .odometer_m
                    .partition_point(|&m| m < now_m - self.max_age_m);
                oldest_kept.max(first_recent as u64 + 1)
            }
            _ => oldest_kept,
        };
        let before = self.cells.len();
        self.cells.retain(|c| {
            c.first_point.metric_distance(center).powi(2) <= max_d2 && c.created_at >= oldest_kept
        });
        if self.cells.len() != before {
            self.index.clear();
            self.index
                .extend(self.cells.iter().enumerate().map(|(i, c)| (c.key, i)));
        }
        self.cells.len() != before
    }

    /// The nearest map point to `query` among the 3^D voxels around the query's voxel, and the
    /// squared distance (m²): KISS-ICP's data association. Exact for neighbours closer than
    /// one voxel; farther ones may be missed, which also caps the correspondence distance.
    pub fn nearest_in_neighbourhood(&self, query: &Point<D>) -> Option<(&Point<D>, f64)> {
        let center = voxel_key(query, self.voxel_m);
        let mut best: Option<(&Point<D>, f64)> = None;
        for code in 0..3usize.pow(D as u32) {
            let mut digits = code;
            let key: VoxelKey<D> = std::array::from_fn(|i| {
                let offset = (digits % 3) as i64 - 1;
                digits /= 3;
                center[i] + offset
            });
            let Some(cell) = self.index.get(&key).map(|&i| &self.cells[i].points) else {
                continue;
            };
            for p in cell {
                let d2 = (p - query).norm_squared();
                if best.is_none_or(|(_, b)| d2 < b) {
                    best = Some((p, d2));
                }
            }
        }
        best
    }

    /// All map points, in a reproducible order.
    pub fn points(&self) -> Vec<Point<D>> {
        let mut points = Vec::with_capacity(self.cells.len());
        for cell in &self.cells {
            points.extend_from_slice(&cell.points);
        }
        points
    }
}

impl<const D: usize> NearestNeighbours<D> for VoxelMap<D> {
    fn nearest(&self, query: &Point<D>) -> Option<(&Point<D>, f64)> {
        self.nearest_in_neighbourhood(query)
    }
}

/// How ICP finds correspondences in a local map.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NeighbourSearch {
    /// Exact nearest neighbour in a kd-tree rebuilt whenever the map changes.
    #[default]
    KdTree,
    /// Nearest point in the 3^D voxels around the query (KISS-ICP): no rebuild, and nothing
    /// farther than about one voxel is matched.
    VoxelNeighbourhood,
    /// Exact nearest neighbour within the gate in a dense grid of map-voxel cells
    /// ([`crate::matching::grid::DenseGrid`]): points go in as they arrive, nothing is rebuilt.
    /// 2D only in practice (the grid is dense over the map's bounding box).
    DenseGrid,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_floor_matches_floor() {
        for v in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            -1.0,
            1.0,
            2.999,
            -2.999,
            1e300,
            -1e300,
            1e19,
            -1e19,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -1e-300,
            4503599627370495.5,
        ] {
            assert_eq!(floor_to_i64(v), v.floor() as i64, "{v}");
        }
    }

    #[test]
    fn downsample_keeps_one_per_voxel() {
        let pts: Vec<Point<2>> = (0..100)
            .map(|i| Point::<2>::new(i as f64 * 0.01, 0.0))
            .collect();
        // 1 m of points every 1 cm into 10 cm voxels: 10 voxels.
        assert_eq!(voxel_downsample(&pts, 0.1).len(), 10);
    }

    #[test]
    fn map_caps_points_and_prunes() {
        let mut map = VoxelMap::<3>::new(1.0, 2);
        let pts: Vec<Point<3>> = (0..10)
            .map(|i| Point::<3>::new(0.5 + i as f64 * 0.01, 0.5, 0.5))
            .collect();
        map.add_points(&pts);
        map.add_points(&[Point::<3>::new(10.5, 0.5, 0.5)]);
        assert_eq!(map.points().len(), 3);
        map.prune(&Point::<3>::zeros(), 5.0);
        assert_eq!(map.points().len(), 2);
    }

    #[test]
    fn prune_drops_voxels_first_filled_too_far_back_along_the_path() {
        let origin = Point::<2>::zeros();
        let mut map = VoxelMap::<2>::new(1.0, 1).with_max_age_m(2.5);
        // Keyframes seen from sensors 1 m apart along x, each filling its own voxel; the
        // third is seen twice from the same place (a turn on the spot: no distance).
        let sensors = [0.0, 1.0, 2.0, 2.0, 3.0];
        for (k, &x) in sensors.iter().enumerate() {
            let voxel = [Point::<2>::new(0.5 + k as f64, 5.5)];
            map.add_keyframe(&voxel, &Point::<2>::new(x, 0.0), None);
        }
        // At 3 m travelled, the keyframe seen at 0 m is 3 m back (dropped); the one at 1 m
        // is 2 m back (kept), however many insertions came since.
        assert!(map.prune(&origin, 100.0));
        let xs: Vec<f64> = map.points().iter().map(|p| p.x).collect();
        assert_eq!(xs, vec![1.5, 2.5, 3.5, 4.5]);
        // Standing still forgets nothing more.
        map.add_keyframe(
            &[Point::<2>::new(9.5, 5.5)],
            &Point::<2>::new(3.0, 0.0),
            None,
        );
        assert!(!map.prune(&origin, 100.0));
        // Half a metre on, the keyframe at 1 m is 2.5 m back: still kept (dropped beyond).
        map.add_keyframe(&[], &Point::<2>::new(3.5, 0.0), None);
        assert!(!map.prune(&origin, 100.0));
        map.add_keyframe(&[], &Point::<2>::new(3.6, 0.0), None);
        assert!(map.prune(&origin, 100.0));
        assert_eq!(map.len(), 4);
    }

    #[test]
    fn prune_drops_voxels_first_filled_too_many_insertions_ago() {
        let at = |x: f64| [Point::<2>::new(x + 0.5, 0.5)];
        let origin = Point::<2>::zeros();
        let mut map = VoxelMap::<2>::new(1.0, 1).with_max_age(2);
        map.add_points(&at(0.0)); // insertion 1
        map.add_points(&at(1.0)); // 2
        map.add_points(&at(2.0)); // 3: the first is 2 insertions old, kept
        assert!(!map.prune(&origin, 100.0));
        assert_eq!(map.len(), 3);
        // Insertion 4 sees the first voxel again: it is still full (nothing added), and it
        // is now 3 insertions old, so it goes.
        map.add_points(&at(0.0));
        assert!(map.prune(&origin, 100.0));
        assert_eq!(map.points(), vec![at(1.0)[0], at(2.0)[0]]);
        // Seen again once dropped, the place is refilled and counts as new.
        map.add_points(&at(0.0)); // 5
        map.add_points(&at(3.0)); // 6: insertions 2 and 3 are now too old
        assert!(map.prune(&origin, 100.0));
        assert_eq!(map.points(), vec![at(0.0)[0], at(3.0)[0]]);
        // The nearest-neighbour index follows the pruned cells.
        assert_eq!(
            map.nearest_in_neighbourhood(&at(1.0)[0]).map(|(p, _)| *p),
            Some(at(0.0)[0])
        );
        // Without an age only the radius prunes.
        let mut keep_all = VoxelMap::<2>::new(1.0, 1);
        for x in 0..10 {
            keep_all.add_points(&at(x as f64));
        }
        assert!(!keep_all.prune(&origin, 100.0));
        assert_eq!(keep_all.len(), 10);
    }

    #[test]
    fn neighbourhood_search_finds_the_nearest_within_a_voxel() {
        let mut map = VoxelMap::<3>::new(1.0, 5);
        let pts = [
            Point::<3>::new(0.9, 0.5, 0.5),
            Point::<3>::new(1.2, 0.5, 0.5),
            Point::<3>::new(3.5, 0.5, 0.5),
        ];
        map.add_points(&pts);
        let (p, d2) = map
            .nearest_in_neighbourhood(&Point::<3>::new(1.1, 0.5, 0.5))
            .unwrap();
        assert_eq!(*p, pts[1]);
        assert!((d2 - 0.01).abs() < 1e-12);
        // From voxel 0 the point in voxel 3 is two voxels away: not searched.
        let (p, _) = map
            .nearest_in_neighbourhood(&Point::<3>::new(0.2, 0.5, 0.5))
            .unwrap();
        assert_eq!(*p, pts[0]);
        assert!(
            map.nearest_in_neighbourhood(&Point::<3>::new(-5.0, 0.0, 0.0))
                .is_none()
        );
    }

    #[test]
    fn min_spacing_rejects_close_points() {
        let mut map = VoxelMap::<2>::new(1.0, 10).with_min_point_spacing(0.25);
        // 0.1 m apart in one voxel: only x = 0.05, 0.35, 0.65, 0.95 survive a 0.25 m spacing.
        let pts: Vec<Point<2>> = (0..10)
            .map(|i| Point::<2>::new(0.05 + i as f64 * 0.1, 0.5))
            .collect();
        map.add_points(&pts);
        let kept: Vec<f64> = map.points().iter().map(|p| p.x).collect();
        assert_eq!(kept.len(), 4, "{kept:?}");
        assert!((kept[1] - 0.35).abs() < 1e-12);
    }

    #[test]
    fn reusable_downsampler_matches_free_function() {
        let pts: Vec<Point<3>> = (0..500)
            .map(|i| {
                let f = i as f64;
                Point::<3>::new((f * 0.37).sin() * 3.0, (f * 0.11).cos() * 2.0, f * 0.01)
            })
            .collect();
        let mut sampler = VoxelDownsampler::default();
        let mut out = Vec::new();
        for voxel in [0.3, 0.7, 0.3] {
            sampler.downsample_into(&pts, voxel, &mut out);
            assert_eq!(out, voxel_downsample(&pts, voxel));
        }
        let mut filter = VoxelFilter::new(0.7);
        filter.add_points(&pts[..250]);
        filter.add_points(&pts[250..]);
        assert_eq!(filter.points(), &voxel_downsample(&pts, 0.7)[..]);
    }
}
