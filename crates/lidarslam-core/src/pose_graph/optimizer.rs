//! The pose-graph optimizer: options, diagnostics, the structure cache, and what its two
//! methods share (linearization, cost, the update `x [+] delta`).
//!
//! The cost is `F(x) = sum_k rho_k(e_k^T Omega_k e_k)` (no factor 1/2). Both methods work on
//! the same local model, from one linearization:
//!
//! - `H = sum_k w_k J_k^T Omega_k J_k`, `g = sum_k w_k J_k^T Omega_k e_k`, `w_k = rho_k'(s_k)`
//!   (IRLS), `J_k = [de/dX_i, de/dX_j]` (analytic, see [`super::edge_jacobians`]); fixed
//!   nodes are left out of the system;
//! - the model `F(x [+] h) ~ F(x) + 2 g^T h + h^T H h`, so a step's predicted decrease is
//!   `-(2 g^T h + h^T H h)` and its gain ratio `rho` the actual decrease over that;
//! - `x [+] h` is additive on x, y, theta, theta wrapped (g2o's SE2 update);
//! - a scaling `D = diag(H)` clamped to `[1e-6, 1e32]` (Marquardt, the default) or `D = I`.
//!
//! [`Method::Dogleg`] (the default, [`super::dogleg`]) factorizes `H` once per linearization
//! and takes Powell's dogleg step in a trust region; [`Method::LevenbergMarquardt`]
//! ([`super::levenberg_marquardt`]) solves `(H + lambda D) delta = -g` for every damping it
//! tries. BENCHMARKS.md ("Pose-graph optimizer") compares them on the public graphs.
//!
//! Everything runs sequentially in a fixed order (faer with `Par::Seq`, no rayon), so the
//! same input gives bitwise the same output on a given machine. (faer picks its SIMD kernels
//! for the CPU at run time, so another CPU may differ in the last bits.)
//!
//! # Re-optimization
//!
//! An [`Optimizer`] keeps, between calls, everything that depends only on the structure of
//! the graph (node count, fixed set, edge endpoints in order): the block pattern of `H` and
//! each edge's offsets into it, the AMD ordering and symbolic Cholesky factorization, and the
//! numeric and scratch buffers. Within one call the structure never changes, so the symbolic
//! factorization is computed at most once per call; a later call on a graph of the same
//! structure (new measurements or poses, e.g. after changing kernels or re-running from a new
//! guess) reuses it ([`OptimizeReport::reused_symbolic`]). When nodes or edges were added,
//! the pattern and symbolic factorization are rebuilt (a few milliseconds for thousands of
//! nodes); the numeric work then starts from the current poses, which after an earlier solve
//! are a warm start, so few iterations are needed.

use std::time::Instant;

use super::sparse::BlockSystem;
use super::{edge_error, edge_jacobians, quadratic_form, Mat3, PoseGraph};
use crate::error::{Error, Result};
use crate::geometry::{wrap_angle, Pose2};

/// How a step is chosen from the local model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Method {
    /// Powell's dogleg in a trust region (Madsen, Nielsen & Tingleff 2004, Algorithm 3.21):
    /// one factorization per linearization, rejected steps re-chosen without a new one.
    #[default]
    Dogleg,
    /// Levenberg–Marquardt with Nielsen's damping (the same text, Algorithm 3.16).
    LevenbergMarquardt,
}

/// Options of [`Optimizer`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OptimizerOptions {
    /// The step rule.
    pub method: Method,
    /// Maximum number of Cholesky factorizations: one per linearization with
    /// [`Method::Dogleg`] (more where `H` must be regularized to factorize), one per
    /// damping tried with [`Method::LevenbergMarquardt`]. The dogleg's rejected steps
    /// cost a cost evaluation each, no factorization ([`OptimizeReport::tried`]).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub relative_cost_tolerance: f64,
    /// Stop when `|delta|_inf <= step_tolerance * (|x|_inf + step_tolerance)`.
    pub step_tolerance: f64,
    /// The scaling `D`: what `lambda` multiplies (Levenberg–Marquardt), the norm
    /// `|D^1/2 h|` the trust region bounds (dogleg).
    pub damping: Damping,
    /// Levenberg–Marquardt's initial damping: `lambda_0 = tau * max diag(H)`
    /// ([`Damping::Identity`]) or `tau` ([`Damping::Diagonal`], whose scaled system has a
    /// unit diagonal).
    pub tau: f64,
    /// Give up (not converged) when the damping exceeds this: Levenberg–Marquardt's
    /// `lambda`, or the regularization the dogleg adds to a singular `H`.
    pub max_lambda: f64,
}

