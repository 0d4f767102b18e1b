//! Places: the graph nodes that have scans, and what a verification registers there. The 2D
//! run matches keyframe submaps ([`KeyframeSubmaps`]); KITTI matches each keyframe's own scan
//! ([`KeyframeScans`]). Also keyframe selection and carrying optimised keyframes to scans.

use super::config::{KeyframeConfig, VerificationConfig};
use crate::geometry::{Point, Rigid};
use crate::matching::voxel::voxel_downsample;

/// The places loop closing connects. Place indices count places; points are in the place's
/// node frame.
pub trait Places<const D: usize>: Sync {
    /// Number of places.
    fn len(&self) -> usize;
    /// True when there is no place.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The graph node of place `place`.
    fn node(&self, place: usize) -> usize;
    /// The run's pose index (scan or frame) of place `place`, for reports and recordings.
    fn pose_index(&self, place: usize) -> usize;
    /// Registration target at `place`, given the current node poses.
    fn target(&self, place: usize, nodes: &[Rigid<D>]) -> Vec<Point<D>>;
    /// Registration source at `place`, given the current node poses.
    fn source(&self, place: usize, nodes: &[Rigid<D>]) -> Vec<Point<D>>;
}

/// Decides keyframes online, scan by scan (see [`KeyframeConfig`]).
#[derive(Clone, Debug)]
pub struct KeyframeSelector<const D: usize> {
    config: KeyframeConfig,
    last: Option<(usize, Rigid<D>)>,
}

impl<const D: usize> KeyframeSelector<D> {
    pub fn new(config: &KeyframeConfig) -> Self {
        Self {
            config: *config,
            last: None,
        }
    }

    /// Whether scan `index` at `pose` is a keyframe (it becomes the new reference if so).
    pub fn is_keyframe(&mut self, index: usize, pose: &Rigid<D>) -> bool {
        let c = &self.config;
        let keep = self.last.as_ref().is_none_or(|(k, last)| {
            let moved = last.between(pose);
            let by_distance = c.translation_m > 0.0 && moved.translation.norm() >= c.translation_m;
            let by_rotation = c.rotation_rad > 0.0 && moved.rotation_angle() >= c.rotation_rad;
            let by_count = c.every_frames > 0 && index - k >= c.every_frames;
            let all_off = c.translation_m <= 0.0 && c.rotation_rad <= 0.0 && c.every_frames == 0;
            all_off || by_distance || by_rotation || by_count
        });
        if keep {
            self.last = Some((index, *pose));
        }
        keep
    }
}

/// Indices of the keyframes among `poses` (see [`KeyframeSelector`]).
pub fn select_keyframes<const D: usize>(poses: &[Rigid<D>], config: &KeyframeConfig) -> Vec<usize> {
    let mut selector = KeyframeSelector::new(config);
    (0..poses.len())
        .filter(|&i| selector.is_keyframe(i, &poses[i]))
        .collect()
}

/// 2D places: every keyframe is a node and a place; targets and sources are submaps of the
/// keyframes around it, built from the current node poses.
pub struct KeyframeSubmaps<'a, const D: usize> {
    /// Valid scan endpoints of every scan, robot frame (m).
    pub scans_robot: &'a [Vec<Point<D>>],
    /// Scan index of each keyframe.
    pub keyframe_scans: &'a [usize],
    pub verification: VerificationConfig,
}

impl<const D: usize> KeyframeSubmaps<'_, D> {
    /// The scans of keyframes `center ± half_width` in keyframe `center`'s frame, downsampled.
    fn submap(&self, center: usize, half_width: usize, nodes: &[Rigid<D>]) -> Vec<Point<D>> {
        let lo = center.saturating_sub(half_width);
        let hi = (center + half_width).min(self.keyframe_scans.len() - 1);
        let t_center_world = nodes[center].inverse();
        let mut points = Vec::new();
        for (node, &scan) in nodes[lo..=hi].iter().zip(&self.keyframe_scans[lo..=hi]) {
            let t_center_k = t_center_world.compose(node);
            points.extend(
                self.scans_robot[scan]
                    .iter()
                    .map(|p| t_center_k.transform_point(p)),
            );
        }
        voxel_downsample(&points, self.verification.voxel_m)
    }
}

impl<const D: usize> Places<D> for KeyframeSubmaps<'_, D> {
    fn len(&self) -> usize {
        self.keyframe_scans.len()
    }
    fn node(&self, place: usize) -> usize {
        place
    }
    fn pose_index(&self, place: usize) -> usize {
        self.keyframe_scans[place]
    }
    fn target(&self, place: usize, nodes: &[Rigid<D>]) -> Vec<Point<D>> {
        self.submap(place, self.verification.submap_half_width, nodes)
    }
    fn source(&self, place: usize, nodes: &[Rigid<D>]) -> Vec<Point<D>> {
        match self.verification.source_half_width {
            0 => voxel_downsample(
                &self.scans_robot[self.keyframe_scans[place]],
                self.verification.voxel_m,
            ),
            half_width => self.submap(place, half_width, nodes),
        }
    }
}

/// A keyframe with its own scan, kept for verification (KITTI: every node is a frame, every
/// `every_frames`-th frame a place).
#[derive(Clone, Debug)]
pub struct KeyframeScan<const D: usize> {
    /// The node (= the run's frame index) of this keyframe.
    pub pose_index: usize,
    /// Registration target when this keyframe is the older one (map-insert density).
    pub target_points: Vec<Point<D>>,
    /// Registration source when it is the newer one (ICP-source density).
    pub source_points: Vec<Point<D>>,
}

/// Places that are keyframes with fixed scans.
pub struct KeyframeScans<'a, const D: usize>(pub &'a [KeyframeScan<D>]);

impl<const D: usize> Places<D> for KeyframeScans<'_, D> {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn node(&self, place: usize) -> usize {
        self.0[place].pose_index
    }
    fn pose_index(&self, place: usize) -> usize {
        self.0[place].pose_index
    }
    fn target(&self, place: usize, _nodes: &[Rigid<D>]) -> Vec<Point<D>> {
        self.0[place].target_points.clone()
    }
    fn source(&self, place: usize, _nodes: &[Rigid<D>]) -> Vec<Point<D>> {
        self.0[place].source_points.clone()
    }
}

/// Poses of every scan from optimised keyframe poses: each scan keeps its offset (in
/// `track`) to the keyframe at or before it.
pub fn propagate_to_scans<const D: usize>(
    track: &[Rigid<D>],
    keyframe_scans: &[usize],
    keyframe_optimized: &[Rigid<D>],
) -> Vec<Rigid<D>> {
    let mut out = Vec::with_capacity(track.len());
    let mut k = 0;
    for (i, pose) in track.iter().enumerate() {
        while k + 1 < keyframe_scans.len() && keyframe_scans[k + 1] <= i {
            k += 1;
        }
        let offset = track[keyframe_scans[k]].between(pose);
        out.push(keyframe_optimized[k].compose(&offset));
    }
    out
}
