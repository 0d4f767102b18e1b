//! The simulator writes the ECE 276A layout: the course reader reads it back exactly, the same
//! seed gives the same bytes, and the sensor streams have the course's shapes and rates.

use gridslam::cli::simulate::{SimulateArgs, config_from_args};
use gridslam::dataset::ece276a::{self, read_recording};
use gridslam::sim::{self, SimConfig};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn config(seed: u64, duration_s: f64) -> SimConfig {
    SimConfig {
        seed,
        duration_s,
        ..SimConfig::default()
    }
}

fn files(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(dir: &Path, root: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, root, out);
            } else {
                let bytes = std::fs::read(&path).unwrap();
                out.insert(path.strip_prefix(root).unwrap().to_path_buf(), bytes);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(root, root, &mut out);
    out
}

#[test]
fn round_trip_through_the_course_reader() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("sim");
    let simulation = sim::simulate(&config(3, 3.0)).unwrap();
    let summary = sim::write_simulation(&root, &simulation).unwrap();
    let back = read_recording(&root, 20).unwrap();
    assert_eq!(back, simulation.recording);
    // Every Kinect stamp has its image, 640×480, 16-bit disparity and 8-bit RGB.
    let kinect = back.kinect.as_ref().unwrap();
    assert_eq!(kinect.disparity_time_stamps.len(), summary.disparity_frames);
    for k in 1..=kinect.disparity_time_stamps.len() {
        let img = image::open(ece276a::disparity_png_path(&root, 20, k)).unwrap();
        assert!(matches!(img, image::DynamicImage::ImageLuma16(_)));
        assert_eq!((img.width(), img.height()), (640, 480));
    }
    for k in 1..=kinect.rgb_time_stamps.len() {
        let img = image::open(ece276a::rgb_png_path(&root, 20, k)).unwrap();
        assert!(matches!(img, image::DynamicImage::ImageRgb8(_)));
    }
    assert!(
        !ece276a::disparity_png_path(&root, 20, kinect.disparity_time_stamps.len() + 1).exists()
    );
    for name in [
        "trajectory.tum",
        "occupancy.png",
        "texture.png",
        "occupancy.yaml",
    ] {
        assert!(root.join("groundtruth").join(name).is_file(), "{name}");
    }
    let gt = gridslam::base::tum::read_tum(&root.join("groundtruth/trajectory.tum")).unwrap();
    assert_eq!(gt.len(), back.hokuyo.as_ref().unwrap().time_stamps.len());
}

#[test]
fn same_seed_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    sim::write_simulation(&a, &sim::simulate(&config(11, 2.5)).unwrap()).unwrap();
    sim::write_simulation(&b, &sim::simulate(&config(11, 2.5)).unwrap()).unwrap();
    sim::write_simulation(&c, &sim::simulate(&config(12, 2.5)).unwrap()).unwrap();
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    assert!(fa.len() > 150, "{} files", fa.len());
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (name, bytes) in &fa {
        assert!(
            bytes == &fb[name],
            "{} differs between runs",
            name.display()
        );
    }
    // Another seed changes the noise.
    let hokuyo = PathBuf::from("data/Hokuyo20.npz");
    assert_ne!(fa[&hokuyo], fc[&hokuyo]);
}

#[test]
fn streams_have_the_course_rates_and_shapes() {
    // Only time stamps for the Kinect: simulate() renders no images, so 40 s is cheap.
    let simulation = sim::simulate(&config(5, 40.0)).unwrap();
    let rec = &simulation.recording;
    let rate = |t: &[f64]| (t.len() - 1) as f64 / (t[t.len() - 1] - t[0]);
    assert!((rate(&rec.encoders.time_stamps) - 40.0).abs() < 0.5);
    assert!((rate(&rec.imu.time_stamps) - 100.0).abs() < 1.0);
    let hokuyo = rec.hokuyo.as_ref().unwrap();
    assert!((rate(&hokuyo.time_stamps) - 40.0).abs() < 0.5);
    assert!(hokuyo.ranges.iter().all(|r| r.len() == 1081));
    let kinect = rec.kinect.as_ref().unwrap();
    // 30 Hz nominal with 2 % dropped frames.
    let disparity_rate = kinect.disparity_time_stamps.len() as f64 / 40.0;
    assert!((27.0..30.5).contains(&disparity_rate), "{disparity_rate}");
    // Stationary first second: zero counts; the gyro shows its bias there.
    let t0 = rec.encoders.time_stamps[0];
    for (t, c) in rec.encoders.time_stamps.iter().zip(&rec.encoders.counts) {
        if t - t0 < 0.95 {
            assert_eq!(*c, [0; 4]);
        }
    }
    let still: Vec<f64> = rec
        .imu
        .time_stamps
        .iter()
        .zip(&rec.imu.angular_velocity)
        .filter(|(t, _)| *t - t0 < 0.95)
        .map(|(_, w)| w[2])
        .collect();
    let bias = still.iter().sum::<f64>() / still.len() as f64;
    assert!((bias - 0.002).abs() < 0.004, "{bias}");
    // Dropouts (0), no-returns (> range_max, through the open door or the far corridor)
    // and valid ranges with ≈ 1 cm noise are all present.
    let all: Vec<f32> = hokuyo.ranges.iter().flatten().copied().collect();
    let dropouts = all.iter().filter(|&&r| r == 0.0).count() as f64 / all.len() as f64;
    assert!((0.003..0.008).contains(&dropouts), "{dropouts}");
    let no_returns = all.iter().filter(|&&r| r > 30.0).count();
    assert!(no_returns > 100, "{no_returns} beams through the open door");
    let valid = all.iter().filter(|&&r| (0.1..=30.0).contains(&r)).count();
    assert!(valid as f64 > 0.95 * all.len() as f64);
    // Wheel travel agrees with the true path length within slip.
    let m_per_tick = std::f64::consts::PI * 0.254 / 360.0;
    let ticks: f64 = rec
        .encoders
        .counts
        .iter()
        .map(|c| c.iter().map(|&v| v as f64).sum::<f64>() / 4.0)
        .sum();
    let truth = simulation.trajectory.states.last().unwrap().distance_m;
    assert!(truth > 15.0);
    assert!(
        (ticks * m_per_tick - truth).abs() < 0.03 * truth,
        "{} vs {truth}",
        ticks * m_per_tick
    );
}

