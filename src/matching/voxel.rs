//! Voxel hashing, generic over the dimension: downsampling a scan and a bounded local map of
//! recent scans (KISS-ICP's VoxelHashMap), both deterministic (fixed hasher, insertion order).

use crate::geometry::Point;
use std::collections::HashMap;
use std::collections::hash_map::DefaultHasher;
use std::hash::BuildHasherDefault;

/// Integer voxel coordinates.
pub type VoxelKey<const D: usize> = [i64; D];

/// A hasher with fixed keys, so iteration order depends only on the insertion sequence.
type FixedState = BuildHasherDefault<DefaultHasher>;

pub fn voxel_key<const D: usize>(p: &Point<D>, voxel_m: f64) -> VoxelKey<D> {
    std::array::from_fn(|i| (p[i] / voxel_m).floor() as i64)
}

/// Keeps the first point that falls in each voxel of size `voxel_m`, in input order.
pub fn voxel_downsample<const D: usize>(points: &[Point<D>], voxel_m: f64) -> Vec<Point<D>> {
    let mut seen: HashMap<VoxelKey<D>, (), FixedState> =
        HashMap::with_capacity_and_hasher(points.len(), FixedState::default());
    points
        .iter()
        .filter(|p| seen.insert(voxel_key(p, voxel_m), ()).is_none())
        .copied()
        .collect()
}

/// A local map: at most `max_points_per_voxel` points per voxel, pruned to a radius around the
/// sensor. Points are kept in voxel-insertion order so the map is reproducible bit for bit.
#[derive(Clone, Debug)]
pub struct VoxelMap<const D: usize> {
    pub voxel_m: f64,
    pub max_points_per_voxel: usize,
    voxels: HashMap<VoxelKey<D>, Vec<Point<D>>, FixedState>,
    /// Voxel keys in first-insertion order.
    order: Vec<VoxelKey<D>>,
}

impl<const D: usize> VoxelMap<D> {
    pub fn new(voxel_m: f64, max_points_per_voxel: usize) -> Self {
        Self {
            voxel_m,
            max_points_per_voxel,
            voxels: HashMap::with_hasher(FixedState::default()),
            order: Vec::new(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// Adds world-frame points; a voxel already full ignores further points.
    pub fn add_points(&mut self, points_world: &[Point<D>]) {
        for p in points_world {
            let key = voxel_key(p, self.voxel_m);
            let cell = self.voxels.entry(key).or_insert_with(|| {
                self.order.push(key);
                Vec::with_capacity(1)
            });
            if cell.len() < self.max_points_per_voxel {
                cell.push(*p);
            }
        }
    }

    /// Drops voxels whose first point is farther than `max_distance_m` from `center`.
    pub fn remove_far(&mut self, center: &Point<D>, max_distance_m: f64) {
        let max_d2 = max_distance_m * max_distance_m;
        let voxels = &mut self.voxels;
        self.order.retain(|key| {
            let keep = voxels[key][0].metric_distance(center).powi(2) <= max_d2;
            if !keep {
                voxels.remove(key);
            }
            keep
        });
    }

    /// All map points, in a reproducible order.
    pub fn points(&self) -> Vec<Point<D>> {
        self.order
            .iter()
            .flat_map(|k| self.voxels[k].iter().copied())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        map.remove_far(&Point::<3>::zeros(), 5.0);
        assert_eq!(map.points().len(), 2);
    }
}
