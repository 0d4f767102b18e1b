//! Loop closing on a synthetic loop: scans of a known world seen along a circle, odometry with a
//! known drift; the SE(3) pose graph with verified loop closures must undo most of the drift.

mod common;

use gridslam::geometry::{Point, Rigid3};
use gridslam::loop_closing::{KeyframeScan, LoopClosureConfig};
use gridslam::matching::voxel_downsample;
use gridslam::pipeline::kitti::{KittiRunOptions, close_loops, run_sequence};
use nalgebra::Vector3;

/// Deterministic pseudo-random numbers in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A 40 m × 40 m walled yard with a ground plane and 16 pillars (Velodyne-like frame, z up).
fn world() -> Vec<Point<3>> {
    let mut rng = Lcg(7);
    let mut points = Vec::new();
    for _ in 0..20000 {
        let (s, z) = (rng.next() * 40.0 - 20.0, rng.next() * 4.0 - 1.7);
        let side = (rng.next() * 4.0) as usize;
        points.push(match side {
            0 => Point::<3>::new(20.0, s, z),
            1 => Point::<3>::new(-20.0, s, z),
            2 => Point::<3>::new(s, 20.0, z),
            _ => Point::<3>::new(s, -20.0, z),
        });
    }
    for _ in 0..15000 {
        points.push(Point::<3>::new(
            rng.next() * 40.0 - 20.0,
            rng.next() * 40.0 - 20.0,
            -1.7,
        ));
    }
    for _ in 0..16 {
        let (cx, cy) = (rng.next() * 30.0 - 15.0, rng.next() * 30.0 - 15.0);
        for _ in 0..400 {
            let a = rng.next() * std::f64::consts::TAU;
            points.push(Point::<3>::new(
                cx + 0.5 * a.cos(),
                cy + 0.5 * a.sin(),
                rng.next() * 3.0 - 1.7,
            ));
        }
    }
    points
}

/// 100 poses on a circle of radius 8 m around the yard centre, heading along the tangent.
fn truth() -> Vec<Rigid3> {
    (0..100)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 100.0;
            Rigid3::from_yaw_translation(
                a + std::f64::consts::FRAC_PI_2,
                Vector3::new(8.0 * a.cos(), 8.0 * a.sin(), 0.0),
            )
        })
        .collect()
}

/// The truth's steps with 1 mrad extra yaw per step and 3 % scale: drifting odometry.
fn drifted(truth: &[Rigid3]) -> Vec<Rigid3> {
    let mut poses = vec![truth[0]];
    for k in 1..truth.len() {
        let step = truth[k - 1].between(&truth[k]);
        let bias = Rigid3::from_yaw_translation(1e-3, Vector3::zeros());
        let noisy = Rigid3::new(step.rotation, step.translation * 1.03) * bias;
        let next = *poses.last().unwrap() * noisy;
        poses.push(next);
    }
    poses
}

fn mean_position_error(a: &[Rigid3], b: &[Rigid3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p.translation - q.translation).norm())
        .sum::<f64>()
        / a.len() as f64
}

#[test]
fn verified_loop_closures_undo_odometry_drift() {
    let world = world();
    let truth = truth();
    let odometry = drifted(&truth);
    let keyframes: Vec<KeyframeScan<3>> = (0..truth.len())
        .step_by(5)
        .map(|k| {
            let sensor_from_world = truth[k].inverse();
            let scan: Vec<Point<3>> = world
                .iter()
                .filter(|p| (*p - truth[k].translation).norm() < 40.0)
                .map(|p| sensor_from_world.transform_point(p))
                .collect();
            let target_points = voxel_downsample(&scan, 0.5);
            let source_points = voxel_downsample(&target_points, 1.5);
            KeyframeScan {
                pose_index: k,
                target_points,
                source_points,
            }
        })
        .collect();
    let config = LoopClosureConfig {
        enabled: true,
        ..LoopClosureConfig::kitti()
    };
    let before = mean_position_error(&odometry, &truth);
    let end_before = (odometry[99].translation - truth[99].translation).norm();
    let (corrected, closed) = close_loops(&odometry, &keyframes, &config).unwrap();
    let report = &closed.report;
    let after = mean_position_error(&corrected, &truth);
    let end_after = (corrected[99].translation - truth[99].translation).norm();
    assert!(report.accepted >= 1, "{:?}", closed.attempts);
    // Every accepted pair really is a loop: near in truth.
    for pair in closed.attempts.iter().filter(|p| p.accepted) {
        let d = (truth[pair.older].translation - truth[pair.newer].translation).norm();
        assert!(d < 10.0, "{pair:?}: {d} m apart in truth");
    }
    assert!(
        report.optimizer.as_ref().unwrap().chi2_final
            < report.optimizer.as_ref().unwrap().chi2_initial
    );
    // Measured: end 0.80 → 0.10 m, mean 0.42 → 0.24 m (the loops all tie back to keyframe 0).
    assert!(
        end_before > 0.5,
        "the drift should be visible: {end_before} m"
    );
    assert!(
        end_after < 0.2 * end_before,
        "end error {end_before} → {end_after} m"
    );
    assert!(after < 0.7 * before, "mean error {before} → {after} m");
}

#[test]
fn real_sequence_without_revisits_keeps_the_odometry() {
    let seq = common::real_data("kitti/sequences/00");
    let mut options = KittiRunOptions {
        frames: Some("10..16".parse().unwrap()),
        ..KittiRunOptions::default()
    };
    let plain = run_sequence(&seq, &options).unwrap();
    options.config.loop_closure.enabled = true;
    options.config.loop_closure.keyframes.every_frames = 2;
    let closed = run_sequence(&seq, &options).unwrap();
    let report = closed.loop_closure.unwrap();
    assert_eq!((report.keyframes, report.accepted), (3, 0));
    assert!(report.optimizer.is_none());
    assert_eq!(plain.poses_velo, closed.poses_velo);
}
