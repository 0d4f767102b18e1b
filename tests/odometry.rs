//! Odometry: analytic cases (exact straight lines and arcs, bias removal, wheel yaw, holds,
//! wrapped interpolation) and the real ECE 276A encoders + IMU of datasets 20 and 21.

mod common;

use common::real_data;
use gridslam::dataset::OdometrySource;
use gridslam::dataset::ece276a::{self, Encoders, Imu};
use gridslam::dataset::npz::NpzFile;
use gridslam::geometry::Rigid2;
use gridslam::odometry::{self, OdometryConfig, YawSource};

const M_PER_TICK: f64 = std::f64::consts::PI * 0.254 / 360.0;

/// Encoders at 40 Hz from t0 with the given counts per reading.
fn encoders(t0: f64, counts: Vec<[i16; 4]>) -> Encoders {
    let time_stamps = (0..counts.len()).map(|k| t0 + k as f64 * 0.025).collect();
    Encoders {
        counts,
        time_stamps,
    }
}

/// IMU samples at the given times with yaw rate `rate(t)`.
fn imu(times: Vec<f64>, rate: impl Fn(f64) -> f64) -> Imu {
    Imu {
        angular_velocity: times.iter().map(|&t| [0.0, 0.0, rate(t)]).collect(),
        linear_acceleration: times.iter().map(|_| [0.0, 0.0, 1.0]).collect(),
        time_stamps: times,
    }
}

fn uniform(t0: f64, t1: f64, dt: f64) -> Vec<f64> {
    let n = ((t1 - t0) / dt).round() as usize;
    (0..=n).map(|k| t0 + k as f64 * dt).collect()
}

fn wheel_imu(e: Encoders, i: Imu) -> OdometrySource {
    OdometrySource::WheelImu {
        encoders: e,
        imu: i,
    }
}

#[test]
fn straight_line_is_exact() {
    let n = 401;
    let e = encoders(100.0, vec![[10, 10, 10, 10]; n]);
    let i = imu(uniform(99.0, 112.0, 0.01), |_| 0.0);
    let times = e.time_stamps.clone();
    let poses = odometry::poses_at(&wheel_imu(e, i), &times, &OdometryConfig::default()).unwrap();
    assert_eq!(poses[0].to_xy_yaw(), [0.0, 0.0, 0.0]);
    let last = poses[n - 1];
    let expected = 10.0 * M_PER_TICK * (n - 1) as f64;
    assert!(
        (last.x() - expected).abs() < 1e-9,
        "{} vs {expected}",
        last.x()
    );
    assert!(last.y().abs() < 1e-12 && last.yaw().abs() < 1e-12);
    // Halfway through an interval: half of its ticks.
    let src = wheel_imu(
        encoders(100.0, vec![[10, 10, 10, 10]; n]),
        imu(uniform(99.0, 112.0, 0.01), |_| 0.0),
    );
    let p = odometry::poses_at(&src, &[100.0, 100.0125], &OdometryConfig::default()).unwrap();
    assert!((p[1].x() - 5.0 * M_PER_TICK).abs() < 1e-12);
}

#[test]
fn constant_yaw_rate_is_an_exact_arc() {
    let n = 801; // 20 s
    let omega = 0.3;
    let e = encoders(50.0, vec![[12, 12, 12, 12]; n]);
    // Unevenly spaced IMU samples: interpolation must follow time, not index.
    let mut t = 49.0;
    let mut times = Vec::new();
    let mut k = 0;
    while t < 71.0 {
        times.push(t);
        t += if k % 3 == 0 { 0.004 } else { 0.013 };
        k += 1;
    }
    let i = imu(times, |_| omega);
    let cfg = OdometryConfig {
        gyro_bias_rad_s: Some(0.0),
        ..Default::default()
    };
    let scan_times: Vec<f64> = (0..300).map(|k| 50.0 + 0.0667 * k as f64).collect();
    let poses = odometry::poses_at(&wheel_imu(e, i), &scan_times, &cfg).unwrap();
    let speed = 12.0 * M_PER_TICK / 0.025;
    let radius = speed / omega;
    for (p, &ts) in poses.iter().zip(&scan_times) {
        let theta = omega * (ts - 50.0);
        let (x, y) = (radius * theta.sin(), radius * (1.0 - theta.cos()));
        assert!(
            (p.x() - x).abs() < 1e-9 && (p.y() - y).abs() < 1e-9,
            "t {ts}: {p:?} vs ({x}, {y})"
        );
        assert!((p.yaw() - gridslam::geometry::wrap_angle(theta)).abs() < 1e-9);
    }
}

