//! Sparse Gauss-Newton and Levenberg-Marquardt on the pose manifold.
//!
//! The normal equations H δ = −g are assembled straight into the fixed upper-triangular CSC
//! pattern ([`BlockPattern`]), so each iteration is: relinearise, refill values, refactor
//! (symbolic analysis reused), solve, retract. The anchored poses ([`PoseGraph::anchors`]) are
//! not variables at all, which fixes the gauge exactly.

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use crate::error::{Error, Result};
use crate::graph::PoseGraph;
use crate::graph::group::{Cost, PoseGroup};
use crate::graph::linear::LinearSolverKind;
use crate::graph::solver::SparseSolver;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Optimisation method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Gauss-Newton, with step halving when a full step goes uphill.
    #[default]
    #[value(name = "gn")]
    #[serde(rename = "gn")]
    GaussNewton,
    /// Levenberg-Marquardt with Marquardt's diagonal damping.
    #[value(name = "lm")]
    #[serde(rename = "lm")]
    LevenbergMarquardt,
}

/// Optimiser settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, documented::DocumentedFields)]
#[serde(default, deny_unknown_fields)]
pub struct OptimizerConfig {
    /// Gauss-Newton or Levenberg-Marquardt.
    pub method: Method,
    /// Objective: g2o's χ² or SE-Sync's F (robust kernels apply to either).
    pub cost: Cost,
    /// Most linear solves.
    pub max_iterations: usize,
    /// Converged when an accepted step lowers the cost by less than this fraction...
    pub relative_tolerance: f64,
    /// ... or by less than this (absolute, in the cost's units: Σ of squared whitened
    /// residuals). Off (0) by default, so the relative test alone decides; gtsam's default
    /// absoluteErrorTol 1e-5 on its cost ½ Σ‖r‖² corresponds to 2e-5 here.
    pub absolute_tolerance: f64,
    /// Sparse solver for the normal equations.
    pub linear_solver: LinearSolverKind,
    /// Levenberg-Marquardt: initial damping λ (relative to the diagonal of H).
    pub lm_initial_lambda: f64,
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        Self {
            method: Method::GaussNewton,
            cost: Cost::G2o,
            max_iterations: 100,
            // gtsam's default relativeErrorTol, so that both stop after the same work.
            relative_tolerance: 1e-5,
            absolute_tolerance: 0.0,
            linear_solver: LinearSolverKind::default(),
            lm_initial_lambda: 1e-5,
        }
    }
}

/// What an optimisation did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OptimizeReport {
    /// Gauss-Newton: iterations (linearisations whose step was taken, incl. the final one
    /// that only confirmed convergence); LM: linear solves (rejected trials too).
    pub iterations: usize,
    /// Numeric factorisations of the normal equations (GN: one fewer than `iterations`
    /// when the final convergence check reused the previous factorisation).
    #[serde(default)]
    pub factorizations: usize,
    /// g2o χ² before and after.
    pub chi2_initial: f64,
    pub chi2_final: f64,
    /// The minimised objective (with kernels) before and after.
    pub cost_initial: f64,
    pub cost_final: f64,
    /// Whether the relative-decrease criterion was met (else: iteration limit or stalled).
    pub converged: bool,
    /// Wall time of the optimisation (s), including the symbolic analysis.
    pub seconds: f64,
    /// Name of the linear solver used.
    pub linear_solver: String,
}

use crate::graph::problem::{Problem, apply_step};

