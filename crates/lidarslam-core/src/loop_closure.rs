//! Loop closure: new nodes matched against finished submaps (Hess et al. 2016, Sec. V).
//!
//! Steps, for a node and a finished submap whose anchor is near the node's current
//! global estimate:
//! 1. The node's pose in the submap frame, from the current global estimates, is the
//!    centre of a branch-and-bound search over the submap's pyramid (exact: the same
//!    optimum as an exhaustive search of the window).
//! 2. A match scoring below `min_score` is discarded. With `min_seen` (on by default)
//!    both scores count only the node's points that land where the submap's scans saw
//!    ([`crate::submap::SeenMask`]), of which there must be at least that fraction: a
//!    pass through a corridor the other way round, with a lidar that looks ahead, sees
//!    the far side of what the old pass saw.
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
    /// Scores count only the node's points where the submap's scans saw
    /// ([`crate::submap::SeenMask`]), and at least this fraction of them must be there
    /// (0 = every point counts). A pass the other way round through a corridor sees
    /// the far side of what the old pass saw: at the right pose only a third to a half
    /// of its points land where the old pass looked, and they alone say how well it fits.
    pub min_seen: f64,
    /// The search that does not trust the current estimate (see [`GlobalSearchOptions`]).
    pub global: GlobalSearchOptions,
}

/// Options of the global search: a node that no closure has tied to the map for a while
/// is searched against finished submaps far beyond the local windows, near each
/// submap's own path and at every heading, on a coarse grid first (Hess et al. 2016's
/// branch and bound on a coarser pyramid), then verified as a local closure.
///
/// Tracking that jumps (a turn mis-matched where a passer-by fills the scan) leaves the
/// estimate tens of metres off by the time the robot comes back, beyond any window
/// around it: the Freiburg hospital's return is 90-130 m away from where it is
/// estimated. A global closure is never taken on its own: it waits for one from a later
/// node that agrees with it through the tracking between the two (see `Slam`, which
/// also searches the submaps where a waiting closure puts later nodes), and is dropped
/// when another from the same node puts the node elsewhere (a look-alike place).
///
/// On by default (every 20th node). On the hospital it ties the return to the first
/// loop (4.64 -> 0.21 m, wall 17 -> 52 s); Intel and Freiburg 079 are unchanged
/// (BENCHMARKS.md, "Measured in the tenth session").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GlobalSearchOptions {
    /// Search from every n-th node (a multiple of the loop search's `every` is searched;
    /// 0 = no global search)...
    pub every: usize,
    /// ...once this many nodes have passed without an accepted closure.
    pub after: usize,
    /// Cell of the coarse grid, metres.
    pub resolution: f64,
    /// Heading window, ± radians (pi = every heading).
    pub angular: f64,
    /// Minimum coarse score of a candidate (it is then verified as a local closure).
    pub min_score: f64,
    /// Submaps are searched when their anchor lies within the local search's reach plus
    /// this fraction of the path since the last closure tying this stretch to them.
    pub drift_rate: f64,
    /// Searched submaps' anchors lie at least this far apart (metres): neighbours
    /// cover nearly the same place.
    pub spacing: f64,
    /// At most this many submaps per search (the nearest, spaced).
    pub max_candidates: usize,
    /// The node is looked for near the submap's own path (its nodes' positions), where
    /// a revisit passes: in the box of the path grown by this many metres, cut to the
    /// submap's extent, searched as the square centred on that box whose side is the
    /// box's longer one (0 = over the submap's whole extent).
    pub path_margin: f64,
    /// The minimum branch-and-bound and ICP scores of a coarse candidate verified with
    /// the node's own scan, below the local search's: a node that comes back to a
    /// place sees it from the edge of what the old pass saw, and the closure waits
    /// for a second one anyway.
    pub verify_min_score: f64,
    pub verify_min_icp_score: f64,
    /// The query is the node's scan fused with this many nodes before it (their
    /// tracked poses): a few metres of travel tell places apart better than one scan.
    pub query_nodes: usize,
}