impl Default for OptimizerOptions {
    fn default() -> Self {
        OptimizerOptions {
            method: Method::default(),
            max_iterations: 100,
            relative_cost_tolerance: 1e-9,
            step_tolerance: 1e-10,
            damping: Damping::Diagonal,
            tau: 1e-5,
            max_lambda: 1e32,
        }
    }
}

impl OptimizerOptions {
    /// The defaults, with at most `max_iterations` iterations.
    pub fn with_iterations(max_iterations: usize) -> OptimizerOptions {
        OptimizerOptions {
            max_iterations,
            ..OptimizerOptions::default()
        }
    }

    pub fn validate(&self) -> Result<()> {
        crate::error::non_negative("relative_cost_tolerance", self.relative_cost_tolerance)?;
        crate::error::non_negative("step_tolerance", self.step_tolerance)?;
        crate::error::positive("tau", self.tau)?;
        crate::error::positive("max_lambda", self.max_lambda)?;
        Ok(())
    }
}

/// The scaling matrix `D` (see [`OptimizerOptions::damping`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Damping {
    /// `D = I` (Levenberg; g2o's choice).
    Identity,
    /// `D = diag(H)`, each entry clamped to `[1e-6, 1e32]` (Marquardt; Ceres' choice): invariant
    /// to the units of x, y and theta, much faster when information matrices are anisotropic.
    #[default]
    Diagonal,
}

/// Why the optimizer stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Termination {
    /// An accepted step lowered the cost by less than `relative_cost_tolerance`.
    RelativeCostDecrease,
    /// The step became smaller than `step_tolerance`.
    SmallStep,
    /// The cost is exactly zero.
    ZeroCost,
    /// No free node or no edge: nothing to optimize.
    NothingToOptimize,
    /// `max_iterations` factorizations were done.
    MaxIterations,
    /// The damping exceeded `max_lambda` without an acceptable step (Levenberg–Marquardt),
    /// or `H + mu D` did not factorize for any `mu <= max_lambda` (dogleg).
    DampingOverflow,
}

/// Diagnostics of one optimization.
#[derive(Clone, Debug, PartialEq)]
pub struct OptimizeReport {
    /// `sum e^T Omega e` before and after.
    pub initial_chi2: f64,
    pub final_chi2: f64,
    /// `sum rho(e^T Omega e)` (the minimized cost) before and after.
    pub initial_cost: f64,
    pub final_cost: f64,
    /// Cholesky factorizations (see [`OptimizerOptions::max_iterations`]).
    pub iterations: usize,
    /// Steps whose cost was evaluated, accepted or rejected.
    pub tried: usize,
    /// Accepted steps.
    pub accepted: usize,
    pub converged: bool,
    pub termination: Termination,
    /// Was the symbolic factorization of an earlier call reused?
    pub reused_symbolic: bool,
    pub seconds: f64,
}

/// The optimizer; keeps its structure cache between calls (see the module docs).
pub struct Optimizer {
    options: OptimizerOptions,
    system: Option<BlockSystem>,
}

/// The state a method's loop works on: the linear system at the current linearization.
pub(super) struct Problem<'a> {
    pub graph: &'a PoseGraph,
    pub sys: &'a mut BlockSystem,
    pub options: OptimizerOptions,
    /// The current poses, their cost and the gradient half `g` at them.
    pub x: Vec<Pose2>,
    pub cost: f64,
    pub g: Vec<f64>,
    /// The diagonal of `D` at the current linearization.
    pub scale: Vec<f64>,
}

