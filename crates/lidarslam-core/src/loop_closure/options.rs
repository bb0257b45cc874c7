//! Options of loop closure: the local search, the checks on what it finds, and the
//! global search.

use crate::matching::icp::IcpOptions;
use crate::matching::search::SearchWindow;
use crate::options::Angle;

crate::options! {
    /// Loop closure: nodes searched against finished submaps, the closures checked and
    /// confirmed before they enter the pose graph.
    pub struct LoopClosureOptions {
        /// Search for loop closures (false = tracking only).
        pub enabled: bool = true;
        /// Search from every n-th node.
        pub every: usize = 10 => count_within(1, 1_000_000);
        /// Submaps whose anchor is farther than this from the node (metres) are not searched
        /// (plus what a grown window adds).
        pub max_distance_m: f64 = 12.0 => within(0.0, 1000.0);
        /// Search window around the current estimate, metres (each way)...
        internal window_m: f64 = 2.0 => within(0.0, MAX_WINDOW_M);
        /// ...and degrees (each way).
        internal window_deg: Angle = Angle::degrees(30.0) => angle_up_to(180.0);
        /// The widest window, metres: used when the frontend's score says tracking is weak,
        /// and the limit of the window's growth with the distance travelled without a
        /// closure...
        internal wide_window_m: f64 = 5.0 => within(0.0, MAX_WINDOW_M);
        /// ...and degrees.
        internal wide_window_deg: Angle = Angle::degrees(45.0) => angle_up_to(180.0);
        /// Growth of the window (metres of window per metre travelled since the last
        /// accepted closure), from the base window up to the wide one; the angular window
        /// grows in proportion. Drift grows with the distance travelled, so must the search.
        internal window_growth: f64 = 0.01 => non_negative;
        /// Frontend scores below this trigger the wide window.
        internal weak_tracking_score: f64 = 0.5 => fraction;
        /// Minimum branch-and-bound score (mean probability) of a closure.
        pub min_score: f64 = 0.65 => fraction;
        /// The minimum score in a window grown beyond the base one (more candidates, more
        /// chances of a look-alike place).
        internal wide_min_score: f64 = 0.65 => fraction;
        /// A closure that moves its node away from the current estimate waits until another
        /// one, found within this many nodes of it, agrees with it (0 = no confirmation
        /// needed); accepted closures of nodes within this many of those that contradict
        /// them are their rivals (`consistency.rs`)...
        internal confirm_within: usize = 100;
        /// ...to within this many metres...
        internal confirm_m: f64 = 0.3 => non_negative;
        /// ...and degrees.
        internal confirm_deg: Angle = Angle::degrees(3.0) => angle_up_to(180.0);
        /// Every closure that disagrees with the current estimate by more than the
        /// tolerance waits for confirmation, not only those from grown windows.
        internal confirm_all: bool = true;
        /// Minimum ICP inlier fraction after refinement.
        internal min_icp_score: f64 = 0.75 => fraction;
        /// Nodes closer than this many to the submap's anchor are already tied to it by
        /// tracking: not searched against it.
        internal min_node_gap: usize = 60;
        /// At most this many (the nearest) submaps are searched per node...
        internal max_candidates: usize = 3 => count_within(0, 100);
        /// ...but one where a closure of a node less than this many metres of path back
        /// agreed with the estimate is not searched: its slot is spent, the search skipped
        /// (`budget.rs`; 0 = search every candidate).
        internal tied_path_m: f64 = 3.0 => within(0.0, 1000.0);
        /// ...no two of them fewer than this many submaps apart (1 = the nearest, whatever
        /// their age).
        internal candidate_spacing: usize = 1;
        /// Largest translational standard deviation (ICP's covariance, metres) of an
        /// accepted closure.
        internal max_std_m: f64 = 0.02 => non_negative;
        /// Largest ratio of the largest to the smallest translational standard deviation
        /// (corridors slide along their axis).
        internal max_anisotropy: f64 = 2.0 => non_negative;
        /// Scores count only the node's points where the submap's scans saw, and at least
        /// this fraction of them must be there (0 = every point counts). A pass the other
        /// way round through a corridor sees the far side of what the old pass saw: at the
        /// right pose only a third to a half of its points land where the old pass looked,
        /// and they alone say how well it fits.
        internal min_seen: f64 = 0.3 => fraction;
        /// ICP refinement of a closure against the submap's fused points.
        internal icp: IcpOptions = IcpOptions {
            max_correspondence_m: 0.3,
            kernel_scale_m: 0.05,
            ..IcpOptions::default()
        };
        /// The search that does not trust the current estimate.
        pub global: GlobalSearchOptions = GlobalSearchOptions::default();
    }
}

