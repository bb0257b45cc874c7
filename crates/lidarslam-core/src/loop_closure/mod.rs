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
//!    covariance must stay below `max_std_m`, and its translational uncertainty must be
//!    nearly isotropic (the ratio of the axes' standard deviations at most
//!    `max_anisotropy`). This rejects the closures that slide along a corridor, where
//!    branch and bound finds many equally good shifts.
//! 4. The closure is checked against the current estimate: one that moves the node more
//!    than `confirm_m` / `confirm_deg` waits for a second one, from another node, that
//!    agrees with it (`confirm_all`, `confirm_within`), however far it moves the node
//!    (drift is what it corrects; a limit on the correction, tried, held back the true
//!    closures of a drifted loop: `injected_drift_is_undone_by_loop_closure`). The
//!    closures that agree enter together only if no larger mutually consistent set of
//!    accepted closures nearby contradicts them (pairwise consistency maximization,
//!    Mangelson et al. 2018; `consistency.rs`): a look-alike place gives a consistent
//!    pair of wrong closures, but the closures around it put the robot elsewhere. The
//!    closures that agreed with the estimate count among those accepted ones (as
//!    rivals only: they moved nothing, so they confirm no correction).
//! 5. The constraint enters the pose graph with a robust (Huber) kernel
//!    (`[slam.pose_graph] closure_kernel`), so that a false closure that passed 2-4 has bounded
//!    influence instead of bending the map.
//!
//! Files: `options.rs` (what can be set), `search.rs` (steps 1-3 for one node and one
//! submap), `global.rs` (the search that does not trust the estimate),
//! `place.rs` (what a place looks like at any heading: the global search's optional
//! place candidates),
//! `consistency.rs` (which closures agree: the largest consistent set),
//! `candidates.rs` (which submaps a node is searched against, and in which windows:
//! [`LoopCloser::plan`]), `budget.rs` (the submaps the last stretch of path already
//! tied, not searched again), `acceptance.rs` (step 4: [`LoopCloser::decide`]).
//!
//! [`LoopCloser`] owns everything loop closure remembers between nodes (the
//! branch-and-bound cache, the accepted closures, those waiting for confirmation). The
//! pipeline asks it to plan a node's searches, runs them (in the background), and
//! asks it to decide on what they found; it adds the accepted closures to the graph.

mod acceptance;
mod budget;
mod candidates;
mod consistency;
mod global;
mod options;
pub mod place;
mod search;

use std::collections::BTreeSet;
use std::sync::{Arc, OnceLock};

pub use acceptance::Accepted;
pub use global::{global_query, global_search, place_search};
pub use options::{GlobalSearchOptions, LoopClosureOptions};
pub use search::{search, Closure};

use crate::error::Result;
use crate::frontend::FrontendOptions;
use crate::geometry::Pose2;
use crate::map_store::MapStore;
use crate::matching::branch_and_bound::BranchAndBoundTarget;
use crate::matching::search::SearchWindow;

/// What loop closure reads of the system: the graph's current estimate of every node,
/// and the map (submaps, the nodes' tracked poses and scans).
#[derive(Clone, Copy)]
pub struct State<'a> {
    pub estimate: &'a [Pose2],
    pub map: &'a MapStore,
}

/// A submap's branch-and-bound target, built by the first search that needs it.
type BnbCell = Arc<OnceLock<Result<BranchAndBoundTarget>>>;

/// What one node's searches found, in candidate order.
pub type Found = Vec<Result<Option<Closure>>>;

/// The searches planned for one node, as [`LoopCloser::decide`] needs to know them.
pub struct Planned {
    node: usize,
    /// (submap, window) of each search; no window: a global search.
    jobs: Vec<(usize, Option<SearchWindow>)>,
}

/// Counters of what loop closure did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LoopStats {
    /// Local searches (one node against one submap) and global ones.
    pub loop_searches: usize,
    pub global_searches: usize,
    /// Candidate submaps not searched: the last stretch of path had tied them
    /// (`budget.rs`).
    pub loop_searches_spared: usize,
    /// Global closures accepted (see [`GlobalSearchOptions`]).
    pub global_closures: usize,
    /// Global closures dropped because another from the same node put it elsewhere.
    pub global_ambiguous: usize,
    /// Closures dropped because a larger consistent set of accepted closures nearby
    /// contradicts them (`consistency.rs`).
    pub inconsistent: usize,
    /// Accepted closures taken out of the graph again: a larger consistent set
    /// contradicted them.
    pub retracted: usize,
}

/// A loop closure waiting for (or having had) confirmation: node `node`'s pose in node
/// `anchor`'s frame.
#[derive(Clone, Copy, Debug)]
struct Tentative {
    node: usize,
    anchor: usize,
    pose: Pose2,
    accepted: bool,
    /// Found by the global search.
    global: bool,
    /// Accepted because it agreed with the estimate: a rival of the closures that
    /// contradict it, never a partner (it moved nothing, so it confirms no correction).
    agreed: bool,
}

