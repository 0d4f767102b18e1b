//! Texture mapping on simulated data: the ground-truth poses must reproduce the floor pattern
//! of `groundtruth/texture.png`; bad frames are counted skips or clear errors.

use gridslam::dataset::ece276a::Kinect;
use gridslam::maps::occupancy::OccupancyGrid;
use gridslam::maps::texture::{
    self, GridGeometry, KinectFrame, KinectFrames, TextureConfig, build_texture, compare_textures,
    read_texture_png, write_texture_png,
};
use gridslam::sim::{self, SimConfig, groundtruth};
use std::path::Path;

fn short_sim(dir: &Path, duration_s: f64) -> sim::Simulation {
    let config = SimConfig {
        duration_s,
        ..SimConfig::default()
    };
    let simulation = sim::simulate(&config).unwrap();
    sim::write_simulation(dir, &simulation).unwrap();
    simulation
}

fn frames_of(dir: &Path, simulation: &sim::Simulation) -> KinectFrames {
    let kinect: &Kinect = simulation.recording.kinect.as_ref().unwrap();
    KinectFrames::discover(dir, simulation.config.index, Some(kinect)).unwrap()
}

/// An occupancy grid with the ground truth's geometry and every cell free.
fn all_free(g: GridGeometry) -> OccupancyGrid {
    OccupancyGrid::from_log_odds(
        g.resolution_m,
        g.origin_m,
        [g.width, g.height],
        &vec![-5.0; g.width * g.height],
        1.0,
    )
}

#[test]
fn groundtruth_poses_reproduce_the_floor() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sim");
    let simulation = short_sim(&dir, 12.0);
    let frames = frames_of(&dir, &simulation);
    let gt_dir = dir.join("groundtruth");
    let gt_geometry = groundtruth::read_groundtruth_geometry(&gt_dir).unwrap();
    // A grid offset by a third of a cell from the ground truth's, as a SLAM map would be.
    let geometry = GridGeometry {
        origin_m: [
            gt_geometry.origin_m[0] + 0.017,
            gt_geometry.origin_m[1] - 0.013,
        ],
        ..gt_geometry
    };
    let grid = all_free(geometry);
    let map = build_texture(
        &frames,
        |t| simulation.pose_at_unix(t),
        &grid,
        &TextureConfig::default(),
    )
    .unwrap();
    assert_eq!(map.stats.frames_skipped, 0, "{:?}", map.stats.skip_reasons);
    assert!(map.textured_cells() > 2000, "{}", map.textured_cells());
    let out = tmp.path().join("texture_groundtruth.png");
    write_texture_png(&out, &map, Some(&grid)).unwrap();
    let error = groundtruth::groundtruth_texture_error(&out, geometry, &gt_dir).unwrap();
    let reference = read_texture_png(&gt_dir.join("texture.png"), gt_geometry).unwrap();
    let cmp = compare_textures(&read_texture_png(&out, geometry).unwrap(), &reference);
    eprintln!(
        "texture error with ground-truth poses: {error:.2} over {} cells",
        cmp.cells_compared
    );
    assert!(cmp.cells_compared > 2000);
    // Tile colours differ by 100–200 levels; a misregistered map scores tens of levels.
    assert!(error < 6.0, "texture error {error}");

    // Poses rotated by 3° about the start: the pattern no longer lines up.
    let rotated = build_texture(
        &frames,
        |t| {
            gridslam::geometry::Rigid2::from_xy_yaw(0.0, 0.0, 0.05)
                .compose(&simulation.pose_at_unix(t))
        },
        &grid,
        &TextureConfig::default(),
    )
    .unwrap();
    let bad = compare_textures(&rotated, &reference).mean_abs_rgb_error;
    eprintln!("texture error with poses rotated 0.05 rad: {bad:.2}");
    assert!(bad > 3.0 * error, "rotated {bad} vs {error}");
}

#[test]
fn bad_frames_are_counted_skips() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sim");
    let simulation = short_sim(&dir, 2.0);
    let mut frames = frames_of(&dir, &simulation);
    let n = frames.disparity.len();
    assert!(n >= 40, "{n}");
    // Frame 0: missing file. Frame 1: 8-bit instead of 16-bit. Frame 2: wrong size.
    std::fs::remove_file(&frames.disparity[0].path).unwrap();
    image::GrayImage::new(640, 480)
        .save(&frames.disparity[1].path)
        .unwrap();
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(320, 240)
        .save(&frames.disparity[2].path)
        .unwrap();
    // Frame 3: its RGB partner is far away in time.
    frames.disparity[3].time_s += 10.0;
    let geometry = groundtruth::read_groundtruth_geometry(&dir.join("groundtruth")).unwrap();
    let config = TextureConfig {
        frame_stride: 1,
        ..TextureConfig::default()
    };
    let map = build_texture(
        &frames,
        |t| simulation.pose_at_unix(t),
        &all_free(geometry),
        &config,
    )
    .unwrap();
    assert_eq!(map.stats.frames_skipped, 4, "{:?}", map.stats.skip_reasons);
    assert_eq!(map.stats.frames_used, n - 4);
    let reasons = map.stats.skip_reasons.join("\n");
    assert!(reasons.contains("disparity20_1.png"), "{reasons}");
    assert!(reasons.contains("16-bit"), "{reasons}");
    assert!(reasons.contains("640×480"), "{reasons}");
    assert!(reasons.contains("no RGB frame"), "{reasons}");
}

#[test]
fn unusable_input_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let grid = all_free(GridGeometry {
        resolution_m: 0.05,
        origin_m: [0.0, 0.0],
        width: 10,
        height: 10,
    });
    let config = TextureConfig::default();
    let pose = |_t: f64| gridslam::geometry::Rigid2::identity();
    // No frames at all.
    let e = build_texture(&KinectFrames::default(), pose, &grid, &config).unwrap_err();
    assert!(e.to_string().contains("no disparity frames"), "{e}");
    // Every frame missing: one line naming the first file.
    let frame = |t: f64, name: &str| KinectFrame {
        time_s: t,
        path: tmp.path().join(name),
    };
    let frames = KinectFrames {
        disparity: vec![frame(1.0, "d1.png")],
        rgb: vec![frame(1.0, "r1.png")],
    };
    let e = build_texture(&frames, pose, &grid, &config)
        .unwrap_err()
        .to_string();
    assert!(e.contains("d1.png") && !e.contains('\n'), "{e}");
    // An RGB frame that is not a PNG.
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(640, 480)
        .save(tmp.path().join("d1.png"))
        .unwrap();
    std::fs::write(tmp.path().join("r1.png"), b"not a png").unwrap();
    let e = build_texture(&frames, pose, &grid, &config)
        .unwrap_err()
        .to_string();
    assert!(e.contains("r1.png") && e.contains("PNG"), "{e}");
    // A dataset without images: discover says so.
    let kinect = Kinect {
        disparity_time_stamps: vec![1.0],
        rgb_time_stamps: vec![1.0],
    };
    assert!(KinectFrames::discover(tmp.path(), 20, Some(&kinect)).is_none());
    assert!(KinectFrames::discover(tmp.path(), 20, None).is_none());
    // Texture and mask grids must agree.
    let other = all_free(GridGeometry {
        resolution_m: 0.05,
        origin_m: [0.0, 0.0],
        width: 11,
        height: 10,
    });
    let map = texture::TextureMap::new(GridGeometry::of(&grid));
    let e = write_texture_png(&tmp.path().join("t.png"), &map, Some(&other)).unwrap_err();
    assert!(e.to_string().contains("geometry"), "{e}");
}
