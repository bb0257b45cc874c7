//! The global search: a node matched at every heading against a far finished submap,
//! near that submap's own path, on a coarse grid, its best candidates verified as local
//! closures (see [`super::GlobalSearchOptions`]).

use super::search::{search, Closure};
use super::LoopClosureOptions;
use crate::error::Result;
use crate::geometry::Pose2;
use crate::grid::cell_set::CellSet;
use crate::matching::branch_and_bound::{
    BranchAndBoundMatcher, BranchAndBoundOptions, BranchAndBoundTarget,
};
use crate::matching::search::SearchWindow;
use crate::matching::ScanMatcher;
use crate::options::Angle;
use crate::submap::LoopTarget;

/// The global search of one finished submap (see [`super::GlobalSearchOptions`]):
/// `query` (robot frame, see [`global_query`]) searched near `path` (the submap's nodes'
/// positions in its frame, see `path_margin_m`; empty = over the submap's whole extent)
/// at headings within `global.heading_window_deg` of `heading` on a coarse grid, each
/// sector of at most `sector_deg` for its own best; the best `verified` of those
/// reaching `global.min_score` are searched again at full resolution in a small window,
/// with the node's own scan `points`, and checked as [`search`] checks a local closure;
/// the verified one scoring best is returned.
pub fn global_search(
    options: &LoopClosureOptions,
    submap: &LoopTarget,
    query: &[[f64; 2]],
    points: &[[f64; 2]],
    heading: f64,
    path: &[[f64; 2]],
) -> Result<Option<Closure>> {
    let g = &options.global;
    let near = submap.points();
    if near.is_empty() || query.is_empty() {
        return Ok(None);
    }
    let coarse = submap.build_coarse_bnb(g.cell_m, g.pyramid_depth)?;
    let query = subsample(query, g.query_points);
    let query = &query[..];
    let b = crate::grid::bounding_box(near.iter().copied())?;
    // A revisit passes where the robot has been: the node is looked for near the
    // submap's own path, in the box of the path grown by `path_margin_m` and cut to the
    // submap's extent (searched as the square on that box, branch and bound's window).
    let b = if path.is_empty() || g.path_margin_m <= 0.0 {
        b
    } else {
        let p = crate::grid::bounding_box(path.iter().copied())?;
        let m = g.path_margin_m;
        [
            (p[0] - m).max(b[0]),
            (p[1] - m).max(b[1]),
            (p[2] + m).min(b[2]),
            (p[3] + m).min(b[3]),
        ]
    };
    if !(b[0] <= b[2] && b[1] <= b[3]) {
        return Ok(None);
    }
    // The heading window in sectors of at most `sector_deg`, each searched for its own best:
    // one best over all headings can be a look-alike that fails verification while the
    // truth, a little lower on the coarse grid, lies at another heading.
    let angular = g.heading_window_deg.rad().min(std::f64::consts::PI);
    let sectors = (2.0 * angular / g.sector_deg.rad()).ceil().max(1.0) as usize;
    let half = angular / sectors as f64;
    let mut hits = Vec::new();
    for k in 0..sectors {
        let centre_heading = heading - angular + (2 * k + 1) as f64 * half;
        let centre = Pose2::new(0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]), centre_heading);
        let window = SearchWindow {
            linear: 0.5 * (b[2] - b[0]).max(b[3] - b[1]),
            angular: half,
        };
        let found = coarse_match(options, &coarse, query, &centre, window)?;
        if found.converged {
            hits.push(found);
        }
    }
    if hits.is_empty() {
        return Ok(None);
    }
    // Best coarse score first; ties in sector order.
    hits.sort_by(|a, b| b.score.total_cmp(&a.score));
    drop(coarse);
    let fine = submap.build_bnb()?;
    let (verify, local) = verification(options, submap);
    // The verified candidate that scores best at full resolution.
    let mut best: Option<Closure> = None;
    for hit in hits.iter().take(g.verified) {
        if let Some(c) = search(&verify, submap, &fine, points, &hit.pose, local)? {
            if best.is_none_or(|b| c.score > b.score) {
                best = Some(c);
            }
        }
    }
    Ok(best)
}

