//! Interactive recordings (`--rerun FILE.rrd`, cargo feature `rerun`): a finished run replayed
//! into a [rerun](https://rerun.io) recording, opened with `rerun FILE.rrd`.
//!
//! The recorder only reads a finished run ([`SlamRun`], [`KittiRun`]); nothing flows back into
//! the pipeline. The file is written under a temporary name next to the target and renamed when
//! complete, like every other output.
//!
//! Timelines: `scan_time` (the primary one: seconds of scan time since the first scan, from the
//! logged stamps) and `scan` (2D: the scan index) or `frame` (KITTI: the frame number). rerun's
//! wall-clock `log_time` / `log_tick` timelines are turned off so two runs on the same input
//! log the same data at the same times.
//!
//! Entities (all in one world frame, z up; the 2D runs lie in the z = 0 plane):
//!
//! | path | what | when |
//! |---|---|---|
//! | `world/scan` | the scan's points in the world frame (best trajectory) | every scan |
//! | `world/robot` | `T_world_robot` of the best trajectory, with axes | every scan |
//! | `world/trajectory/{odometry,icp,optimized}` | line strip up to the current time | every [`SNAPSHOT_INTERVAL_S`] |
//! | `world/map` | occupancy grid (rerun `GridMap`, ROS values: 0–100 % occupied, 255 unknown) replayed along the best trajectory; the last snapshot is the run's best map | every [`SNAPSHOT_INTERVAL_S`] |
//! | `world/loop_closures/{accepted,rejected}` | segments between the two scans' optimised poses | every [`SNAPSHOT_INTERVAL_S`] |
//! | `world/texture` | the floor texture of the best trajectory (RGBA `GridMap`) | last scan |
//!
//! KITTI (world = the Velodyne frame of the first frame): `world/scan` (every
//! [`KITTI_POINT_STRIDE`]th point of each frame, re-read from disk) and `world/sensor`
//! (`T_world_velo`) every frame; `world/trajectory/{estimate,ground_truth}` and
//! `world/loop_closures/{accepted,rejected}` every [`KITTI_TRAJECTORY_INTERVAL_S`]; `world/map`
//! (the global voxel map) at the last frame.
//!
//! 2D scans are logged with all their points (a few hundred a scan). The file also holds a
//! default blueprint (rerun's automatic layout, time panel on `scan_time`).
//!
//! With several ECE datasets in one run, each dataset's entities sit under its own root,
//! `{dataset}/world/...`.

use crate::dataset::kitti::{correct_vertical_angle, list_scans, read_velodyne_bin_into};
use crate::error::{Error, Result};
use crate::geometry::{Point, Rigid2, Rigid3};
use crate::maps::MappingConfig;
use crate::maps::occupancy::{CellState, MapBuilder, OccupancyGrid};
use crate::outputs::results::{COLOUR_ICP, COLOUR_ODOMETRY, COLOUR_OPTIMIZED, KittiRun, SlamRun};
use rerun::{RecordingStream, RecordingStreamBuilder};
use std::path::Path;

/// Seconds of scan time between updates of the growing entities: occupancy-map snapshots,
/// trajectory strips and loop-closure segments (the last scan always gets one too). Each map
/// snapshot is a full image, so this bounds the file size: ACES (1366 s) gets 269, 56 MB in all.
pub const SNAPSHOT_INTERVAL_S: f64 = 5.0;

/// KITTI: seconds of scan time between updates of the trajectory strips and loop-closure
/// segments (a car covers ~ 10 m a second; 5 s would be too coarse). The map is logged once, at
/// the last frame.
pub const KITTI_TRAJECTORY_INTERVAL_S: f64 = 1.0;

/// KITTI: every this-many-th point of each scan is logged (~ 12 000 of ~ 120 000 points,
/// ~ 150 kB a frame): enough to see the scene, small enough for whole sequences.
pub const KITTI_POINT_STRIDE: usize = 10;