/// Optimises `graph.poses` in place. Validates the graph first (information matrices must
/// be positive definite; the error names the offending edges).
pub fn optimize<G: PoseGroup>(
    graph: &mut PoseGraph<G>,
    config: &OptimizerConfig,
) -> Result<OptimizeReport> {
    let information_sqrt = graph.validated_information_sqrt()?;
    let start = Instant::now();
    let problem = Problem::new(graph, config.cost, config.linear_solver, information_sqrt)?;
    let cost_initial = problem.cost_at(graph, &graph.poses);
    // Without kernels the g2o cost is χ² (as ‖U e‖² instead of eᵀΩe).
    let cost_is_chi2 = config.cost == Cost::G2o && graph.edges.iter().all(|e| e.kernel.is_none());
    let chi2_initial = if cost_is_chi2 {
        cost_initial
    } else {
        graph.chi2()
    };
    let mut solver = config.linear_solver.make()?;
    let n = problem.pattern.dim();
    let mut report = OptimizeReport {
        iterations: 0,
        factorizations: 0,
        chi2_initial,
        chi2_final: chi2_initial,
        cost_initial,
        cost_final: 0.0,
        converged: false,
        seconds: 0.0,
        linear_solver: config.linear_solver.name().to_string(),
    };
    let mut poses = graph.poses.clone();
    let mut cost = report.cost_initial;
    if n > 0 && !graph.edges.is_empty() {
        solver.analyse(&problem.pattern)?;
        let mut state = IterationState {
            problem: &problem,
            solver: solver.as_mut(),
            values: vec![0.0; problem.pattern.nnz()],
            gradient: vec![0.0; n],
        };
        match config.method {
            Method::GaussNewton => gauss_newton(
                graph,
                config,
                &mut state,
                &mut poses,
                &mut cost,
                &mut report,
            )?,
            Method::LevenbergMarquardt => levenberg_marquardt(
                graph,
                config,
                &mut state,
                &mut poses,
                &mut cost,
                &mut report,
            )?,
        }
    } else {
        report.converged = true;
    }
    graph.poses = poses;
    report.cost_final = cost;
    report.chi2_final = if cost_is_chi2 { cost } else { graph.chi2() };
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

struct IterationState<'a> {
    problem: &'a Problem,
    solver: &'a mut dyn SparseSolver,
    values: Vec<f64>,
    gradient: Vec<f64>,
}

impl IterationState<'_> {
    /// δ = −H⁻¹ g with the current values (damped by the caller if needed).
    fn solve(&mut self, values: &[f64]) -> Option<Vec<f64>> {
        let mut step: Vec<f64> = self.gradient.iter().map(|g| -g).collect();
        self.solver.factor_solve(values, &mut step).ok()?;
        step.iter().all(|v| v.is_finite()).then_some(step)
    }

    /// δ = −H'⁻¹ g with the current gradient and the last factorisation H'.
    fn solve_with_last_factor(&mut self) -> Option<Vec<f64>> {
        let mut step: Vec<f64> = self.gradient.iter().map(|g| -g).collect();
        self.solver.solve(&mut step);
        step.iter().all(|v| v.is_finite()).then_some(step)
    }
}

fn relative_decrease(old: f64, new: f64) -> f64 {
    (old - new) / old.abs().max(f64::MIN_POSITIVE)
}

impl OptimizerConfig {
    /// Whether going from cost `old` to `new` changes the cost by less than the tolerances
    /// (a decrease below either, or a rise: at noise level).
    fn negligible_change(&self, old: f64, new: f64) -> bool {
        relative_decrease(old, new).abs() < self.relative_tolerance
            || (old - new).abs() < self.absolute_tolerance
    }
}

/// Most step halvings per Gauss-Newton iteration.
const MAX_HALVINGS: usize = 8;

/// A cost below this fraction of the initial cost is at round-off level.
const ROUND_OFF: f64 = 1e-20;

/// The final-iteration shortcut of [`gauss_newton`] is tried only after a step that lowered
/// the cost by less than this fraction (the quadratic-convergence regime).
const REUSE_FACTOR_BELOW: f64 = 0.1;

/// The Gauss-Newton iteration at `poses` decided from the previous factorisation H' of the
/// normal equations, when it is the final one: the step δ = −H'⁻¹ g (g the current
/// gradient) is taken and convergence declared if both the model decrease −gᵀδ and the
/// actual decrease are below the tolerances. Near the optimum H' differs from the current
/// H by O(‖last step‖), so this is the test a full iteration would make, without its
/// factorisation. None: not (verifiably) converged, do a full iteration.
fn final_step_with_last_factor<G: PoseGroup>(
    graph: &PoseGraph<G>,
    config: &OptimizerConfig,
    state: &mut IterationState,
    poses: &[G::Pose],
    cost: f64,
) -> Option<(Vec<G::Pose>, f64)> {
    let step = state.solve_with_last_factor()?;
    let predicted: f64 = -step
        .iter()
        .zip(&state.gradient)
        .map(|(d, g)| d * g)
        .sum::<f64>();
    if !(predicted >= 0.0 && config.negligible_change(cost, cost - predicted)) {
        return None;
    }
    let candidate = apply_step::<G>(state.problem, poses, &step);
    let new_cost = state.problem.cost_at(graph, &candidate);
    (new_cost <= cost && config.negligible_change(cost, new_cost)).then_some((candidate, new_cost))
}

