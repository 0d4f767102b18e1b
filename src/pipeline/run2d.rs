//! `gridslam run INPUT --out DIR`: the 2D pipeline. It only wires the stages —
//! dataset → odometry → matching → graph → maps → outputs — and times each one.

use crate::base::tum;
use crate::config::Config;
use crate::dataset::Dataset2d;
use crate::error::{Error, Result};
use crate::geometry::{Point, Rigid2};
use crate::loop_closing::{VerifyAhead, close_loops_2d};
use crate::maps::occupancy::MapBuilder;
use crate::maps::{OccupancyGrid, build_map};
use crate::matching::degeneracy::information_fraction_along;
use crate::matching::grid::GridTooLarge;
use crate::matching::{OdometryCalibration, OdometryCorrection, ScanToMap};
use crate::outputs::report::{RunReport, StageTimer, write_report};
pub use crate::outputs::results::SlamRun;
use crate::outputs::results::{COLOUR_ICP, COLOUR_ODOMETRY, COLOUR_OPTIMIZED};
use crate::outputs::{mapfiles, plot};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

/// Runs every stage on one dataset and writes its outputs into `dir`.
pub fn process_dataset(
    data: Dataset2d,
    config: &Config,
    dir: &Path,
    mut timer: StageTimer,
    progress: bool,
) -> Result<SlamRun> {
    let mut run = slam(&data, config, &mut timer)?;
    if progress && !odometry_moves(&run.odometry) {
        eprintln!(
            "{}: warning: the odometry never moves, so no scan is registered and every scan \
             stays at the first pose (the 2D pipeline predicts from wheel odometry; a log \
             without it is not supported)",
            data.path.display()
        );
    }
    run.best_texture = timer.time("texture", || write_textures(&run, config, dir, progress))?;
    timer.time("outputs", || write_outputs(&run, dir))?;
    let (stages, total_seconds) = timer.finish();
    run.report.stages = stages;
    run.report.total_seconds = total_seconds;
    write_report(&dir.join("report.json"), &run.report)?;
    Ok(run)
}