/// Colour of the scan points in the viewer.
const COLOUR_SCAN: [u8; 3] = [220, 40, 40];
/// Colours of accepted and rejected loop closures.
const COLOUR_ACCEPTED: [u8; 3] = [40, 180, 40];
const COLOUR_REJECTED: [u8; 3] = [200, 60, 200];
/// Ground-truth trajectory colour (KITTI).
const COLOUR_GROUND_TRUTH: [u8; 3] = [90, 90, 90];

/// The scan-time and index timelines.
const TIMELINE_SCAN_TIME: &str = "scan_time";
const TIMELINE_SCAN: &str = "scan";
const TIMELINE_FRAME: &str = "frame";

/// One recording file being written: the stream and the file name its errors carry.
struct Recording<'p> {
    stream: RecordingStream,
    path: &'p Path,
}

impl Recording<'_> {
    fn log(&self, entity: &str, archetype: &impl rerun::AsComponents) -> Result<()> {
        self.stream
            .log(entity, archetype)
            .map_err(|e| Error::file(self.path, format!("rerun logging {entity}: {e}")))
    }

    fn log_static(&self, entity: &str, archetype: &impl rerun::AsComponents) -> Result<()> {
        self.stream
            .log_static(entity, archetype)
            .map_err(|e| Error::file(self.path, format!("rerun logging {entity}: {e}")))
    }

    /// Sets the time of what is logged next: `time_s` since `start_s` on `scan_time`, and
    /// `index` on the index timeline.
    fn set_time(&self, index_timeline: &'static str, index: usize, time_s: f64, start_s: f64) {
        self.stream
            .set_duration_secs(TIMELINE_SCAN_TIME, time_s - start_s);
        self.stream
            .set_time_sequence(index_timeline, i64::try_from(index).unwrap_or(i64::MAX));
    }
}

/// Writes a recording to `path` atomically: `fill` logs into a stream saving to a temporary
/// sibling, which is flushed, closed and renamed into place.
fn write_recording(
    path: &Path,
    name: &str,
    fill: impl FnOnce(&Recording) -> Result<()>,
) -> Result<()> {
    // Parent folders are created, as for `--out`.
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| Error::file(parent, e))?;
    }
    crate::base::atomic::write_with(path, |tmp| {
        // The default view follows scan time (rerun would otherwise pick a timeline itself).
        let blueprint = rerun::blueprint::Blueprint::auto()
            .with_time_panel(rerun::blueprint::TimePanel::new().with_timeline(TIMELINE_SCAN_TIME));
        let stream = RecordingStreamBuilder::new("gridslam")
            .recording_name(name)
            .with_default_blueprint(blueprint)
            .save(tmp)
            .map_err(|e| Error::file(path, format!("cannot start the rerun recording: {e}")))?;
        // Wall-clock timelines would make every recording of the same run differ.
        stream.set_log_time_enabled(false);
        stream.set_log_tick_enabled(false);
        let recording = Recording { stream, path };
        fill(&recording)?;
        // A failed write surfaces here (the file writer thread stops on the first error).
        recording
            .stream
            .flush_blocking()
            .map_err(|e| Error::file(path, format!("writing the rerun recording: {e}")))?;
        // Dropping the last handle writes the footer and closes the file before the rename.
        drop(recording);
        Ok(())
    })
}

/// Writes the recording of one or more 2D runs (several when an ECE run processed several
/// datasets: each then gets its own entity root).
pub fn record_slam_runs(runs: &[SlamRun], mapping: &MappingConfig, path: &Path) -> Result<()> {
    let name = match runs {
        [run] => run.dataset_name.clone(),
        _ => runs
            .iter()
            .map(|r| r.dataset_name.as_str())
            .collect::<Vec<_>>()
            .join("+"),
    };
    write_recording(path, &name, |rec| {
        for run in runs {
            let root = match runs.len() {
                1 => String::new(),
                _ => format!("{}/", entity_name(&run.dataset_name)),
            };
            record_slam_run(rec, run, mapping, &root)?;
        }
        Ok(())
    })
}

