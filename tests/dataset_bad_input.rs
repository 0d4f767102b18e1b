//! Bad input: every case gives a one-line error naming the file and the problem, never a
//! panic.

use gridslam::dataset::carmen;
use gridslam::dataset::ece276a::{self, Encoders, Hokuyo, Imu};
use gridslam::dataset::npz::{NpyArray, NpyData, NpzFile, NpzWriter, npy_bytes, parse_npy};
use gridslam::dataset::{self, OdometrySource, Scan2d};
use gridslam::geometry::Rigid2;
use gridslam::odometry::{self, OdometryConfig};
use std::io::Write;
use std::path::{Path, PathBuf};

fn err_text<T: std::fmt::Debug>(r: gridslam::Result<T>) -> String {
    let e = r.expect_err("expected an error").to_string();
    assert!(!e.contains('\n'), "error must be one line: {e}");
    e
}

fn small_encoders() -> Encoders {
    Encoders {
        counts: (0..50).map(|k| [k as i16 % 3, 1, 2, -1]).collect(),
        time_stamps: (0..50).map(|k| 1000.0 + 0.025 * k as f64).collect(),
    }
}

fn write_npz(path: &Path, arrays: &[(&str, NpyArray)]) {
    let mut w = NpzWriter::new(path);
    for (name, a) in arrays {
        w.add(name, a).unwrap();
    }
    w.finish().unwrap();
}

fn times(n: usize) -> NpyArray {
    NpyArray::vector(NpyData::F64((0..n).map(|k| k as f64 * 0.1).collect()))
}

#[test]
fn missing_files() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("data/Encoders20.npz");
    let e = err_text(ece276a::read_encoders(&p));
    assert!(
        e.starts_with(&p.display().to_string()) && e.contains("No such file"),
        "{e}"
    );
    let e = err_text(ece276a::read_recording(dir.path(), 20));
    assert!(e.contains("Encoders20.npz"), "{e}");
    let e = err_text(carmen::read_log(&dir.path().join("x.clf"), true));
    assert!(e.contains("x.clf") && e.contains("No such file"), "{e}");
    let e = err_text(dataset::detect_format(&dir.path().join("nothing")));
    assert!(e.ends_with("nothing: no such file or folder"), "{e}");
    let e = err_text(dataset::detect_format(dir.path()));
    assert!(e.contains("no data/Encoders{N}.npz"), "{e}");
    let txt = dir.path().join("notes.txt");
    std::fs::write(&txt, "hello").unwrap();
    let e = err_text(dataset::detect_format(&txt));
    assert!(e.contains("notes.txt: not a dataset"), "{e}");
    assert!(ece276a::find_indices(dir.path()).is_err());
}

#[test]
fn truncated_and_corrupt_npz() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("Encoders1.npz");
    ece276a::write_encoders(&p, &small_encoders()).unwrap();
    let good = std::fs::read(&p).unwrap();
    assert_eq!(ece276a::read_encoders(&p).unwrap(), small_encoders());
    // Every truncation fails cleanly (the zip directory is at the end).
    for cut in 0..good.len() {
        std::fs::write(&p, &good[..cut]).unwrap();
        let e = err_text(ece276a::read_encoders(&p));
        assert!(e.starts_with(&p.display().to_string()), "{e}");
    }
    std::fs::write(&p, &good[..good.len() / 2]).unwrap();
    let e = err_text(ece276a::read_encoders(&p));
    assert!(e.contains("not a valid npz (zip) archive"), "{e}");
    // Flipping any byte never panics; corrupting the compressed data is an error.
    let mut errors = 0;
    for pos in 0..good.len() {
        let mut bad = good.clone();
        bad[pos] ^= 0x5a;
        std::fs::write(&p, &bad).unwrap();
        if let Err(e) = ece276a::read_encoders(&p) {
            assert!(e.to_string().starts_with(&p.display().to_string()));
            errors += 1;
        }
    }
    assert!(errors > good.len() / 2, "{errors} of {}", good.len());
    // Byte 45 is inside the first entry's DEFLATE data (30-byte local header + "counts.npy").
    let mut bad = good.clone();
    bad[45] ^= 0xff;
    std::fs::write(&p, &bad).unwrap();
    let e = err_text(ece276a::read_encoders(&p));
    assert!(e.contains("array \"counts\""), "{e}");
    // Not a zip at all.
    std::fs::write(&p, b"hello world, not a zip file at all").unwrap();
    assert!(err_text(ece276a::read_encoders(&p)).contains("not a valid npz"));
}