/// Branch-and-bound targets kept at once (each a grid and its pyramid), at least
/// `max_candidates`. Not an option: the cache changes how often a target is rebuilt,
/// never what a search finds (a target is a function of its submap).
const BNB_CACHE: usize = 4;

/// Plans the loop-closure searches of nodes and decides on what they found.
pub struct LoopCloser {
    options: LoopClosureOptions,
    /// What loop closure needs of the frontend's options: the range of the grids' returns
    /// and the nodes per submap.
    grid_range: f64,
    scans_per_submap: usize,
    /// Branch-and-bound targets of recently searched submaps, least recently used first.
    bnb_cache: Vec<(usize, BnbCell)>,
    /// Accepted closures as (submap anchor node, node), in the order found.
    closure_log: Vec<(usize, usize)>,
    /// Accepted closures that agreed with the estimate, as (anchor, node): they tie
    /// their places (`budget.rs`).
    agreed: Vec<(usize, usize)>,
    /// Closures awaiting (or having had) confirmation.
    tentative: Vec<Tentative>,
    /// The anchor of the last submap the global search took in turn.
    global_cursor: usize,
    /// The places of the finished submaps (see [`place`]), in submap order...
    places: Vec<place::Place>,
    /// ...of the first this many submaps.
    places_done: usize,
    /// The node where the frontend was last lost (it started a new map there), while no
    /// closure has tied that map to the submaps before it.
    untied_from: Option<usize>,
    /// The graph's estimate reflects the first this many accepted closures (those of the
    /// last optimization applied): only they tie places together in it.
    reflected: usize,
    /// Accepted closures contradicted by a larger consistent set, not yet taken out of
    /// the graph (`take_retracted`)...
    retracted: Vec<(usize, usize)>,
    /// ...and all ever retracted.
    retracted_all: BTreeSet<(usize, usize)>,
    stats: LoopStats,
}

impl LoopCloser {
    pub fn new(options: LoopClosureOptions, frontend: &FrontendOptions) -> LoopCloser {
        LoopCloser {
            options,
            grid_range: frontend.submap.grid_range_m,
            scans_per_submap: frontend.scans_per_submap,
            bnb_cache: Vec::new(),
            closure_log: Vec::new(),
            agreed: Vec::new(),
            tentative: Vec::new(),
            global_cursor: 0,
            places: Vec::new(),
            places_done: 0,
            untied_from: None,
            reflected: 0,
            retracted: Vec::new(),
            retracted_all: BTreeSet::new(),
            stats: LoopStats::default(),
        }
    }

    pub fn stats(&self) -> LoopStats {
        self.stats
    }

    /// The frontend was lost at `node` (`frontend/lost.rs`): from it on, the estimate says
    /// little about where the nodes are against the older submaps. Until a closure ties
    /// the two, the nodes are also searched against every older submap, however far, by
    /// the global search at its rhythm (not only after `after` nodes without a closure).
    pub fn lost_at(&mut self, node: usize) {
        self.untied_from = Some(node);
    }

    /// Going on with a saved map (`pipeline/state.rs`): its closures, as (anchor, node)
    /// in the order found, are the accepted ones, and the estimate reflects them all.
    pub fn resumed_with(&mut self, closures: Vec<(usize, usize)>) {
        self.reflected = closures.len();
        self.closure_log = closures;
    }

    /// The graph's estimate now reflects the first `closures` accepted closures (an
    /// optimization that held them has put its poses into it).
    pub fn estimate_reflects(&mut self, closures: usize) {
        self.reflected = closures;
    }

    /// The node from which node `node`'s map is not tied to the older submaps, if it is not.
    fn untied(&self, node: usize) -> Option<usize> {
        self.untied_from.filter(|&start| node >= start)
    }

    /// Submap `s`'s branch-and-bound target from the cache (most recently used last),
    /// a new empty cell if it is not there (the search that needs it builds it); the
    /// least recently used one is evicted beyond the capacity (a search holding it keeps it).
    fn cache_target(&mut self, s: usize) -> BnbCell {
        if let Some(i) = self.bnb_cache.iter().position(|(k, _)| *k == s) {
            let entry = self.bnb_cache.remove(i);
            self.bnb_cache.push(entry);
        } else {
            if self.bnb_cache.len() >= BNB_CACHE.max(self.options.max_candidates) {
                self.bnb_cache.remove(0);
            }
            self.bnb_cache.push((s, Arc::new(OnceLock::new())));
        }
        Arc::clone(&self.bnb_cache.last().expect("just pushed").1)
    }

    /// Path length from node `anchor` to node `node` that no closure shortens: from the
    /// later of `anchor` and the last node closed to a submap anchored at or before
    /// `anchor` (an approximation of the graph distance that drift accumulates over).
    fn unclosed_path(&self, map: &MapStore, anchor: usize, node: usize) -> f64 {
        let from = self
            .closure_log
            .iter()
            .rev()
            .find(|(a, _)| *a <= anchor)
            .map_or(anchor, |&(_, n)| n.max(anchor));
        match (map.path_to(node), map.path_to(from)) {
            (Some(b), Some(a)) => (b - a).max(0.0),
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests;