crate::options! {
    /// Options of the global search: a node that no closure has tied to the map for a while
    /// is searched against finished submaps far beyond the local windows, near each
    /// submap's own path and at every heading, on a coarse grid first (Hess et al. 2016's
    /// branch and bound on a coarser pyramid), then verified as a local closure.
    ///
    /// Tracking that jumps (a turn mis-matched where a passer-by fills the scan) leaves the
    /// estimate tens of metres off by the time the robot comes back, beyond any window
    /// around it: the Freiburg hospital's return is 90-130 m away from where it is
    /// estimated. A global closure is never taken on its own: it waits for one from a later
    /// node that agrees with it through the tracking between the two (see `acceptance.rs`; `candidates.rs`
    /// also searches the submaps where a waiting closure puts later nodes), and is dropped
    /// when another from the same node puts the node elsewhere (a look-alike place).
    ///
    /// On by default: what it does on the benchmark's logs is in BENCHMARKS.md
    /// ("Measured in the tenth session").
    pub struct GlobalSearchOptions {
        /// Search from every n-th node (a multiple of the loop search's `every` is
        /// searched; 0 = no global search), once 100 nodes have passed without an
        /// accepted closure (`after`, in `loop_closure/options.rs`).
        pub every: usize = 20;
        /// The global search starts once this many nodes have passed without an
        /// accepted closure.
        internal after: usize = 100;
        /// Cell of the coarse grid, metres.
        internal cell_m: f64 = 0.2 => within(MIN_CELL_M, MAX_CELL_M);
        /// Pyramid depth of the coarse grids (blocks of up to 2^(depth-1) cells).
        internal pyramid_depth: usize = 6 => count_within(1, 16);
        /// Heading window, degrees each way (180 = every heading).
        internal heading_window_deg: Angle = Angle::degrees(180.0) => angle_up_to(180.0);
        /// The heading window is searched in sectors at most this wide, each for its own
        /// best: one best over all headings can be a look-alike that fails verification
        /// while the truth, a little lower on the coarse grid, lies at another heading.
        internal sector_deg: Angle = Angle::degrees(45.0) => angle_within(1.0, 360.0);
        /// Minimum coarse score of a candidate (it is then verified as a local closure).
        internal min_score: f64 = 0.6 => fraction;
        /// At most this many of the sectors' best coarse candidates are verified.
        internal verified: usize = 3 => count_within(1, 64);
        /// Submaps are searched when their anchor lies within the local search's reach plus
        /// this fraction of the path since the last closure tying this stretch to them.
        internal drift_rate: f64 = 0.25 => non_negative;
        /// Searched submaps' anchors lie at least this far apart (metres): neighbours
        /// cover nearly the same place.
        internal spacing_m: f64 = 8.0 => non_negative;
        /// At most this many submaps per search (the nearest, spaced).
        internal max_candidates: usize = 48 => count_within(0, 1000);
        /// The node is looked for near the submap's own path (its nodes' positions), where
        /// a revisit passes: in the box of the path grown by this many metres, cut to the
        /// submap's extent, searched as the square centred on that box whose side is the
        /// box's longer one (0 = over the submap's whole extent).
        internal path_margin_m: f64 = 5.0 => within(0.0, 100.0);
        /// The query is the node's scan fused with this many nodes before it (their
        /// tracked poses): a few metres of travel tell places apart better than one scan.
        internal query_nodes: usize = 20 => count_within(0, 1000);
        /// At most about this many query points are scored (every n-th of the query).
        internal query_points: usize = 100 => count_within(1, 10_000);
        /// Also search the submaps of this many places that look most like the node's
        /// surroundings, beyond the local reach, however far the estimate puts them
        /// (rotation-invariant place signatures, see `place.rs`; 0 = off). Each is
        /// searched on the coarse grid around the pose its signature gives, then
        /// verified as the others are. Off by default: see BENCHMARKS.md ("Place
        /// signatures").
        pub places: usize = 0 => count_within(0, 64);
    }
}

impl LoopClosureOptions {
    /// The base search window.
    pub fn window(&self) -> SearchWindow {
        SearchWindow {
            linear: self.window_m,
            angular: self.window_deg.rad(),
        }
    }

    /// The widest search window.
    pub fn wide_window(&self) -> SearchWindow {
        SearchWindow {
            linear: self.wide_window_m,
            angular: self.wide_window_deg.rad(),
        }
    }

    /// Farthest a submap's anchor can be from a node and still be searched locally:
    /// `max_distance_m` plus what the widest window adds beyond the base one.
    pub fn reach(&self) -> f64 {
        self.max_distance_m + (self.wide_window_m - self.window_m).max(0.0)
    }

    /// Is `window` wider than the base `window` on either axis?
    pub fn is_grown(&self, window: &SearchWindow) -> bool {
        window.linear > self.window_m || window.angular > self.window_deg.rad()
    }

    /// The search window after travelling `travelled` metres since the last accepted
    /// closure, or the widest one if tracking is weak.
    pub fn window_for(&self, travelled: f64, weak: bool) -> SearchWindow {
        let (base, wide) = (self.window(), self.wide_window());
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
