//! g2o files: `VERTEX_SE2`, `EDGE_SE2`, `VERTEX_SE3:QUAT`, `EDGE_SE3:QUAT`, `FIX`.
//!
//! Information matrices are stored as their upper triangle, row-major. Files with edges but no
//! vertices get their initial guess by composing the odometry chain (edges in file order).
//! Every problem is reported as `FILE: line N: what`.

use crate::error::{Error, Result};
use crate::graph::{Edge, PoseGraph, PoseGroup, Se2, Se3};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// A graph read from a g2o file, with the file's vertex ids (`ids[k]` is pose k's id; ids are
/// sorted ascending).
#[derive(Clone, Debug, PartialEq)]
pub struct G2oGraph<G: PoseGroup> {
    pub graph: PoseGraph<G>,
    pub ids: Vec<i64>,
    /// Whether the file had vertex lines (else the initial guess is the odometry chain).
    pub had_vertices: bool,
}

/// A g2o file of either dimension.
#[derive(Clone, Debug, PartialEq)]
pub enum AnyG2o {
    Se2(G2oGraph<Se2>),
    Se3(G2oGraph<Se3>),
}

/// Reads a file whose dimension is told by its first vertex or edge tag.
pub fn read_g2o_any(path: &Path) -> Result<AnyG2o> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
    parse_g2o_any(path, &text)
}

/// [`read_g2o_any`] on text already in memory (`path` only names the file in errors).
pub fn parse_g2o_any(path: &Path, text: &str) -> Result<AnyG2o> {
    for line in text.lines() {
        match line.split_whitespace().next() {
            Some("VERTEX_SE2" | "EDGE_SE2") => {
                return parse_g2o::<Se2>(path, text).map(AnyG2o::Se2);
            }
            Some("VERTEX_SE3:QUAT" | "EDGE_SE3:QUAT") => {
                return parse_g2o::<Se3>(path, text).map(AnyG2o::Se3);
            }
            _ => {}
        }
    }
    // No vertex or edge at all: a file of other lines is not a pose graph (saying which
    // tags a 2D graph knows would hide that 3D ones are read too); an empty one is reported
    // by the parser.
    let first_line = text.lines().enumerate().find(|(_, l)| {
        let t = l.trim();
        !t.is_empty() && !t.starts_with('#')
    });
    if let Some((k, line)) = first_line {
        let tag = line.split_whitespace().next().unwrap_or("");
        return Err(Error::file(
            path,
            format!(
                "not a g2o pose graph: no VERTEX_SE2, EDGE_SE2, VERTEX_SE3:QUAT or \
                 EDGE_SE3:QUAT line (line {}: tag {tag:?})",
                k + 1
            ),
        ));
    }
    parse_g2o::<Se2>(path, text).map(AnyG2o::Se2)
}

/// Reads a g2o file of group G.
pub fn read_g2o<G: PoseGroup>(path: &Path) -> Result<G2oGraph<G>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
    parse_g2o::<G>(path, &text)
}

struct RawEdge<G: PoseGroup> {
    line: usize,
    from: i64,
    to: i64,
    measurement: G::Pose,
    information: G::Information,
}

