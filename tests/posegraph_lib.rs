//! Library-level pose-graph checks: g2o write/read round trip, FIX, determinism, LM vs GN.

mod common;

use gridslam::geometry::{Rigid2, Rigid3};
use gridslam::graph::g2o::{read_g2o, write_g2o};
use gridslam::graph::{Edge, Method, OptimizerConfig, PoseGraph, PoseGroup, Se2, Se3, optimize};

#[test]
fn g2o_round_trip_keeps_ids_fix_and_values() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = PoseGraph::<Se3>::new();
    g.poses = vec![
        Rigid3::identity(),
        Rigid3::from_translation_quaternion([1.0, 2.0, 3.0], [0.1, 0.2, 0.3, 0.9]),
        Rigid3::from_translation_quaternion([-1.0, 0.5, 0.0], [0.0, 0.0, 0.7, 0.7]),
    ];
    let info = Se3::information_from_fn(|r, c| {
        if r == c {
            10.0 + r as f64
        } else if r + c == 5 {
            0.5
        } else {
            0.0
        }
    });
    g.edges
        .push(Edge::new(0, 1, g.poses[0].between(&g.poses[1]), info));
    g.edges
        .push(Edge::new(1, 2, g.poses[1].between(&g.poses[2]), info));
    g.fixed = vec![1];
    let path = dir.path().join("g.g2o");
    write_g2o(&path, &g, Some(&[10, 20, 35])).unwrap();
    let back = read_g2o::<Se3>(&path).unwrap();
    assert_eq!(back.ids, vec![10, 20, 35]);
    assert_eq!(back.graph.fixed, vec![1]);
    assert_eq!(back.graph.edges.len(), 2);
    assert_eq!(back.graph.edges[1].information, info);
    for (a, b) in back.graph.poses.iter().zip(&g.poses) {
        assert!((a.rotation - b.rotation).norm() < 1e-14);
        assert!((a.translation - b.translation).norm() < 1e-14);
    }
    // Writing is deterministic (same graph, same bytes).
    let path2 = dir.path().join("g2.g2o");
    write_g2o(&path2, &g, Some(&[10, 20, 35])).unwrap();
    let a = std::fs::read(&path).unwrap();
    let b = std::fs::read(&path2).unwrap();
    assert_eq!(a, b);
}

/// A noisy 2D grid-like loop graph built from a deterministic formula.
fn noisy_loop() -> PoseGraph<Se2> {
    let n = 60;
    let truth: Vec<Rigid2> = (0..n)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 20.0;
            Rigid2::from_xy_yaw(5.0 * a.cos(), 5.0 * a.sin() + 0.1 * k as f64, a + 1.57)
        })
        .collect();
    let mut g = PoseGraph::<Se2>::new();
    let info = Se2::information_from_fn(|r, c| if r == c { [50.0, 50.0, 400.0][r] } else { 0.0 });
    let noise = |k: usize| {
        let s = (k as f64 * 12.9898).sin() * 43758.5453;
        s - s.floor() - 0.5
    };
    for k in 0..n {
        for j in [k + 1, k + 20] {
            if j < n {
                let z = truth[k].between(&truth[j]);
                let z = z.compose(&Rigid2::from_xy_yaw(
                    0.05 * noise(3 * k + j),
                    0.05 * noise(5 * k + j),
                    0.02 * noise(7 * k + j),
                ));
                g.edges.push(Edge::new(k, j, z, info));
            }
        }
    }
    // Start from dead reckoning with the noisy odometry.
    g.poses = vec![Rigid2::identity(); n];
    g.poses[0] = truth[0];
    for e in g.edges.clone().iter().filter(|e| e.to == e.from + 1) {
        g.poses[e.to] = g.poses[e.from].compose(&e.measurement);
    }
    g
}

#[test]
fn optimisation_is_deterministic_and_gn_lm_agree() {
    let config = OptimizerConfig {
        relative_tolerance: 1e-12,
        ..OptimizerConfig::default()
    };
    let mut a = noisy_loop();
    let mut b = noisy_loop();
    let ra = optimize(&mut a, &config).unwrap();
    let rb = optimize(&mut b, &config).unwrap();
    assert_eq!(a.poses, b.poses, "bit-identical results");
    assert_eq!(ra.chi2_final, rb.chi2_final);
    assert!(ra.chi2_final < ra.chi2_initial * 1e-2, "{ra:?}");
    let mut c = noisy_loop();
    let lm = OptimizerConfig {
        method: Method::LevenbergMarquardt,
        ..config
    };
    let rc = optimize(&mut c, &lm).unwrap();
    assert!(
        (rc.chi2_final - ra.chi2_final).abs() < 1e-6 * ra.chi2_final,
        "GN {} vs LM {}",
        ra.chi2_final,
        rc.chi2_final
    );
    // At the optimum the gradient vanishes: perturbing any pose raises χ².
    for k in [5, 30, 59] {
        let mut p = a.clone();
        p.poses[k] = Se2::retract(&p.poses[k], &[1e-4, -1e-4, 1e-4]);
        assert!(p.chi2() > a.chi2());
    }
}
