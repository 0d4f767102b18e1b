//! Chordal initialisation (Carlone et al. 2015; Martinec & Pajdla 2007): an initial guess that
//! does not depend on the file's, so the optimiser can escape bad starts (torus3D).
//!
//! 1. Rotations: relax Rᵢ ∈ SO(D) to any D×D matrix and minimise Σ κ‖Rⱼ − Rᵢ R̃ᵢⱼ‖²_F, a linear
//!    least-squares problem (each row of R separately, all rows sharing one normal matrix),
//!    then project each Rᵢ back onto SO(D).
//! 2. Translations: with the rotations fixed, minimise Σ τ‖tⱼ − tᵢ − Rᵢ t̃ᵢⱼ‖², also linear.
//!
//! κ and τ are SE-Sync's weights, so this is the chordal relaxation of SE-Sync's objective.
//! Anchored poses keep their current rotation and translation.

// Index loops over small dense blocks read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

use crate::error::{Error, Result};
use crate::geometry::Rigid;
use crate::geometry::project_to_rotation;
use crate::graph::linear::{LinearSolverKind, VariableNumbering, number_variables};
use crate::graph::solver::SparseSolver;
use crate::graph::sparse::BlockPattern;
use crate::graph::{PoseGraph, PoseGroup};
use nalgebra::{SMatrix, SVector};

/// Replaces the free poses of `graph` by the chordal estimate.
/// The groups chordal initialisation is defined for (SE(2), SE(3)): lets code generic over the
/// group call [`initialize`] without naming the dimension.
pub trait Chordal: PoseGroup {
    fn chordal_initialize(graph: &mut PoseGraph<Self>) -> Result<()>;
}

impl Chordal for crate::graph::Se2 {
    fn chordal_initialize(graph: &mut PoseGraph<Self>) -> Result<()> {
        initialize::<Self, 2>(graph)
    }
}

impl Chordal for crate::graph::Se3 {
    fn chordal_initialize(graph: &mut PoseGraph<Self>) -> Result<()> {
        initialize::<Self, 3>(graph)
    }
}

pub fn initialize<G: PoseGroup<Pose = Rigid<D>>, const D: usize>(
    graph: &mut PoseGraph<G>,
) -> Result<()> {
    graph.validate()?;
    let anchors = graph.anchors();
    let kind = LinearSolverKind::default();
    let VariableNumbering {
        var_of_pose,
        pairs,
        n_vars,
    } = number_variables(
        kind,
        graph.poses.len(),
        &anchors,
        graph.edges.iter().map(|e| (e.from, e.to)),
    )?;
    if n_vars == 0 {
        return Ok(());
    }
    let pattern = BlockPattern::with_triangle(D, n_vars, &pairs, kind.triangle());
    let mut solver = kind.make()?;
    solver.analyse(&pattern)?;
    let weights: Vec<(f64, f64)> = graph
        .edges
        .iter()
        .map(|e| G::sesync_weights(&e.information))
        .collect();

    // 1. Rotations, one right-hand side per row of R.
    let mut values = vec![0.0; pattern.nnz()];
    let mut rhs = vec![vec![0.0; n_vars * D]; D];
    for (e, &(kappa, _)) in graph.edges.iter().zip(&weights) {
        let z_rot = e.measurement.rotation;
        let (vi, vj) = (var_of_pose[e.from], var_of_pose[e.to]);
        // Residual per row k: v_j − R̃ᵀ v_i with v = (row k of R)ᵀ.
        if let Some(vi) = vi {
            add_scaled_identity(&pattern, &mut values, vi, kappa);
            if vj.is_none() {
                let r_to = graph.poses[e.to].rotation;
                for (k, b) in rhs.iter_mut().enumerate() {
                    let v_fixed: SVector<f64, D> = r_to.row(k).transpose();
                    let add = z_rot * v_fixed * kappa;
                    add_vector(b, vi, add.as_slice());
                }
            }
        }
        if let Some(vj) = vj {
            add_scaled_identity(&pattern, &mut values, vj, kappa);
            if vi.is_none() {
                let r_from = graph.poses[e.from].rotation;
                for (k, b) in rhs.iter_mut().enumerate() {
                    let v_fixed: SVector<f64, D> = r_from.row(k).transpose();
                    let add = z_rot.transpose() * v_fixed * kappa;
                    add_vector(b, vj, add.as_slice());
                }
            }
        }
        if let (Some(vi), Some(vj)) = (vi, vj) {
            add_off_diagonal(&pattern, &mut values, vi, vj, &(-z_rot * kappa));
        }
    }
    factor(solver.as_mut(), &values)?;
    let mut rotations = vec![SMatrix::<f64, D, D>::zeros(); n_vars];
    for (k, b) in rhs.iter_mut().enumerate() {
        solver.solve(b);
        for (v, rot) in rotations.iter_mut().enumerate() {
            for c in 0..D {
                rot[(k, c)] = b[v * D + c];
            }
        }
    }
    for (pose, var) in graph.poses.iter_mut().zip(&var_of_pose) {
        if let Some(v) = var {
            pose.rotation = project_to_rotation(&rotations[*v]);
        }
    }

    // 2. Translations with the rotations fixed: r = t_j − t_i − R_i t̃.
    values.fill(0.0);
    let mut b = vec![0.0; n_vars * D];
    for (e, &(_, tau)) in graph.edges.iter().zip(&weights) {
        let (vi, vj) = (var_of_pose[e.from], var_of_pose[e.to]);
        let mut r0 = -(graph.poses[e.from].rotation * e.measurement.translation);
        if vj.is_none() {
            r0 += graph.poses[e.to].translation;
        }
        if vi.is_none() {
            r0 -= graph.poses[e.from].translation;
        }
        if let Some(vi) = vi {
            add_scaled_identity(&pattern, &mut values, vi, tau);
            add_vector(&mut b, vi, (r0 * tau).as_slice());
        }
        if let Some(vj) = vj {
            add_scaled_identity(&pattern, &mut values, vj, tau);
            add_vector(&mut b, vj, (-r0 * tau).as_slice());
        }
        if let (Some(vi), Some(vj)) = (vi, vj) {
            let m = -SMatrix::<f64, D, D>::identity() * tau;
            add_off_diagonal(&pattern, &mut values, vi, vj, &m);
        }
    }
    factor(solver.as_mut(), &values)?;
    solver.solve(&mut b);
    for (pose, var) in graph.poses.iter_mut().zip(&var_of_pose) {
        if let Some(v) = var {
            pose.translation = SVector::<f64, D>::from_column_slice(&b[v * D..(v + 1) * D]);
        }
    }
    Ok(())
}