impl Problem<'_> {
    /// Relinearizes at `self.x`.
    pub fn linearize(&mut self) {
        linearize(self.graph, &self.x, self.sys, &mut self.g);
        self.scale = damping_scale(self.sys, self.options.damping);
    }

    /// Is `delta` below the step tolerance?
    pub fn small_step(&self, delta: &[f64]) -> bool {
        let step = delta.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let size = self.x.iter().fold(0.0f64, |m, p| {
            m.max(p.x.abs()).max(p.y.abs()).max(p.theta.abs())
        });
        let tol = self.options.step_tolerance;
        step <= tol * (size + tol)
    }

    /// `out = x [+] delta`, and its cost.
    pub fn retract(&self, delta: &[f64], out: &mut [Pose2]) -> f64 {
        for (i, (xn, xo)) in out.iter_mut().zip(&self.x).enumerate() {
            *xn = match self.sys.block_of(i) {
                Some(b) => Pose2::new(
                    xo.x + delta[3 * b],
                    xo.y + delta[3 * b + 1],
                    wrap_angle(xo.theta + delta[3 * b + 2]),
                ),
                None => *xo,
            };
        }
        cost_and_chi2(self.graph, out).0
    }

    /// Takes `x_new` (cost `cost_new`) as the new poses; `Some(termination)` when that ends
    /// the optimization, else relinearizes.
    pub fn accept(&mut self, x_new: &mut Vec<Pose2>, cost_new: f64) -> Option<Termination> {
        std::mem::swap(&mut self.x, x_new);
        let relative = (self.cost - cost_new) / self.cost;
        self.cost = cost_new;
        if cost_new == 0.0 {
            return Some(Termination::ZeroCost);
        }
        if relative < self.options.relative_cost_tolerance {
            return Some(Termination::RelativeCostDecrease);
        }
        self.linearize();
        None
    }
}

impl Optimizer {
    pub fn new(options: OptimizerOptions) -> Result<Self> {
        options.validate()?;
        Ok(Optimizer {
            options,
            system: None,
        })
    }

    pub fn options(&self) -> &OptimizerOptions {
        &self.options
    }

    /// Forgets the cached structure.
    pub fn clear_cache(&mut self) {
        self.system = None;
    }

    /// Optimizes the free poses of `graph` in place.
    pub fn optimize(&mut self, graph: &mut PoseGraph) -> Result<OptimizeReport> {
        let start = Instant::now();
        graph.validate()?;
        let x: Vec<Pose2> = graph.nodes().to_vec();
        let (cost, chi2_0) = cost_and_chi2(graph, &x);
        let mut report = OptimizeReport {
            initial_chi2: chi2_0,
            final_chi2: chi2_0,
            initial_cost: cost,
            final_cost: cost,
            iterations: 0,
            tried: 0,
            accepted: 0,
            converged: true,
            termination: Termination::NothingToOptimize,
            reused_symbolic: false,
            seconds: 0.0,
        };
        if !cost.is_finite() {
            return Err(Error::NonFinite {
                what: "pose-graph cost",
            });
        }
        let reuse = self.system.as_ref().is_some_and(|s| s.matches(graph));
        if !reuse {
            self.system = BlockSystem::new(graph)?;
        }
        report.reused_symbolic = reuse;
        if self.system.is_some() && !graph.edges().is_empty() && cost == 0.0 {
            report.termination = Termination::ZeroCost;
        }
        let sys = match self.system.as_mut() {
            Some(sys) if !graph.edges().is_empty() && cost != 0.0 => sys,
            _ => {
                report.seconds = start.elapsed().as_secs_f64();
                return Ok(report);
            }
        };
        let n = sys.dim();
        let mut problem = Problem {
            graph,
            sys,
            options: self.options,
            x,
            cost,
            g: vec![0.0; n],
            scale: Vec::new(),
        };
        problem.linearize();
        let termination = match self.options.method {
            Method::Dogleg => super::dogleg::run(&mut problem, &mut report)?,
            Method::LevenbergMarquardt => {
                super::levenberg_marquardt::run(&mut problem, &mut report)?
            }
        };
        let x = std::mem::take(&mut problem.x);
        graph.nodes_mut().copy_from_slice(&x);
        let (final_cost, final_chi2) = cost_and_chi2(graph, &x);
        report.final_cost = final_cost;
        report.final_chi2 = final_chi2;
        report.termination = termination;
        report.converged = !matches!(
            termination,
            Termination::MaxIterations | Termination::DampingOverflow
        );
        report.seconds = start.elapsed().as_secs_f64();
        Ok(report)
    }
}

