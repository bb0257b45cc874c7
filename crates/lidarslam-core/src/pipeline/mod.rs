//! The SLAM system: frontend tracking, loop closure, pose-graph optimization.
//!
//! `Slam::add_scan` tracks a scan and returns its pose; nodes and constraints go into
//! a pose graph (chain constraints from tracking, loop closures from
//! [`crate::loop_closure`]), re-optimized (Powell's dogleg, `pose_graph::optimizer`) every
//! `optimize_every` nodes once new closures have arrived, and once more by
//! [`Slam::finish`]. Every scan keeps its pose relative to the node before it, so the
//! final trajectory has one optimized pose per input scan.
//!
//! With two or more threads, a node's loop-closure searches and the periodic
//! optimizations run on a background thread while the frontend tracks the next scans
//! (Cartographer's split, Hess et al. 2016, Sec. V). What they deliver enters the graph
//! at later search nodes fixed by the node count, never "when ready": the output is the
//! same for any timing and any thread count (with one thread the work is done at once
//! and held until that point).
//!
//! Files: `executor.rs` (the background thread), `optimization.rs` (when the graph is
//! optimized), `options.rs` (the system's options), `state.rs` (saving the system and
//! going on with it), `stats.rs` (the counters).

pub(crate) mod executor;
mod optimization;
mod options;
mod state;
mod stats;

use std::time::Instant;

pub use options::{PoseGraphOptions, SlamOptions};
pub use stats::SlamStats;

use crate::error::Result;
use crate::frontend::Frontend;
use crate::geometry::Pose2;
use crate::loop_closure::{Found, LoopCloser, Planned, State};
use crate::pose_graph::{Edge, PoseGraph, Robust};
use executor::{Background, Pending};
use optimization::Schedule;

/// The standard deviations (metres, radians) of the edge into a node where the frontend
/// was lost: a hundred metres and half a turn, next to nothing against the tracking's and
/// the closures' centimetres (see `frontend/lost.rs`).
const LOST_SIGMA: [f64; 2] = [100.0, std::f64::consts::PI];

/// The information matrix of a constraint with standard deviations `sigma` (metres, radians).
fn information(sigma: [f64; 2]) -> [[f64; 3]; 3] {
    let (t, r) = (1.0 / (sigma[0] * sigma[0]), 1.0 / (sigma[1] * sigma[1]));
    [[t, 0.0, 0.0], [0.0, t, 0.0], [0.0, 0.0, r]]
}

/// The loop closures of a graph as (from, to) pairs, in their order in it: the edges
/// that do not join neighbours (tracking edges do; closures span at least
/// `min_node_gap` nodes).
fn closure_pairs(graph: &PoseGraph) -> Vec<(usize, usize)> {
    graph
        .edges()
        .iter()
        .filter(|e| e.to > e.from + 1)
        .map(|e| (e.from, e.to))
        .collect()
}

struct ScanRecord {
    stamp: f64,
    /// The node at or before this scan, and the scan's pose relative to it (local frame).
    node: usize,
    relative: Pose2,
}

/// The loop-closure searches of one node. They run on a background thread while the
/// frontend tracks the next scans, and what they found enters the graph when the next
/// search node arrives (or at `finish`): a point fixed by the node count, so the result
/// does not depend on the threads' timing, and is the same with one thread (where the
/// searches run at once and wait).
struct LoopSearch {
    planned: Planned,
    pending: Pending<(Found, f64)>,
}

/// Odometry-free 2D lidar SLAM.
pub struct Slam {
    options: SlamOptions,
    /// Tracking, and the map it builds (submaps, nodes' scans).
    frontend: Frontend,
    graph: PoseGraph,
    scans: Vec<ScanRecord>,
    loop_closer: LoopCloser,
    /// The searches of the last search node, until the next one (or `finish`).
    loop_search: Option<LoopSearch>,
    /// The thread that runs the searches and the periodic optimizations.
    background: Background,
    optimization: Schedule,
    stats: SlamStats,
}

impl Slam {
    /// The system; `options` are checked first (an error names the option's key path).
    pub fn new(options: SlamOptions) -> Result<Slam> {
        crate::options::Options::validate(&options, "slam")?;
        Ok(Slam {
            options,
            frontend: Frontend::new(options.frontend)?,
            graph: PoseGraph::new(),
            scans: Vec::new(),
            loop_closer: LoopCloser::new(options.loop_closure, &options.frontend),
            loop_search: None,
            background: Background::default(),
            optimization: Schedule::default(),
            stats: SlamStats::default(),
        })
    }

