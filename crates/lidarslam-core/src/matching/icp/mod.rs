//! Iterative closest point, point-to-point and point-to-line (Censi, "An ICP variant
//! using a point-to-line metric", ICRA 2008), with a robust kernel.
//!
//! Steps:
//! 1. Target (once): an index for exact nearest-point searches over the target points,
//!    and for each target point the line through its `k` nearest target points (itself
//!    included) by PCA: the normal `n_j` is the eigenvector of the smallest eigenvalue of
//!    their 2x2 covariance. A point whose neighbours all coincide has no line and is
//!    matched point-to-point. The index (`nearest.rs`) is ours: a scan has a few hundred
//!    points and a new target comes with every scan pair, where a general-purpose k-d
//!    tree's build and k-nearest queries cost more than the matching itself. Points in
//!    angular order about the origin (a scan in its sensor frame) are searched along the
//!    scan, from the last answer, without a tree (a "fan"); any other point set (a
//!    submap's) in a k-d tree. Both give the same answers, ties included.
//! 2. Each iteration, at the current pose `T = (t, θ)`, for each scan point `p_i`:
//!    `q_i = R(θ) p_i + t`, its nearest target point `m_j`; pairs farther apart than
//!    `max_correspondence_m` are dropped.
//! 3. Residuals and their Jacobians in `(x, y, θ)`, with `p'_i = R(θ) p_i`:
//!    point-to-point `e_i = q_i - m_j`, `J_i = [I | (-p'_y, p'_x)^T]`       (Equation (1))
//!    point-to-line   `e_i = n_j^T (q_i - m_j)`, `J_i = n_j^T [I | (-p'_y, p'_x)^T]` (Equation (2))
//!    (equations numbered in this file; (2) is Censi's point-to-line distance, with the
//!    line fitted to `k` target points instead of through the two closest).
//! 4. Robust weights (iteratively reweighted least squares) from `|e_i|` and the
//!    kernel scale `k`: Huber `w = min(1, k / |e|)`, Cauchy `w = 1 / (1 + (|e| / k)^2)`.
//! 5. Gauss-Newton: `H = Σ w J^T J`, `g = Σ w J^T e`, solve `H δ = -g` (3x3 Cholesky,
//!    with a tiny ridge if `H` is singular, e.g. along a corridor), `T <- T + δ`.
//! 6. Stop when `|δ_t| < translation_tolerance_m` and `|δ_θ| < rotation_tolerance_rad`
//!    (`converged = true`), or after `max_iterations`.
//! 7. At the final pose: `score` = fraction of scan points with a correspondence within
//!    `max_correspondence_m`; covariance = `σ² H^-1` with
//!    `σ² = Σ w e² / (m - 3)` over the `m` residual rows (`None` if `m <= 3`).
//!
//! Files: the options (`options.rs`); step 1, the target and its line fits
//! (`target.rs`) over the nearest-point index (`nearest.rs`); step 2's correspondences
//! (`correspondence.rs`); the prior toward the prediction (`prior.rs`); step 5's 3x3
//! solves (`cholesky.rs`); the iteration itself here.

use crate::error::{finite_points, Error, Result};
use crate::geometry::{wrap_angle, Pose2};
use crate::matching::{MatchResult, ScanMatcher};

mod cholesky;
mod correspondence;
mod nearest;
mod options;
mod prior;
mod target;

pub use options::{IcpMetric, IcpOptions, RobustKernel};
pub use target::{IcpTarget, DEFAULT_NEIGHBOURS};

use cholesky::{factor, solve};
use correspondence::Correspondence;
use nearest::Nearest;
use prior::add_prior;
use target::Index;

/// ICP matcher.
#[derive(Clone, Copy, Debug, Default)]
pub struct Icp {
    pub options: IcpOptions,
}

/// The normal equations of one linearisation (step 5).
struct Normal {
    h: [[f64; 3]; 3],
    g: [f64; 3],
    /// Σ w e².
    chi2: f64,
    rows: usize,
    inliers: usize,
}

impl Normal {
    fn add(&mut self, j: [f64; 3], e: f64, w: f64) {
        for r in 0..3 {
            for c in 0..3 {
                self.h[r][c] += w * j[r] * j[c];
            }
            self.g[r] += w * j[r] * e;
        }
        self.chi2 += w * e * e;
        self.rows += 1;
    }
}

impl Icp {
    /// The robust weight of a residual of norm `e` (step 4).
    fn weight(&self, e: f64) -> f64 {
        let k = self.options.kernel_scale_m;
        match self.options.kernel {
            RobustKernel::None => 1.0,
            RobustKernel::Huber => {
                if e <= k {
                    1.0
                } else {
                    k / e
                }
            }
            RobustKernel::Cauchy => 1.0 / (1.0 + (e / k) * (e / k)),
        }
    }

