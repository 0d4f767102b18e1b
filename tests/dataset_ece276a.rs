//! ECE 276A reader/writer on the real course files (Encoders, Imu, Kinect 20/21, the sample
//! scan, the real Hokuyo time stamps) and on a full recording written and read back.

mod common;

use common::real_data;
use gridslam::dataset::ece276a::{self, Ece276aRecording, Hokuyo};
use gridslam::dataset::npz::{NpzFile, read_npy};
use gridslam::dataset::{self, DatasetFormat, Scan2d};
use gridslam::geometry::Rigid2;

fn ece_root() -> std::path::PathBuf {
    real_data("ece276a")
}

#[test]
fn real_recordings_have_the_documented_sizes() {
    let root = ece_root();
    for (n, enc, imu, disp, rgb) in [(20, 4956, 12187, 2407, 2289), (21, 4789, 11730, 2188, 2112)] {
        let r = ece276a::read_recording(&root, n).unwrap();
        assert_eq!(r.index, n);
        assert_eq!(r.encoders.counts.len(), enc);
        assert_eq!(r.encoders.time_stamps.len(), enc);
        assert_eq!(r.imu.angular_velocity.len(), imu);
        assert_eq!(r.imu.linear_acceleration.len(), imu);
        assert_eq!(r.imu.time_stamps.len(), imu);
        let k = r.kinect.as_ref().expect("Kinect file exists");
        assert_eq!(k.disparity_time_stamps.len(), disp);
        assert_eq!(k.rgb_time_stamps.len(), rgb);
        assert!(r.hokuyo.is_none(), "no Hokuyo file in the shared data");
        // Encoders read zero for the first second.
        let t0 = r.encoders.time_stamps[0];
        let first_second = r.encoders.time_stamps.iter().take_while(|&&t| t < t0 + 1.0);
        assert!(first_second.count() > 30);
        for (c, _) in r
            .encoders
            .counts
            .iter()
            .zip(&r.encoders.time_stamps)
            .take_while(|(_, t)| **t < t0 + 1.0)
        {
            assert_eq!(*c, [0, 0, 0, 0]);
        }
        // Linear acceleration z is ~1 g (rows are x, y, z: checks the Fortran-order read).
        let az: f64 = r.imu.linear_acceleration.iter().map(|a| a[2]).sum::<f64>() / imu as f64;
        assert!((az - 1.0).abs() < 0.05, "mean a_z = {az} g");
        // Ticks are small per-reading increments, forward positive overall.
        let total: i64 = r
            .encoders
            .counts
            .iter()
            .flatten()
            .map(|&c| i64::from(c))
            .sum();
        assert!(total > 0);
        assert!(r.encoders.counts.iter().flatten().all(|c| c.abs() < 40));
    }
    assert_eq!(ece276a::find_indices(&root).unwrap(), vec![20, 21]);
    assert_eq!(
        dataset::detect_format(&root).unwrap(),
        DatasetFormat::Ece276a
    );
}

#[test]
fn rewriting_real_files_gives_identical_npy_entries() {
    // Our writer reproduces the course's .npy bytes exactly (header text, padding, order).
    let root = ece_root();
    let dir = tempfile::tempdir().unwrap();
    let r = ece276a::read_recording(&root, 20).unwrap();
    let mut copy = r.clone();
    copy.hokuyo = None;
    ece276a::write_recording(dir.path(), &copy).unwrap();
    for (file, arrays) in [
        ("Encoders20.npz", &["counts", "time_stamps"][..]),
        (
            "Imu20.npz",
            &["angular_velocity", "linear_acceleration", "time_stamps"][..],
        ),
        (
            "Kinect20.npz",
            &["disparity_time_stamps", "rgb_time_stamps"][..],
        ),
    ] {
        let mut ours = NpzFile::open(&dir.path().join("data").join(file)).unwrap();
        let mut theirs = NpzFile::open(&root.join("data").join(file)).unwrap();
        assert_eq!(ours.array_names(), theirs.array_names());
        for a in arrays {
            assert_eq!(
                ours.npy_bytes(a).unwrap(),
                theirs.npy_bytes(a).unwrap(),
                "{file} {a}"
            );
        }
    }
    assert_eq!(ece276a::read_recording(dir.path(), 20).unwrap(), copy);
}

