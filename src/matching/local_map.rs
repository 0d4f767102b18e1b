//! The local map of [`crate::matching::ScanToMap`] behind one trait, [`LocalMapIndex`]: a
//! voxel map of recent keyframes plus the structure ICP queries for correspondences, one
//! implementation per [`NeighbourSearch`], each with its own upkeep (when it rebuilds, prunes
//! or refills). A new neighbour search is one more implementation and one more
//! [`LocalMap`] variant.

use crate::geometry::{Point, Rigid};
use crate::matching::grid::{DenseGrid, GridTooLarge};
use crate::matching::icp::{KdTarget, NearestNeighbours};
use crate::matching::params::ScanToMapParams;
use crate::matching::voxel::{NeighbourSearch, VoxelMap};
use std::borrow::Cow;

/// A local map ICP can register against.
pub trait LocalMapIndex<const D: usize> {
    /// What ICP queries for correspondences.
    type Target: NearestNeighbours<D> + Sync;

    /// Adds a keyframe's (downsampled) points, world frame, taken with the sensor at
    /// `sensor_world`, and does the index's upkeep (pruning far voxels, rebuilding).
    fn insert_keyframe(&mut self, points_world: &[Point<D>], sensor_world: &Point<D>);

    /// Narrows the target's searches to the current gate (m), where it can use it.
    fn set_gate_m(&mut self, _gate_m: f64) {}

    /// The correspondence target; None while nothing was inserted.
    fn target(&self) -> Option<&Self::Target>;

    /// The voxel map every index keeps (it decides which points the local map holds).
    fn voxel_map(&self) -> &VoxelMap<D>;

    /// The map points the correlative search's likelihood field is built from.
    fn field_points(&self) -> Cow<'_, [Point<D>]> {
        Cow::Owned(self.voxel_map().points())
    }

    /// Every point of the local map, in a reproducible order.
    fn map_points(&self) -> Vec<Point<D>> {
        self.voxel_map().points()
    }

    /// Refuses a scan (sensor frame) predicted at `predicted` whose points, moved by up to
    /// `max_correction_m`, would make the index outgrow its bound; only the dense grid has one.
    fn reserve_for_scan(
        &mut self,
        _scan_sensor: &[Point<D>],
        _predicted: &Rigid<D>,
        _max_correction_m: f64,
    ) -> Result<(), GridTooLarge> {
        Ok(())
    }
}

/// The local map for the configured [`NeighbourSearch`]: an enum rather than a trait object,
/// so ICP's inner loop calls each target without dynamic dispatch.
pub enum LocalMap<const D: usize> {
    KdTree(KdTreeIndex<D>),
    VoxelNeighbourhood(VoxelNeighbourhoodIndex<D>),
    DenseGrid(DenseGridIndex<D>),
}

impl<const D: usize> LocalMap<D> {
    pub fn new(params: &ScanToMapParams) -> Self {
        let v = &params.voxels;
        let map = VoxelMap::new(v.map_voxel_m, v.max_points_per_voxel)
            .with_min_point_spacing(v.map_min_point_spacing_m)
            .with_max_age(v.max_age_keyframes as u64)
            .with_max_age_m(v.max_age_m);
        let upkeep = Upkeep {
            local_map_radius_m: v.local_map_radius_m,
            full_rebuild_keyframes: params.keyframes.full_rebuild_keyframes.max(1),
            keyframes_since_rebuild: 0,
        };
        match params.neighbour_search {
            NeighbourSearch::KdTree => Self::KdTree(KdTreeIndex {
                map,
                upkeep,
                target: None,
                recent_points: Vec::new(),
            }),
            NeighbourSearch::VoxelNeighbourhood => {
                Self::VoxelNeighbourhood(VoxelNeighbourhoodIndex { map, upkeep })
            }
            NeighbourSearch::DenseGrid => Self::DenseGrid(DenseGridIndex {
                grid: DenseGrid::new(v.map_voxel_m, params.gate.initial_threshold_m),
                map,
                upkeep,
                reserved: None,
            }),
        }
    }

    /// Bounds the dense grid (if this is one) to `max_cells` cells.
    pub fn with_max_grid_cells(mut self, max_cells: usize) -> Self {
        if let Self::DenseGrid(index) = &mut self {
            index.grid.set_max_cells(max_cells);
        }
        self
    }

    /// The index as the trait, for the calls that do not need its target type.
    fn as_index(&mut self) -> &mut dyn IndexUpkeep<D> {
        match self {
            Self::KdTree(i) => i,
            Self::VoxelNeighbourhood(i) => i,
            Self::DenseGrid(i) => i,
        }
    }

    fn as_index_ref(&self) -> &dyn IndexUpkeep<D> {
        match self {
            Self::KdTree(i) => i,
            Self::VoxelNeighbourhood(i) => i,
            Self::DenseGrid(i) => i,
        }
    }

    pub fn insert_keyframe(&mut self, points_world: &[Point<D>], sensor_world: &Point<D>) {
        self.as_index().insert_keyframe(points_world, sensor_world);
    }