/// A dataset name as one entity-path part (letters, digits, `_`, `-`).
fn entity_name(name: &str) -> String {
    name.chars()
        .map(
            |c| match c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                true => c,
                false => '_',
            },
        )
        .collect()
}

/// One 2D run under `root` (empty, or `name/`).
fn record_slam_run(
    rec: &Recording,
    run: &SlamRun,
    mapping: &MappingConfig,
    root: &str,
) -> Result<()> {
    let n = run.times_s.len();
    let optimized_len = run.optimized().map_or(n, <[Rigid2]>::len);
    if n == 0
        || [
            run.odometry.len(),
            run.icp.len(),
            optimized_len,
            run.scans_robot.len(),
        ] != [n; 4]
    {
        return Err(Error::file(
            rec.path,
            "recording: the run's trajectories and scans have different lengths",
        ));
    }
    let world = format!("{root}world");
    rec.log_static(&world, &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
    rec.log_static(&format!("{world}/robot"), &rerun::TransformAxes3D::new(0.5))?;
    let (_, best, _) = run.best();
    let mut tracks: Vec<(&str, &[Rigid2], [u8; 3])> = vec![
        ("odometry", &run.odometry, COLOUR_ODOMETRY),
        ("icp", &run.icp, COLOUR_ICP),
    ];
    if let Some(optimized) = run.optimized() {
        tracks.push(("optimized", optimized, COLOUR_OPTIMIZED));
    }
    let attempts = run
        .loop_closing
        .as_ref()
        .map_or(&[][..], |l| l.attempts.as_slice());
    let mut map = MapBuilder::new(run.sensor_robot, mapping);
    let start_s = run.times_s[0];
    let mut last_snapshot_s = f64::NEG_INFINITY;
    for i in 0..n {
        rec.set_time(TIMELINE_SCAN, i, run.times_s[i], start_s);
        let t_world_robot = best[i];
        let points_world_m: Vec<[f32; 3]> = run.scans_robot[i]
            .iter()
            .map(|p| xyz2(&t_world_robot.transform_point(p)))
            .collect();
        rec.log(
            &format!("{world}/scan"),
            &rerun::Points3D::new(points_world_m)
                .with_colors([COLOUR_SCAN])
                .with_radii([rerun::Radius::new_ui_points(2.0)]),
        )?;
        rec.log(
            &format!("{world}/robot"),
            &transform_of(&t_world_robot.to_rigid3()),
        )?;
        map.add_scan(&run.scans_robot[i], &t_world_robot)
            .map_err(|e| e.at_scan(i, &t_world_robot))?;
        let last = i + 1 == n;
        if run.times_s[i] - last_snapshot_s >= SNAPSHOT_INTERVAL_S || last {
            last_snapshot_s = run.times_s[i];
            for (name, poses, colour) in &tracks {
                let strip: Vec<[f32; 3]> =
                    poses[..=i].iter().map(|p| xyz2(&p.translation)).collect();
                rec.log(
                    &format!("{world}/trajectory/{name}"),
                    &line_strips([strip], *colour),
                )?;
            }
            log_closures(
                rec,
                &world,
                attempts.iter().map(|a| (a.older, a.newer, a.accepted)),
                i,
                |k| best.get(k).map(|p| xyz2(&p.translation)),
            )?;
            // Nothing to show before the first integrated scan.
            if map.grid().width > 0 {
                rec.log(
                    &format!("{world}/map"),
                    &occupancy_grid_map(&map.snapshot()),
                )?;
            }
        }
    }
    if let Some(texture) = &run.best_texture {
        let (_, _, grid) = run.best();
        let rgba = crate::maps::texture::texture_rgba_north_up(texture, Some(grid));
        let geometry = texture.geometry;
        rec.log(
            &format!("{world}/texture"),
            &grid_map(
                rgba,
                rerun::ColorModel::RGBA,
                [geometry.width, geometry.height],
                geometry.resolution_m,
                geometry.origin_m,
            )
            // Above the occupancy map, which it covers only on the floor.
            .with_draw_order(1.0),
        )?;
    }
    Ok(())
}

/// Loop-closure attempts `(older, newer, accepted)` whose newer pose is at or before `upto`, as
/// segments between the two poses' positions (`position`, None = no such pose); accepted and
/// rejected ones as two entities. Nothing is logged when there are no attempts.
fn log_closures<I>(
    rec: &Recording,
    world: &str,
    attempts: I,
    upto: usize,
    position: impl Fn(usize) -> Option<[f32; 3]>,
) -> Result<()>
where
    I: Iterator<Item = (usize, usize, bool)> + Clone,
{
    if attempts.clone().next().is_none() {
        return Ok(());
    }
    for (accepted, name, colour) in [
        (true, "accepted", COLOUR_ACCEPTED),
        (false, "rejected", COLOUR_REJECTED),
    ] {
        let segments: Vec<[[f32; 3]; 2]> = attempts
            .clone()
            .filter(|&(_, newer, a)| a == accepted && newer <= upto)
            .filter_map(|(older, newer, _)| Some([position(older)?, position(newer)?]))
            .collect();
        rec.log(
            &format!("{world}/loop_closures/{name}"),
            &line_strips(segments, colour),
        )?;
    }
    Ok(())
}

/// The occupancy grid as a rerun `GridMap` with ROS `OccupancyGrid` values (occupancy
/// probability in percent for known cells, 255 = unknown) and rviz's map colours.
fn occupancy_grid_map(grid: &OccupancyGrid) -> rerun::GridMap {
    let (w, h) = (grid.width, grid.height);
    let mut values = Vec::with_capacity(w * h);
    // rerun images are top row first; grid row 0 is the lowest y.
    for row in (0..h).rev() {
        for col in 0..w {
            values.push(match grid.state(col, row) {
                CellState::Unknown => 255,
                _ => (grid.probability(col, row) * 100.0).round() as u8,
            });
        }
    }
    grid_map(
        values,
        rerun::ColorModel::L,
        [w, h],
        grid.resolution_m,
        grid.origin_m,
    )
    .with_colormap(rerun::components::Colormap::RvizMap)
}

/// A `GridMap` of `pixels` (top row first) whose lower-left corner is at `origin_m`.
fn grid_map(
    pixels: Vec<u8>,
    colour_model: rerun::ColorModel,
    [width, height]: [usize; 2],
    resolution_m: f64,
    origin_m: [f64; 2],
) -> rerun::GridMap {
    let format = rerun::components::ImageFormat::from_color_model(
        [width as u32, height as u32],
        colour_model,
        rerun::ChannelDatatype::U8,
    );
    rerun::GridMap::new(pixels, format, resolution_m as f32).with_translation([
        origin_m[0] as f32,
        origin_m[1] as f32,
        0.0,
    ])
}

fn line_strips(
    strips: impl IntoIterator<Item = impl Into<rerun::LineStrip3D>>,
    colour: [u8; 3],
) -> rerun::LineStrips3D {
    rerun::LineStrips3D::new(strips)
        .with_colors([colour])
        .with_radii([rerun::Radius::new_ui_points(1.5)])
}

/// A 2D point (m) on the z = 0 plane.
fn xyz2(p: &Point<2>) -> [f32; 3] {
    [p.x as f32, p.y as f32, 0.0]
}

fn xyz3(p: &Point<3>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

/// `T_parent_child` as a rerun transform.
fn transform_of(t: &Rigid3) -> rerun::Transform3D {
    let q = t.quaternion_xyzw();
    rerun::Transform3D::from_translation_rotation(
        xyz3(&t.translation),
        rerun::Quaternion::from_xyzw([q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32]),
    )
}

/// Writes the recording of a KITTI run. The scans are re-read from `seq_dir` (the run keeps
/// none) with the run's vertical correction (`None`: off), and placed with the run's final
/// poses.
pub fn record_kitti_run(
    run: &KittiRun,
    seq_dir: &Path,
    vertical_correction_deg: Option<f64>,
    path: &Path,
) -> Result<()> {
    let n = run.frames.len();
    if n == 0 || run.poses_velo.len() != n || run.times_s.len() != n {
        return Err(Error::file(
            path,
            "recording: the run's frames, poses and times have different lengths",
        ));
    }
    let files: std::collections::HashMap<usize, std::path::PathBuf> = list_scans(seq_dir)?
        .into_iter()
        .map(|s| (s.frame, s.path))
        .collect();
    let name = seq_dir
        .file_name()
        .map_or_else(|| "kitti".to_string(), |s| s.to_string_lossy().into_owned());
    write_recording(path, &name, |rec| {
        rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        rec.log_static("world/sensor", &rerun::TransformAxes3D::new(2.0))?;
        let ground_truth = run.evaluation.as_ref().map(|e| e.gt_velo.as_slice());
        let pairs = run.loop_closure_attempts.as_slice();
        let (mut bytes, mut points_velo) = (Vec::new(), Vec::new());
        let vertical_offset_rad = vertical_correction_deg.map(f64::to_radians);
        let start_s = run.times_s[0];
        let mut last_snapshot_s = f64::NEG_INFINITY;
        for (i, &frame) in run.frames.iter().enumerate() {
            rec.set_time(TIMELINE_FRAME, frame, run.times_s[i], start_s);
            let scan_path = files.get(&frame).ok_or_else(|| {
                Error::file(seq_dir, format!("frame {frame} has no scan file any more"))
            })?;
            read_velodyne_bin_into(scan_path, &mut bytes, &mut points_velo)?;
            if let Some(offset_rad) = vertical_offset_rad {
                correct_vertical_angle(&mut points_velo, offset_rad);
            }
            let t_world_velo = &run.poses_velo[i];
            let points_world_m: Vec<[f32; 3]> = points_velo
                .iter()
                .step_by(KITTI_POINT_STRIDE)
                .map(|p| xyz3(&t_world_velo.transform_point(p)))
                .collect();
            rec.log(
                "world/scan",
                &rerun::Points3D::new(points_world_m)
                    .with_colors([COLOUR_SCAN])
                    .with_radii([rerun::Radius::new_ui_points(1.5)]),
            )?;
            rec.log("world/sensor", &transform_of(t_world_velo))?;
            let last = i + 1 == n;
            if run.times_s[i] - last_snapshot_s >= KITTI_TRAJECTORY_INTERVAL_S || last {
                last_snapshot_s = run.times_s[i];
                let strip: Vec<[f32; 3]> = run.poses_velo[..=i]
                    .iter()
                    .map(|p| xyz3(&p.translation))
                    .collect();
                rec.log(
                    "world/trajectory/estimate",
                    &line_strips([strip], COLOUR_OPTIMIZED),
                )?;
                if let Some(gt) = ground_truth {
                    let strip: Vec<[f32; 3]> = gt[..(i + 1).min(gt.len())]
                        .iter()
                        .map(|p| xyz3(&p.translation))
                        .collect();
                    rec.log(
                        "world/trajectory/ground_truth",
                        &line_strips([strip], COLOUR_GROUND_TRUTH),
                    )?;
                }
                log_closures(
                    rec,
                    "world",
                    pairs.iter().map(|p| (p.older, p.newer, p.accepted)),
                    i,
                    |k| (k < n).then(|| xyz3(&run.poses_velo[k].translation)),
                )?;
            }
        }
        if !run.map_points.is_empty() {
            let map_world_m: Vec<[f32; 3]> = run.map_points.iter().map(xyz3).collect();
            rec.log(
                "world/map",
                &rerun::Points3D::new(map_world_m)
                    .with_colors([[150, 150, 150]])
                    .with_radii([rerun::Radius::new_ui_points(1.0)]),
            )?;
        }
        Ok(())
    })
}
