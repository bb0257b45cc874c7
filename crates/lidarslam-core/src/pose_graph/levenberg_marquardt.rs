//! Levenberg–Marquardt on SE(2) pose graphs, with sparse normal equations.
//!
//! The damping strategy is Nielsen's, as in Madsen, Nielsen & Tingleff, "Methods for
//! Non-Linear Least Squares Problems" (2004), Algorithm 3.16. The cost is
//! `F(x) = sum_k rho_k(e_k^T Omega_k e_k)` (no factor 1/2). Steps:
//!
//! 1. linearize: `H = sum_k w_k J_k^T Omega_k J_k`, `g = sum_k w_k J_k^T Omega_k e_k`,
//!    `w_k = rho_k'(s_k)` (IRLS), `J_k = [de/dX_i, de/dX_j]` (analytic, see
//!    [`edge_jacobians`]); fixed nodes are left out of the system;
//! 2. damping `D = diag(H)` clamped (Marquardt, the default) or `D = I` (Levenberg);
//!    `lambda_0 = tau` (or `tau * max_i H_ii` for `D = I`), `nu = 2`;
//! 3. solve `(H + lambda D) delta = -g` by sparse Cholesky (faer; AMD ordering of the node graph);
//! 4. stop if `|delta|_inf <= eps_step (|x|_inf + eps_step)`;
//! 5. `x_new = x [+] delta` (additive on x, y, theta, theta wrapped: g2o's SE2 update);
//! 6. gain ratio `rho = (F(x) - F(x_new)) / (delta^T (lambda D delta - g))`, the denominator
//!    being the decrease the linear model predicts for this `F`;
//! 7. `rho > 0`: accept, stop if `(F - F_new) / F < eps_cost`, relinearize,
//!    `lambda *= max(1/3, 1 - (2 rho - 1)^3)`, `nu = 2` (D follows the new `H`);
//!    otherwise reject: `lambda *= nu`, `nu *= 2`;
//! 8. repeat from 3 until `max_iterations` linear solves.
//!
//! Everything runs sequentially in a fixed order (faer with `Par::Seq`, no rayon), so the
//! same input gives bitwise the same output on a given machine. (faer picks its SIMD kernels
//! for the CPU at run time, so another CPU may differ in the last bits.)
//!
//! # Re-optimization
//!
//! A [`LevenbergMarquardt`] keeps, between calls, everything that depends only on the
//! structure of the graph (node count, fixed set, edge endpoints in order): the block
//! pattern of `H` and each edge's offsets into it, the AMD ordering and symbolic Cholesky
//! factorization, and the numeric and scratch buffers. Within one call the structure never
//! changes, so the symbolic factorization is computed at most once per call; a later call on
//! a graph of the same structure (new measurements or poses, e.g. after changing kernels or
//! re-running from a new guess) reuses it ([`OptimizeReport::reused_symbolic`]). When nodes
//! or edges were added, the pattern and symbolic factorization are rebuilt (a few
//! milliseconds for thousands of nodes); the numeric work then starts from the current
//! poses, which after an earlier solve are a warm start, so few iterations are needed.

use std::time::Instant;

use super::sparse::BlockSystem;
use super::{edge_error, edge_jacobians, quadratic_form, Mat3, PoseGraph};
use crate::error::{Error, Result};
use crate::geometry::{wrap_angle, Pose2};

/// Options of [`LevenbergMarquardt`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmOptions {
    /// Maximum number of linear solves (accepted and rejected steps).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub relative_cost_tolerance: f64,
    /// Stop when `|delta|_inf <= step_tolerance * (|x|_inf + step_tolerance)`.
    pub step_tolerance: f64,
    /// What `lambda` multiplies.
    pub damping: Damping,
    /// Initial damping: `lambda_0 = tau * max diag(H)` ([`Damping::Identity`]) or `tau`
    /// ([`Damping::Diagonal`], whose scaled system has a unit diagonal).
    pub tau: f64,
    /// Give up (not converged) when the damping exceeds this.
    pub max_lambda: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions {
            max_iterations: 100,
            relative_cost_tolerance: 1e-9,
            step_tolerance: 1e-10,
            damping: Damping::Diagonal,
            tau: 1e-5,
            max_lambda: 1e32,
        }
    }
}

