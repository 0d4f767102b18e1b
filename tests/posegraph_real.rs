//! Real-data checks of the pose-graph optimiser on the public g2o benchmarks
//! (shared/datasets/posegraph): SE-Sync's published global optima f* and g2o's χ² optima.

mod common;

use common::real_data;
use gridslam::graph::chordal::Chordal;
use gridslam::graph::g2o::{AnyG2o, read_g2o_any};
use gridslam::graph::{Cost, Method, OptimizerConfig, optimize};

/// Optimises `file` and returns (SE-Sync objective F, g2o χ²) at the result.
fn solve(file: &str, cost: Cost, chordal: bool, method: Method) -> (f64, f64) {
    let config = OptimizerConfig {
        cost,
        method,
        ..OptimizerConfig::default()
    };
    fn run<G: Chordal>(
        mut graph: gridslam::graph::PoseGraph<G>,
        chordal: bool,
        config: &OptimizerConfig,
    ) -> (f64, f64) {
        if chordal {
            G::chordal_initialize(&mut graph).unwrap();
        }
        let report = optimize(&mut graph, config).unwrap();
        assert!(report.converged, "{report:?}");
        assert!((report.chi2_final - graph.chi2()).abs() <= 1e-9 * report.chi2_final);
        (graph.sesync_objective(), graph.chi2())
    }
    match read_g2o_any(&real_data(&format!("posegraph/{file}"))).unwrap() {
        AnyG2o::Se2(g) => run(g.graph, chordal, &config),
        AnyG2o::Se3(g) => run(g.graph, chordal, &config),
    }
}

/// Within `rel` of the published value (which is itself rounded to 4 digits).
fn assert_close(name: &str, value: f64, published: f64, rel: f64) {
    let err = (value - published).abs() / published;
    assert!(
        err <= rel,
        "{name}: {value} vs published {published} (rel. error {err:.2e} > {rel:.0e})"
    );
}

#[test]
fn sesync_cost_reaches_published_optimum_2d() {
    // SE-Sync (Rosen et al. 2019) Table 1/2 f*.
    let (f, _) = solve(
        "2d/intel_sesync.g2o",
        Cost::Sesync,
        false,
        Method::GaussNewton,
    );
    assert_close("intel", f, 52.35, 1e-3);
    let (f, _) = solve(
        "2d/manhattan_sesync.g2o",
        Cost::Sesync,
        false,
        Method::GaussNewton,
    );
    assert_close("manhattan", f, 6432.0, 1e-3);
    let (f, _) = solve("2d/city10000.g2o", Cost::Sesync, false, Method::GaussNewton);
    assert_close("city10000", f, 638.6, 1e-3);
}

#[test]
fn sesync_cost_reaches_published_optimum_3d() {
    let (f, _) = solve(
        "3d/sphere2500.g2o",
        Cost::Sesync,
        false,
        Method::GaussNewton,
    );
    assert_close("sphere2500", f, 1687.0, 1e-3);
    let (f, _) = solve(
        "3d/parking-garage.g2o",
        Cost::Sesync,
        false,
        Method::GaussNewton,
    );
    assert_close("parking-garage", f, 1.263, 1e-3);
    // The file's guess for torus leads every local method to a bad minimum (F ≈ 57960):
    // the chordal initialisation escapes it.
    let (f, _) = solve("3d/torus3D.g2o", Cost::Sesync, true, Method::GaussNewton);
    assert_close("torus3D", f, 24230.0, 1e-3);
}

#[test]
fn g2o_cost_matches_g2o_optimum_and_differs_from_sesync() {
    // g2o's own GN optimum (shared README, table C): intel 45.0047, city 511.9852,
    // garage 1.238684.
    let (f, chi2) = solve("2d/intel_sesync.g2o", Cost::G2o, false, Method::GaussNewton);
    assert_close("intel chi2", chi2, 45.0047, 1e-5);
    // F at the χ² optimum is 54.50, not f* = 52.35: the two costs have different optima.
    assert_close("intel F at chi2 optimum", f, 54.5039, 1e-4);
    let (_, chi2) = solve(
        "2d/city10000.g2o",
        Cost::G2o,
        false,
        Method::LevenbergMarquardt,
    );
    assert_close("city chi2", chi2, 511.9852, 1e-5);
    let (_, chi2) = solve(
        "3d/parking-garage.g2o",
        Cost::G2o,
        false,
        Method::GaussNewton,
    );
    assert_close("garage chi2", chi2, 1.238684, 1e-4);
}