/// The search of one finished submap at a place that looks like the node's surroundings
/// (see [`super::place`]): `query` (robot frame, see [`global_query`]) searched in
/// `window` around `centre` (the node's pose in the submap's frame that the place's
/// signature gives) on the coarse grid; an optimum reaching `global.min_score` is searched
/// again at full resolution with the node's own scan `points` on the submap's target
/// `fine`, and checked as the global search's candidates are.
pub fn place_search(
    options: &LoopClosureOptions,
    submap: &LoopTarget,
    fine: &BranchAndBoundTarget,
    query: &[[f64; 2]],
    points: &[[f64; 2]],
    centre: &Pose2,
    window: SearchWindow,
) -> Result<Option<Closure>> {
    let g = &options.global;
    if submap.points().is_empty() || query.is_empty() {
        return Ok(None);
    }
    let coarse = submap.build_coarse_bnb(g.cell_m, g.pyramid_depth)?;
    let query = subsample(query, g.query_points);
    let found = coarse_match(options, &coarse, &query, centre, window)?;
    if !found.converged {
        return Ok(None);
    }
    drop(coarse);
    let (verify, local) = verification(options, submap);
    search(&verify, submap, fine, points, &found.pose, local)
}

/// About `n` of `query`'s points (every k-th).
fn subsample(query: &[[f64; 2]], n: usize) -> Vec<[f64; 2]> {
    let stride = query.len().div_ceil(n.max(1)).max(1);
    query.iter().step_by(stride).copied().collect()
}

/// The branch-and-bound optimum of `query` on a submap's coarse grid, in `window` around
/// `centre`, pruned below the global search's `min_score`.
fn coarse_match(
    options: &LoopClosureOptions,
    coarse: &BranchAndBoundTarget,
    query: &[[f64; 2]],
    centre: &Pose2,
    window: SearchWindow,
) -> Result<crate::matching::MatchResult> {
    BranchAndBoundMatcher {
        options: BranchAndBoundOptions {
            window,
            min_score: options.global.min_score,
            prune_below_min_score: true,
            prior: None,
        },
    }
    .match_scan(coarse, query, centre)
}

/// The options and window a coarse candidate is verified with: a small window at full
/// resolution, with the node's own scan and the local search's checks, bars and scoring
/// (only where the submap saw, `min_seen`). A node that comes back to a place sees much
/// of it from beyond the edge of what the old pass saw, so over all of its points even
/// the right pose scores low (the hospital's return: BENCHMARKS.md, "The hospital's
/// unstable return"); a look-alike is left to the confirmation that every global closure
/// waits for (`acceptance.rs`).
fn verification(
    options: &LoopClosureOptions,
    submap: &LoopTarget,
) -> (LoopClosureOptions, SearchWindow) {
    let g = &options.global;
    let step = crate::matching::search::angular_step(g.cell_m, submap.grid_range);
    let local = SearchWindow {
        linear: 2.0 * g.cell_m,
        angular: (2.0 * step).max(2f64.to_radians()),
    };
    let verify = LoopClosureOptions {
        window_m: local.linear,
        window_deg: Angle::radians(local.angular),
        ..*options
    };
    (verify, local)
}

/// The global search's query: the points of `nodes` (each `(pose, points)`, poses in
/// one frame, the last being the query node), in the last node's frame, only returns
/// within `grid_range` of their own scan, one per cell of `resolution` (the first in
/// order).
pub fn global_query(
    nodes: &[(Pose2, &[[f64; 2]])],
    grid_range: f64,
    resolution: f64,
) -> Vec<[f64; 2]> {
    let Some(&(last, _)) = nodes.last() else {
        return Vec::new();
    };
    let r2 = grid_range * grid_range;
    let mut seen = CellSet::new(resolution);
    let mut out = Vec::new();
    for &(pose, points) in nodes.iter().rev() {
        let rel = last.between(&pose);
        for q in points.iter().filter(|p| crate::geometry::within(p, r2)) {
            let p = rel.transform_point(*q);
            if seen.insert(p) {
                out.push(p);
            }
        }
    }
    out
}
