//! 2D pose graphs: SE(2) nodes, relative-pose edges, robust kernels, and their cost.
//!
//! The edge model is g2o's `EDGE_SE2` (Kümmerle et al., "g2o: A General Framework for
//! Graph Optimization", ICRA 2011). An edge `from -> to` measures `Z`, the pose of `to`
//! in the frame of `from`. With `X_i`, `X_j` the node poses, its error is
//!
//! ```text
//! e = t2v(Z^-1 (X_i^-1 X_j))          (dx, dy, dtheta), dtheta wrapped to [-pi, pi)
//!   = ( R_z^T (R_i^T (t_j - t_i) - t_z),  wrap(theta_j - theta_i - theta_z) )
//! ```
//!
//! and it costs `rho(e^T Omega e)`, `Omega` the edge's information matrix and `rho` its
//! robust kernel. [`PoseGraph::chi2`] is `sum e^T Omega e` (no factor 1/2, no kernel):
//! the number g2o and the `lidarslam optimize` command report.
//!
//! - [`optimizer`]: the optimizer (sparse normal equations, faer Cholesky), with its two
//!   step rules [`dogleg`] (the default) and [`levenberg_marquardt`].
//! - [`g2o`]: reading and writing g2o / TORO files.
//!
//! The graph keeps its invariants by construction (edges name existing nodes, information
//! matrices are symmetric positive definite), so the cost functions here cannot fail;
//! poses set through [`PoseGraph::nodes_mut`] are checked for finiteness by the optimizer.

pub mod dogleg;
pub mod g2o;
pub mod levenberg_marquardt;
pub mod optimizer;
mod sparse;

use std::collections::{BTreeSet, VecDeque};

use crate::error::{Error, Result};
use crate::geometry::{wrap_angle, Pose2};

pub use optimizer::{Damping, Method, OptimizeReport, Optimizer, OptimizerOptions, Termination};

/// A 3x3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// Robust kernel applied to the squared Mahalanobis norm `s = e^T Omega e` of an edge.
///
/// The optimizer uses it by iteratively reweighted least squares: each linearization
/// weighs the edge by `rho'(s)`.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Robust {
    /// `rho(s) = s`.
    #[default]
    None,
    /// `rho(s) = s` for `s <= delta^2`, else `2 delta sqrt(s) - delta^2` (g2o's Huber).
    Huber(f64),
    /// `rho(s) = c^2 ln(1 + s / c^2)`.
    Cauchy(f64),
}

impl Robust {
    /// The kernel's value `rho(s)` for `s >= 0`.
    pub fn rho(&self, s: f64) -> f64 {
        match *self {
            Robust::None => s,
            Robust::Huber(delta) => {
                if s <= delta * delta {
                    s
                } else {
                    2.0 * delta * s.sqrt() - delta * delta
                }
            }
            Robust::Cauchy(c) => {
                let c2 = c * c;
                c2 * (s / c2).ln_1p()
            }
        }
    }

    /// The IRLS weight `rho'(s)`, in `(0, 1]`.
    pub fn weight(&self, s: f64) -> f64 {
        match *self {
            Robust::None => 1.0,
            Robust::Huber(delta) => {
                if s <= delta * delta {
                    1.0
                } else {
                    delta / s.sqrt()
                }
            }
            Robust::Cauchy(c) => 1.0 / (1.0 + s / (c * c)),
        }
    }

    fn check(&self) -> Result<()> {
        match *self {
            Robust::None => Ok(()),
            Robust::Huber(p) | Robust::Cauchy(p) => {
                crate::error::positive("robust kernel parameter", p).map(|_| ())
            }
        }
    }
}

/// A relative-pose constraint between two nodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    pub from: usize,
    pub to: usize,
    /// Pose of `to` in the frame of `from`.
    pub measurement: Pose2,
    /// Information matrix (inverse covariance) of `(dx, dy, dtheta)`, symmetric positive definite.
    pub information: Mat3,
    pub kernel: Robust,
}

impl Edge {
    /// An edge with no robust kernel.
    pub fn new(from: usize, to: usize, measurement: Pose2, information: Mat3) -> Self {
        Edge {
            from,
            to,
            measurement,
            information,
            kernel: Robust::None,
        }
    }

