//! Step 2 of the frontend: the scan's pose against the older active submap, found by a
//! ladder of searches that widens only while the match is poor.
//!
//! 1. ICP from the prediction (kept alone with `correlative = Fallback` if it scores
//!    `icp_min_score` within the window).
//! 2. Correlative search in `window` (Olson 2009), refined by ICP held toward the
//!    prediction.
//! 3. Below `retry_below_score`: the same in `retry_window` (a turn the prediction
//!    missed); the higher inlier fraction wins.
//! 4. Still below it, or with the optimum on its window's edge (the truth may lie
//!    beyond: a trust region's test), or whatever the match once the log is known to
//!    be sparse, if `wide_window` reaches beyond the retry window and the log is
//!    sparse (`regime.rs`; never on a dense log): branch and
//!    bound (Hess et al. 2016, Sec. V) on a coarse grid of the submap, in the window halfway (in ratio) between the retry window and the wide
//!    one, then in the wide one; each optimum searched again as in step 2 around
//!    itself, the refinement still held toward the prediction (where the scan cannot
//!    see, as along a corridor, the prediction is all there is). A scan a metre and
//!    tens of degrees from its prediction (a sparse log, dropped frames, a hand-carried
//!    sensor) is found here; branch and bound makes the wide windows affordable.
//!
//! Step 4 searches with, and compares by, the fit (the mean grid value of the points,
//! Hess et al. 2016, eq. 6, at the refined pose: unlike the inlier fraction it does not
//! saturate, so two matches a few degrees apart are told apart) less the cost of a
//! motion prior ([`MotionPrior`]): flat over the retry window, Gaussian beyond it with
//! the spread of the recent prediction errors (`Frontend::prior`). Without the prior, a
//! corridor whose axis the scan cannot see would be matched anywhere along it; with it,
//! a far match wins only by fitting much better.

use super::Frontend;
use crate::error::Result;
use crate::geometry::Pose2;
use crate::matching::branch_and_bound::{
    BranchAndBoundMatcher, BranchAndBoundOptions, BranchAndBoundTarget, MotionPrior,
};
use crate::matching::correlative::{CorrelativeMatcher, CorrelativeOptions};
use crate::matching::icp::Icp;
use crate::matching::search::SearchWindow;
use crate::matching::ScanMatcher;

/// The ladder's result: pose in the local frame, score, and whether its search missed
/// (ICP left the searched window's optimum: the pose lies outside the window).
pub(super) struct Track {
    pub pose: Pose2,
    pub score: f64,
    pub missed: bool,
    /// The search's optimum lay on its window's edge (the ladder widens; only tested
    /// when it can, `wide_window_m` beyond the retry window).
    pub edge: bool,
}

/// Does `m` stay within `linear` metres and `angular` radians of `from`?
fn near(m: &Pose2, from: &Pose2, linear: f64, angular: f64) -> bool {
    let d = from.between(m);
    d.x.hypot(d.y) <= linear && d.theta.abs() <= angular
}