    pub fn set_gate_m(&mut self, gate_m: f64) {
        self.as_index().set_gate_m(gate_m);
    }

    pub fn field_points(&self) -> Cow<'_, [Point<D>]> {
        self.as_index_ref().field_points()
    }

    pub fn map_points(&self) -> Vec<Point<D>> {
        self.as_index_ref().map_points()
    }

    pub fn reserve_for_scan(
        &mut self,
        scan_sensor: &[Point<D>],
        predicted: &Rigid<D>,
        max_correction_m: f64,
    ) -> Result<(), GridTooLarge> {
        self.as_index()
            .reserve_for_scan(scan_sensor, predicted, max_correction_m)
    }
}

/// The object-safe part of [`LocalMapIndex`] (all but the typed target).
trait IndexUpkeep<const D: usize> {
    fn insert_keyframe(&mut self, points_world: &[Point<D>], sensor_world: &Point<D>);
    fn set_gate_m(&mut self, gate_m: f64);
    fn field_points(&self) -> Cow<'_, [Point<D>]>;
    fn map_points(&self) -> Vec<Point<D>>;
    fn reserve_for_scan(
        &mut self,
        scan_sensor: &[Point<D>],
        predicted: &Rigid<D>,
        max_correction_m: f64,
    ) -> Result<(), GridTooLarge>;
}

impl<const D: usize, T: LocalMapIndex<D>> IndexUpkeep<D> for T {
    fn insert_keyframe(&mut self, points_world: &[Point<D>], sensor_world: &Point<D>) {
        LocalMapIndex::insert_keyframe(self, points_world, sensor_world);
    }

    fn set_gate_m(&mut self, gate_m: f64) {
        LocalMapIndex::set_gate_m(self, gate_m);
    }

    fn field_points(&self) -> Cow<'_, [Point<D>]> {
        LocalMapIndex::field_points(self)
    }

    fn map_points(&self) -> Vec<Point<D>> {
        LocalMapIndex::map_points(self)
    }

    fn reserve_for_scan(
        &mut self,
        scan_sensor: &[Point<D>],
        predicted: &Rigid<D>,
        max_correction_m: f64,
    ) -> Result<(), GridTooLarge> {
        LocalMapIndex::reserve_for_scan(self, scan_sensor, predicted, max_correction_m)
    }
}

/// The pruning radius and the every-n-keyframes rhythm of the indexes that walk the whole map
/// only now and then.
#[derive(Clone, Copy, Debug)]
struct Upkeep {
    local_map_radius_m: f64,
    /// At least 1.
    full_rebuild_keyframes: usize,
    keyframes_since_rebuild: usize,
}

impl Upkeep {
    /// Counts a keyframe; true when this one is due for the whole-map upkeep (and restarts
    /// the count).
    fn full_rebuild_due(&mut self) -> bool {
        self.keyframes_since_rebuild += 1;
        let due = self.keyframes_since_rebuild >= self.full_rebuild_keyframes;
        if due {
            self.keyframes_since_rebuild = 0;
        }
        due
    }
}

/// [`NeighbourSearch::KdTree`]: the map is pruned and its full kd-tree rebuilt only every
/// `full_rebuild_keyframes` keyframes (both walk the whole map); the keyframes in between go
/// to the small tree of recent points.
pub struct KdTreeIndex<const D: usize> {
    map: VoxelMap<D>,
    upkeep: Upkeep,
    target: Option<TwoTierTarget<D>>,
    /// Points (world frame) of the keyframes added since the last full rebuild.
    recent_points: Vec<Point<D>>,
}

impl<const D: usize> LocalMapIndex<D> for KdTreeIndex<D> {
    type Target = TwoTierTarget<D>;

    fn insert_keyframe(&mut self, points_world: &[Point<D>], sensor_world: &Point<D>) {
        self.map.add_keyframe(points_world, sensor_world, None);
        let due = self.upkeep.full_rebuild_due();
        // The first keyframe builds the full tree whatever the count says.
        match self.target.take() {
            Some(target) if !due => {
                self.recent_points.extend_from_slice(points_world);
                self.target = Some(TwoTierTarget {
                    full: target.full,
                    recent: Some(KdTarget::new(self.recent_points.clone())),
                });
            }
            _ => {
                self.map.prune(sensor_world, self.upkeep.local_map_radius_m);
                self.upkeep.keyframes_since_rebuild = 0;
                self.recent_points.clear();
                self.target = Some(TwoTierTarget {
                    full: KdTarget::new(self.map.points()),
                    recent: None,
                });
            }
        }
    }

    fn target(&self) -> Option<&Self::Target> {
        self.target.as_ref()
    }

    fn voxel_map(&self) -> &VoxelMap<D> {
        &self.map
    }
}

