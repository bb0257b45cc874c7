//! Options of loop closure: the local search, the checks on what it finds, and the
//! global search.

use crate::matching::icp::IcpOptions;
use crate::matching::search::SearchWindow;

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
