//! Scratch: parameter sweeps of the 2D matcher on ACES (not part of the product).
use gridslam::config::Config;
use gridslam::eval::relations::{evaluate, read_relations};
use gridslam::outputs::tum::StampedPose;
use std::time::Instant;

fn main() {
    let root = gridslam::dataset::data_root().join("carmen/radish_slamevaluation");
    let cfg0 = Config::default();
    let log = std::env::var("LOG").unwrap_or("aces".into());
    let data =
        gridslam::dataset::load_carmen_with(&root.join(format!("{log}.clf.bz2")), &cfg0.dataset)
            .unwrap();
    let rel = read_relations(&root.join("aces.relations")).unwrap();
    let times: Vec<f64> = data.scans.iter().map(|s| s.time_s).collect();
    let logged: Vec<f64> = data.scans.iter().map(|s| s.logged_time_s).collect();
    let odo = gridslam::odometry::poses_at(&data.odometry, &times, &cfg0.odometry).unwrap();
    let scans: Vec<_> = data
        .scans
        .iter()
        .map(|s| s.points_robot(&data.t_robot_lidar).points_robot)
        .collect();
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Ok(spec) = std::env::var("DIAG") {
        let mut cfg = Config::default();
        cfg.matching = toml::from_str(&spec.replace(';', "\n")).unwrap();
        diag(&scans, &odo, &cfg);
        return;
    }
    for spec in args {
        let mut cfg = Config::default();
        let text = spec.replace(';', "\n");
        cfg.matching = toml::from_str(&text).unwrap();
        let t0 = Instant::now();
        let (poses, fb) = gridslam::pipeline::run2d::match_scans(&scans, &odo, &cfg, false);
        let dt = t0.elapsed().as_secs_f64();
        let traj: Vec<StampedPose> = logged
            .iter()
            .zip(&poses)
            .map(|(&t, p)| StampedPose {
                time_s: t,
                pose: p.to_rigid3(),
            })
            .collect();
        let r = evaluate(&traj, &rel);
        println!(
            "{spec:60} {dt:6.2}s fb={fb:3} trans={:.4} rot={:.3}",
            r.trans_mean_m, r.rot_mean_deg
        );
    }
}

/// Per-scan diagnostics for one config: writes /tmp/exp/diag.csv.
#[allow(dead_code)]
pub fn diag(
    scans: &[Vec<gridslam::geometry::Point<2>>],
    odo: &[gridslam::geometry::Rigid2],
    cfg: &Config,
) {
    use std::io::Write;
    let mut f = std::fs::File::create("/tmp/exp/diag.csv").unwrap();
    let mut m = gridslam::matching::ScanToMap::<2>::new(cfg.matching);
    let mut poses: Vec<gridslam::geometry::Rigid2> = Vec::new();
    for (i, scan) in scans.iter().enumerate() {
        let pred = if i == 0 {
            odo[0]
        } else {
            poses[i - 1].compose(&odo[i - 1].between(&odo[i]))
        };
        let r = m.register(scan, &pred);
        m.update_threshold(&pred, &r.pose);
        let c = pred.between(&r.pose);
        if let Some(icp) = r.icp {
            let inc = odo[i.max(1) - 1].between(&odo[i]);
            writeln!(
                f,
                "{i},{},{},{:.4},{:.4},{:.5},{:.3},{:.4},{},{:.4},{:.3}",
                scan.len(),
                icp.iterations,
                icp.inlier_fraction,
                icp.inlier_rmse_m,
                c.translation.norm(),
                c.rotation_angle().to_degrees(),
                m.threshold_m(),
                r.fallback as u8,
                inc.translation.norm(),
                inc.yaw().to_degrees()
            )
            .unwrap();
        }
        poses.push(r.pose);
    }
}