impl PoseGraph {
    /// One-shot optimization with `options` (no structure cache kept).
    pub fn optimize(&mut self, options: &OptimizerOptions) -> Result<OptimizeReport> {
        Optimizer::new(*options)?.optimize(self)
    }
}

/// The diagonal of `D` at the current linearization.
fn damping_scale(sys: &BlockSystem, damping: Damping) -> Vec<f64> {
    match damping {
        Damping::Identity => vec![1.0; sys.dim()],
        Damping::Diagonal => sys
            .diagonal()
            .into_iter()
            .map(|d| d.clamp(1e-6, 1e32))
            .collect(),
    }
}

/// `(sum rho(s), sum s)` at poses `x`.
fn cost_and_chi2(graph: &PoseGraph, x: &[Pose2]) -> (f64, f64) {
    let mut cost = 0.0;
    let mut chi2 = 0.0;
    for e in graph.edges() {
        let s = quadratic_form(
            &e.information,
            &edge_error(&x[e.from], &x[e.to], &e.measurement),
        );
        cost += e.kernel.rho(s);
        chi2 += s;
    }
    (cost, chi2)
}

fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut m = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            m[r][c] = a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c];
        }
    }
    m
}

/// `a^T b`.
fn tmul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut m = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            m[r][c] = a[0][r] * b[0][c] + a[1][r] * b[1][c] + a[2][r] * b[2][c];
        }
    }
    m
}

/// `a^T v`.
fn tvec(a: &Mat3, v: &[f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|c| a[0][c] * v[0] + a[1][c] * v[1] + a[2][c] * v[2])
}

/// Fills `sys.values` with `H` and `g` with the gradient half `sum w J^T Omega e` at `x`.
fn linearize(graph: &PoseGraph, x: &[Pose2], sys: &mut BlockSystem, g: &mut [f64]) {
    sys.clear();
    g.fill(0.0);
    for (k, e) in graph.edges().iter().enumerate() {
        let slot = sys.slots[k];
        if e.from == e.to || (slot.bi.is_none() && slot.bj.is_none()) {
            continue; // constant error, or both ends fixed: no contribution
        }
        let (xi, xj) = (&x[e.from], &x[e.to]);
        let err = edge_error(xi, xj, &e.measurement);
        let w = e.kernel.weight(quadratic_form(&e.information, &err));
        let omega = e.information.map(|row| row.map(|v| w * v));
        let (a, b) = edge_jacobians(xi, xj, &e.measurement);
        let wa = mul(&omega, &a);
        let wb = mul(&omega, &b);
        let we = tvec(&omega, &err); // omega is symmetric: omega^T e = omega e
        if let Some(bi) = slot.bi {
            sys.add_diagonal(bi, &tmul(&a, &wa));
            let gi = tvec(&a, &we);
            (0..3).for_each(|r| g[3 * bi + r] += gi[r]);
        }
        if let Some(bj) = slot.bj {
            sys.add_diagonal(bj, &tmul(&b, &wb));
            let gj = tvec(&b, &we);
            (0..3).for_each(|r| g[3 * bj + r] += gj[r]);
        }
        if let (Some(bi), Some(bj)) = (slot.bi, slot.bj) {
            sys.add_off_diagonal(slot, bi, bj, &tmul(&a, &wb));
        }
    }
}