impl Frontend {
    /// The ladder for one scan (`points` in the robot frame) predicted at `predicted`.
    pub(super) fn track(
        &mut self,
        points: &[[f64; 2]],
        predicted: &Pose2,
        prior: MotionPrior,
    ) -> Result<Track> {
        let o = self.options;
        let sparse = self.motion.sparse(&o);
        // Sparse, and not merely undecided (one selection over the history, not two).
        let known_sparse = sparse && self.motion.decided();
        let target = *self.active.first().ok_or(crate::Error::Internal {
            what: "tracking without an active submap".into(),
        })?;
        let submap = self.map.submap_mut(target);
        let anchor = submap.anchor_local;
        let initial = anchor.between(predicted);
        let icp = Icp { options: o.icp };
        let direct = icp.match_scan(submap.icp_target()?, points, &initial)?;
        let direct_ok = direct.converged
            && direct.score >= o.icp_min_score
            && near(&direct.pose, &initial, o.window_m, o.window_deg.rad());
        if direct_ok && o.correlative == super::Correlative::Fallback {
            return Ok(Track {
                pose: anchor.compose(&direct.pose),
                score: direct.score,
                missed: false,
                edge: false,
            });
        }
        self.stats.correlative_runs += 1;
        let submap = &self.map.submaps()[target];
        let grid = submap.grid().ok_or(crate::Error::EmptyScan {
            what: "active submap grid",
        })?;
        // The search uses the returns within `search_range_m` (and the grid's range: no
        // farther one is in the grid): far points would shrink its angular step (Hess et
        // al. 2016, eq. 7) and multiply its cost; ICP uses them all.
        // (`hypot`, not the grids' squared test `geometry::within`: the two can round
        // differently for a return at the range itself, and this one is measured so.)
        let range = o.search_range_m.min(submap.grid_range());
        let near_points: Vec<[f64; 2]> = points
            .iter()
            .copied()
            .filter(|p| p[0].hypot(p[1]) <= range)
            .collect();
        // With fewer near returns than a wall's worth (20), the search keeps them all:
        // too few points would make its score meaningless, and then the cost is small.
        let search_points = if near_points.len() >= 20 {
            &near_points[..]
        } else {
            points
        };
        let icp_target = submap.built_icp_target().ok_or(crate::Error::EmptyScan {
            what: "active submap points",
        })?;
        let retry = o.retry_window();
        let wide = o.wide_window();
        // Only on a sparse log (`regime.rs`): on a dense one a far match is a look-alike.
        let reaches = wide.linear > retry.linear && sparse;
        // The search's angular step (eq. 7), for the edge test.
        let step = if reaches {
            let d_max = search_points
                .iter()
                .map(|p| p[0].hypot(p[1]))
                .fold(0.0, f64::max);
            crate::matching::search::angular_step(o.submap.cell_m, d_max)
        } else {
            0.0
        };
        // How well the search's points fit the submap's grid at `pose`: their mean grid
        // value (Hess et al. 2016, eq. 6). Step 4 compares by it: unlike the inlier
        // fraction it does not saturate (every point within the correspondence distance
        // counts fully there), so two matches a few degrees apart are told apart.
        let fit = |pose: &Pose2| {
            let sum: f64 = search_points
                .iter()
                .map(|p| grid.value_at(pose.transform_point(*p)) as f64)
                .sum();
            sum / search_points.len().max(1) as f64
        };
        // Correlative search in `window` around `centre`, then ICP held toward `centre`;
        // the refinement may not leave the cell and angular step the search resolved.
        let search_and_refine = |centre: &Pose2, window: SearchWindow| -> Result<Track> {
            let search = CorrelativeMatcher {
                options: CorrelativeOptions {
                    window,
                    min_score: 0.0,
                },
            };
            let coarse = search.match_scan(grid, search_points, centre)?;
            // The optimum on the window's edge: the best pose may lie beyond it.
            let d = [
                coarse.pose.x - centre.x,
                coarse.pose.y - centre.y,
                crate::geometry::wrap_angle(coarse.pose.theta - centre.theta),
            ];
            let edge = reaches
                && (d[0].abs().max(d[1].abs()) > window.linear - 0.5 * o.submap.cell_m
                    || d[2].abs() > window.angular - 0.5 * step);
            let refined = icp.match_with_prior(icp_target, points, &coarse.pose, &initial)?;
            // Two cells and two degrees: a little more than the search's own resolution
            // (one cell, and an angular step of about a degree at the submaps' ranges),
            // so that a refinement within the optimum's basin is kept.
            let cell = 2.0 * o.submap.cell_m;
            let missed = !near(&refined.pose, &coarse.pose, cell, 2f64.to_radians());
            // A missed refinement keeps the window's optimum.
            let pose = if missed { coarse.pose } else { refined.pose };
            Ok(Track {
                pose,
                score: refined.score,
                missed,
                edge,
            })
        };
        let mut best = search_and_refine(&initial, o.window())?;
        if direct_ok && direct.score > best.score {
            best = Track {
                pose: direct.pose,
                score: direct.score,
                missed: false,
                edge: false,
            };
        }
        if best.score < o.retry_below_score {
            self.stats.retries += 1;
            let retry = search_and_refine(&initial, retry)?;
            if retry.score > best.score {
                best = retry;
            } else {
                best.edge |= retry.edge;
            }
        }
        // Steps 4-5: branch and bound on a coarse grid, in the wide window, and first in
        // the one halfway (in ratio) between it and the retry window.
        let middle = SearchWindow {
            linear: (wide.linear * retry.linear).sqrt(),
            angular: (wide.angular * retry.angular).sqrt(),
        };
        let mut coarse_grid: Option<BranchAndBoundTarget> = None;
        for window in [middle, wide] {
            // On a log known to be sparse the wide steps always run: there the cheap
            // match can score well a metre from the truth (a corridor's walls fit
            // nearly as well all along it), so its score says little; the fit less the
            // prior decides. Until the log is known, only a poor match escalates.
            if !reaches || (!known_sparse && best.score >= o.retry_below_score && !best.edge) {
                break;
            }
            self.stats.wide_searches += 1;
            let target = match coarse_grid {
                Some(ref g) => g,
                None => coarse_grid.insert(submap.coarse_bnb_target(o.wide_cell_m)?),
            };
            let found = BranchAndBoundMatcher {
                options: BranchAndBoundOptions {
                    window,
                    min_score: 0.0,
                    prune_below_min_score: false,
                    prior: Some(prior),
                },
            }
            .match_scan(target, search_points, &initial)?;
            let found = search_and_refine(&found.pose, o.window())?;
            let posterior = |t: &Track| fit(&t.pose) - prior.cost_of(&initial, &t.pose);
            if posterior(&found) > posterior(&best) {
                self.stats.wide_matches += 1;
                best = found;
            }
        }
        best.pose = anchor.compose(&best.pose);
        Ok(best)
    }
}