    /// Steps 2-4 at `pose` against the points of `nn` and their `normals`; `found` holds
    /// each scan point's last correspondence search.
    fn linearise<T: Nearest>(
        &self,
        nn: &T,
        normals: &[Option<[f64; 2]>],
        scan: &[[f64; 2]],
        pose: &Pose2,
        found: &mut [Correspondence],
    ) -> Normal {
        let max_d = self.options.max_correspondence_m;
        let max_d2 = max_d.powi(2);
        let radius = 2.0 * max_d;
        let (s, c) = pose.theta.sin_cos();
        let mut ne = Normal {
            h: [[0.0; 3]; 3],
            g: [0.0; 3],
            chi2: 0.0,
            rows: 0,
            inliers: 0,
        };
        // Where to search from for a scan point with no correspondence yet: the last
        // scan point's nearest (neighbours in a scan are near each other).
        let mut hint = 0;
        for (p, found) in scan.iter().zip(found.iter_mut()) {
            let r = [c * p[0] - s * p[1], s * p[0] + c * p[1]];
            let q = [r[0] + pose.x, r[1] + pose.y];
            let Some(j) = found.nearest(nn, q, max_d, max_d2, radius, hint) else {
                continue;
            };
            hint = j;
            ne.inliers += 1;
            let m = nn.points()[j];
            let d = [q[0] - m[0], q[1] - m[1]];
            let normal = match self.options.metric {
                IcpMetric::PointToLine => normals[j],
                IcpMetric::PointToPoint => None,
            };
            match normal {
                // Equation (2).
                Some(n) => {
                    let e = n[0] * d[0] + n[1] * d[1];
                    ne.add(
                        [n[0], n[1], -n[0] * r[1] + n[1] * r[0]],
                        e,
                        self.weight(e.abs()),
                    );
                }
                // Equation (1).
                None => {
                    let w = self.weight(d[0].hypot(d[1]));
                    ne.add([1.0, 0.0, -r[1]], d[0], w);
                    ne.add([0.0, 1.0, r[0]], d[1], w);
                }
            }
        }
        ne
    }

    /// Distance of the farthest scan point from the scan origin (for the trust region).
    fn scan_radius(&self, scan: &[[f64; 2]]) -> f64 {
        scan.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max)
    }

    fn validate(&self) -> Result<()> {
        crate::options::Options::validate(&self.options, "icp")
    }
}

impl ScanMatcher for Icp {
    type Target = IcpTarget;

    /// Score: fraction of scan points with a target point within `max_correspondence_m`
    /// at the final pose.
    fn match_scan(
        &self,
        target: &IcpTarget,
        scan: &[[f64; 2]],
        initial: &Pose2,
    ) -> Result<MatchResult> {
        self.match_with_prior(target, scan, initial, initial)
    }
}

impl Icp {
    /// ICP from `initial` with the prior (`prior_translation`, `prior_rotation`) centred on `prior` instead: a
    /// refinement that starts from a search result but is held toward a prediction.
    pub fn match_with_prior(
        &self,
        target: &IcpTarget,
        scan: &[[f64; 2]],
        initial: &Pose2,
        prior: &Pose2,
    ) -> Result<MatchResult> {
        match &target.index {
            Index::Fan(fan) => self.run(fan, &target.normals, scan, initial, prior),
            Index::Tree(tree, _) => self.run(tree, &target.normals, scan, initial, prior),
        }
    }

    /// [`match_with_prior`](Self::match_with_prior) against the points of `nn` and their
    /// line `normals`.
    fn run<T: Nearest>(
        &self,
        nn: &T,
        normals: &[Option<[f64; 2]>],
        scan: &[[f64; 2]],
        initial: &Pose2,
        prior: &Pose2,
    ) -> Result<MatchResult> {
        self.validate()?;
        finite_points("scan", scan)?;
        if scan.is_empty() {
            return Err(Error::EmptyScan { what: "scan" });
        }
        if !initial.is_finite() || !prior.is_finite() {
            return Err(Error::NonFinite {
                what: "initial pose",
            });
        }
        let o = &self.options;
        let centre = *prior;
        let mut pose = *initial;
        let radius = self.scan_radius(scan);
        let mut found = vec![Correspondence::UNKNOWN; scan.len()];
        let (mut iterations, mut converged) = (0, false);
        while iterations < o.max_iterations {
            let mut ne = self.linearise(nn, normals, scan, &pose, &mut found);
            if ne.rows < 3 {
                break;
            }
            add_prior(
                &mut ne.h,
                &mut ne.g,
                &pose,
                &centre,
                [o.prior_translation, o.prior_rotation],
                o.prior_fade,
            );
            let Some(l) = factor(&ne.h) else { break };
            let mut d = solve(&l, [-ne.g[0], -ne.g[1], -ne.g[2]]);
            if !d.iter().all(|v| v.is_finite()) {
                return Err(Error::NonFinite {
                    what: "ICP update (coordinates too large?)",
                });
            }
            // A step may not carry points farther than half the correspondence distance
            // (a trust region: the linearisation only holds that far).
            let reach = 0.5 * o.max_correspondence_m;
            let moved = d[0].hypot(d[1]) + d[2].abs() * radius;
            if moved > reach {
                d.iter_mut().for_each(|v| *v *= reach / moved);
            }
            pose = Pose2::new(pose.x + d[0], pose.y + d[1], wrap_angle(pose.theta + d[2]));
            iterations += 1;
            if d[0].hypot(d[1]) < o.translation_tolerance_m && d[2].abs() < o.rotation_tolerance_rad
            {
                converged = true;
                break;
            }
        }
        // Step 7 at the final pose.
        let ne = self.linearise(nn, normals, scan, &pose, &mut found);
        let covariance = if ne.rows > 3 {
            factor(&ne.h).map(|l| {
                let sigma2 = ne.chi2 / (ne.rows - 3) as f64;
                let cols = [
                    solve(&l, [1.0, 0.0, 0.0]),
                    solve(&l, [0.0, 1.0, 0.0]),
                    solve(&l, [0.0, 0.0, 1.0]),
                ];
                let mut cov = [[0.0; 3]; 3];
                for (r, row) in cov.iter_mut().enumerate() {
                    for (c, v) in row.iter_mut().enumerate() {
                        *v = sigma2 * 0.5 * (cols[c][r] + cols[r][c]);
                    }
                }
                cov
            })
        } else {
            None
        };
        Ok(MatchResult {
            pose,
            score: ne.inliers as f64 / scan.len() as f64,
            iterations,
            converged,
            covariance,
        })
    }
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_target;
