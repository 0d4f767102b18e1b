//! Pose-graph optimisation speed on city10000 and sphere2500 (real data from
//! `$GRIDSLAM_DATA/posegraph`), Gauss-Newton from the file's guess, per linear solver.
//! Run: `GRIDSLAM_DATA=/work/shared/datasets cargo bench --bench posegraph`.

use criterion::{Criterion, criterion_group, criterion_main};
use gridslam::graph::g2o::{AnyG2o, read_g2o_any};
use gridslam::graph::{LinearSolverKind, OptimizerConfig, PoseGroup, optimize};

fn bench_graph<G: PoseGroup>(c: &mut Criterion, name: &str, graph: &gridslam::graph::PoseGraph<G>) {
    let mut solvers = vec![LinearSolverKind::Qdldl];
    if cfg!(feature = "faer") {
        solvers.push(LinearSolverKind::Faer);
        solvers.push(LinearSolverKind::Supernodal);
    }
    for solver in solvers {
        let config = OptimizerConfig {
            linear_solver: solver,
            ..OptimizerConfig::default()
        };
        c.bench_function(&format!("{name} gn {}", solver.name()), |b| {
            b.iter(|| {
                let mut g = graph.clone();
                optimize(&mut g, &config).expect("optimise")
            })
        });
    }
}

fn posegraph(c: &mut Criterion) {
    let root = gridslam::dataset::data_root().join("posegraph");
    for file in ["2d/city10000.g2o", "3d/sphere2500.g2o"] {
        let path = root.join(file);
        let graph = match read_g2o_any(&path) {
            Ok(g) => g,
            Err(e) => panic!("benchmark data missing: {e}"),
        };
        match graph {
            AnyG2o::Se2(g) => bench_graph(c, file, &g.graph),
            AnyG2o::Se3(g) => bench_graph(c, file, &g.graph),
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = posegraph
}
criterion_main!(benches);