    fn tracking_sigma(&self) -> [f64; 2] {
        let g = &self.options.pose_graph;
        [g.tracking_sigma_m, g.tracking_sigma_deg.rad()]
    }

    fn closure_sigma(&self) -> [f64; 2] {
        let g = &self.options.pose_graph;
        [g.closure_sigma_m, g.closure_sigma_deg.rad()]
    }

    /// A tracking constraint `z` with the injected drift (see
    /// [`PoseGraphOptions::inject_drift_deg_per_m`]); `None` when none is injected.
    fn injected_drift(&self, z: &Pose2) -> Option<Pose2> {
        let g = &self.options.pose_graph;
        if g.inject_drift_deg_per_m == 0.0 && g.inject_scale == 0.0 {
            return None;
        }
        let s = 1.0 + g.inject_scale;
        let turn = g.inject_drift_deg_per_m.to_radians() * z.x.hypot(z.y);
        Some(Pose2::new(s * z.x, s * z.y, z.theta + turn))
    }

    /// Global pose of a local pose, through the latest graph node's correction.
    fn to_global(&self, local: &Pose2) -> Pose2 {
        let nodes_local = self.frontend.map().nodes_local();
        match self.graph.nodes().len().min(nodes_local.len()) {
            0 => *local,
            n => {
                let last = n - 1;
                let correction = self.graph.nodes()[last].compose(&nodes_local[last].inverse());
                correction.compose(local)
            }
        }
    }

    /// Tracks a scan (`points` in the robot frame; time `stamp` in seconds); returns
    /// its current global pose estimate.
    pub fn add_scan(&mut self, stamp: f64, points: &[[f64; 2]]) -> Result<Pose2> {
        self.add_scan_with_odometry(stamp, points, None)
    }

    /// As [`Slam::add_scan`], with the robot's odometry pose at the scan (in any fixed
    /// odometry frame): its motion since the previous scan becomes the prediction.
    pub fn add_scan_with_odometry(
        &mut self,
        stamp: f64,
        points: &[[f64; 2]],
        odometry: Option<Pose2>,
    ) -> Result<Pose2> {
        if !stamp.is_finite() {
            return Err(crate::Error::NonFinite {
                what: "scan timestamp",
            });
        }
        // Checked here, once: a NaN is neither near nor far (see `SubmapOptions::grid_range_m`).
        if points.iter().flatten().any(|v| !v.is_finite()) {
            return Err(crate::Error::NonFinite { what: "scan point" });
        }
        let tracked = self.frontend.add(stamp, points, odometry.as_ref())?;
        self.stats.scans += 1;
        if let Some(node) = tracked.node {
            let mut global = self.to_global(&tracked.local);
            let mut step = None;
            if node > 0 {
                let mut z = self.frontend.map().nodes_local()[node - 1].between(&tracked.local);
                if let Some(biased) = self.injected_drift(&z) {
                    // The chain carries the injected drift into the global estimate.
                    global = self.graph.nodes()[node - 1].compose(&biased);
                    z = biased;
                }
                step = Some(z);
            }
            self.graph.add_node(global)?;
            if let Some(z) = step {
                // A node where the frontend was lost starts a new map: its pose relative
                // to the node before says nothing, and its edge only keeps the graph in
                // one piece until loop closure ties the new map to the old one.
                let sigma = if tracked.lost {
                    self.loop_closer.lost_at(node);
                    LOST_SIGMA
                } else {
                    self.tracking_sigma()
                };
                self.graph
                    .add_edge(Edge::new(node - 1, node, z, information(sigma)))?;
            }
            self.optimization.node_added();
            if self.options.loop_closure.enabled
                && node % self.options.loop_closure.every.max(1) == 0
            {
                self.close_loops(node)?;
            }
        }
        let nodes_local = self.frontend.map().nodes_local();
        let node = nodes_local.len().saturating_sub(1);
        let relative = match nodes_local.get(node) {
            Some(n) => n.between(&tracked.local),
            None => Pose2::IDENTITY,
        };
        self.scans.push(ScanRecord {
            stamp,
            node,
            relative,
        });
        Ok(self.to_global(&tracked.local))
    }