fn gauss_newton<G: PoseGroup>(
    graph: &PoseGraph<G>,
    config: &OptimizerConfig,
    state: &mut IterationState,
    poses: &mut Vec<G::Pose>,
    cost: &mut f64,
    report: &mut OptimizeReport,
) -> Result<()> {
    let mut last_decrease = f64::INFINITY;
    let initial_cost = *cost;
    while report.iterations < config.max_iterations {
        state
            .problem
            .build(graph, poses, &mut state.values, &mut state.gradient);
        if last_decrease < REUSE_FACTOR_BELOW {
            let last = final_step_with_last_factor(graph, config, state, poses, *cost);
            if let Some((candidate, new_cost)) = last {
                report.iterations += 1;
                *poses = candidate;
                *cost = new_cost;
                report.converged = true;
                break;
            }
        }
        let values = std::mem::take(&mut state.values);
        let step = state.solve(&values);
        state.values = values;
        report.iterations += 1;
        report.factorizations += 1;
        let Some(step) = step else {
            return Err(Error::msg(
                "Gauss-Newton: the normal equations are singular (is every pose connected to \
                 an anchored pose?); try --method lm",
            ));
        };
        // Backtracking: a full GN step that goes uphill (far from the optimum, or
        // ill-conditioned graphs) is halved a few times before giving up.
        let mut scale = 1.0;
        let mut best = None;
        let mut lowest_tried = f64::INFINITY;
        for _ in 0..MAX_HALVINGS {
            let scaled: Vec<f64> = step.iter().map(|v| v * scale).collect();
            let candidate = apply_step::<G>(state.problem, poses, &scaled);
            let new_cost = state.problem.cost_at(graph, &candidate);
            if new_cost <= *cost {
                best = Some((candidate, new_cost));
                break;
            }
            lowest_tried = lowest_tried.min(new_cost);
            scale *= 0.5;
        }
        let Some((candidate, new_cost)) = best else {
            // No descent along the GN direction: at a minimum if the rise is at noise level
            // or the cost is at round-off level (zero-residual optimum, where relative
            // changes are noise), else stalled (reported as not converged).
            report.converged =
                config.negligible_change(*cost, lowest_tried) || *cost <= ROUND_OFF * initial_cost;
            break;
        };
        let decrease = relative_decrease(*cost, new_cost);
        let negligible = config.negligible_change(*cost, new_cost);
        *poses = candidate;
        *cost = new_cost;
        if negligible {
            report.converged = true;
            break;
        }
        last_decrease = decrease;
    }
    Ok(())
}