/// The SLAM stages proper, no file output.
pub fn slam(data: &Dataset2d, config: &Config, timer: &mut StageTimer) -> Result<SlamRun> {
    let times_s: Vec<f64> = data.scans.iter().map(|s| s.logged_time_s).collect();
    let sync_times_s: Vec<f64> = data.scans.iter().map(|s| s.time_s).collect();
    check_time_stamps(data, &sync_times_s)?;
    let odometry = timer.time("odometry", || {
        crate::odometry::poses_at(&data.odometry, &sync_times_s, &config.odometry)
    })?;
    let (odometry, odometry_jumps) =
        crate::odometry::bridge_jumps(odometry, &sync_times_s, config.dataset.max_speed_m_per_s);

    timer.start("scan_points");
    let mut invalid_readings = 0;
    let mut max_range_readings = 0;
    let scans_robot: Vec<Vec<Point<2>>> = data
        .scans
        .iter()
        .map(|scan| {
            let pts = scan.points_robot(&data.t_robot_lidar);
            invalid_readings += pts.n_invalid;
            max_range_readings += pts.n_max_range;
            pts.points_robot
        })
        .collect();
    if scans_robot.iter().all(Vec::is_empty) {
        return Err(Error::file(
            &data.path,
            format!(
                "no valid reading in any scan ({} scans: {max_range_readings} readings at or \
                 beyond the no-return range, {invalid_readings} invalid); nothing to map",
                data.scans.len()
            ),
        ));
    }

    let sensor_robot = data.t_robot_lidar.translation;
    let in_input = |e: Error| Error::file(&data.path, e);
    let map_of = |poses: &[Rigid2]| {
        build_map(&scans_robot, poses, sensor_robot, &config.mapping).map_err(in_input)
    };
    // Two cores, while ICP (single-threaded) runs: the second builds the odometry map, which
    // needs nothing from the later stages, then the ICP map from each pose as it is chosen, and
    // verifies the first loop-closing round's candidates as their keyframes become final.
    // Scans are integrated in the same order as `build_map` would, so the maps are the same.
    let loop_config = &config.loop_closure;
    let matching_done = AtomicBool::new(false);
    let keep_verifying = || !matching_done.load(Ordering::Relaxed);
    let (matched, loop_closing, map_odometry, map_optimized, map_icp) =
        std::thread::scope(|s| -> Result<_> {
            let (pose_tx, pose_rx) = std::sync::mpsc::channel::<(usize, Rigid2)>();
            let side = std::thread::Builder::new().name("maps-and-closures".into());
            let side_thread = side.spawn_scoped(s, || -> Result<_> {
                let map_odometry = map_of(&odometry)?;
                let mut icp_map = MapBuilder::new(sensor_robot, &config.mapping);
                let mut ahead = loop_config
                    .enabled
                    .then(|| VerifyAhead::new(&scans_robot, loop_config));
                for (i, pose) in pose_rx {
                    icp_map
                        .add_scan(&scans_robot[i], &pose)
                        .map_err(|e| in_input(e.at_scan(i, &pose)))?;
                    if let Some(ahead) = &mut ahead {
                        ahead.add_pose(i, &pose, keep_verifying);
                    }
                }
                let preverified = ahead.map(VerifyAhead::finish).unwrap_or_default();
                Ok((map_odometry, icp_map.into_grid(), preverified))
            });
            let side_thread =
                side_thread.map_err(|e| Error::msg(format!("cannot start a thread: {e}")))?;
            let bar = timer.start_counted("matching", scans_robot.len() as u64);
            let matched = match_scans(&scans_robot, &odometry, config, &bar, |i, pose| {
                // A closed receiver means the map thread stopped (an error its join reports).
                pose_tx.send((i, *pose)).ok();
            });
            drop(pose_tx);
            // What is left unverified, the graph stage verifies on both cores.
            matching_done.store(true, Ordering::Relaxed);
            let matched = matched.map_err(in_input)?;
            timer.start("graph");
            let (map_odometry, map_icp, preverified) =
                side_thread.join().expect("map thread panicked")?;
            let loop_closing = match loop_config.enabled {
                true => Some(close_loops_2d(
                    &scans_robot,
                    &matched.poses,
                    &matched.odometry_calibrated,
                    &matched.fit_rmse_m,
                    loop_config,
                    preverified,
                )?),
                false => None,
            };
            timer.start("maps");
            let map_optimized = loop_closing
                .as_ref()
                .map(|l| map_of(&l.optimized))
                .transpose()?;
            Ok((matched, loop_closing, map_odometry, map_optimized, map_icp))
        })?;
    let MatchedScans {
        poses: icp,
        fallbacks: icp_fallbacks,
        odometry_correction,
        correlative_searches,
        correlative_seeds,
        odometry_calibrated: _,
        fit_rmse_m: _,
    } = matched;
    timer.stop();

    let mut report = RunReport {
        input: data.path.display().to_string(),
        format: serde_json::to_value(data.format)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default(),
        scans: data.scans.len(),
        invalid_readings,
        icp_fallbacks,
        ..RunReport::default()
    };
    report
        .extra
        .insert("max_range_readings".into(), max_range_readings.into());
    report
        .extra
        .insert("odometry_jumps".into(), odometry_jumps.into());
    report
        .extra
        .insert("odometry_moves".into(), odometry_moves(&odometry).into());
    if config.matching.correlative.enabled {
        report.extra.insert(
            "correlative".into(),
            serde_json::json!({"searches": correlative_searches, "seeds": correlative_seeds}),
        );
    }
    if config.prediction.calibrate_odometry {
        report.extra.insert(
            "odometry_correction".into(),
            serde_json::to_value(odometry_correction).map_err(Error::msg)?,
        );
    }
    if let Some(l) = &loop_closing {
        report.extra.insert(
            "loop_closures".into(),
            serde_json::to_value(&l.report).map_err(Error::msg)?,
        );
    }
    // The texture stage's own check: stamps present and both image folders there.
    let kinect = data.kinect.as_ref().and_then(|k| {
        crate::maps::texture::KinectFrames::discover(&k.root, k.index, Some(&k.stamps))
    });
    Ok(SlamRun {
        dataset_name: data.name.clone(),
        report,
        times_s,
        odometry,
        icp,
        scans_robot,
        sensor_robot,
        loop_closing,
        map_odometry,
        map_icp,
        map_optimized,
        kinect,
        best_texture: None,
    })
}