#[test]
fn corrupt_npy_headers_never_panic() {
    let a = NpyArray::fortran_columns(4, NpyData::I16((0..40).collect())).unwrap();
    let good = npy_bytes(&a);
    for pos in 0..128 {
        for v in [b' ', b'\'', b'(', b')', b'9', b'-', 0, 0xff, b'}', b'x'] {
            let mut bad = good.clone();
            bad[pos] = v;
            let _ = parse_npy(&bad);
        }
    }
    // A header claiming a huge shape is refused before any allocation.
    let text = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000,), }";
    let mut huge = b"\x93NUMPY\x01\x00".to_vec();
    huge.extend((text.len() as u16 + 1).to_le_bytes());
    huge.extend(text.as_bytes());
    huge.push(b'\n');
    huge.extend([0u8; 64]);
    assert!(parse_npy(&huge).unwrap_err().contains("truncated npy data"));
}

#[test]
fn missing_keys_wrong_shapes_and_dtypes() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("Encoders20.npz");
    let counts = |rows: usize, n: usize| {
        NpyArray::fortran_columns(rows, NpyData::I16(vec![0; rows * n])).unwrap()
    };
    write_npz(&p, &[("counts", counts(4, 10))]);
    let e = err_text(ece276a::read_encoders(&p));
    assert_eq!(e, format!("{}: missing array \"time_stamps\"", p.display()));

    write_npz(&p, &[("counts", counts(3, 10)), ("time_stamps", times(10))]);
    let e = err_text(ece276a::read_encoders(&p));
    assert_eq!(
        e,
        format!(
            "{}: array \"counts\" has shape (3, 10), expected (4, N)",
            p.display()
        )
    );

    let float_counts = NpyArray::fortran_columns(4, NpyData::F64(vec![0.0; 40])).unwrap();
    write_npz(&p, &[("counts", float_counts), ("time_stamps", times(10))]);
    let e = err_text(ece276a::read_encoders(&p));
    assert!(
        e.ends_with("array \"counts\" has dtype float64, expected int16"),
        "{e}"
    );

    let f32_times = NpyArray::vector(NpyData::F32(vec![0.0; 10]));
    write_npz(&p, &[("counts", counts(4, 10)), ("time_stamps", f32_times)]);
    let e = err_text(ece276a::read_encoders(&p));
    assert!(
        e.ends_with("array \"time_stamps\" has dtype float32, expected float64"),
        "{e}"
    );

    write_npz(&p, &[("counts", counts(4, 10)), ("time_stamps", times(9))]);
    let e = err_text(ece276a::read_encoders(&p));
    assert!(
        e.ends_with("array \"counts\" has 10 readings but \"time_stamps\" has 9"),
        "{e}"
    );

    let wide = NpyArray::fortran_columns(4, NpyData::I32(vec![40000; 40])).unwrap();
    write_npz(&p, &[("counts", wide), ("time_stamps", times(10))]);
    assert!(err_text(ece276a::read_encoders(&p)).contains("does not fit in int16"));

    // int32 counts that fit are accepted; C order is read correctly too.
    let c_order = NpyArray::new(
        vec![4, 2],
        false,
        NpyData::I32(vec![1, 2, 3, 4, 5, 6, 7, 8]),
    )
    .unwrap();
    write_npz(&p, &[("counts", c_order), ("time_stamps", times(2))]);
    assert_eq!(
        ece276a::read_encoders(&p).unwrap().counts,
        vec![[1, 3, 5, 7], [2, 4, 6, 8]]
    );

    // Hokuyo: a (1, 1) angle_increment is fine, a (2,) one is not; range_max must be integral.
    let h = dir.path().join("Hokuyo20.npz");
    let hokuyo = Hokuyo {
        angle_min: -1.0,
        angle_max: 1.0,
        angle_increment: 0.5,
        range_min: 0.1,
        range_max: 30,
        ranges: vec![vec![1.0, f32::NAN, 0.05, 31.0, f32::INFINITY]; 3],
        time_stamps: vec![1.0, 2.0, 3.0],
    };
    ece276a::write_hokuyo(&h, &hokuyo).unwrap();
    let back = ece276a::read_hokuyo(&h).unwrap();
    assert!(back.ranges[0][1].is_nan() && back.ranges[0][4] == f32::INFINITY);
    let mut npz = NpzFile::open(&h).unwrap();
    let arrays: Vec<(String, NpyArray)> = npz
        .array_names()
        .to_vec()
        .into_iter()
        .map(|n| {
            let a = npz.array(&n).unwrap();
            (n, a)
        })
        .collect();
    let rewrite = |replace: &str, with: NpyArray| {
        let list: Vec<(&str, NpyArray)> = arrays
            .iter()
            .map(|(n, a)| {
                (
                    n.as_str(),
                    if n == replace {
                        with.clone()
                    } else {
                        a.clone()
                    },
                )
            })
            .collect();
        write_npz(&h, &list);
        ece276a::read_hokuyo(&h)
    };
    let e = err_text(rewrite(
        "angle_increment",
        NpyArray::vector(NpyData::F64(vec![0.1, 0.2])),
    ));
    assert!(
        e.ends_with("array \"angle_increment\" has shape (2,), expected () (a single value)"),
        "{e}"
    );
    let e = err_text(rewrite(
        "range_max",
        NpyArray::scalar(NpyData::F64(vec![30.5])),
    ));
    assert!(e.contains("\"range_max\" holds 30.5"), "{e}");
    let e = err_text(rewrite(
        "angle_increment",
        NpyArray::scalar(NpyData::F64(vec![f64::NAN])),
    ));
    assert!(e.contains("\"angle_increment\" is not finite"), "{e}");
    let e = err_text(rewrite(
        "ranges",
        NpyArray::vector(NpyData::F64(vec![1.0; 3])),
    ));
    assert!(
        e.contains("\"ranges\" has shape (3,), expected (beams, N)"),
        "{e}"
    );
    // Scan points: NaN and 0.05 are invalid, 31 m and +inf are max range.
    let scan = Scan2d {
        time_s: 0.0,
        logged_time_s: 0.0,
        angle_min_rad: back.angle_min,
        angle_increment_rad: back.angle_increment,
        range_min_m: back.range_min,
        range_max_m: back.range_max as f64,
        ranges_m: back.ranges[0].clone(),
    };
    let pts = scan.points_robot(&Rigid2::identity());
    assert_eq!(
        (pts.points_robot.len(), pts.n_invalid, pts.n_max_range),
        (1, 2, 2)
    );
}

