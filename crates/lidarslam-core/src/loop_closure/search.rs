//! The local loop-closure search of one node against one finished submap: steps 1-3
//! of the module's list (branch and bound in a window, the score where the submap saw,
//! ICP refinement and its covariance checks).

use super::LoopClosureOptions;
use crate::error::Result;
use crate::geometry::{within, Pose2};
use crate::matching::branch_and_bound::{
    BranchAndBoundMatcher, BranchAndBoundOptions, BranchAndBoundTarget,
};
use crate::matching::icp::Icp;
use crate::matching::search::SearchWindow;
use crate::matching::ScanMatcher;
use crate::submap::LoopTarget;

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
    let seen_only = options.min_seen > 0.0;
    // The grid holds only returns within the submap's grid range: farther points would
    // only lower the score. ICP uses them all.
    let r2 = submap.grid_range * submap.grid_range;
    let near: Vec<[f64; 2]>;
    let search_points = if points.iter().all(|p| within(p, r2)) {
        points
    } else {
        near = points.iter().copied().filter(|p| within(p, r2)).collect();
        &near[..]
    };
    // Over all points, a match scoring `min_score` where the submap saw scores at least
    // `min_score * min_seen`: the bar branch and bound prunes with.
    let bar = if seen_only {
        min_score * options.min_seen.min(1.0)
    } else {
        min_score
    };
    let bnb = BranchAndBoundMatcher {
        options: BranchAndBoundOptions {
            window,
            min_score: bar,
            prune_below_min_score: true,
            prior: None,
        },
    };
    let coarse = bnb.match_scan(target, search_points, initial)?;
    if !coarse.converged {
        return Ok(None);
    }
    // The fraction of the points where the submap saw, and their mean grid value.
    let (score, seen) = if seen_only {
        let placed: Vec<[f64; 2]> = coarse
            .pose
            .transform_points(search_points)
            .into_iter()
            .filter(|p| submap.seen.contains(*p))
            .collect();
        let fraction = placed.len() as f64 / search_points.len().max(1) as f64;
        if placed.is_empty() || fraction < options.min_seen {
            return Ok(None);
        }
        let grid = target.grid();
        let sum: f64 = placed.iter().map(|p| grid.value_at(*p) as f64).sum();
        (sum / placed.len() as f64, placed.len())
    } else {
        (coarse.score, search_points.len())
    };
    if score < min_score {
        return Ok(None);
    }
    let refined = Icp {
        options: options.icp,
    }
    .match_scan(icp_target, points, &coarse.pose)?;
    // ICP's inlier fraction among the points that can have a correspondence: those
    // where the submap saw, and the far ones (the submap keeps its far returns for ICP).
    let icp_score = if seen_only {
        let matchable = seen + (points.len() - search_points.len());
        (refined.score * points.len() as f64 / matchable.max(1) as f64).min(1.0)
    } else {
        refined.score
    };
    if icp_score < options.min_icp_score {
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
        && largest <= options.max_std_m * options.max_std_m
        && largest <= ratio2 * smallest)
    {
        return Ok(None);
    }
    Ok(Some(Closure {
        pose: refined.pose,
        score,
        icp_score,
    }))
}
