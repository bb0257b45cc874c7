//! Powell's dogleg on the optimizer's local model ([`super::optimizer`]).
//!
//! Madsen, Nielsen & Tingleff, "Methods for Non-Linear Least Squares Problems" (2004),
//! Algorithm 3.21, in the scaled norm `|h|_D = |D^1/2 h|` (so that metres and radians
//! weigh as the problem weighs them). Per linearization:
//!
//! 1. the Gauss–Newton step `h_gn = -H^-1 g`, by one sparse Cholesky factorization. Where
//!    `H` is not positive definite (a graph with no fixed node, a kernel that switched
//!    edges off), `(H + mu D)` with the least `mu` of `1e-9, 1e-8, ...` that factorizes;
//!    the next linearization starts from `mu / 10`;
//! 2. the Cauchy point `h_sd = -alpha D^-1 g`, the model's minimum along the scaled
//!    steepest descent (`alpha = g^T D^-1 g / (D^-1 g)^T H (D^-1 g)`);
//! 3. the step in the trust region of radius `r`: `h_gn` if `|h_gn|_D <= r`; else `h_sd`
//!    cut to `r` if `|h_sd|_D >= r`; else the point of the segment `h_sd -> h_gn` at `r`;
//! 4. gain ratio `rho` = actual over predicted decrease: accept if `rho > 0` (and the
//!    model predicts a decrease); accepted with `rho > 1/2`: `r = max(r, 3 |h|_D)`;
//!    rejected or `rho < 1/4`: `r = |h|_D / 2` (the text halves `r`; halving the step
//!    taken shrinks at once to below a Gauss–Newton step that fell inside `r`);
//! 5. a rejected step is re-chosen from 3 with the smaller radius, with no new
//!    factorization, until a step is accepted or falls below the step tolerance (each
//!    rejection halves the step, so this ends); an accepted one relinearizes.
//!
//! The first radius is `|h_gn|_D`: the first step tried is the full Gauss–Newton step.
//!
//! The radius grows above `rho = 1/2`, not the text's `3/4`: pose graphs far from their
//! optimum keep gaining 0.35-0.6 of the prediction for tens of steps while the Gauss–Newton
//! step is ten times the radius, and a radius that never grows there crawls. BENCHMARKS.md
//! ("Pose-graph optimizer") has the measurements on the public graphs, thresholds 0.3-0.75.

use super::optimizer::{OptimizeReport, Problem, Termination};
use crate::error::Result;

/// `rho` above which the radius grows (see the module docs).
const GROW_ABOVE: f64 = 0.5;
/// `rho` below which it shrinks.
const SHRINK_BELOW: f64 = 0.25;
/// The first regularization tried when `H` does not factorize.
const FIRST_MU: f64 = 1e-9;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `|h|_D`, `scale` the diagonal of `D`.
fn scaled_norm(h: &[f64], scale: &[f64]) -> f64 {
    h.iter()
        .zip(scale)
        .map(|(a, s)| a * a * s)
        .sum::<f64>()
        .sqrt()
}

/// The dogleg step of radius `radius` into `h` (step 3 of the module docs).
fn dogleg_step(gn: &[f64], sd: &[f64], scale: &[f64], radius: f64, h: &mut [f64]) {
    let (n_gn, n_sd) = (scaled_norm(gn, scale), scaled_norm(sd, scale));
    if n_gn <= radius {
        h.copy_from_slice(gn);
    } else if n_sd >= radius {
        let f = if n_sd > 0.0 { radius / n_sd } else { 0.0 };
        h.iter_mut().zip(sd).for_each(|(a, b)| *a = f * b);
    } else {
        // beta in (0, 1] with |sd + beta (gn - sd)|_D = radius (the text's equation 3.22,
        // in the form without cancellation).
        let (mut a, mut c) = (0.0, 0.0);
        for ((g, s), w) in gn.iter().zip(sd).zip(scale) {
            a += (g - s) * (g - s) * w;
            c += s * (g - s) * w;
        }
        let r2 = radius * radius - n_sd * n_sd;
        let root = (c * c + a * r2).sqrt();
        let beta = if c <= 0.0 {
            (root - c) / a
        } else {
            r2 / (c + root)
        };
        for ((o, g), s) in h.iter_mut().zip(gn).zip(sd) {
            *o = s + beta * (g - s);
        }
    }
}

/// The radius after a step of scaled length `step` with gain ratio `gain` (step 4).
fn next_radius(radius: f64, step: f64, gain: f64, accepted: bool) -> f64 {
    if accepted && gain > GROW_ABOVE {
        radius.max(3.0 * step)
    } else if !accepted || gain < SHRINK_BELOW {
        step / 2.0
    } else {
        radius
    }
}