    /// The same edge with another kernel.
    pub fn with_kernel(mut self, kernel: Robust) -> Self {
        self.kernel = kernel;
        self
    }
}

/// The error `e = t2v(Z^-1 (X_i^-1 X_j))` of an edge with measurement `z` between `xi` and `xj`.
pub fn edge_error(xi: &Pose2, xj: &Pose2, z: &Pose2) -> [f64; 3] {
    let (si, ci) = xi.theta.sin_cos();
    let (sz, cz) = z.theta.sin_cos();
    let (dx, dy) = (xj.x - xi.x, xj.y - xi.y);
    // r = R_i^T (t_j - t_i) - t_z, then e_t = R_z^T r.
    let rx = ci * dx + si * dy - z.x;
    let ry = -si * dx + ci * dy - z.y;
    [
        cz * rx + sz * ry,
        -sz * rx + cz * ry,
        wrap_angle(xj.theta - xi.theta - z.theta),
    ]
}

/// Jacobians `(de/dX_i, de/dX_j)` of [`edge_error`] for the additive update
/// `(x, y, theta) += delta` of each pose.
///
/// With `d = t_j - t_i` and `R'(theta) = dR/dtheta`:
/// `de_t/dt_i = -R_z^T R_i^T`, `de_t/dtheta_i = R_z^T R_i'^T d`, `de_t/dt_j = R_z^T R_i^T`,
/// `de_theta/dtheta_i = -1`, `de_theta/dtheta_j = 1`; the rest is zero.
pub fn edge_jacobians(xi: &Pose2, xj: &Pose2, z: &Pose2) -> (Mat3, Mat3) {
    let (si, ci) = xi.theta.sin_cos();
    let (sz, cz) = z.theta.sin_cos();
    let (dx, dy) = (xj.x - xi.x, xj.y - xi.y);
    // M = R_z^T R_i^T = R(-(theta_i + theta_z)).
    let (sm, cm) = (sz * ci + cz * si, cz * ci - sz * si);
    // g = R_i'^T d, then R_z^T g.
    let (gx, gy) = (-si * dx + ci * dy, -ci * dx - si * dy);
    let (hx, hy) = (cz * gx + sz * gy, -sz * gx + cz * gy);
    let a = [[-cm, -sm, hx], [sm, -cm, hy], [0.0, 0.0, -1.0]];
    let b = [[cm, sm, 0.0], [-sm, cm, 0.0], [0.0, 0.0, 1.0]];
    (a, b)
}

/// `e^T m e`.
pub(crate) fn quadratic_form(m: &Mat3, e: &[f64; 3]) -> f64 {
    let mut s = 0.0;
    for r in 0..3 {
        s += e[r] * (m[r][0] * e[0] + m[r][1] * e[1] + m[r][2] * e[2]);
    }
    s
}

/// Checks that `m` is finite, symmetric (to 1e-9 relative) and positive definite; returns it
/// exactly symmetrized.
pub(crate) fn check_information(m: &Mat3) -> std::result::Result<Mat3, String> {
    if m.iter().flatten().any(|v| !v.is_finite()) {
        return Err("information matrix has a non-finite entry".into());
    }
    let scale = m.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
    let mut s = *m;
    for r in 0..3 {
        for c in r + 1..3 {
            if (m[r][c] - m[c][r]).abs() > 1e-9 * scale {
                return Err(format!("information matrix is not symmetric ({r},{c})"));
            }
            let v = 0.5 * (m[r][c] + m[c][r]);
            s[r][c] = v;
            s[c][r] = v;
        }
    }
    // Cholesky pivots: all must be > 0 (leading principal minors positive).
    let d0 = s[0][0];
    let d1 = s[1][1] - s[0][1] * s[0][1] / d0;
    let l21 = (s[1][2] - s[0][1] * s[0][2] / d0) / d1;
    let d2 = s[2][2] - s[0][2] * s[0][2] / d0 - l21 * l21 * d1;
    if !(d0 > 0.0 && d1 > 0.0 && d2 > 0.0) {
        return Err("information matrix is not positive definite".into());
    }
    Ok(s)
}