/// Parses g2o text (`path` only names the file in errors).
pub fn parse_g2o<G: PoseGroup>(path: &Path, text: &str) -> Result<G2oGraph<G>> {
    let info_fields = G::DOF * (G::DOF + 1) / 2;
    let mut vertices: BTreeMap<i64, (usize, G::Pose)> = BTreeMap::new();
    let mut raw_edges: Vec<RawEdge<G>> = Vec::new();
    let mut fixed_ids: Vec<(usize, i64)> = Vec::new();
    let bad = |line: usize, msg: String| Error::file(path, format!("line {line}: {msg}"));
    for (k, line) in text.lines().enumerate() {
        let line_no = k + 1;
        let mut tokens = line.split_whitespace();
        let Some(tag) = tokens.next() else { continue };
        if tag.starts_with('#') {
            continue;
        }
        let rest: Vec<&str> = tokens.collect();
        if tag == G::VERTEX_TAG {
            let (id, fields) = parse_fields(&rest, 1, G::POSE_FIELDS)
                .and_then(|(id, f)| check_quaternion(&f).map(|()| (id, f)))
                .map_err(|m| bad(line_no, format!("{tag}: {m}")))?;
            if vertices
                .insert(id[0], (line_no, G::pose_from_fields(&fields)))
                .is_some()
            {
                return Err(bad(
                    line_no,
                    format!("{tag}: vertex {} defined twice", id[0]),
                ));
            }
        } else if tag == G::EDGE_TAG {
            let (ids, fields) = parse_fields(&rest, 2, G::POSE_FIELDS + info_fields)
                .and_then(|(ids, f)| check_quaternion(&f[..G::POSE_FIELDS]).map(|()| (ids, f)))
                .map_err(|m| bad(line_no, format!("{tag}: {m}")))?;
            let information = information_from_upper::<G>(&fields[G::POSE_FIELDS..]);
            if G::information_sqrt(&information).is_none() {
                return Err(bad(
                    line_no,
                    format!(
                        "{tag} {} {}: information matrix is not symmetric positive definite",
                        ids[0], ids[1]
                    ),
                ));
            }
            if ids[0] == ids[1] {
                return Err(bad(
                    line_no,
                    format!("{tag}: edge from vertex {} to itself", ids[0]),
                ));
            }
            raw_edges.push(RawEdge {
                line: line_no,
                from: ids[0],
                to: ids[1],
                measurement: G::pose_from_fields(&fields[..G::POSE_FIELDS]),
                information,
            });
        } else if tag == "FIX" {
            if rest.is_empty() {
                return Err(bad(line_no, "FIX without a vertex id".into()));
            }
            for t in &rest {
                let id = t
                    .parse::<i64>()
                    .map_err(|_| bad(line_no, format!("FIX: bad vertex id {t:?}")))?;
                fixed_ids.push((line_no, id));
            }
        } else {
            return Err(bad(
                line_no,
                format!(
                    "unknown tag {tag:?} (a {} pose graph has {}, {} and FIX lines)",
                    if G::DOF == 3 { "2D" } else { "3D" },
                    G::VERTEX_TAG,
                    G::EDGE_TAG
                ),
            ));
        }
    }
    if vertices.is_empty() && raw_edges.is_empty() {
        return Err(Error::file(
            path,
            format!("no {} or {} lines", G::VERTEX_TAG, G::EDGE_TAG),
        ));
    }
    let had_vertices = !vertices.is_empty();
    if !had_vertices {
        // Vertex ids come from the edges; poses from the odometry chain below.
        for e in &raw_edges {
            for id in [e.from, e.to] {
                vertices.entry(id).or_insert((e.line, G::identity()));
            }
        }
    }
    let ids: Vec<i64> = vertices.keys().copied().collect();
    let index_of = |id: i64| ids.binary_search(&id).ok();
    let mut graph = PoseGraph::<G>::new();
    graph.poses = vertices.values().map(|(_, p)| *p).collect();
    for e in &raw_edges {
        let (Some(from), Some(to)) = (index_of(e.from), index_of(e.to)) else {
            let missing = if index_of(e.from).is_none() {
                e.from
            } else {
                e.to
            };
            return Err(bad(
                e.line,
                format!(
                    "{} {} {}: vertex {missing} does not exist",
                    G::EDGE_TAG,
                    e.from,
                    e.to
                ),
            ));
        };
        graph
            .edges
            .push(Edge::new(from, to, e.measurement, e.information));
    }
    for (line, id) in fixed_ids {
        let idx =
            index_of(id).ok_or_else(|| bad(line, format!("FIX: vertex {id} does not exist")))?;
        graph.fixed.push(idx);
    }
    graph.fixed.sort_unstable();
    graph.fixed.dedup();
    if !had_vertices {
        compose_odometry_chain(&mut graph).map_err(|e| Error::file(path, e))?;
    }
    Ok(G2oGraph {
        graph,
        ids,
        had_vertices,
    })
}

/// `n_ids` integer ids, then exactly `n_values` finite numbers.
fn parse_fields(
    tokens: &[&str],
    n_ids: usize,
    n_values: usize,
) -> std::result::Result<(Vec<i64>, Vec<f64>), String> {
    if tokens.len() != n_ids + n_values {
        return Err(format!(
            "expected {} fields, found {}",
            n_ids + n_values,
            tokens.len()
        ));
    }
    let ids = tokens[..n_ids]
        .iter()
        .map(|t| t.parse::<i64>().map_err(|_| format!("bad vertex id {t:?}")))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let values = tokens[n_ids..]
        .iter()
        .map(|t| match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(format!("non-finite value {t:?}")),
            Err(_) => Err(format!("bad number {t:?}")),
        })
        .collect::<std::result::Result<Vec<_>, _>>()?;
    Ok((ids, values))
}