/// Runs the dogleg from `p.x` (linearized); returns why it stopped.
pub(super) fn run(p: &mut Problem, report: &mut OptimizeReport) -> Result<Termination> {
    let opts = p.options;
    let n = p.sys.dim();
    let (mut gn, mut sd, mut h, mut hv) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut damping = vec![0.0; n];
    let mut x_new = p.x.clone();
    let mut radius = f64::NAN;
    let mut mu = 0.0f64;
    'linearized: loop {
        // Step 1: Gauss-Newton, regularized where H did not factorize (from mu / 10).
        mu = if mu / 10.0 < FIRST_MU { 0.0 } else { mu / 10.0 };
        loop {
            if report.iterations >= opts.max_iterations {
                return Ok(Termination::MaxIterations);
            }
            crate::interrupt::check()?;
            report.iterations += 1;
            damping
                .iter_mut()
                .zip(&p.scale)
                .for_each(|(d, s)| *d = mu * s);
            gn.iter_mut().zip(&p.g).for_each(|(d, g)| *d = -g);
            if p.sys.solve_damped(&damping, &mut gn)? {
                break;
            }
            mu = if mu == 0.0 { FIRST_MU } else { mu * 10.0 };
            if mu > opts.max_lambda {
                return Ok(Termination::DampingOverflow);
            }
        }
        // Step 2: the Cauchy point (hv = D^-1 g, then sd = -alpha D^-1 g).
        hv.iter_mut()
            .zip(&p.g)
            .zip(&p.scale)
            .for_each(|((v, g), s)| *v = g / s);
        p.sys.mul_vec(&hv, &mut sd);
        let curvature = dot(&hv, &sd);
        let alpha = if curvature > 0.0 {
            dot(&p.g, &hv) / curvature
        } else {
            0.0
        };
        sd.iter_mut().zip(&hv).for_each(|(s, v)| *s = -alpha * v);
        if radius.is_nan() {
            radius = scaled_norm(&gn, &p.scale);
        }
        // Steps 3-5; each rejection halves the radius to below the step, down to a small step.
        loop {
            crate::interrupt::check()?;
            dogleg_step(&gn, &sd, &p.scale, radius, &mut h);
            if p.small_step(&h) {
                return Ok(Termination::SmallStep);
            }
            report.tried += 1;
            let cost_new = p.retract(&h, &mut x_new);
            p.sys.mul_vec(&h, &mut hv);
            let predicted = -(2.0 * dot(&p.g, &h) + dot(&h, &hv));
            let gain = (p.cost - cost_new) / predicted;
            let step = scaled_norm(&h, &p.scale);
            // A model that predicts no decrease (rounding in a singular H's null space)
            // counts as a rejection, which always shrinks: the loop cannot repeat a step.
            let accepted = cost_new.is_finite() && predicted > 0.0 && gain > 0.0;
            radius = next_radius(radius, step, gain, accepted);
            if accepted {
                report.accepted += 1;
                if let Some(done) = p.accept(&mut x_new, cost_new) {
                    return Ok(done);
                }
                continue 'linearized;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GN: [f64; 2] = [4.0, 0.0];
    const SD: [f64; 2] = [0.0, 1.0];

    fn step(scale: [f64; 2], radius: f64) -> [f64; 2] {
        let mut h = [0.0; 2];
        dogleg_step(&GN, &SD, &scale, radius, &mut h);
        h
    }

    #[test]
    fn the_radius_grows_on_a_good_step_and_shrinks_on_every_rejection() {
        assert_eq!(next_radius(1.0, 1.0, 0.9, true), 3.0);
        assert_eq!(next_radius(1.0, 1.0, 0.4, true), 1.0);
        assert_eq!(next_radius(1.0, 0.5, 0.1, true), 0.25);
        // A rejection shrinks below the step whatever the ratio says: a model predicting
        // no decrease gives a rejected step a positive (or infinite, or NaN) ratio.
        for gain in [-3.0, 0.4, 0.9, f64::INFINITY, f64::NAN] {
            assert_eq!(next_radius(1.0, 1.0, gain, false), 0.5, "{gain}");
        }
    }

    #[test]
    fn the_gauss_newton_step_when_it_fits() {
        assert_eq!(step([1.0, 1.0], 4.0), GN);
    }

    #[test]
    fn the_cauchy_step_cut_to_the_radius_when_it_does_not() {
        assert_eq!(step([1.0, 1.0], 0.5), [0.0, 0.5]);
        // The radius is in the scaled norm: |(0, 0.5)|_D = 1 with D = diag(1, 4).
        assert_eq!(step([1.0, 4.0], 1.0), [0.0, 0.5]);
    }

    #[test]
    fn between_them_the_point_of_the_leg_at_the_radius() {
        for scale in [[1.0, 1.0], [4.0, 0.25]] {
            let radius = 1.5 * scaled_norm(&SD, &scale);
            let h = step(scale, radius);
            assert!((scaled_norm(&h, &scale) - radius).abs() < 1e-12, "{h:?}");
            // On the segment SD -> GN: h = SD + beta (GN - SD), 0 < beta < 1.
            let beta = h[0] / GN[0];
            assert!(beta > 0.0 && beta < 1.0);
            assert!(
                (h[1] - (SD[1] + beta * (GN[1] - SD[1]))).abs() < 1e-12,
                "{h:?}"
            );
        }
    }
}