fn hokuyo_geometry(ranges: Vec<Vec<f32>>, time_stamps: Vec<f64>) -> Hokuyo {
    Hokuyo {
        angle_min: -2.35619449,
        angle_max: 2.35619449,
        angle_increment: 0.00436332,
        range_min: 0.1,
        range_max: 30,
        ranges,
        time_stamps,
    }
}

#[test]
fn sample_scan_points() {
    let a = read_npy(&real_data("ece276a/data/test_ranges.npy")).unwrap();
    assert_eq!(a.shape, vec![1081]);
    let ranges: Vec<f32> = a.data.to_f64().iter().map(|&r| r as f32).collect();
    // float64 holding float32-rounded metres: the narrowing is exact.
    assert!(
        a.data
            .to_f64()
            .iter()
            .zip(&ranges)
            .all(|(&d, &f)| f64::from(f) == d)
    );
    let scan = Scan2d {
        time_s: 0.0,
        logged_time_s: 0.0,
        angle_min_rad: -2.35619449,
        angle_increment_rad: 0.00436332,
        range_min_m: 0.1,
        range_max_m: 30.0,
        ranges_m: ranges,
    };
    let t_robot_lidar = Rigid2::from_xy_yaw(dataset::ECE276A_LIDAR_FORWARD_M, 0.0, 0.0);
    let pts = scan.points_robot(&t_robot_lidar);
    // 5 readings are 0.001 m (< range_min), none beyond 30 m.
    assert_eq!(pts.n_invalid, 5);
    assert_eq!(pts.n_max_range, 0);
    assert_eq!(pts.points_robot.len(), 1076);
    // Beam 540 looks straight ahead: 3.103 m plus the LiDAR's 0.13323 m offset.
    let i = pts.beams.iter().position(|&b| b == 540).unwrap();
    let p = pts.points_robot[i];
    assert!((p.x - (3.103 + 0.13323)).abs() < 1e-4, "{p:?}");
    assert!(p.y.abs() < 1e-4);
    // Beam 0 is at −135°: the first reading (1.284 m) lies behind-right.
    let p0 = pts.points_robot[pts.beams.iter().position(|&b| b == 0).unwrap()];
    let r0 = 1.284f32 as f64;
    assert!((p0.x - (0.13323 - r0 * 0.5f64.sqrt())).abs() < 1e-4);
    assert!((p0.y + r0 * 0.5f64.sqrt()).abs() < 1e-4);
}

/// A full recording: the real encoders, IMU and Kinect 20, plus a Hokuyo with the real scan
/// times (4962) and the sample scan's ranges, perturbed per scan (some invalid, some max range).
fn full_recording() -> Ece276aRecording {
    let mut r = ece276a::read_recording(&ece_root(), 20).unwrap();
    let stamps = NpzFile::open(&real_data(
        "ece276a/third_party/weixiao-zhan_ECE276A_PR2/odometry_20_icp.npz",
    ))
    .unwrap()
    .vector_f64("stamps")
    .unwrap();
    assert_eq!(stamps.len(), 4962);
    let base: Vec<f32> = read_npy(&real_data("ece276a/data/test_ranges.npy"))
        .unwrap()
        .data
        .to_f64()
        .iter()
        .map(|&r| r as f32)
        .collect();
    let ranges = (0..stamps.len())
        .map(|k| {
            let mut s: Vec<f32> = base.iter().map(|&r| r + (k % 17) as f32 * 0.001).collect();
            s[k % 1081] = 35.0; // beyond range_max
            s
        })
        .collect();
    r.hokuyo = Some(hokuyo_geometry(ranges, stamps));
    r
}