    /// Loop closure at search node `node`: the previous search node's results enter the
    /// graph, then `node`'s searches start (in the background when there is more than
    /// one thread).
    ///
    /// Re-optimization too happens at search nodes: once closures have arrived and
    /// `optimize_every` nodes have passed, a copy of the graph is optimized in the
    /// background, and its poses replace the graph's two search nodes later (nodes added
    /// meanwhile move with the copy's last node). Both the searches and the optimization
    /// deliver at points fixed by the node count: the result never depends on timing.
    fn close_loops(&mut self, node: usize) -> Result<()> {
        self.optimization
            .apply_due(Some(node), &mut self.graph, &mut self.stats)?;
        if let Some(previous) = self.loop_search.take() {
            self.collect_loops(previous)?;
        }
        let search = self.start_loops(node)?;
        self.loop_search = Some(search);
        self.optimization.start_if_due(
            self.options.pose_graph.optimize_every,
            self.stats.loop_closures,
            self.options.pose_graph.iterations,
            node + self.options.pose_graph.apply_lag * self.options.loop_closure.every.max(1),
            &self.graph,
            &mut self.background,
            &mut self.stats,
        );
        Ok(())
    }

    /// Plans `node`'s searches and starts them in the background.
    fn start_loops(&mut self, node: usize) -> Result<LoopSearch> {
        let t0 = Instant::now();
        let state = State {
            estimate: self.graph.nodes(),
            map: self.frontend.map(),
        };
        let (planned, run) = self.loop_closer.plan(state, node)?;
        let pending = self.background.submit(run);
        self.stats.loop_seconds += t0.elapsed().as_secs_f64();
        Ok(LoopSearch { planned, pending })
    }

    /// Waits for a search started by [`Slam::start_loops`] and adds the closures loop
    /// closure accepts of what it found.
    fn collect_loops(&mut self, search: LoopSearch) -> Result<()> {
        let t0 = Instant::now();
        let (found, seconds) = search.pending.wait()?;
        self.stats.loop_search_seconds += seconds;
        let state = State {
            estimate: self.graph.nodes(),
            map: self.frontend.map(),
        };
        self.loop_closer
            .estimate_reflects(self.optimization.absorbed());
        let accepted = self.loop_closer.decide(state, search.planned, found)?;
        let retracted = self.loop_closer.take_retracted();
        if !retracted.is_empty() {
            self.graph.remove_edges_where(|e, _| {
                e.to > e.from + 1 && retracted.contains(&(e.from, e.to))
            });
        }
        for c in accepted {
            let edge = Edge::new(c.anchor, c.node, c.pose, information(self.closure_sigma()))
                .with_kernel(Robust::Huber(self.options.pose_graph.closure_kernel));
            self.graph.add_edge(edge)?;
            self.stats.loop_closures += 1;
            self.optimization.closure_added();
        }
        self.stats.loop_seconds += t0.elapsed().as_secs_f64();
        Ok(())
    }

    /// Optimizes the graph now, with every closure found so far: the searches and the
    /// background optimization still running are waited for first. More scans may follow
    /// (a live source that wants its map corrected before the log ends); the result then
    /// depends on where the calls fall, as it would on where the log had ended.
    pub fn optimize(&mut self) -> Result<()> {
        self.optimization
            .apply_due(None, &mut self.graph, &mut self.stats)?;
        if let Some(previous) = self.loop_search.take() {
            self.collect_loops(previous)?;
        }
        if self.stats.loop_closures > 0 {
            let iterations = self.options.pose_graph.final_iterations;
            self.optimization
                .optimize_now(&mut self.graph, iterations, &mut self.stats)?;
            self.optimization.reflect(self.stats.loop_closures);
        }
        Ok(())
    }