fn factor(solver: &mut dyn SparseSolver, values: &[f64]) -> Result<()> {
    solver.factor(values).map_err(|_| {
        Error::msg(
            "chordal initialisation: the linear system is singular (is every pose connected to \
             an anchored pose?)",
        )
    })
}

fn add_scaled_identity(pattern: &BlockPattern, values: &mut [f64], var: usize, w: f64) {
    if let Some(slot) = pattern.slot(var, var) {
        for c in 0..pattern.block {
            values[pattern.value_index(slot, c, c)] += w;
        }
    }
}

fn add_vector(b: &mut [f64], var: usize, v: &[f64]) {
    let d = v.len();
    for (dst, src) in b[var * d..(var + 1) * d].iter_mut().zip(v) {
        *dst += src;
    }
}

/// Adds H[vi, vj] = m (column-major nalgebra block).
fn add_off_diagonal<const D: usize>(
    pattern: &BlockPattern,
    values: &mut [f64],
    vi: usize,
    vj: usize,
    m: &SMatrix<f64, D, D>,
) {
    // add_block wants row-major; nalgebra's slice is column-major, i.e. mᵀ = H[vj, vi]
    // row-major.
    if let Some(slot) = pattern.slot(vj, vi) {
        pattern.add_block(values, slot, m.as_slice(), D);
    }
}

#[cfg(test)]
mod tests {
    use super::Chordal;
    use crate::geometry::{Rigid2, Rigid3};
    use crate::graph::{Edge, PoseGraph, PoseGroup, Se2, Se3};

    #[test]
    fn chordal_recovers_noise_free_graphs_from_identity_start() {
        // Noise-free loop in 2D: the chordal estimate is exact whatever the start.
        let truth: Vec<Rigid2> = (0..8)
            .map(|k| {
                let a = k as f64 * std::f64::consts::FRAC_PI_4;
                Rigid2::from_xy_yaw(3.0 * a.cos(), 3.0 * a.sin(), a + 1.0)
            })
            .collect();
        let mut g = PoseGraph::<Se2>::new();
        g.poses = vec![Rigid2::identity(); 8];
        g.poses[0] = truth[0];
        for k in 0..8 {
            let j = (k + 1) % 8;
            g.edges.push(Edge::new(
                k,
                j,
                truth[k].between(&truth[j]),
                Se2::information_identity(),
            ));
        }
        <Se2 as Chordal>::chordal_initialize(&mut g).unwrap();
        for (p, t) in g.poses.iter().zip(&truth) {
            assert!((p.translation - t.translation).norm() < 1e-9);
            assert!((p.rotation - t.rotation).norm() < 1e-9);
        }

        let truth3: Vec<Rigid3> = (0..6)
            .map(|k| {
                let k = k as f64;
                Rigid3::from_translation_quaternion(
                    [k, k * k * 0.1, -k],
                    [0.3 * k, -0.2, 0.1 * k, 1.0],
                )
            })
            .collect();
        let mut g3 = PoseGraph::<Se3>::new();
        g3.poses = vec![Rigid3::identity(); 6];
        g3.poses[0] = truth3[0];
        for k in 0..5 {
            g3.edges.push(Edge::new(
                k,
                k + 1,
                truth3[k].between(&truth3[k + 1]),
                Se3::information_identity(),
            ));
        }
        g3.edges.push(Edge::new(
            5,
            0,
            truth3[5].between(&truth3[0]),
            Se3::information_identity(),
        ));
        <Se3 as Chordal>::chordal_initialize(&mut g3).unwrap();
        for (p, t) in g3.poses.iter().zip(&truth3) {
            assert!((p.translation - t.translation).norm() < 1e-9);
            assert!((p.rotation - t.rotation).norm() < 1e-9);
        }
    }
}