#[test]
fn bias_is_estimated_on_the_stationary_start_and_removed() {
    let bias = 0.0123;
    let omega = -0.2;
    let mut counts = vec![[0i16; 4]; 80]; // 2 s still
    counts.extend(vec![[8, 8, 8, 8]; 400]);
    let e = encoders(10.0, counts);
    let move_start = e.time_stamps[79];
    let i = imu(uniform(10.1, 22.5, 0.01), |t| {
        bias + if t > move_start { omega } else { 0.0 }
    });
    let b = odometry::estimate_gyro_bias(&e, &i, &OdometryConfig::default()).unwrap();
    assert!((b.bias_rad_s - bias).abs() < 1e-12, "{b:?}");
    assert_eq!(b.window_end_s, move_start);
    assert_eq!(
        b.samples,
        i.time_stamps.iter().filter(|&&t| t <= move_start).count()
    );
    let end = *e.time_stamps.last().unwrap();
    let poses = odometry::poses_at(
        &wheel_imu(e, i),
        &[move_start, end],
        &OdometryConfig::default(),
    )
    .unwrap();
    let turned = omega * (end - move_start);
    // The step in the rate falls between IMU samples: linear interpolation smears it over one
    // 0.01 s sample, an error of at most |ω|·dt/2 = 1e-3 rad.
    assert!(
        (poses[1].yaw() - turned).abs() < 1e-3,
        "{} vs {turned}",
        poses[1].yaw()
    );
    // A window cap limits the samples; a given bias is used as is.
    let e = encoders(10.0, vec![[0; 4]; 80]);
    let i = imu(uniform(10.0, 12.0, 0.01), |_| bias);
    let capped = odometry::estimate_gyro_bias(
        &e,
        &i,
        &OdometryConfig {
            gyro_bias_window_max_s: Some(0.5),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(capped.samples, 51);
    let given = odometry::estimate_gyro_bias(
        &e,
        &i,
        &OdometryConfig {
            gyro_bias_rad_s: Some(0.5),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(given.bias_rad_s, 0.5);
}

#[test]
fn wheel_yaw_and_imu_gaps() {
    // Right wheels 12 ticks, left 8 per reading: Δθ = 4·m/track per reading.
    let n = 201;
    let e = encoders(0.0, vec![[12, 8, 12, 8]; n]);
    let cfg = OdometryConfig {
        yaw_source: YawSource::Wheels,
        ..Default::default()
    };
    let end = *e.time_stamps.last().unwrap();
    let src = wheel_imu(e.clone(), imu(vec![], |_| 0.0));
    let p = odometry::poses_at(&src, &[0.0, end], &cfg).unwrap();
    let expected = 200.0 * 4.0 * M_PER_TICK / 0.3937;
    assert!((p[1].yaw() - gridslam::geometry::wrap_angle(expected)).abs() < 1e-9);
    // IMU mode where the IMU covers only the first half: the wheels fill the rest.
    let i = imu(uniform(-1.0, end / 2.0, 0.01), |_| {
        4.0 * M_PER_TICK / 0.3937 / 0.025
    });
    let cfg = OdometryConfig {
        gyro_bias_rad_s: Some(0.0),
        ..Default::default()
    };
    let p = odometry::poses_at(&wheel_imu(e, i), &[0.0, end], &cfg).unwrap();
    assert!(
        (p[1].yaw() - gridslam::geometry::wrap_angle(expected)).abs() < 1e-6,
        "{}",
        p[1].yaw()
    );
}

#[test]
fn times_outside_the_span_hold_the_ends() {
    let e = encoders(10.0, vec![[10, 10, 10, 10]; 41]);
    let i = imu(uniform(10.0, 11.0, 0.01), |_| 0.0);
    let src = wheel_imu(e, i);
    let p = odometry::poses_at(&src, &[5.0, 10.0, 11.0, 20.0], &OdometryConfig::default()).unwrap();
    assert_eq!(p[0].to_xy_yaw(), [0.0, 0.0, 0.0]);
    assert_eq!(p[1].to_xy_yaw(), [0.0, 0.0, 0.0]);
    assert_eq!(p[2], p[3]);
    assert!((p[3].x() - 400.0 * M_PER_TICK).abs() < 1e-12);
}

#[test]
fn logged_poses_interpolate_with_wrapped_yaw() {
    let src = OdometrySource::Poses {
        time_s: vec![0.0, 1.0, 3.0],
        poses: vec![
            Rigid2::from_xy_yaw(1.0, 2.0, 3.0),
            Rigid2::from_xy_yaw(2.0, 2.0, -3.0),
            Rigid2::from_xy_yaw(2.0, 4.0, -3.0),
        ],
    };
    let p = odometry::poses_at(&src, &[-1.0, 0.5, 2.0, 9.0], &OdometryConfig::default()).unwrap();
    assert_eq!(p[0].to_xy_yaw(), [0.0, 0.0, 0.0]); // held at the first pose = world origin
    // Halfway 3.0 → −3.0 passes through π (Δ = 2π − 6), not through 0.
    let yaw_half = 3.0 + 0.5 * (2.0 * std::f64::consts::PI - 6.0);
    let first = Rigid2::from_xy_yaw(1.0, 2.0, 3.0);
    let expected = first.between(&Rigid2::from_xy_yaw(1.5, 2.0, yaw_half));
    assert!((p[1].x() - expected.x()).abs() < 1e-12 && (p[1].y() - expected.y()).abs() < 1e-12);
    assert!((p[1].yaw() - expected.yaw()).abs() < 1e-12);
    let held = first.between(&Rigid2::from_xy_yaw(2.0, 4.0, -3.0));
    assert!((p[3].x() - held.x()).abs() < 1e-12 && (p[3].y() - held.y()).abs() < 1e-12);
}

#[test]
fn real_wheel_imu_odometry_20_and_21() {
    let root = real_data("ece276a");
    for (n, expected_first_second_bias) in [(20, 0.0022), (21, -0.0016)] {
        let r = ece276a::read_recording(&root, n).unwrap();
        let cfg = OdometryConfig::default();
        let traj = odometry::wheel_imu_trajectory(&r.encoders, &r.imu, &cfg).unwrap();
        assert_eq!(traj.poses.len(), r.encoders.counts.len());
        assert_eq!(traj.poses[0].to_xy_yaw(), [0.0, 0.0, 0.0]);
        assert!(
            traj.poses
                .iter()
                .all(|p| p.to_xy_yaw().iter().all(|v| v.is_finite()))
        );
        let length = odometry::path_length_m(&traj.poses);
        // Independent check of the length: total ticks of the four wheels / 4 · m per tick.
        let ticks: f64 = r.encoders.counts[1..]
            .iter()
            .flatten()
            .map(|&c| f64::from(c))
            .sum();
        assert!(
            (length - ticks / 4.0 * M_PER_TICK).abs() < 0.01 * length,
            "{length}"
        );
        assert!(length > 20.0 && length < 200.0, "{length}");
        // The bias windows: DATASETS.md quotes the first second.
        let first_second = odometry::estimate_gyro_bias(
            &r.encoders,
            &r.imu,
            &OdometryConfig {
                gyro_bias_window_max_s: Some(1.0),
                ..Default::default()
            },
        )
        .unwrap();
        assert!(
            (first_second.bias_rad_s - expected_first_second_bias).abs() < 5e-5,
            "{first_second:?}"
        );
        let b = traj.gyro_bias;
        assert!(b.bias_rad_s.abs() < 0.003 && b.samples > 500, "{b:?}");
        let still: Vec<f64> = r
            .imu
            .time_stamps
            .iter()
            .zip(&r.imu.angular_velocity)
            .filter(|(t, _)| **t <= b.window_end_s)
            .map(|(_, w)| w[2])
            .collect();
        assert_eq!(still.len(), b.samples);
        let end = traj.poses.last().unwrap();
        let first_second_cfg = OdometryConfig {
            gyro_bias_window_max_s: Some(1.0),
            ..Default::default()
        };
        let alt = odometry::wheel_imu_trajectory(&r.encoders, &r.imu, &first_second_cfg).unwrap();
        println!(
            "dataset {n}: with the first-second bias the end yaw is {:.3} rad",
            alt.poses.last().unwrap().yaw()
        );
        println!(
            "dataset {n}: path {length:.2} m, end ({:.2}, {:.2}) m, yaw {:.3} rad; bias {:.5} rad/s over {:.2} s ({} samples), first second {:.5}",
            end.x(),
            end.y(),
            end.yaw(),
            b.bias_rad_s,
            b.window_end_s - b.window_start_s,
            b.samples,
            first_second.bias_rad_s
        );
        // At the real LiDAR times (4962 / 4785 scans): starts at the identity.
        let icp = NpzFile::open(&real_data(&format!(
            "ece276a/third_party/weixiao-zhan_ECE276A_PR2/odometry_{n}_icp.npz"
        )))
        .unwrap()
        .vector_f64("stamps")
        .unwrap();
        let src = OdometrySource::WheelImu {
            encoders: r.encoders.clone(),
            imu: r.imu.clone(),
        };
        let at_scans = odometry::poses_at(&src, &icp, &cfg).unwrap();
        assert_eq!(at_scans.len(), if n == 20 { 4962 } else { 4785 });
        assert_eq!(at_scans[0].to_xy_yaw(), [0.0, 0.0, 0.0]);
        let scan_length = odometry::path_length_m(&at_scans);
        assert!(
            (scan_length - length).abs() < 0.02 * length,
            "{scan_length} vs {length}"
        );
    }
}