#[test]
fn non_finite_and_backward_times_in_npz() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("Encoders20.npz");
    let mut e = small_encoders();
    e.time_stamps[7] = f64::NAN;
    ece276a::write_encoders(&p, &e).unwrap();
    let msg = err_text(ece276a::read_encoders(&p));
    assert!(
        msg.ends_with("array \"time_stamps\" has a non-finite time stamp NaN at index 7"),
        "{msg}"
    );
    let mut e = small_encoders();
    e.time_stamps[9] = e.time_stamps[8] - 0.01;
    ece276a::write_encoders(&p, &e).unwrap();
    let msg = err_text(ece276a::read_encoders(&p));
    assert!(msg.contains("time stamps go backwards at index 9"), "{msg}");
    let empty = Encoders::default();
    ece276a::write_encoders(&p, &empty).unwrap();
    assert!(err_text(ece276a::read_encoders(&p)).contains("is empty (no readings)"));

    let p = dir.path().join("Imu20.npz");
    let mut imu = Imu {
        angular_velocity: vec![[0.0; 3]; 5],
        linear_acceleration: vec![[0.0, 0.0, 1.0]; 5],
        time_stamps: vec![1.0, 2.0, 3.0, 4.0, 5.0],
    };
    imu.angular_velocity[3][2] = f64::INFINITY;
    ece276a::write_imu(&p, &imu).unwrap();
    let msg = err_text(ece276a::read_imu(&p));
    assert!(
        msg.ends_with("array \"angular_velocity\" has a non-finite value at reading 3"),
        "{msg}"
    );
}