/// A 7-field (SE(3)) pose's quaternion `qx qy qz qw` must be normalisable: a zero (or
/// overflowing) one would give a NaN rotation.
fn check_quaternion(pose_fields: &[f64]) -> std::result::Result<(), String> {
    let [.., qx, qy, qz, qw] = pose_fields else {
        return Ok(());
    };
    if pose_fields.len() != 7 {
        return Ok(());
    }
    let norm = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
    if norm.is_finite() && norm > 1e-9 {
        Ok(())
    } else {
        Err(format!(
            "quaternion ({qx}, {qy}, {qz}, {qw}) has norm {norm}, cannot be normalised"
        ))
    }
}

fn information_from_upper<G: PoseGroup>(upper: &[f64]) -> G::Information {
    G::information_from_fn(|r, c| upper[upper_offset(G::DOF, r.min(c), r.max(c))])
}

/// Offset of entry (r, c), r ≤ c, in the row-major upper triangle of an n×n matrix:
/// rows 0..r hold n + (n−1) + ... + (n−r+1) entries.
fn upper_offset(n: usize, r: usize, c: usize) -> usize {
    r * n - r * r.saturating_sub(1) / 2 + (c - r)
}

/// Initial guess from the odometry chain: edges in file order propagate known poses
/// (x_to = x_from · z, or x_from = x_to · z⁻¹), starting from the smallest id at the
/// identity, repeated until nothing changes.
pub fn compose_odometry_chain<G: PoseGroup>(graph: &mut PoseGraph<G>) -> Result<()> {
    let n = graph.poses.len();
    if n == 0 {
        return Ok(());
    }
    let mut known = vec![false; n];
    for &f in &graph.fixed {
        known[f] = true;
    }
    if !known.iter().any(|k| *k) {
        graph.poses[0] = G::identity();
        known[0] = true;
    }
    loop {
        let mut changed = false;
        for e in &graph.edges {
            match (known[e.from], known[e.to]) {
                (true, false) => {
                    graph.poses[e.to] = G::compose(&graph.poses[e.from], &e.measurement);
                    known[e.to] = true;
                    changed = true;
                }
                (false, true) => {
                    graph.poses[e.from] =
                        G::compose(&graph.poses[e.to], &G::inverse(&e.measurement));
                    known[e.from] = true;
                    changed = true;
                }
                _ => {}
            }
        }
        if !changed {
            break;
        }
    }
    if let Some(k) = known.iter().position(|k| !k) {
        return Err(Error::msg(format!(
            "pose {k} is not connected to the first pose by any chain of edges"
        )));
    }
    Ok(())
}

/// Writes `graph` as g2o text (vertex ids `ids`, or 0..n when None), atomically. Numbers are
/// printed with Rust's shortest round-trip format (translations and information entries read
/// back bit for bit; rotations go through an angle or a quaternion, exact to ~1e-16).
pub fn write_g2o<G: PoseGroup>(
    path: &Path,
    graph: &PoseGraph<G>,
    ids: Option<&[i64]>,
) -> Result<()> {
    let text = format_g2o(graph, ids).map_err(|e| Error::file(path, e))?;
    crate::base::atomic::write_file(path, text.as_bytes())
}

/// The g2o text of `graph` (see [`write_g2o`]).
pub fn format_g2o<G: PoseGroup>(graph: &PoseGraph<G>, ids: Option<&[i64]>) -> Result<String> {
    if let Some(ids) = ids
        && ids.len() != graph.poses.len()
    {
        return Err(Error::msg(format!(
            "{} ids for {} poses",
            ids.len(),
            graph.poses.len()
        )));
    }
    let id = |k: usize| ids.map_or(k as i64, |ids| ids[k]);
    let mut out = String::new();
    for (k, pose) in graph.poses.iter().enumerate() {
        let _ = write!(out, "{} {}", G::VERTEX_TAG, id(k));
        for v in G::pose_to_fields(pose) {
            let _ = write!(out, " {v}");
        }
        out.push('\n');
    }
    for &f in &graph.fixed {
        let _ = writeln!(out, "FIX {}", id(f));
    }
    for e in &graph.edges {
        let _ = write!(out, "{} {} {}", G::EDGE_TAG, id(e.from), id(e.to));
        for v in G::pose_to_fields(&e.measurement) {
            let _ = write!(out, " {v}");
        }
        for r in 0..G::DOF {
            for c in r..G::DOF {
                let _ = write!(out, " {}", G::information_entry(&e.information, r, c));
            }
        }
        out.push('\n');
    }
    Ok(out)
}