/// [`NeighbourSearch::VoxelNeighbourhood`]: the voxel map answers itself, pruned at every
/// keyframe (nothing to rebuild).
pub struct VoxelNeighbourhoodIndex<const D: usize> {
    map: VoxelMap<D>,
    upkeep: Upkeep,
}

impl<const D: usize> LocalMapIndex<D> for VoxelNeighbourhoodIndex<D> {
    type Target = VoxelMap<D>;

    fn insert_keyframe(&mut self, points_world: &[Point<D>], sensor_world: &Point<D>) {
        self.map.add_keyframe(points_world, sensor_world, None);
        self.map.prune(sensor_world, self.upkeep.local_map_radius_m);
    }

    fn target(&self) -> Option<&Self::Target> {
        (!self.map.is_empty()).then_some(&self.map)
    }

    fn voxel_map(&self) -> &VoxelMap<D> {
        &self.map
    }
}

/// [`NeighbourSearch::DenseGrid`]: the points the voxel map keeps go straight into the grid;
/// pruning (and then a re-fill) only every `full_rebuild_keyframes` keyframes, as it walks
/// the whole map.
pub struct DenseGridIndex<const D: usize> {
    map: VoxelMap<D>,
    grid: DenseGrid<D>,
    upkeep: Upkeep,
    /// The box (m) every point of the scans reserved so far can reach, as (low, high) corners.
    reserved: Option<([f64; D], [f64; D])>,
}

impl<const D: usize> LocalMapIndex<D> for DenseGridIndex<D> {
    type Target = DenseGrid<D>;

    fn insert_keyframe(&mut self, points_world: &[Point<D>], sensor_world: &Point<D>) {
        let mut kept = Vec::with_capacity(points_world.len());
        self.map
            .add_keyframe(points_world, sensor_world, Some(&mut kept));
        self.grid.extend(&kept);
        if self.upkeep.full_rebuild_due()
            && self.map.prune(sensor_world, self.upkeep.local_map_radius_m)
        {
            self.grid.clear();
            self.grid.extend(&self.map.points());
        }
    }

    fn set_gate_m(&mut self, gate_m: f64) {
        // The grid answers within the gate only, exactly what ICP keeps.
        self.grid.search_radius_m = gate_m;
    }

    fn target(&self) -> Option<&Self::Target> {
        (!self.grid.is_empty()).then_some(&self.grid)
    }

    fn voxel_map(&self) -> &VoxelMap<D> {
        &self.map
    }

    fn field_points(&self) -> Cow<'_, [Point<D>]> {
        Cow::Borrowed(self.grid.points())
    }

    /// The grid's slots span the bounding box of the map points, so a corrupt range or pose
    /// would make it allocate without bound: the disc any point of the scan can reach (ICP may
    /// turn the scan about the prediction and move it by `max_correction_m`) is reserved
    /// before the scan is registered, and refused when its slots, the tiles allocated and a
    /// new tile per point of the scan would exceed the grid's cell bound.
    fn reserve_for_scan(
        &mut self,
        scan_sensor: &[Point<D>],
        predicted: &Rigid<D>,
        max_correction_m: f64,
    ) -> Result<(), GridTooLarge> {
        let reach_m = scan_sensor.iter().map(|p| p.norm()).fold(0.0, f64::max) + max_correction_m;
        let (mut lo, mut hi) = self
            .reserved
            .unwrap_or(([f64::INFINITY; D], [f64::NEG_INFINITY; D]));
        for i in 0..D {
            let c = predicted.translation[i];
            lo[i] = lo[i].min(c - reach_m);
            hi[i] = hi[i].max(c + reach_m);
        }
        self.reserved = Some((lo, hi));
        self.grid.check_extent(&lo, &hi, scan_sensor.len())
    }
}

/// The local map as a kd-tree over all of it (rebuilt now and then) plus one over the points
/// added since (rebuilt at every keyframe, small): the nearest neighbour is the nearer of the two.
pub struct TwoTierTarget<const D: usize> {
    full: KdTarget<D>,
    recent: Option<KdTarget<D>>,
}

impl<const D: usize> NearestNeighbours<D> for TwoTierTarget<D> {
    fn nearest(&self, query: &Point<D>) -> Option<(&Point<D>, f64)> {
        let a = self.full.nearest(query);
        let b = self.recent.as_ref().and_then(|r| r.nearest(query));
        match (a, b) {
            (Some(a), Some(b)) => Some(if b.1 < a.1 { b } else { a }),
            (a, b) => a.or(b),
        }
    }

    fn nearest_with_margin(&self, query: &Point<D>) -> Option<(&Point<D>, f64, f64)> {
        let a = self.full.nearest_two(query);
        let b = self.recent.as_ref().and_then(|r| r.nearest_two(query));
        match (a, b) {
            // The margin is the second-nearest over both trees.
            (Some(a), Some(b)) if b.1 < a.1 => Some((b.0, b.1, b.2.min(a.1))),
            (Some(a), Some(b)) => Some((a.0, a.1, a.2.min(b.1))),
            (a, b) => a.or(b),
        }
    }
}