fn write_text(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn flaser(n: usize, range: &str, t: f64) -> String {
    let ranges = vec![range; n].join(" ");
    format!("FLASER {n} {ranges} 1 2 0.5 1 2 0.5 {t:.6} host {t:.6}\n")
}

#[test]
fn carmen_bad_lines() {
    let dir = tempfile::tempdir().unwrap();
    let header = "# CARMEN log\nPARAM robot_frontlaser_offset 0.1 nohost 0\n";
    let good = format!(
        "{header}ODOM 1 2 0.5 0 0 0 1.0 host 1.0\n{}{}",
        flaser(180, "2.5", 1.0),
        flaser(180, "2.5", 1.1)
    );
    let p = write_text(dir.path(), "ok.clf", &good);
    let ds = dataset::load_carmen(&p).unwrap();
    assert_eq!(ds.scans.len(), 2);
    assert_eq!(ds.t_robot_lidar.to_xy_yaw(), [0.1, 0.0, 0.0]);

    let short = format!("{header}FLASER 180 1.0 2.0 3.0 1 2 0.5\n");
    let p = write_text(dir.path(), "short.clf", &short);
    let e = err_text(dataset::load_carmen(&p));
    assert!(
        e.ends_with("short.clf: line 3: FLASER has 8 fields, expected 191 for 180 ranges"),
        "{e}"
    );

    let p = write_text(dir.path(), "odom.log", "ODOM 1 2 3\n");
    assert!(err_text(dataset::load_carmen(&p)).ends_with("line 1: ODOM has 4 fields, expected 10"));

    let p = write_text(
        dir.path(),
        "nanpose.clf",
        "ODOM 1 nan 3 0 0 0 1.0 host 1.0\n",
    );
    let e = err_text(dataset::load_carmen(&p));
    assert!(
        e.ends_with("line 1: ODOM has a non-finite pose (NaN) in field 2"),
        "{e}"
    );

    let p = write_text(dir.path(), "inftime.clf", &flaser(3, "1.0", f64::INFINITY));
    let e = err_text(dataset::load_carmen(&p));
    assert!(
        e.contains("line 1: FLASER has a non-finite ipc_timestamp (inf)"),
        "{e}"
    );

    let p = write_text(dir.path(), "word.clf", &flaser(3, "abc", 1.0));
    let e = err_text(dataset::load_carmen(&p));
    assert!(
        e.ends_with("line 1: FLASER range 0 is not a number: \"abc\""),
        "{e}"
    );

    let p = write_text(dir.path(), "count.clf", "FLASER many 1 2 3\n");
    assert!(err_text(dataset::load_carmen(&p)).contains("line 1: FLASER field 1 is not a count"));

    // NaN ranges are invalid readings: parsed, then dropped and counted.
    let p = write_text(
        dir.path(),
        "nanrange.clf",
        &format!("{}{}", flaser(4, "nan", 1.0), flaser(4, "1.5", 2.0)),
    );
    let ds = dataset::load_carmen(&p).unwrap();
    let pts = ds.scans[0].points_robot(&ds.t_robot_lidar);
    assert_eq!((pts.points_robot.len(), pts.n_invalid), (0, 4));

    // Time stamps going backwards (not a repairable single glitch).
    let back: String = [1.0, 2.0, 3.0, 1.5, 1.6, 4.0]
        .iter()
        .map(|&t| flaser(3, "1.0", t))
        .collect();
    let p = write_text(dir.path(), "back.clf", &back);
    let e = err_text(dataset::load_carmen(&p));
    assert!(
        e.ends_with(
            "line 4: FLASER time stamp 1.500000 goes backwards (previous 3.000000 at line 3)"
        ),
        "{e}"
    );

    // Empty logs.
    let p = write_text(dir.path(), "empty.clf", "# nothing here\n\n");
    assert!(
        err_text(dataset::load_carmen(&p))
            .ends_with("empty.clf: no laser scans (FLASER: 0, ROBOTLASER1: 0, ODOM: 0)")
    );
    let p = write_text(
        dir.path(),
        "odomonly.log",
        "ODOM 1 2 0.5 0 0 0 1.0 host 1.0\n",
    );
    assert!(err_text(dataset::load_carmen(&p)).contains("no laser scans"));
    let p = write_text(dir.path(), "zero.clf", "");
    assert!(err_text(dataset::load_carmen(&p)).contains("no laser scans"));

    // A bad PARAM value used for the geometry.
    let p = write_text(
        dir.path(),
        "param.clf",
        &format!(
            "PARAM robot_frontlaser_offset abc nohost 0\n{}",
            flaser(3, "1.0", 1.0)
        ),
    );
    assert!(
        err_text(dataset::load_carmen(&p))
            .contains("PARAM robot_frontlaser_offset has a bad value \"abc\"")
    );
}

#[test]
fn carmen_truncated_and_corrupt_compression() {
    let dir = tempfile::tempdir().unwrap();
    let text: String = (0..400)
        .map(|k| flaser(180, "3.25", 10.0 + 0.1 * k as f64))
        .collect();
    // bzip2: one 900 kB block (decoded on this thread), and 100 kB blocks (four of them,
    // decoded on every core; a damaged one is left to the sequential decoder, which names it).
    for level in [bzip2::Compression::best(), bzip2::Compression::fast()] {
        let mut enc = bzip2::write::BzEncoder::new(Vec::new(), level);
        enc.write_all(text.as_bytes()).unwrap();
        let bz = enc.finish().unwrap();
        let p = dir.path().join("log.clf.bz2");
        std::fs::write(&p, &bz).unwrap();
        assert_eq!(dataset::load_carmen(&p).unwrap().scans.len(), 400);
        std::fs::write(&p, &bz[..bz.len() / 2]).unwrap();
        let e = err_text(dataset::load_carmen(&p));
        assert!(
            e.starts_with(&p.display().to_string()) && e.contains("corrupt or truncated bzip2"),
            "{e}"
        );
        let mut bad = bz.clone();
        bad[bz.len() / 2] ^= 0xff;
        std::fs::write(&p, &bad).unwrap();
        assert!(err_text(dataset::load_carmen(&p)).contains("corrupt or truncated bzip2"));
    }
    // gzip, detected by magic bytes even under a .clf name.
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(text.as_bytes()).unwrap();
    let gz = enc.finish().unwrap();
    let p = dir.path().join("misnamed.clf");
    std::fs::write(&p, &gz).unwrap();
    assert_eq!(dataset::load_carmen(&p).unwrap().scans.len(), 400);
    for cut in [10, gz.len() / 2, gz.len() - 4] {
        std::fs::write(&p, &gz[..cut]).unwrap();
        let e = err_text(dataset::load_carmen(&p));
        assert!(e.contains("corrupt or truncated gzip"), "cut {cut}: {e}");
    }
    let mut bad = gz.clone();
    bad[gz.len() / 2] ^= 0xff;
    std::fs::write(&p, &bad).unwrap();
    assert!(err_text(dataset::load_carmen(&p)).contains("gzip"));
}

#[test]
fn odometry_rejects_bad_numbers_and_times() {
    let e = small_encoders();
    let imu = Imu {
        angular_velocity: vec![[0.0; 3]; 10],
        linear_acceleration: vec![[0.0; 3]; 10],
        time_stamps: (0..10).map(|k| 1000.0 + 0.2 * k as f64).collect(),
    };
    let src = OdometrySource::WheelImu {
        encoders: e.clone(),
        imu: imu.clone(),
    };
    let cfg = OdometryConfig::default();
    let msg = err_text(odometry::poses_at(&src, &[1000.0, f64::NAN], &cfg));
    assert_eq!(msg, "scan time stamp 1 is not finite (NaN)");
    let msg = err_text(odometry::poses_at(&src, &[1000.5, 1000.4], &cfg));
    assert!(
        msg.starts_with("scan time stamps go backwards at index 1"),
        "{msg}"
    );
    let mut bad_imu = imu.clone();
    bad_imu.angular_velocity[4][2] = f64::NAN;
    let src = OdometrySource::WheelImu {
        encoders: e.clone(),
        imu: bad_imu,
    };
    assert_eq!(
        err_text(odometry::poses_at(&src, &[1000.0], &cfg)),
        "odometry: IMU yaw rate 4 is not finite"
    );
    let mut back = e.clone();
    back.time_stamps[3] = 0.0;
    let src = OdometrySource::WheelImu {
        encoders: back,
        imu: imu.clone(),
    };
    assert!(
        err_text(odometry::poses_at(&src, &[1000.0], &cfg))
            .starts_with("encoder time stamps go backwards at index 3")
    );
    let src = OdometrySource::WheelImu {
        encoders: Encoders::default(),
        imu,
    };
    assert_eq!(
        err_text(odometry::poses_at(&src, &[1000.0], &cfg)),
        "odometry: no encoder readings"
    );
    let src = OdometrySource::Poses {
        time_s: vec![0.0, 1.0],
        poses: vec![
            Rigid2::identity(),
            Rigid2::from_xy_yaw(f64::INFINITY, 0.0, 0.0),
        ],
    };
    assert_eq!(
        err_text(odometry::poses_at(&src, &[0.5], &cfg)),
        "odometry: pose 1 is not finite"
    );
    let bad_cfg = OdometryConfig {
        m_per_tick: -1.0,
        ..Default::default()
    };
    let src = OdometrySource::WheelImu {
        encoders: e,
        imu: Imu::default(),
    };
    assert!(
        err_text(odometry::poses_at(&src, &[1000.0], &bad_cfg))
            .contains("m_per_tick must be a positive number")
    );
}

#[test]
fn robotlaser1_and_laser_offset_from_poses() {
    let dir = tempfile::tempdir().unwrap();
    // n = 3 ranges, 0 remissions; robot at (1, 1, π/2), laser 0.2 m ahead of it.
    let line = |t: f64| {
        format!(
            "ROBOTLASER1 0 -1.5 3.0 0.75 30.0 0.01 0 3 1.0 30.0 nan 0 1.0 1.2 1.5707963267948966 1.0 1.0 1.5707963267948966 0 0 0 0 0 {t} host {t}\n"
        )
    };
    let p = write_text(
        dir.path(),
        "robot.log",
        &format!("{}{}", line(5.0), line(5.1)),
    );
    let ds = dataset::load_carmen(&p).unwrap();
    assert_eq!(ds.scans.len(), 2);
    let s = &ds.scans[0];
    assert_eq!(
        (s.angle_min_rad, s.angle_increment_rad, s.range_max_m),
        (-1.5, 0.75, 30.0)
    );
    let [x, y, yaw] = ds.t_robot_lidar.to_xy_yaw();
    assert!((x - 0.2).abs() < 1e-12 && y.abs() < 1e-12 && yaw.abs() < 1e-12);
    let pts = s.points_robot(&ds.t_robot_lidar);
    assert_eq!(
        (pts.points_robot.len(), pts.n_max_range, pts.n_invalid),
        (1, 1, 1)
    );
    let p = write_text(
        dir.path(),
        "robot_short.log",
        "ROBOTLASER1 0 -1.5 3.0 0.75 30.0 0.01 0 3 1.0 30.0 nan 0 1 2\n",
    );
    let e = err_text(dataset::load_carmen(&p));
    assert!(
        e.ends_with("line 1: ROBOTLASER1 has 15 fields, expected 27 for 3 ranges and 0 remissions"),
        "{e}"
    );
}

#[test]
fn configs_round_trip_through_toml() {
    let d = dataset::DatasetConfig::default();
    let text = toml::to_string(&d).unwrap();
    assert_eq!(toml::from_str::<dataset::DatasetConfig>(&text).unwrap(), d);
    let o = OdometryConfig::default();
    let text = toml::to_string(&o).unwrap();
    assert_eq!(toml::from_str::<OdometryConfig>(&text).unwrap(), o);
    let custom: OdometryConfig =
        toml::from_str("yaw_source = \"wheels\"\ngyro_bias_window_max_s = 1.0").unwrap();
    assert_eq!(custom.yaw_source, odometry::YawSource::Wheels);
    assert_eq!(custom.gyro_bias_window_max_s, Some(1.0));
    assert!(toml::from_str::<OdometryConfig>("bogus = 1").is_err());
    let c: dataset::DatasetConfig =
        toml::from_str("carmen_flaser_angle_step = \"pi_over_n_minus_1\"").unwrap();
    assert_eq!(
        c.carmen_flaser_angle_step.step_rad(180),
        std::f64::consts::PI / 179.0
    );
}

#[test]
fn absurd_counts_do_not_overflow() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_text(
        dir.path(),
        "huge.clf",
        "FLASER 18446744073709551615 1 2 3\n",
    );
    let e = err_text(dataset::load_carmen(&p));
    assert!(e.contains("line 1: FLASER has 5 fields"), "{e}");
    let p = write_text(
        dir.path(),
        "huge2.log",
        "ROBOTLASER1 0 -1.5 3.0 0.75 30.0 0.01 0 18446744073709551615 1 2\n",
    );
    assert!(err_text(dataset::load_carmen(&p)).contains("too few"));
    let p = write_text(
        dir.path(),
        "huge3.log",
        "ROBOTLASER1 0 -1.5 3.0 0.75 30.0 0.01 0 1 1.0 18446744073709551615 1 2\n",
    );
    assert!(err_text(dataset::load_carmen(&p)).contains("line 1: ROBOTLASER1 has 13 fields"));
}