/// A 2D pose graph: node poses, edges between them, and the nodes held fixed.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseGraph {
    nodes: Vec<Pose2>,
    edges: Vec<Edge>,
    fixed: BTreeSet<usize>,
}

impl Default for PoseGraph {
    fn default() -> Self {
        Self::new()
    }
}

impl PoseGraph {
    /// An empty graph. Node 0 is fixed by default (once it exists), which removes the gauge freedom.
    pub fn new() -> Self {
        PoseGraph {
            nodes: Vec::new(),
            edges: Vec::new(),
            fixed: BTreeSet::from([0]),
        }
    }

    /// Adds a node with its initial pose; returns its index.
    pub fn add_node(&mut self, pose: Pose2) -> Result<usize> {
        if !pose.is_finite() {
            return Err(Error::NonFinite { what: "node pose" });
        }
        self.nodes.push(pose);
        Ok(self.nodes.len() - 1)
    }

    /// Adds an edge after checking it (nodes exist, finite measurement, SPD information,
    /// valid kernel); returns its index. The information matrix is stored exactly symmetric.
    pub fn add_edge(&mut self, edge: Edge) -> Result<usize> {
        let n = self.nodes.len();
        if edge.from >= n || edge.to >= n {
            return Err(Error::InvalidParameter {
                name: "edge",
                reason: format!(
                    "edge {}->{} names a node outside 0..{n}",
                    edge.from, edge.to
                ),
            });
        }
        if !edge.measurement.is_finite() {
            return Err(Error::NonFinite {
                what: "edge measurement",
            });
        }
        let information =
            check_information(&edge.information).map_err(|reason| Error::InvalidParameter {
                name: "edge information",
                reason,
            })?;
        edge.kernel.check()?;
        self.edges.push(Edge {
            information,
            ..edge
        });
        Ok(self.edges.len() - 1)
    }

    pub fn nodes(&self) -> &[Pose2] {
        &self.nodes
    }

    /// The poses, to edit in place (e.g. a new initial guess). The optimizer rejects non-finite ones.
    pub fn nodes_mut(&mut self) -> &mut [Pose2] {
        &mut self.nodes
    }

    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// Sets the robust kernel of one edge.
    pub fn set_kernel(&mut self, edge: usize, kernel: Robust) -> Result<()> {
        kernel.check()?;
        let n = self.edges.len();
        let e = self
            .edges
            .get_mut(edge)
            .ok_or_else(|| Error::InvalidParameter {
                name: "edge",
                reason: format!("edge index {edge} outside 0..{n}"),
            })?;
        e.kernel = kernel;
        Ok(())
    }

    /// Sets the robust kernel of every edge.
    pub fn set_kernel_all(&mut self, kernel: Robust) -> Result<()> {
        kernel.check()?;
        self.edges.iter_mut().for_each(|e| e.kernel = kernel);
        Ok(())
    }

    /// Indices of the fixed nodes. Indices beyond the node count (only the default 0 of an
    /// empty graph) have no effect.
    pub fn fixed(&self) -> &BTreeSet<usize> {
        &self.fixed
    }

    pub fn is_fixed(&self, node: usize) -> bool {
        self.fixed.contains(&node)
    }

    /// Fixes (`true`) or frees (`false`) a node.
    pub fn set_fixed(&mut self, node: usize, fixed: bool) -> Result<()> {
        if node >= self.nodes.len() {
            return Err(Error::InvalidParameter {
                name: "fixed node",
                reason: format!("node {node} outside 0..{}", self.nodes.len()),
            });
        }
        if fixed {
            self.fixed.insert(node);
        } else {
            self.fixed.remove(&node);
        }
        Ok(())
    }

    /// Frees every node (the problem then has a gauge freedom that only the damping resolves).
    pub fn clear_fixed(&mut self) {
        self.fixed.clear();
    }

    /// The error vector of edge `k` at the current poses, `None` if there is no such edge.
    pub fn edge_error(&self, k: usize) -> Option<[f64; 3]> {
        let e = self.edges.get(k)?;
        Some(edge_error(
            &self.nodes[e.from],
            &self.nodes[e.to],
            &e.measurement,
        ))
    }