#[test]
fn scan_ranges_match_the_true_pose() {
    // A noise-free scan from the true pose hits the walls where the world says.
    let mut cfg = config(6, 3.0);
    cfg.hokuyo.range_noise_m = 0.0;
    cfg.hokuyo.far_range_noise_m = 0.0;
    cfg.hokuyo.dropout_probability = 0.0;
    cfg.kinect.enabled = false;
    let simulation = sim::simulate(&cfg).unwrap();
    let hokuyo = simulation.recording.hokuyo.as_ref().unwrap();
    // Robot still at the origin facing +x: LiDAR at (0.133, 0). Beam 540 (0°) runs along the
    // south corridor to the east outer wall at x = 11.5 (+ the half-cell face offset).
    let offset = sim::world::FACE_OFFSET_M;
    let r = hokuyo.ranges[0][540];
    assert!((r as f64 - (11.5 + offset - 0.133)).abs() < 1e-4, "{r}");
    // Beam 180 (−90°): the south wall at y = −1.5 + offset.
    assert!((hokuyo.ranges[0][180] as f64 - (1.5 - offset)).abs() < 1e-4);
    assert!(simulation.recording.kinect.is_none());
}

#[test]
fn bad_configuration_is_an_error() {
    let e = sim::simulate(&SimConfig {
        world: "moon".into(),
        ..SimConfig::default()
    })
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("moon") && e.contains("office"), "{e}");
    assert!(sim::simulate(&config(1, -1.0)).is_err());
    // Refuses to replace a folder that is not an earlier simulation.
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("precious.txt"), b"x").unwrap();
    let sim = sim::simulate(&config(1, 0.5)).unwrap();
    let e = sim::write_simulation(tmp.path(), &sim)
        .unwrap_err()
        .to_string();
    assert!(e.contains("refusing"), "{e}");
    assert!(tmp.path().join("precious.txt").exists());
}

#[test]
fn cli_same_seed_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let out = tmp.path().join(name);
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_gridslam"))
            .args([
                "simulate",
                "--seed",
                "9",
                "--duration",
                "1.5",
                "--world",
                "office",
            ])
            .arg("--out")
            .arg(&out)
            .stdout(std::process::Stdio::null())
            .status()
            .unwrap();
        assert!(status.success());
        files(&out)
    };
    let (a, b) = (run("a"), run("b"));
    assert!(a.len() > 80, "{} files", a.len());
    assert!(a == b, "two runs with the same seed differ");
}

#[test]
fn config_file_then_flags() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("sim.toml");
    std::fs::write(
        &path,
        "seed = 4\nduration_s = 10.0\n[hokuyo]\nrange_noise_m = 0.03\n",
    )
    .unwrap();
    let args = |seed: Option<u64>| SimulateArgs {
        out: tmp.path().join("out"),
        seed,
        duration: None,
        world: None,
        config: Some(path.clone()),
        json: false,
        from_log: Default::default(),
    };
    let c = config_from_args(&args(None)).unwrap();
    assert_eq!(
        (c.seed, c.duration_s, c.hokuyo.range_noise_m),
        (4, 10.0, 0.03)
    );
    assert_eq!(c.imu, SimConfig::default().imu);
    assert_eq!(config_from_args(&args(Some(5))).unwrap().seed, 5);
    std::fs::write(&path, "[hokuyo]\nrange_noise = 0.03\n").unwrap();
    let e = config_from_args(&args(None)).unwrap_err().to_string();
    assert!(e.contains("sim.toml") && e.contains("range_noise"), "{e}");
}
