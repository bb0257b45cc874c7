//! Scan matchers. One algorithm per file; all share [`ScanMatcher`] and [`MatchResult`].
//!
//! A matcher estimates the pose of a scan (points in the scan's own frame) in the
//! frame of a target (the previous scan, a submap, ...), starting from an initial guess:
//! `target ≈ result.pose.transform_point(scan_point)`.

pub mod branch_and_bound;
pub mod correlative;
pub mod icp;
pub mod pattern;
pub mod search;
pub mod study_icp;

use crate::error::Result;
use crate::geometry::Pose2;

/// What every matcher returns: the pose and diagnostics.
#[derive(Clone, Debug, PartialEq)]
pub struct MatchResult {
    /// Pose of the scan frame in the target frame.
    pub pose: Pose2,
    /// Match quality in [0, 1], higher is better; each matcher documents its definition.
    pub score: f64,
    /// Iterations (ICP) or candidate poses evaluated (searches).
    pub iterations: usize,
    /// Did the matcher reach its own convergence criterion?
    pub converged: bool,
    /// Covariance of `(x, y, theta)` where the matcher can estimate one.
    pub covariance: Option<[[f64; 3]; 3]>,
}

/// The one signature every matcher has.
pub trait ScanMatcher {
    /// What the scan is matched against (a prepared previous scan, a grid, ...).
    type Target;

    /// Matches `scan` (points in the scan frame) against `target`, starting at `initial`.
    fn match_scan(
        &self,
        target: &Self::Target,
        scan: &[[f64; 2]],
        initial: &Pose2,
    ) -> Result<MatchResult>;
}