/// What the matching stage produced.
pub struct MatchedScans {
    /// `T_world_robot` per scan.
    pub poses: Vec<Rigid2>,
    /// Scans whose ICP result was implausible and kept the prediction.
    pub fallbacks: usize,
    /// The odometry correction learned by the end of the run.
    pub odometry_correction: OdometryCorrection,
    /// Scans for which the correlative search ran, and those registered from its pose.
    pub correlative_searches: usize,
    pub correlative_seeds: usize,
    /// `T_world_robot` per scan by the wheel odometry alone, each increment corrected by the
    /// calibration as it stood when the front-end predicted with it.
    pub odometry_calibrated: Vec<Rigid2>,
    /// Per scan: the registration's inlier RMS residual (m), NaN where none was accepted.
    pub fit_rmse_m: Vec<f64>,
}

/// Refuses scans that cannot be placed in time: several scans, all with one time stamp.
fn check_time_stamps(data: &Dataset2d, sync_times_s: &[f64]) -> Result<()> {
    match (sync_times_s.first(), sync_times_s.last()) {
        (Some(first), Some(last)) if sync_times_s.len() > 1 && first >= last => Err(Error::file(
            &data.path,
            format!(
                "time stamps never increase: all {} scans are stamped {first} s, so \
                     odometry cannot be matched to them",
                sync_times_s.len()
            ),
        )),
        _ => Ok(()),
    }
}

/// The error of a scan the matcher's dense grid refused to plan for (see
/// [`ScanToMap::reserve_for_scan`]): a corrupt range or pose, or a limit too small for the log.
fn grid_too_large(i: usize, predicted: &Rigid2, e: &GridTooLarge) -> Error {
    let [x, y, yaw] = predicted.to_xy_yaw();
    Error::msg(format!(
        "scan {i} at predicted pose x = {x} m, y = {y} m, yaw = {yaw:.3} rad: the scan \
         matcher's grid would need {:.3e} cells at {} m, more than \
         mapping.max_map_cells = {} (check that scan's pose and ranges, or raise the limit)",
        e.cells, e.cell_m, e.max_cells
    ))
}

/// Scan-to-map ICP seeded by the (online-calibrated) odometry increment.
/// `on_pose(i, T_world_robot)` is called for each scan as soon as its pose is chosen.
pub fn match_scans(
    scans_robot: &[Vec<Point<2>>],
    odometry: &[Rigid2],
    config: &Config,
    bar: &indicatif::ProgressBar,
    mut on_pose: impl FnMut(usize, &Rigid2),
) -> Result<MatchedScans> {
    let mut matcher =
        ScanToMap::<2>::new(config.matching).with_max_grid_cells(config.mapping.max_map_cells);
    let mut calibration = OdometryCalibration::new(config.prediction);
    let mut poses: Vec<Rigid2> = Vec::with_capacity(scans_robot.len());
    let mut fallbacks = 0;
    let (mut correlative_searches, mut correlative_seeds) = (0, 0);
    // The last scan whose pose was measured (registered, or the first), the start of the
    // interval the calibration learns from next.
    let mut last_measured: Option<usize> = None;
    let mut odometry_calibrated: Vec<Rigid2> = Vec::with_capacity(scans_robot.len());
    let mut fit_rmse_m: Vec<f64> = Vec::with_capacity(scans_robot.len());
    for (i, scan) in scans_robot.iter().enumerate() {
        let (predicted, calibrated) = match i {
            0 => (odometry[0], odometry[0]),
            _ => {
                let step = calibration.correct(&odometry[i - 1].between(&odometry[i]));
                (
                    poses[i - 1].compose(&step),
                    odometry_calibrated[i - 1].compose(&step),
                )
            }
        };
        odometry_calibrated.push(calibrated);
        matcher
            .reserve_for_scan(scan, &predicted)
            .map_err(|e| grid_too_large(i, &predicted, &e))?;
        let registered = matcher.register(scan, &predicted);
        matcher.update_threshold(&predicted, &registered.pose);
        fallbacks += registered.fallback as usize;
        fit_rmse_m.push(match (&registered.icp, registered.fallback) {
            (Some(r), false) => r.inlier_rmse_m,
            _ => f64::NAN,
        });
        correlative_searches += registered.searched as usize;
        correlative_seeds += registered.seeded_by_search as usize;
        if registered.fallback {
            last_measured = None;
        } else if registered.icp.is_some() || i == 0 {
            if let Some(j) = last_measured {
                calibration.observe(
                    &odometry[j].between(&odometry[i]),
                    &poses[j].between(&registered.pose),
                    || information_fraction_along(scan, &nalgebra::Vector2::x()),
                );
            }
            last_measured = Some(i);
        }
        on_pose(i, &registered.pose);
        poses.push(registered.pose);
        bar.inc(1);
    }
    Ok(MatchedScans {
        poses,
        fallbacks,
        odometry_correction: *calibration.correction(),
        correlative_searches,
        correlative_seeds,
        odometry_calibrated,
        fit_rmse_m,
    })
}