#[test]
fn full_recording_round_trip_and_file_layout() {
    let recording = full_recording();
    let dir = tempfile::tempdir().unwrap();
    ece276a::write_recording(dir.path(), &recording).unwrap();
    let back = ece276a::read_recording(dir.path(), 20).unwrap();
    assert_eq!(back, recording);
    assert_eq!(ece276a::find_indices(dir.path()).unwrap(), vec![20]);

    // The Hokuyo file's layout, inspected with npyz directly (independent of our reader).
    let path = ece276a::hokuyo_path(dir.path(), 20);
    let mut npz = npyz::npz::NpzArchive::open(&path).unwrap();
    let mut names: Vec<String> = npz.array_names().map(str::to_string).collect();
    names.sort();
    assert_eq!(
        names,
        [
            "angle_increment",
            "angle_max",
            "angle_min",
            "range_max",
            "range_min",
            "ranges",
            "time_stamps"
        ]
    );
    let expect = [
        ("angle_min", "<f8", vec![], npyz::Order::C),
        ("angle_max", "<f8", vec![], npyz::Order::C),
        ("angle_increment", "<f8", vec![1, 1], npyz::Order::C),
        ("range_min", "<f8", vec![], npyz::Order::C),
        ("range_max", "<i8", vec![], npyz::Order::C),
        ("ranges", "<f8", vec![1081, 4962], npyz::Order::Fortran),
        ("time_stamps", "<f8", vec![4962], npyz::Order::C),
    ];
    for (name, descr, shape, order) in expect {
        let a = npz.by_name(name).unwrap().unwrap();
        assert_eq!(a.dtype().descr(), format!("'{descr}'"), "{name}");
        assert_eq!(a.shape(), &shape[..], "{name}");
        assert_eq!(a.order(), order, "{name}");
    }
    let range_max: Vec<i64> = npz
        .by_name("range_max")
        .unwrap()
        .unwrap()
        .into_vec()
        .unwrap();
    assert_eq!(range_max, vec![30]);
    let inc: Vec<f64> = npz
        .by_name("angle_increment")
        .unwrap()
        .unwrap()
        .into_vec()
        .unwrap();
    assert_eq!(inc, vec![0.00436332]);
    // Fortran order: the first 1081 stored values are scan 0.
    let ranges: Vec<f64> = npz.by_name("ranges").unwrap().unwrap().into_vec().unwrap();
    let h = recording.hokuyo.as_ref().unwrap();
    assert!(
        ranges[..1081]
            .iter()
            .zip(&h.ranges[0])
            .all(|(&a, &b)| a == f64::from(b))
    );
    // The zip entries are DEFLATE-compressed.
    let zip = npz.zip_archive();
    for i in 0..zip.len() {
        assert_eq!(
            zip.by_index(i).unwrap().compression(),
            npyz::zip::CompressionMethod::Deflated
        );
    }

    // The unified 2D input.
    let ds = dataset::load_ece276a(dir.path(), 20).unwrap();
    assert_eq!(ds.format, DatasetFormat::Ece276a);
    assert_eq!(ds.name, "ece276a-20");
    assert_eq!(ds.scans.len(), 4962);
    assert_eq!(ds.scans[7].ranges_m, h.ranges[7]);
    assert_eq!(ds.scans[7].time_s, h.time_stamps[7]);
    assert!((ds.t_robot_lidar.x() - 0.13323).abs() < 1e-12);
    let kinect = ds.kinect.as_ref().unwrap();
    assert_eq!(kinect.stamps.disparity_time_stamps.len(), 2407);
    assert_eq!(
        ece276a::disparity_png_path(&kinect.root, kinect.index, 1),
        dir.path().join("dataRGBD/Disparity20/disparity20_1.png")
    );
    assert_eq!(
        ece276a::rgb_png_path(dir.path(), 20, 2289),
        dir.path().join("dataRGBD/RGB20/rgb20_2289.png")
    );
    // Scan 7 has beam 7 at 35 m: one max-range reading, 5 invalid (0.001 + 0.007 < 0.1).
    let pts = ds.scans[7].points_robot(&ds.t_robot_lidar);
    assert_eq!((pts.n_invalid, pts.n_max_range), (5, 1));
    // load_dataset finds the only index with a Hokuyo file.
    let auto = dataset::load_dataset(dir.path(), None, &Default::default()).unwrap();
    assert_eq!(auto.scans.len(), 4962);
    assert_eq!(
        dataset::detect_format(&dir.path().join("data")).unwrap(),
        DatasetFormat::Ece276a
    );
}

#[test]
fn hokuyo_is_required_for_the_2d_pipeline() {
    let e = dataset::load_ece276a(&ece_root(), 20)
        .unwrap_err()
        .to_string();
    assert!(e.contains("Hokuyo20.npz") && e.contains("missing"), "{e}");
    let e = dataset::load_dataset(&ece_root(), None, &Default::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("no Hokuyo"), "{e}");
}