    /// Removes the edges for which `drop(edge, e^T Omega e)` holds (at the current
    /// poses); returns how many were removed. Later edges' indices shift down.
    pub fn remove_edges_where(&mut self, mut drop: impl FnMut(&Edge, f64) -> bool) -> usize {
        let nodes = &self.nodes;
        let before = self.edges.len();
        self.edges.retain(|e| {
            let err = edge_error(&nodes[e.from], &nodes[e.to], &e.measurement);
            !drop(e, quadratic_form(&e.information, &err))
        });
        before - self.edges.len()
    }

    /// `sum over edges of e^T Omega e`: no factor 1/2, robust kernels ignored.
    pub fn chi2(&self) -> f64 {
        self.edges
            .iter()
            .map(|e| quadratic_form(&e.information, &self.error_of(e)))
            .sum()
    }

    /// `sum over edges of rho(e^T Omega e)`: what the optimizer minimizes.
    pub fn robust_cost(&self) -> f64 {
        self.edges
            .iter()
            .map(|e| {
                e.kernel
                    .rho(quadratic_form(&e.information, &self.error_of(e)))
            })
            .sum()
    }

    fn error_of(&self, e: &Edge) -> [f64; 3] {
        edge_error(&self.nodes[e.from], &self.nodes[e.to], &e.measurement)
    }

    /// Checks that every pose is finite (the other invariants hold by construction).
    pub fn validate(&self) -> Result<()> {
        if self.nodes.iter().all(Pose2::is_finite) {
            Ok(())
        } else {
            Err(Error::NonFinite { what: "node pose" })
        }
    }

    /// Replaces every pose by one composed from the edges, ignoring the current poses:
    ///
    /// 1. node 0 sits at the identity (or keeps its pose if it is fixed);
    /// 2. the chain: for k = 0, 1, ..., the first edge between k and k+1 (either direction)
    ///    places node k+1 from node k, while the chain is unbroken;
    /// 3. every node not yet placed is reached by a breadth-first spanning tree over all
    ///    edges (in edge order) from the placed nodes;
    /// 4. a component with no placed node starts at the identity at its lowest index.
    pub fn initialize_from_edges(&mut self) {
        let n = self.nodes.len();
        if n == 0 {
            return;
        }
        let mut placed = vec![false; n];
        let mut pose = vec![Pose2::IDENTITY; n];
        if self.fixed.contains(&0) {
            pose[0] = self.nodes[0];
        }
        placed[0] = true;
        // Adjacency: for each node, (edge index) in edge order.
        let mut adjacency: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (k, e) in self.edges.iter().enumerate() {
            adjacency[e.from].push(k);
            if e.to != e.from {
                adjacency[e.to].push(k);
            }
        }
        // Step 2: the chain.
        for k in 0..n - 1 {
            if !placed[k] {
                break;
            }
            let Some(next) = adjacency[k]
                .iter()
                .find_map(|&ei| self.relative(ei, k, k + 1))
            else {
                break;
            };
            pose[k + 1] = pose[k].compose(&next);
            placed[k + 1] = true;
        }
        // Steps 3 and 4: BFS from everything placed, then from new roots.
        let mut queue: VecDeque<usize> = (0..n).filter(|&i| placed[i]).collect();
        let mut next_root = 0;
        loop {
            while let Some(i) = queue.pop_front() {
                for &ei in &adjacency[i] {
                    let e = &self.edges[ei];
                    let j = if e.from == i { e.to } else { e.from };
                    if placed[j] {
                        continue;
                    }
                    if let Some(rel) = self.relative(ei, i, j) {
                        pose[j] = pose[i].compose(&rel);
                        placed[j] = true;
                        queue.push_back(j);
                    }
                }
            }
            while next_root < n && placed[next_root] {
                next_root += 1;
            }
            if next_root == n {
                break;
            }
            placed[next_root] = true;
            queue.push_back(next_root);
        }
        self.nodes = pose;
    }

    /// The pose of `b` in the frame of `a` according to edge `ei`, if it joins them.
    fn relative(&self, ei: usize, a: usize, b: usize) -> Option<Pose2> {
        let e = &self.edges[ei];
        if e.from == a && e.to == b {
            Some(e.measurement)
        } else if e.from == b && e.to == a {
            Some(e.measurement.inverse())
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests;