impl LmOptions {
    /// The defaults, with at most `max_iterations` iterations.
    pub fn with_iterations(max_iterations: usize) -> LmOptions {
        LmOptions {
            max_iterations,
            ..LmOptions::default()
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

/// The damping matrix `D` of `(H + lambda D) delta = -g`.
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
    /// `max_iterations` linear solves were done.
    MaxIterations,
    /// The damping exceeded `max_lambda` without an acceptable step.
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
    /// Linear solves, accepted or rejected.
    pub iterations: usize,
    /// Accepted steps.
    pub accepted: usize,
    pub converged: bool,
    pub termination: Termination,
    /// Was the symbolic factorization of an earlier call reused?
    pub reused_symbolic: bool,
    pub seconds: f64,
}

/// The optimizer; keeps its structure cache between calls (see the module docs).
pub struct LevenbergMarquardt {
    options: LmOptions,
    system: Option<BlockSystem>,
}

impl LevenbergMarquardt {
    pub fn new(options: LmOptions) -> Result<Self> {
        options.validate()?;
        Ok(LevenbergMarquardt {
            options,
            system: None,
        })
    }

    pub fn options(&self) -> &LmOptions {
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
        let opts = self.options;
        let mut x: Vec<Pose2> = graph.nodes().to_vec();
        let (mut cost, chi2_0) = cost_and_chi2(graph, &x);
        let mut report = OptimizeReport {
            initial_chi2: chi2_0,
            final_chi2: chi2_0,
            initial_cost: cost,
            final_cost: cost,
            iterations: 0,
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
        let Some(sys) = self.system.as_mut() else {
            report.seconds = start.elapsed().as_secs_f64();
            return Ok(report);
        };
        if graph.edges().is_empty() {
            report.seconds = start.elapsed().as_secs_f64();
            return Ok(report);
        }
        if cost == 0.0 {
            report.termination = Termination::ZeroCost;
            report.seconds = start.elapsed().as_secs_f64();
            return Ok(report);
        }

        let n = sys.dim();
        let mut g = vec![0.0; n];
        linearize(graph, &x, sys, &mut g);
        let mut scale = damping_scale(sys, opts.damping);
        let mut lambda = match opts.damping {
            Damping::Identity => {
                let max_diag = sys.diagonal().into_iter().fold(0.0f64, f64::max);
                opts.tau * if max_diag > 0.0 { max_diag } else { 1.0 }
            }
            Damping::Diagonal => opts.tau,
        };
        let mut nu = 2.0;
        let mut delta = vec![0.0; n];
        let mut damping = vec![0.0; n];
        let mut x_new = x.clone();
        let mut termination = Termination::MaxIterations;
        while report.iterations < opts.max_iterations {
            crate::interrupt::check()?;
            report.iterations += 1;
            for (d, s) in damping.iter_mut().zip(&scale) {
                *d = lambda * s;
            }
            for (d, gi) in delta.iter_mut().zip(&g) {
                *d = -gi;
            }
            if !sys.solve_damped(&damping, &mut delta)? {
                // Not positive definite at this damping: raise it.
                lambda *= nu;
                nu *= 2.0;
                if lambda > opts.max_lambda {
                    termination = Termination::DampingOverflow;
                    break;
                }
                continue;
            }
            // Step 4: small step.
            let step = delta.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let size = x.iter().fold(0.0f64, |m, p| {
                m.max(p.x.abs()).max(p.y.abs()).max(p.theta.abs())
            });
            if step <= opts.step_tolerance * (size + opts.step_tolerance) {
                termination = Termination::SmallStep;
                break;
            }
            // Step 5: x [+] delta.
            for (i, (xn, xo)) in x_new.iter_mut().zip(&x).enumerate() {
                *xn = match sys.block_of(i) {
                    Some(b) => Pose2::new(
                        xo.x + delta[3 * b],
                        xo.y + delta[3 * b + 1],
                        wrap_angle(xo.theta + delta[3 * b + 2]),
                    ),
                    None => *xo,
                };
            }
            let (cost_new, _) = cost_and_chi2(graph, &x_new);
            // Step 6: gain ratio against the decrease the model predicts.
            let predicted: f64 = delta
                .iter()
                .zip(&g)
                .zip(&damping)
                .map(|((d, gi), dd)| d * (dd * d - gi))
                .sum();
            let gain = (cost - cost_new) / predicted;
            if cost_new.is_finite() && predicted > 0.0 && gain > 0.0 {
                // Step 7: accept.
                std::mem::swap(&mut x, &mut x_new);
                let relative = (cost - cost_new) / cost;
                cost = cost_new;
                report.accepted += 1;
                if cost == 0.0 {
                    termination = Termination::ZeroCost;
                    break;
                }
                if relative < opts.relative_cost_tolerance {
                    termination = Termination::RelativeCostDecrease;
                    break;
                }
                linearize(graph, &x, sys, &mut g);
                scale = damping_scale(sys, opts.damping);
                // (kept > 0 so that a later rejection can raise it again)
                lambda = (lambda * (1.0 - (2.0 * gain - 1.0).powi(3)).max(1.0 / 3.0))
                    .max(f64::MIN_POSITIVE);
                nu = 2.0;
            } else {
                lambda *= nu;
                nu *= 2.0;
                if lambda > opts.max_lambda {
                    termination = Termination::DampingOverflow;
                    break;
                }
            }
        }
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
    pub fn optimize(&mut self, options: &LmOptions) -> Result<OptimizeReport> {
        LevenbergMarquardt::new(*options)?.optimize(self)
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
