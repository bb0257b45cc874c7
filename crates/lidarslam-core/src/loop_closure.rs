//! Loop closure: new nodes matched against finished submaps (Hess et al. 2016, Sec. V).
//!
//! Steps, for a node and a finished submap whose anchor is near the node's current
//! global estimate:
//! 1. The node's pose in the submap frame, from the current global estimates, is the
//!    centre of a branch-and-bound search over the submap's pyramid (exact: the same
//!    optimum as an exhaustive search of the window).
//! 2. A match scoring below `min_score` is discarded.
//! 3. The match is refined by point-to-line ICP against the submap's fused points; it
//!    must keep `min_icp_score` of its points matched, and the refined pose must be
//!    well determined: the largest translational standard deviation of ICP's
//!    covariance must stay below `max_std`, and its translational uncertainty must be
//!    nearly isotropic (the ratio of the axes' standard deviations at most
//!    `max_anisotropy`). This rejects the closures that slide along a corridor, where
//!    branch and bound finds many equally good shifts.
//! 4. The pipeline then checks the closure against its current estimate: one that moves
//!    the node more than `confirm_tolerance` waits for a second one that agrees
//!    (`confirm_all`, `confirm_within`), and one that moves it farther than the drift
//!    the path since the last closure allows (`max_drift_rate`) for a second one to
//!    another pass through the place.
//! 5. The constraint enters the pose graph with a robust (Huber) kernel, so that a
//!    false closure that passed 2-4 has bounded influence instead of bending the map.

use crate::error::Result;
use crate::geometry::Pose2;
use crate::matching::branch_and_bound::{
    BranchAndBoundMatcher, BranchAndBoundOptions, BranchAndBoundTarget,
};
use crate::matching::icp::{Icp, IcpOptions};
use crate::matching::search::SearchWindow;
use crate::matching::ScanMatcher;
use crate::submap::LoopTarget;

/// Options of the loop-closure search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopClosureOptions {
    /// Submaps whose anchor is farther than this from the node (metres) are not searched.
    pub max_distance: f64,
    /// Search window around the current estimate.
    pub window: SearchWindow,
    /// The widest window: used when the frontend's score says tracking is weak, and the
    /// limit of the window's growth with the distance travelled without a closure.
    pub wide_window: SearchWindow,
    /// Growth of the window (metres of window per metre travelled since the last
    /// accepted closure), from `window` up to `wide_window`; the angular window grows
    /// in proportion. Drift grows with the distance travelled, so must the search.
    pub window_growth: f64,
    /// Frontend scores below this trigger the wide window.
    pub weak_tracking_score: f64,
    /// Minimum branch-and-bound score (mean probability) of a closure.
    pub min_score: f64,
    /// The minimum score in a window grown beyond `window` (more candidates, more
    /// chances of a look-alike place).
    pub wide_min_score: f64,
    /// A closure from a grown window is accepted only once another one, found within
    /// this many nodes of it, agrees with it (0 = no confirmation needed)...
    pub confirm_within: usize,
    /// ...to within these metres and radians (see `Slam`'s check).
    pub confirm_tolerance: [f64; 2],
    /// Every closure that disagrees with the current estimate by more than the
    /// tolerance waits for confirmation, not only those from grown windows.
    pub confirm_all: bool,
    /// A closure that moves its node away from the current estimate by more than
    /// `confirm_tolerance[0] + max_drift_rate * path` metres, `path` being the distance
    /// travelled that no closure ties to the submap yet (see `Slam`), is accepted only
    /// once a closure to another pass through the place (a submap anchored at least
    /// `min_node_gap` nodes away) agrees with it. Tracking drifts by a few percent of
    /// the distance travelled; a larger correction is a look-alike place (Freiburg 079's
    /// rows of identical offices give closures 2-4 m off that agree with each other,
    /// all to submaps of one pass) or a jump of the tracking (which every pass shows).
    /// Not applied when tracking is weak. 0 = no limit.
    pub max_drift_rate: f64,
    /// Minimum ICP inlier fraction after refinement.
    pub min_icp_score: f64,
    pub icp: IcpOptions,
    /// Search every n-th node.
    pub every: usize,
    /// Nodes closer than this many to the submap's anchor are already tied to it by tracking.
    pub min_node_gap: usize,
    /// At most this many (the nearest) submaps are searched per node...
    pub max_candidates: usize,
    /// ...no two of them fewer than this many submaps apart (1 = the nearest, whatever
    /// their age).
    pub candidate_spacing: usize,
    /// Largest translational standard deviation (metres) of an accepted closure.
    pub max_std: f64,
    /// Largest ratio of the largest to the smallest translational standard deviation.
    pub max_anisotropy: f64,
}

