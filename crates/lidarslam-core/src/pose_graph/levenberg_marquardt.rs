//! Levenberg–Marquardt steps on the optimizer's local model ([`super::optimizer`]).
//!
//! The damping strategy is Nielsen's, as in Madsen, Nielsen & Tingleff, "Methods for
//! Non-Linear Least Squares Problems" (2004), Algorithm 3.16:
//!
//! 1. `lambda_0 = tau` (or `tau * max_i H_ii` for `D = I`), `nu = 2`;
//! 2. solve `(H + lambda D) delta = -g` by sparse Cholesky;
//! 3. stop if the step is below the step tolerance;
//! 4. gain ratio `rho = (F(x) - F(x [+] delta)) / (delta^T (lambda D delta - g))`, the
//!    denominator being the decrease the linear model predicts for this `F`;
//! 5. `rho > 0`: accept, stop if the cost fell by less than the relative tolerance,
//!    relinearize, `lambda *= max(1/3, 1 - (2 rho - 1)^3)`, `nu = 2`;
//!    otherwise reject: `lambda *= nu`, `nu *= 2`;
//! 6. repeat from 2 until `max_iterations` linear solves.
//!
//! Nielsen's factor is 1 at `rho = 1/2`, so a problem whose steps keep gaining about half
//! of what the model predicts keeps its damping and crawls (BENCHMARKS.md: MIT); the
//! dogleg is the default for that reason.

use super::optimizer::{Damping, OptimizeReport, Problem, Termination};
use crate::error::Result;

/// Runs Levenberg–Marquardt from `p.x` (linearized); returns why it stopped.
pub(super) fn run(p: &mut Problem, report: &mut OptimizeReport) -> Result<Termination> {
    let opts = p.options;
    let n = p.sys.dim();
    let mut lambda = match opts.damping {
        Damping::Identity => {
            let max_diag = p.sys.diagonal().into_iter().fold(0.0f64, f64::max);
            opts.tau * if max_diag > 0.0 { max_diag } else { 1.0 }
        }
        Damping::Diagonal => opts.tau,
    };
    let mut nu = 2.0;
    let mut delta = vec![0.0; n];
    let mut damping = vec![0.0; n];
    let mut x_new = p.x.clone();
    while report.iterations < opts.max_iterations {
        crate::interrupt::check()?;
        report.iterations += 1;
        for (d, s) in damping.iter_mut().zip(&p.scale) {
            *d = lambda * s;
        }
        for (d, gi) in delta.iter_mut().zip(&p.g) {
            *d = -gi;
        }
        let solved = p.sys.solve_damped(&damping, &mut delta)?;
        if solved {
            if p.small_step(&delta) {
                return Ok(Termination::SmallStep);
            }
            report.tried += 1;
            let cost_new = p.retract(&delta, &mut x_new);
            let predicted: f64 = delta
                .iter()
                .zip(&p.g)
                .zip(&damping)
                .map(|((d, gi), dd)| d * (dd * d - gi))
                .sum();
            let gain = (p.cost - cost_new) / predicted;
            if cost_new.is_finite() && predicted > 0.0 && gain > 0.0 {
                report.accepted += 1;
                if let Some(done) = p.accept(&mut x_new, cost_new) {
                    return Ok(done);
                }
                // (kept > 0 so that a later rejection can raise it again)
                lambda = (lambda * (1.0 - (2.0 * gain - 1.0).powi(3)).max(1.0 / 3.0))
                    .max(f64::MIN_POSITIVE);
                nu = 2.0;
                continue;
            }
        }
        // Rejected, or not positive definite at this damping: raise it.
        lambda *= nu;
        nu *= 2.0;
        if lambda > opts.max_lambda {
            return Ok(Termination::DampingOverflow);
        }
    }
    Ok(Termination::MaxIterations)
}