    /// Final optimization; call once after the last scan.
    pub fn finish(&mut self) -> Result<()> {
        self.optimization
            .apply_due(None, &mut self.graph, &mut self.stats)?;
        // The last node closes its loop even off the `every` rhythm: a log often ends
        // where it began, after a stretch that nothing else corrects.
        if let Some(previous) = self.loop_search.take() {
            self.collect_loops(previous)?;
        }
        let n = self.graph.nodes().len();
        if self.options.loop_closure.enabled
            && n > 0
            && (n - 1) % self.options.loop_closure.every.max(1) != 0
        {
            let last = self.start_loops(n - 1)?;
            self.collect_loops(last)?;
        }
        if self.stats.loop_closures > 0 {
            let iterations = self.options.pose_graph.final_iterations;
            self.optimization
                .optimize_now(&mut self.graph, iterations, &mut self.stats)?;
            let limit = self.options.pose_graph.closure_outlier;
            let rounds = self.options.pose_graph.outlier_rounds;
            for _ in 0..if limit > 0.0 { rounds } else { 0 } {
                // Closures span at least `min_node_gap` nodes; tracking edges join neighbours.
                let removed = self
                    .graph
                    .remove_edges_where(|e, d2| e.to > e.from + 1 && d2 > limit * limit);
                if removed == 0 {
                    break;
                }
                self.stats.closures_removed += removed;
                self.optimization
                    .optimize_now(&mut self.graph, iterations, &mut self.stats)?;
            }
        }
        Ok(())
    }

    /// One pose per scan added: `(stamp, global pose)`.
    pub fn trajectory(&self) -> Vec<(f64, Pose2)> {
        let nodes = self.graph.nodes();
        self.scans
            .iter()
            .map(|s| match nodes.get(s.node) {
                Some(n) => (s.stamp, n.compose(&s.relative)),
                None => (s.stamp, s.relative),
            })
            .collect()
    }

    /// The options the system runs with.
    pub fn options(&self) -> &SlamOptions {
        &self.options
    }

    /// Submaps made so far.
    pub fn submap_count(&self) -> usize {
        self.frontend.map().submaps().len()
    }

    /// Submap `s`: its anchor node's pose now, its fused returns within the grid range
    /// (anchor frame), and whether it is finished; `None` if there is no such submap.
    pub fn submap(&self, s: usize) -> Option<(Pose2, &[[f64; 2]], bool)> {
        let sub = self.frontend.map().submaps().get(s)?;
        let anchor = self.graph.nodes().get(sub.anchor).copied()?;
        Some((anchor, sub.points(), sub.is_finished()))
    }

    /// The loop closures in the graph, as (from, to) node pairs (the edges that do not
    /// join neighbours).
    pub fn closures(&self) -> Vec<(usize, usize)> {
        closure_pairs(&self.graph)
    }

    /// Node `k`'s returns (robot frame), if there is such a node.
    pub fn node_points(&self, k: usize) -> Option<&[[f64; 2]]> {
        (k < self.frontend.map().nodes_local().len()).then(|| self.frontend.map().node_points(k))
    }

    pub fn graph(&self) -> &PoseGraph {
        &self.graph
    }

    /// Each pose-graph node's stamp: that of the scan the node was made from (the
    /// first scan recorded against it; a node's own scan sits at its pose).
    pub fn node_stamps(&self) -> Vec<f64> {
        let mut stamps = vec![f64::NAN; self.graph.nodes().len()];
        for s in self.scans.iter().rev() {
            if let Some(t) = stamps.get_mut(s.node) {
                *t = s.stamp;
            }
        }
        stamps
    }

    pub fn stats(&self) -> SlamStats {
        let mut ms: Vec<f32> = self
            .frontend
            .match_seconds()
            .iter()
            .map(|s| s * 1000.0)
            .collect();
        ms.sort_by(f32::total_cmp);
        // Nearest rank: the smallest value with at least q of the values at or below it.
        let quantile = |q: f64| match ms.len() {
            0 => 0.0,
            n => ms[((q * n as f64).ceil() as usize).clamp(1, n) - 1] as f64,
        };
        let frontend = self.frontend.stats();
        let lc = self.loop_closer.stats();
        SlamStats {
            match_ms_median: quantile(0.5),
            match_ms_p90: quantile(0.9),
            nodes: self.graph.nodes().len(),
            submaps: self.frontend.map().submaps().len(),
            correlative_runs: frontend.correlative_runs,
            retries: frontend.retries,
            odometry_fallbacks: frontend.odometry_fallbacks,
            wide_searches: frontend.wide_searches,
            wide_matches: frontend.wide_matches,
            held_scans: frontend.held_scans,
            lost: frontend.lost,
            loop_searches: lc.loop_searches,
            loop_searches_spared: lc.loop_searches_spared,
            global_searches: lc.global_searches,
            global_closures: lc.global_closures,
            global_ambiguous: lc.global_ambiguous,
            closures_inconsistent: lc.inconsistent,
            closures_retracted: lc.retracted,
            ..self.stats
        }
    }
}

#[cfg(test)]
mod tests;