/// False for a log without odometry (zeros in every odometry field): registration waits for
/// the prediction to move, so every scan stays at the first pose, which the run must say
/// rather than map nothing.
fn odometry_moves(odometry: &[Rigid2]) -> bool {
    odometry.windows(2).any(|w| w[0] != w[1])
}

fn xy(poses: &[Rigid2]) -> Vec<[f64; 2]> {
    poses.iter().map(|p| [p.x(), p.y()]).collect()
}

/// The texture stage: `texture_{odometry,icp,optimized}.png`, each masked by its own map's
/// free space; returns the best trajectory's texture (the last one built, as the optimised
/// track is added exactly when [`SlamRun::best`] picks it). Skipped with a notice when the
/// dataset has no Kinect images.
fn write_textures(
    run: &SlamRun,
    config: &Config,
    dir: &Path,
    progress: bool,
) -> Result<Option<crate::maps::texture::TextureMap>> {
    let Some(frames) = &run.kinect else {
        if progress {
            eprintln!(
                "{}: no Kinect images, texture maps skipped",
                run.dataset_name
            );
        }
        return Ok(None);
    };
    let mut tracks: Vec<(&str, &[Rigid2], &OccupancyGrid)> = vec![
        ("odometry", &run.odometry, &run.map_odometry),
        ("icp", &run.icp, &run.map_icp),
    ];
    if let (Some(poses), Some(map)) = (run.optimized(), &run.map_optimized) {
        tracks.push(("optimized", poses, map));
    }
    let mut best = None;
    for (name, poses, grid) in tracks {
        let pose_at = |t: f64| crate::odometry::interpolate_pose(&run.times_s, poses, t);
        let texture = crate::maps::texture::build_texture(frames, pose_at, grid, &config.texture)?;
        crate::maps::texture::write_texture_png(
            &dir.join(format!("texture_{name}.png")),
            &texture,
            Some(grid),
        )?;
        best = Some(texture);
    }
    Ok(best)
}

fn write_outputs(run: &SlamRun, dir: &Path) -> Result<()> {
    tum::write_tum_2d(
        &dir.join("trajectory_odometry.tum"),
        &run.times_s,
        &run.odometry,
    )?;
    tum::write_tum_2d(&dir.join("trajectory_icp.tum"), &run.times_s, &run.icp)?;
    let (odo_xy, icp_xy) = (xy(&run.odometry), xy(&run.icp));
    mapfiles::write_map_png(
        &dir.join("map_odometry.png"),
        &run.map_odometry,
        &[(&odo_xy, COLOUR_ODOMETRY)],
    )?;
    mapfiles::write_map_png(
        &dir.join("map_icp.png"),
        &run.map_icp,
        &[(&icp_xy, COLOUR_ICP)],
    )?;
    mapfiles::write_map_server(
        &dir.join("map_icp.pgm"),
        &dir.join("map_icp.yaml"),
        &run.map_icp,
    )?;
    let mut tracks = vec![
        plot::Track {
            label: "odometry".into(),
            colour: COLOUR_ODOMETRY,
            points_xy_m: odo_xy,
        },
        plot::Track {
            label: "ICP".into(),
            colour: COLOUR_ICP,
            points_xy_m: icp_xy,
        },
    ];
    if let (Some(l), Some(map)) = (&run.loop_closing, &run.map_optimized) {
        tum::write_tum_2d(
            &dir.join("trajectory_optimized.tum"),
            &run.times_s,
            &l.optimized,
        )?;
        let opt_xy = xy(&l.optimized);
        mapfiles::write_map_png(
            &dir.join("map_optimized.png"),
            map,
            &[(&opt_xy, COLOUR_OPTIMIZED)],
        )?;
        mapfiles::write_map_server(
            &dir.join("map_optimized.pgm"),
            &dir.join("map_optimized.yaml"),
            map,
        )?;
        crate::graph::g2o::write_g2o(&dir.join("posegraph.g2o"), &l.graph, None)?;
        tracks.push(plot::Track {
            label: "optimized".into(),
            colour: COLOUR_OPTIMIZED,
            points_xy_m: opt_xy,
        });
    }
    plot::write_trajectories_png(&dir.join("trajectories.png"), &tracks, &run.dataset_name)
}