fn levenberg_marquardt<G: PoseGroup>(
    graph: &PoseGraph<G>,
    config: &OptimizerConfig,
    state: &mut IterationState,
    poses: &mut Vec<G::Pose>,
    cost: &mut f64,
    report: &mut OptimizeReport,
) -> Result<()> {
    const LAMBDA_MAX: f64 = 1e12;
    let mut lambda = config.lm_initial_lambda;
    let mut rebuild = true;
    let mut damped = vec![0.0; state.values.len()];
    while report.iterations < config.max_iterations {
        if rebuild {
            state
                .problem
                .build(graph, poses, &mut state.values, &mut state.gradient);
            rebuild = false;
        }
        damped.copy_from_slice(&state.values);
        for &d in &state.problem.diagonal {
            damped[d] += lambda * state.values[d].max(1e-9);
        }
        let step = state.solve(&damped);
        report.iterations += 1;
        report.factorizations += 1;
        let accepted = step.and_then(|step| {
            let candidate = apply_step::<G>(state.problem, poses, &step);
            let new_cost = state.problem.cost_at(graph, &candidate);
            (new_cost <= *cost).then_some((candidate, new_cost))
        });
        match accepted {
            Some((candidate, new_cost)) => {
                let negligible = config.negligible_change(*cost, new_cost);
                *poses = candidate;
                *cost = new_cost;
                lambda = (lambda / 10.0).max(1e-12);
                rebuild = true;
                if negligible {
                    report.converged = true;
                    break;
                }
            }
            None => {
                lambda *= 10.0;
                if lambda > LAMBDA_MAX {
                    // No step lowers the cost any more: a (local) minimum.
                    report.converged = true;
                    break;
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Rigid2, Rigid3};
    use crate::graph::Kernel;
    use crate::graph::{Edge, Se2, Se3};

    /// A square loop with consistent measurements: the optimum has χ² = 0 and recovers the
    /// true poses from a perturbed start.
    fn square_graph() -> (PoseGraph<Se2>, Vec<Rigid2>) {
        let truth: Vec<Rigid2> = (0..4)
            .map(|k| {
                let a = k as f64 * std::f64::consts::FRAC_PI_2;
                Rigid2::from_xy_yaw(a.cos(), a.sin(), a + std::f64::consts::FRAC_PI_2)
            })
            .collect();
        let mut g = PoseGraph::<Se2>::new();
        g.poses = truth
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let noise = Rigid2::from_xy_yaw(0.1 * k as f64, -0.05 * k as f64, 0.1 * k as f64);
                if k == 0 { *p } else { p.compose(&noise) }
            })
            .collect();
        let info = Se2::information_identity();
        for k in 0..4 {
            let j = (k + 1) % 4;
            g.edges
                .push(Edge::new(k, j, truth[k].between(&truth[j]), info));
        }
        (g, truth)
    }

    #[test]
    fn gn_and_lm_recover_a_consistent_loop() {
        for method in [Method::GaussNewton, Method::LevenbergMarquardt] {
            for cost in [Cost::G2o, Cost::Sesync] {
                let (mut g, truth) = square_graph();
                let config = OptimizerConfig {
                    method,
                    cost,
                    ..OptimizerConfig::default()
                };
                let report = optimize(&mut g, &config).unwrap();
                assert!(report.chi2_final < 1e-12, "{method:?} {cost:?}: {report:?}");
                for (p, t) in g.poses.iter().zip(&truth) {
                    assert!((p.translation - t.translation).norm() < 1e-6);
                }
            }
        }
    }

    #[test]
    fn se3_chain_with_fixed_pose_keeps_anchor() {
        let truth: Vec<Rigid3> = (0..5)
            .map(|k| {
                let k = k as f64;
                Rigid3::from_translation_quaternion(
                    [k, 0.3 * k, 0.1 * k],
                    [0.05 * k, 0.0, 0.1 * k, 1.0],
                )
            })
            .collect();
        let mut g = PoseGraph::<Se3>::new();
        g.poses = truth
            .iter()
            .map(|p| {
                p.compose(&Rigid3::from_translation_quaternion(
                    [0.1, 0.0, -0.1],
                    [0.02, 0.01, 0.0, 1.0],
                ))
            })
            .collect();
        g.poses[2] = truth[2];
        g.fixed = vec![2];
        let info = Se3::information_identity();
        for k in 0..4 {
            g.edges
                .push(Edge::new(k, k + 1, truth[k].between(&truth[k + 1]), info));
        }
        g.edges
            .push(Edge::new(0, 4, truth[0].between(&truth[4]), info));
        let report = optimize(&mut g, &OptimizerConfig::default()).unwrap();
        assert!(report.converged && report.chi2_final < 1e-12, "{report:?}");
        assert_eq!(g.poses[2], truth[2]);
        for (p, t) in g.poses.iter().zip(&truth) {
            assert!((p.translation - t.translation).norm() < 1e-6);
        }
    }

    #[test]
    fn robust_kernel_resists_a_wrong_loop_closure() {
        // A straight 10-pose corridor (odometry exact) plus one wrong loop closure claiming
        // pose 9 sits on pose 0.
        let truth: Vec<Rigid2> = (0..10)
            .map(|k| Rigid2::from_xy_yaw(k as f64, 0.0, 0.0))
            .collect();
        let build = |kernel: Option<Kernel>| {
            let mut g = PoseGraph::<Se2>::new();
            g.poses = truth.clone();
            let info = Se2::information_from_fn(|r, c| if r == c { 100.0 } else { 0.0 });
            for k in 0..9 {
                g.edges
                    .push(Edge::new(k, k + 1, truth[k].between(&truth[k + 1]), info));
            }
            g.edges.push(Edge::new(0, 9, Rigid2::identity(), info));
            g.set_kernels(None, kernel);
            g
        };
        let mut plain = build(None);
        optimize(&mut plain, &OptimizerConfig::default()).unwrap();
        let mut robust = build(Some(Kernel::Cauchy { scale: 1.0 }));
        let config = OptimizerConfig {
            method: Method::LevenbergMarquardt,
            ..OptimizerConfig::default()
        };
        optimize(&mut robust, &config).unwrap();
        let end_plain = plain.poses[9].translation.x;
        let end_robust = robust.poses[9].translation.x;
        assert!(
            end_plain < 6.0,
            "least squares is bent by the outlier: {end_plain}"
        );
        assert!(
            (end_robust - 9.0).abs() < 0.05,
            "robust end pose at {end_robust}"
        );
    }

    #[test]
    fn indefinite_information_is_reported_with_edge_id() {
        let (mut g, _) = square_graph();
        g.edges[2].information[(0, 0)] = -1.0;
        let err = optimize(&mut g, &OptimizerConfig::default())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("2 (2->3)") && err.contains("positive definite"),
            "{err}"
        );
    }
}
