//! `gridslam posegraph IN.g2o [--out OUT.g2o] [--method gn|lm] [--init file|chordal]
//! [--max-iterations N] [--cost g2o|sesync] [--solver supernodal|faer|qdldl] [--json]`.

use crate::error::{Error, Result};
use crate::graph::g2o::{AnyG2o, G2oGraph, read_g2o_any, write_g2o};
use crate::graph::{Cost, Kernel, LinearSolverKind, Method, OptimizerConfig, optimize};
use std::path::PathBuf;
use std::time::Instant;

/// Where the optimisation starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Init {
    /// The file's vertices (or the odometry chain when it has none).
    #[default]
    File,
    /// Chordal relaxation: rotations by linear least squares, then translations.
    Chordal,
}

/// Optimise a g2o pose graph.
#[derive(clap::Args, Debug, Clone)]
pub struct PosegraphArgs {
    /// Input g2o file (VERTEX_SE2/EDGE_SE2 or VERTEX_SE3:QUAT/EDGE_SE3:QUAT, FIX).
    pub input: PathBuf,
    /// Write the optimised graph here (g2o, written atomically).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Gauss-Newton or Levenberg-Marquardt.
    #[arg(long, value_enum, default_value_t = Method::GaussNewton)]
    pub method: Method,
    /// Initial guess.
    #[arg(long, value_enum, default_value_t = Init::File)]
    pub init: Init,
    /// Most linear solves.
    #[arg(long, default_value_t = 100)]
    pub max_iterations: usize,
    /// Converged when a step lowers the objective by less than this fraction...
    #[arg(long, default_value_t = OptimizerConfig::default().relative_tolerance)]
    pub tolerance: f64,
    /// ... or by less than this (absolute; 0 = off; gtsam's default absoluteErrorTol
    /// corresponds to 2e-5, as the objective here has no ½).
    #[arg(long, default_value_t = OptimizerConfig::default().absolute_tolerance)]
    pub absolute_tolerance: f64,
    /// Objective: g2o's χ² with the full information matrices, or SE-Sync's F (whose global
    /// optimum is the published f*).
    #[arg(long, value_enum, default_value_t = Cost::G2o)]
    pub cost: Cost,
    /// Sparse linear solver.
    #[arg(long, value_enum, default_value_t = LinearSolverKind::default())]
    pub solver: LinearSolverKind,
    /// Robust kernel for loop-closure edges (non-consecutive poses): huber:D, cauchy:C, dcs:PHI.
    #[arg(long)]
    pub robust_loop: Option<String>,
    /// Robust kernel for odometry edges (consecutive poses).
    #[arg(long)]
    pub robust_odometry: Option<String>,
    /// Print one JSON object with the results instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `gridslam posegraph`.
pub fn run_posegraph(args: &PosegraphArgs) -> Result<()> {
    let load_start = Instant::now();
    let file = read_g2o_any(&args.input)?;
    let load_seconds = load_start.elapsed().as_secs_f64();
    match file {
        AnyG2o::Se2(g) => run_group(g, args, load_seconds),
        AnyG2o::Se3(g) => run_group(g, args, load_seconds),
    }
}

fn parse_kernel(text: &Option<String>) -> Result<Option<Kernel>> {
    text.as_deref().map(Kernel::parse).transpose()
}

fn run_group<G: crate::graph::chordal::Chordal>(
    mut file: G2oGraph<G>,
    args: &PosegraphArgs,
    load_seconds: f64,
) -> Result<()> {
    let odometry_kernel = parse_kernel(&args.robust_odometry)?;
    let loop_kernel = parse_kernel(&args.robust_loop)?;
    let graph = &mut file.graph;
    graph.set_kernels(odometry_kernel, loop_kernel);
    let with_path = |e: Error| match e {
        Error::Msg(m) => Error::file(&args.input, m),
        other => other,
    };
    graph.validate().map_err(with_path)?;
    let start = Instant::now();
    if args.init == Init::Chordal {
        crate::graph::chordal::Chordal::chordal_initialize(graph).map_err(with_path)?;
    }
    let init_seconds = start.elapsed().as_secs_f64();
    let config = OptimizerConfig {
        method: args.method,
        cost: args.cost,
        max_iterations: args.max_iterations,
        relative_tolerance: args.tolerance,
        absolute_tolerance: args.absolute_tolerance,
        linear_solver: args.solver,
        ..OptimizerConfig::default()
    };
    let report = optimize(graph, &config).map_err(with_path)?;
    let optimize_seconds = start.elapsed().as_secs_f64();
    let sesync_objective = graph.sesync_objective();
    if let Some(out) = &args.out {
        write_g2o(out, graph, Some(&file.ids))?;
    }
    let method = match args.method {
        Method::GaussNewton => "gn",
        Method::LevenbergMarquardt => "lm",
    };
    let cost = match args.cost {
        Cost::G2o => "g2o",
        Cost::Sesync => "sesync",
    };
    let init = match args.init {
        Init::File => "file",
        Init::Chordal => "chordal",
    };
    if args.json {
        let value = serde_json::json!({
            "poses": graph.poses.len(),
            "edges": graph.edges.len(),
            "chi2_initial": report.chi2_initial,
            "chi2_final": report.chi2_final,
            "sesync_objective": sesync_objective,
            "iterations": report.iterations,
            "factorizations": report.factorizations,
            "load_seconds": load_seconds,
            "optimize_seconds": optimize_seconds,
            "init_seconds": init_seconds,
            "converged": report.converged,
            "method": method,
            "cost": cost,
            "init": init,
            "linear_solver": report.linear_solver,
        });
        println!("{value}");
    } else {
        println!(
            "{}: {} poses, {} edges (SE({})), init {init}, method {method}, cost {cost}, solver {}",
            args.input.display(),
            graph.poses.len(),
            graph.edges.len(),
            G::DIM,
            report.linear_solver
        );
        println!(
            "chi2 {:.6} -> {:.6}, SE-Sync objective {:.6}, {} iterations{}",
            report.chi2_initial,
            report.chi2_final,
            sesync_objective,
            report.iterations,
            if report.converged {
                ""
            } else {
                " (not converged)"
            }
        );
        println!(
            "load {load_seconds:.3} s, optimise {optimize_seconds:.3} s (init {init_seconds:.3} s)"
        );
    }
    Ok(())
}