impl Default for LoopClosureOptions {
    fn default() -> Self {
        LoopClosureOptions {
            max_distance: 12.0,
            window: SearchWindow {
                linear: 2.0,
                angular: 30f64.to_radians(),
            },
            wide_window: SearchWindow {
                linear: 5.0,
                angular: 45f64.to_radians(),
            },
            window_growth: 0.0,
            weak_tracking_score: 0.5,
            min_score: 0.65,
            wide_min_score: 0.65,
            confirm_within: 100,
            confirm_tolerance: [0.3, 3f64.to_radians()],
            confirm_all: true,
            max_drift_rate: 0.05,
            min_icp_score: 0.75,
            icp: IcpOptions {
                max_correspondence_distance: 0.3,
                kernel_scale: 0.05,
                ..IcpOptions::default()
            },
            every: 10,
            min_node_gap: 60,
            max_candidates: 3,
            candidate_spacing: 1,
            max_std: 0.02,
            max_anisotropy: 2.0,
        }
    }
}

impl LoopClosureOptions {
    /// Is `window` wider than the base `window` on either axis?
    pub fn is_grown(&self, window: &SearchWindow) -> bool {
        window.linear > self.window.linear || window.angular > self.window.angular
    }

    /// The search window after travelling `travelled` metres since the last accepted
    /// closure, or the widest one if tracking is weak.
    pub fn window_for(&self, travelled: f64, weak: bool) -> SearchWindow {
        let (base, wide) = (self.window, self.wide_window);
        if weak {
            return wide;
        }
        let span = wide.linear - base.linear;
        if span <= 0.0 {
            return base;
        }
        let grown = (base.linear + self.window_growth * travelled.max(0.0)).min(wide.linear);
        let f = (grown - base.linear) / span;
        SearchWindow {
            linear: grown,
            angular: base.angular + f * (wide.angular - base.angular).max(0.0),
        }
    }
}

/// A found closure: the pose of the node in the submap (anchor) frame.
#[derive(Clone, Copy, Debug)]
pub struct Closure {
    pub pose: Pose2,
    pub score: f64,
    pub icp_score: f64,
}

/// Steps 1-3 for one node (`points` in the robot frame) and one finished submap
/// (see [`crate::submap::Submap::loop_target`]), given its branch-and-bound target
/// ([`LoopTarget::build_bnb`]), searching `window` (see
/// [`LoopClosureOptions::window_for`]) around `initial`.
pub fn search(
    options: &LoopClosureOptions,
    submap: &LoopTarget,
    target: &BranchAndBoundTarget,
    points: &[[f64; 2]],
    initial: &Pose2,
    window: SearchWindow,
) -> Result<Option<Closure>> {
    let icp_target = &*submap.icp;
    let min_score = if options.is_grown(&window) {
        options.wide_min_score.max(options.min_score)
    } else {
        options.min_score
    };
    let bnb = BranchAndBoundMatcher {
        options: BranchAndBoundOptions {
            window,
            min_score,
            prune_below_min_score: true,
        },
    };
    // The grid holds only returns within the submap's grid range: farther points would
    // only lower the score. ICP uses them all.
    let r2 = submap.grid_range * submap.grid_range;
    let near: Vec<[f64; 2]>;
    let search_points = if points.iter().all(|p| p[0] * p[0] + p[1] * p[1] <= r2) {
        points
    } else {
        near = points
            .iter()
            .copied()
            .filter(|p| p[0] * p[0] + p[1] * p[1] <= r2)
            .collect();
        &near[..]
    };
    let coarse = bnb.match_scan(target, search_points, initial)?;
    if !coarse.converged {
        return Ok(None);
    }
    let refined = Icp {
        options: options.icp,
    }
    .match_scan(icp_target, points, &coarse.pose)?;
    if refined.score < options.min_icp_score {
        return Ok(None);
    }
    // Largest eigenvalue of the 2x2 translational covariance.
    let Some(c) = refined.covariance else {
        return Ok(None);
    };
    let (a, b, d) = (c[0][0], c[0][1], c[1][1]);
    let spread = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    let (largest, smallest) = (0.5 * (a + d) + spread, 0.5 * (a + d) - spread);
    let ratio2 = options.max_anisotropy * options.max_anisotropy;
    if !(largest.is_finite()
        && largest <= options.max_std * options.max_std
        && largest <= ratio2 * smallest)
    {
        return Ok(None);
    }
    Ok(Some(Closure {
        pose: refined.pose,
        score: coarse.score,
        icp_score: refined.score,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_grows_with_travel_up_to_the_wide_window() {
        let o = LoopClosureOptions {
            window: SearchWindow {
                linear: 2.0,
                angular: 0.5,
            },
            wide_window: SearchWindow {
                linear: 5.0,
                angular: 0.8,
            },
            window_growth: 0.05,
            ..LoopClosureOptions::default()
        };
        assert_eq!(o.window_for(0.0, false), o.window);
        let w = o.window_for(30.0, false); // 2 + 1.5 m: halfway
        assert!(
            (w.linear - 3.5).abs() < 1e-12 && (w.angular - 0.65).abs() < 1e-12,
            "{w:?}"
        );
        assert_eq!(o.window_for(1000.0, false), o.wide_window);
        assert_eq!(o.window_for(0.0, true), o.wide_window);
        let fixed = LoopClosureOptions {
            window_growth: 0.0,
            ..o
        };
        assert_eq!(fixed.window_for(1000.0, false), o.window);
    }
}