impl Default for GlobalSearchOptions {
    fn default() -> Self {
        GlobalSearchOptions {
            every: 20,
            after: 100,
            resolution: 0.2,
            angular: std::f64::consts::PI,
            min_score: 0.6,
            drift_rate: 0.25,
            spacing: 8.0,
            max_candidates: 48,
            query_nodes: 20,
            path_margin: 5.0,
            verify_min_score: 0.55,
            verify_min_icp_score: 0.7,
        }
    }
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
            window_growth: 0.01,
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
            min_seen: 0.3,
            global: GlobalSearchOptions::default(),
        }
    }
}

impl LoopClosureOptions {
    /// Farthest a submap's anchor can be from a node and still be searched locally:
    /// `max_distance` plus what the widest window adds beyond the base one.
    pub fn reach(&self) -> f64 {
        self.max_distance + (self.wide_window.linear - self.window.linear).max(0.0)
    }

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
    let seen_only = options.min_seen > 0.0;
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
        && largest <= options.max_std * options.max_std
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

/// Pyramid depth of the global search's coarse grids (blocks of up to 64 cells).
const GLOBAL_DEPTH: usize = 6;
/// The global search's heading sectors are at most this wide (radians).
const SECTOR: f64 = std::f64::consts::FRAC_PI_4;
/// At most this many of the sectors' best coarse candidates are verified.
const GLOBAL_VERIFIED: usize = 3;
/// At most about this many query points are scored (every n-th of the query).
const GLOBAL_QUERY_POINTS: usize = 100;

/// The global search of one finished submap (see [`GlobalSearchOptions`]): `query`
/// (robot frame, see [`global_query`]) searched near `path` (the submap's nodes'
/// positions in its frame, see `GlobalSearchOptions::path_margin`; empty = over the
/// submap's whole extent) at headings within `global.angular` of `heading` on a coarse grid, each
/// 45-degree sector for its own best; the best three of those reaching
/// `global.min_score` are searched again at full resolution in a small window, with
/// the node's own scan `points`, and checked as [`search`] checks, with the bar of
/// `global.verify_min_score` and `global.verify_min_icp_score`; the verified one
/// scoring best is returned.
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
    let coarse = submap.build_coarse_bnb(g.resolution, GLOBAL_DEPTH)?;
    let stride = query.len().div_ceil(GLOBAL_QUERY_POINTS.max(1)).max(1);
    let query: Vec<[f64; 2]> = query.iter().step_by(stride).copied().collect();
    let query = &query[..];
    let b = crate::grid::bounding_box(near.iter().copied())?;
    // A revisit passes where the robot has been: the node is looked for near the
    // submap's own path, in the box of the path grown by `path_margin` and cut to the
    // submap's extent (searched as the square on that box, branch and bound's window).
    let b = if path.is_empty() || g.path_margin <= 0.0 {
        b
    } else {
        let p = crate::grid::bounding_box(path.iter().copied())?;
        let m = g.path_margin;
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
    // The heading window in sectors of at most `SECTOR`, each searched for its own best:
    // one best over all headings can be a look-alike that fails verification while the
    // truth, a little lower on the coarse grid, lies at another heading.
    let angular = g.angular.min(std::f64::consts::PI);
    let sectors = (2.0 * angular / SECTOR).ceil().max(1.0) as usize;
    let half = angular / sectors as f64;
    let mut hits = Vec::new();
    for k in 0..sectors {
        let centre_heading = heading - angular + (2 * k + 1) as f64 * half;
        let centre = Pose2::new(0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]), centre_heading);
        let window = SearchWindow {
            linear: 0.5 * (b[2] - b[0]).max(b[3] - b[1]),
            angular: half,
        };
        let found = BranchAndBoundMatcher {
            options: BranchAndBoundOptions {
                window,
                min_score: g.min_score,
                prune_below_min_score: true,
            },
        }
        .match_scan(&coarse, query, &centre)?;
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
    let step = crate::matching::search::angular_step(g.resolution, submap.grid_range);
    let local = SearchWindow {
        linear: 2.0 * g.resolution,
        angular: (2.0 * step).max(2f64.to_radians()),
    };
    let verify = LoopClosureOptions {
        min_score: g.verify_min_score,
        wide_min_score: g.verify_min_score,
        min_icp_score: g.verify_min_icp_score,
        window: local,
        // Its bars are lowered for the edge of the old pass's view already (measured
        // with every point counting; scoring only where the submap saw, on top,
        // accepted wrong global closures on the hospital).
        min_seen: 0.0,
        ..*options
    };
    // The verified candidate that scores best at full resolution.
    let mut best: Option<Closure> = None;
    for hit in hits.iter().take(GLOBAL_VERIFIED) {
        if let Some(c) = search(&verify, submap, &fine, points, &hit.pose, local)? {
            if best.is_none_or(|b| c.score > b.score) {
                best = Some(c);
            }
        }
    }
    Ok(best)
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
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::new();
    for &(pose, points) in nodes.iter().rev() {
        let rel = last.between(&pose);
        for q in points.iter().filter(|p| p[0] * p[0] + p[1] * p[1] <= r2) {
            let p = rel.transform_point(*q);
            let cell = (
                (p[0] / resolution).floor() as i64,
                (p[1] / resolution).floor() as i64,
            );
            if seen.insert(cell) {
                out.push(p);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{scan_points, World};
    use crate::submap::{Submap, SubmapOptions};

    /// The pipeline tests' furnished room (no symmetry to alias).
    fn room() -> World {
        crate::pipeline::tests::furnished_room(vec![
            [6.0, 4.5, 0.6],
            [10.0, 2.0, 0.3],
            [2.5, 7.5, 0.4],
        ])
    }

    /// A finished submap of scans along a short drive, anchored at the first pose.
    fn submap_of(world: &World, poses: &[Pose2]) -> LoopTarget {
        let mut submap = Submap::new(0, Pose2::IDENTITY, &SubmapOptions::default()).unwrap();
        for p in poses {
            submap
                .insert(&poses[0].between(p), &scan_points(world, p, 360, 20.0))
                .unwrap();
        }
        submap.finish().unwrap();
        submap.loop_target().unwrap()
    }

    /// A submap of a short drive through the furnished room, and a node 5 m from its
    /// anchor: its pose in the submap's frame, its scan and its global query.
    struct FarNode {
        target: LoopTarget,
        truth: Pose2,
        points: Vec<[f64; 2]>,
        query: Vec<[f64; 2]>,
    }

    fn far_node() -> FarNode {
        let world = room();
        let poses: Vec<Pose2> = (0..30)
            .map(|k| Pose2::new(2.5 + 0.25 * k as f64, 3.0 + 0.05 * k as f64, 0.1))
            .collect();
        let target = submap_of(&world, &poses);
        let truth_world = Pose2::new(8.0, 4.0, 2.2);
        let points = scan_points(&world, &truth_world, 360, 20.0);
        let query = global_query(&[(Pose2::IDENTITY, &points[..])], 30.0, 0.2);
        FarNode {
            target,
            truth: poses[0].between(&truth_world),
            points,
            query,
        }
    }

    /// `pose` within `linear` metres and `degrees` of `truth`.
    fn assert_near(pose: &Pose2, truth: &Pose2, linear: f64, degrees: f64) {
        let d = truth.between(pose);
        assert!(
            d.x.hypot(d.y) < linear && d.theta.abs() < degrees.to_radians(),
            "{pose:?} against {truth:?}"
        );
    }

    /// A corridor 40 m long with niches and pillars along it (nothing repeats).
    fn corridor() -> World {
        let mut segments = Vec::new();
        // Walls at y = 0 and y = 3, each broken by niches 0.5 m deep.
        for (y, out, niches) in [
            (
                0.0,
                -0.5,
                [
                    (-8.5, 1.2),
                    (-3.0, 0.8),
                    (3.5, 1.5),
                    (11.0, 1.0),
                    (17.5, 0.9),
                ],
            ),
            (
                3.0,
                0.5,
                [
                    (-6.0, 1.0),
                    (0.5, 1.3),
                    (7.0, 0.9),
                    (13.5, 1.6),
                    (20.0, 1.1),
                ],
            ),
        ] {
            let mut x = -12.0;
            for (start, width) in niches {
                segments.push([x, y, start, y]);
                segments.push([start, y, start, y + out]);
                segments.push([start, y + out, start + width, y + out]);
                segments.push([start + width, y + out, start + width, y]);
                x = start + width;
            }
            segments.push([x, y, 28.0, y]);
        }
        segments.push([-12.0, 0.0, -12.0, 3.0]);
        segments.push([28.0, 0.0, 28.0, 3.0]);
        World::new(
            segments,
            vec![
                [-5.0, 0.6, 0.2],
                [1.8, 2.3, 0.25],
                [3.0, 0.8, 0.15],
                [9.0, 0.7, 0.3],
                [15.0, 2.2, 0.2],
            ],
        )
        .unwrap()
    }

    /// A lidar that looks ahead (180 degrees), as the Freiburg hospital's.
    fn ahead(world: &World, pose: &Pose2) -> Vec<[f64; 2]> {
        scan_points(world, pose, 720, 20.0)
            .into_iter()
            .filter(|p| p[0] > 0.0)
            .collect()
    }

    /// A pass the other way round along a corridor is found by scoring only the points
    /// where the old pass saw (`min_seen`), and not without: the node looks back along
    /// the corridor, half of its points beyond where the old pass looked.
    #[test]
    fn a_pass_the_other_way_round_is_scored_where_the_old_pass_saw() {
        let world = corridor();
        let poses: Vec<Pose2> = (0..30)
            .map(|k| Pose2::new(2.0 + 0.2 * k as f64, 1.5, 0.0))
            .collect();
        let mut submap = Submap::new(0, Pose2::IDENTITY, &SubmapOptions::default()).unwrap();
        for p in &poses {
            submap
                .insert(&poses[0].between(p), &ahead(&world, p))
                .unwrap();
        }
        submap.finish().unwrap();
        let target = submap.loop_target().unwrap();
        let bnb = target.build_bnb().unwrap();
        let truth_world = Pose2::new(3.6, 1.4, std::f64::consts::PI - 0.05);
        let truth = poses[0].between(&truth_world);
        let points = ahead(&world, &truth_world);
        let initial = truth.compose(&Pose2::new(0.6, -0.4, 4f64.to_radians()));
        let seen = LoopClosureOptions::default();
        assert!(seen.min_seen > 0.0);
        let plain = LoopClosureOptions {
            min_seen: 0.0,
            ..seen
        };
        let window = plain.window;
        let fraction = |pose: &Pose2, points: &[[f64; 2]]| {
            points
                .iter()
                .filter(|p| target.seen.contains(pose.transform_point(**p)))
                .count() as f64
                / points.len() as f64
        };
        let f = fraction(&truth, &points);
        assert!(f > 0.4 && f < 0.7, "{f}");
        assert!(search(&plain, &target, &bnb, &points, &initial, window)
            .unwrap()
            .is_none());
        let found = search(&seen, &target, &bnb, &points, &initial, window)
            .unwrap()
            .expect("a closure");
        assert_near(&found.pose, &truth, 0.05, 1.0);
        assert!(found.score >= seen.min_score && found.icp_score >= seen.min_icp_score);
        // Looking back from before the old pass's start, the node sees almost nothing
        // the old pass saw: too little to score.
        let before_world = Pose2::new(0.5, 1.5, std::f64::consts::PI);
        let before = poses[0].between(&before_world);
        let points = ahead(&world, &before_world);
        assert!(fraction(&before, &points) < 0.1);
        assert!(search(&seen, &target, &bnb, &points, &before, window)
            .unwrap()
            .is_none());
    }

    /// A node 5 m away and turned 110 degrees from where the estimate puts it (far
    /// beyond any local window) is found, at the exact pose, by the global search over
    /// every heading, and not when the heading window leaves the truth out.
    #[test]
    fn the_global_search_finds_a_node_whatever_the_estimate() {
        let FarNode {
            target,
            truth,
            points,
            query,
        } = far_node();
        assert!(query.len() < points.len() && !query.is_empty());
        let estimate = truth.theta + 110f64.to_radians();
        let options = LoopClosureOptions::default();
        let found = global_search(&options, &target, &query, &points, estimate, &[])
            .unwrap()
            .expect("a closure");
        assert_near(&found.pose, &truth, 0.03, 0.5);
        let narrow = LoopClosureOptions {
            global: GlobalSearchOptions {
                angular: 45f64.to_radians(),
                ..options.global
            },
            ..options
        };
        let missed = global_search(&narrow, &target, &query, &points, estimate, &[]).unwrap();
        assert!(
            missed.is_none_or(|c| truth.between(&c.pose).x.hypot(truth.between(&c.pose).y) > 0.5),
            "{missed:?}"
        );
    }

    /// The search looks for the node near the submap's own path: found with a path
    /// that passes 1 m from it, not with one 11 m off (the window, the square on the
    /// path's box grown by `path_margin`, then holds only the room's west end), and found
    /// again with that path when the margin is 0 (the whole extent).
    #[test]
    fn the_global_search_keeps_to_the_submaps_path() {
        let FarNode {
            target,
            truth,
            points,
            query,
        } = far_node();
        let estimate = truth.theta + 110f64.to_radians();
        let options = LoopClosureOptions::default();
        // A short path through (truth.x - dx, truth.y + dy).
        let path = |dx: f64, dy: f64| -> Vec<[f64; 2]> {
            (0..5)
                .map(|k| [truth.x - dx - 1.0 + 0.5 * k as f64, truth.y + dy])
                .collect()
        };
        let is_truth = |c: &Option<Closure>| {
            c.is_some_and(|c| {
                let d = truth.between(&c.pose);
                d.x.hypot(d.y) < 0.03 && d.theta.abs() < 0.5f64.to_radians()
            })
        };
        let near = global_search(
            &options,
            &target,
            &query,
            &points,
            estimate,
            &path(0.0, 1.0),
        );
        assert!(is_truth(near.as_ref().unwrap()), "{near:?}");
        let far = path(options.global.path_margin + 6.0, 0.0);
        let off = global_search(&options, &target, &query, &points, estimate, &far).unwrap();
        assert!(!is_truth(&off), "{off:?}");
        let whole = LoopClosureOptions {
            global: GlobalSearchOptions {
                path_margin: 0.0,
                ..options.global
            },
            ..options
        };
        let again = global_search(&whole, &target, &query, &points, estimate, &far).unwrap();
        assert!(is_truth(&again), "{again:?}");
    }

    #[test]
    fn the_global_query_fuses_nodes_in_the_last_frame_one_point_per_cell() {
        let a = [[1.0, 0.0], [1.05, 0.02], [40.0, 0.0]];
        let b = [[0.5, 0.0]];
        let nodes = [
            (Pose2::new(0.0, 0.0, 0.0), &a[..]),
            (Pose2::new(0.5, 0.0, 0.0), &b[..]),
        ];
        let q = global_query(&nodes, 30.0, 0.2);
        // b's point at 0.5 ahead of the last node is a's 1.0 and 1.05 (one cell, b's
        // first), the 40 m return is beyond the grid range.
        assert_eq!(q, vec![[0.5, 0.0]]);
        assert!(global_query(&[], 30.0, 0.2).is_empty());
    }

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
