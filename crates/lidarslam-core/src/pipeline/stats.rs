//! What the system did: its counters and timings.

/// Counters of what the system did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlamStats {
    pub scans: usize,
    pub nodes: usize,
    pub submaps: usize,
    pub loop_searches: usize,
    /// Candidate submaps not searched: the last stretch of path had tied them.
    pub loop_searches_spared: usize,
    pub loop_closures: usize,
    /// Global searches (one node against one far submap) and the closures they found
    /// that were accepted (see [`crate::loop_closure::GlobalSearchOptions`]).
    pub global_searches: usize,
    pub global_closures: usize,
    /// Global closures dropped because another from the same node put it elsewhere.
    pub global_ambiguous: usize,
    /// Closures dropped as contradicted by a larger consistent set of accepted ones.
    pub closures_inconsistent: usize,
    /// Accepted closures taken out of the graph when a larger consistent set contradicted them.
    pub closures_retracted: usize,
    /// Closures removed as outliers by the final optimization.
    pub closures_removed: usize,
    pub optimizations: usize,
    pub correlative_runs: usize,
    /// Scans the frontend searched again in its retry window.
    pub retries: usize,
    /// Scans given odometry that the frontend tracked again from the constant-velocity
    /// prediction (the odometry's matched poorly).
    pub odometry_fallbacks: usize,
    /// Scans the frontend searched by branch and bound in its wide window.
    pub wide_searches: usize,
    /// Wide searches whose match replaced the narrower ones'.
    pub wide_matches: usize,
    /// Scans the frontend held back from the map (their best match was poor), and the
    /// times a run of them started the map afresh (see `frontend/lost.rs`).
    pub held_scans: usize,
    pub lost: usize,
    /// Time optimization took from tracking (copying the graph, waiting for a
    /// background optimization, the final optimizations)...
    pub optimize_seconds: f64,
    /// ...and the optimizer's own time (in the background with 2+ threads).
    pub optimize_run_seconds: f64,
    /// Time loop closure took from tracking: choosing candidates, waiting for the
    /// searches, adding what they found.
    pub loop_seconds: f64,
    /// Time of the searches themselves (on a background thread with 2+ threads).
    pub loop_search_seconds: f64,
    /// Median and 90th percentile of the scan-to-submap match time (the frontend's
    /// search and refinement of one scan), milliseconds; 0 before the second scan.
    pub match_ms_median: f64,
    pub match_ms_p90: f64,
}
