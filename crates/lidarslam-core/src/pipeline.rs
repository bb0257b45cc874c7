//! The SLAM system: frontend tracking, loop closure, pose-graph optimization.
//!
//! `Slam::add_scan` tracks a scan and returns its pose; nodes and constraints go into
//! a pose graph (chain constraints from tracking, loop closures from
//! [`crate::loop_closure`]), re-optimized by Levenberg–Marquardt every
//! `optimize_every` nodes once new closures have arrived, and once more by
//! [`Slam::finish`]. Every scan keeps its pose relative to the node before it, so the
//! final trajectory has one optimized pose per input scan.

use rayon::prelude::*;

use crate::error::Result;
use crate::frontend::{Frontend, FrontendOptions};
use crate::geometry::Pose2;
use crate::loop_closure::{self, LoopClosureOptions};
use crate::matching::branch_and_bound::BranchAndBoundTarget;
use crate::matching::search::SearchWindow;
use crate::pose_graph::levenberg_marquardt::{LevenbergMarquardt, LmOptions};
use crate::pose_graph::{Edge, PoseGraph, Robust};

/// Options of the whole system.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlamOptions {
    pub frontend: FrontendOptions,
    pub loop_closure: LoopClosureOptions,
    /// Standard deviations of a tracking (chain) constraint: metres and radians.
    pub odometry_sigma: [f64; 2],
    /// Standard deviations of a loop-closure constraint: metres and radians.
    pub closure_sigma: [f64; 2],
    /// Huber kernel scale of loop closures (on the Mahalanobis norm): bounded influence,
    /// yet a closure far from the current estimate still pulls (a Cauchy kernel would
    /// ignore the very closures that correct a long loop's drift).
    pub closure_kernel: f64,
    /// After the final optimization, loop closures whose Mahalanobis error
    /// `sqrt(e^T Omega e)` still exceeds this are removed as inconsistent with the rest
    /// of the graph, and the graph is optimized again (up to three rounds; 0 = off).
    pub closure_outlier: f64,
    /// Re-optimize after this many new nodes, if closures arrived meanwhile.
    pub optimize_every: usize,
    /// Levenberg–Marquardt iterations of the periodic and the final optimizations.
    pub iterations: usize,
    pub final_iterations: usize,
    /// Enable loop closure (off = tracking only).
    pub loop_closure_enabled: bool,
}

impl Default for SlamOptions {
    fn default() -> Self {
        SlamOptions {
            frontend: FrontendOptions::default(),
            loop_closure: LoopClosureOptions::default(),
            odometry_sigma: [0.02, 0.2f64.to_radians()],
            closure_sigma: [0.05, 1f64.to_radians()],
            closure_kernel: 2.0,
            closure_outlier: 3.0,
            optimize_every: 50,
            iterations: 10,
            final_iterations: 50,
            loop_closure_enabled: true,
        }
    }
}

/// Branch-and-bound targets kept at once (each a grid and its pyramid).
const BNB_CACHE: usize = 4;

fn information(sigma: [f64; 2]) -> [[f64; 3]; 3] {
    let (t, r) = (1.0 / (sigma[0] * sigma[0]), 1.0 / (sigma[1] * sigma[1]));
    [[t, 0.0, 0.0], [0.0, t, 0.0], [0.0, 0.0, r]]
}

/// Counters of what the system did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlamStats {
    pub scans: usize,
    pub nodes: usize,
    pub submaps: usize,
    pub loop_searches: usize,
    pub loop_closures: usize,
    /// Closures removed as outliers by the final optimization.
    pub closures_removed: usize,
    /// Closures found that move their node beyond the drift allowed (accepted only once
    /// a closure to another pass through the place agrees with them).
    pub closures_beyond_drift: usize,
    pub optimizations: usize,
    pub correlative_runs: usize,
    /// Scans the frontend searched again in its retry window.
    pub retries: usize,
    pub optimize_seconds: f64,
    pub loop_seconds: f64,
    /// Median and 90th percentile of the scan-to-submap match time (the frontend's
    /// search and refinement of one scan), milliseconds; 0 before the second scan.
    pub match_ms_median: f64,
    pub match_ms_p90: f64,
}

/// A loop closure found in a grown window: node `node`'s pose in node `anchor`'s frame.
#[derive(Clone, Copy, Debug)]
struct Tentative {
    node: usize,
    anchor: usize,
    pose: Pose2,
    accepted: bool,
    /// It moves its node beyond the drift allowed (see `within_drift`).
    beyond: bool,
}

struct ScanRecord {
    stamp: f64,
    /// The node at or before this scan, and the scan's pose relative to it (local frame).
    node: usize,
    relative: Pose2,
}

/// Odometry-free 2D lidar SLAM.
pub struct Slam {
    options: SlamOptions,
    frontend: Frontend,
    graph: PoseGraph,
    /// Points (robot frame) of each node, kept for loop closure.
    node_points: Vec<Vec<[f64; 2]>>,
    node_scores: Vec<f64>,
    scans: Vec<ScanRecord>,
    /// Branch-and-bound targets of recently searched submaps, least recently used first.
    bnb_cache: Vec<(usize, BranchAndBoundTarget)>,
    pending_closures: usize,
    nodes_since_optimize: usize,
    /// Path length (metres, along the nodes) from the first node to each node.
    node_path: Vec<f64>,
    /// Accepted closures as (submap anchor node, node), in the order found.
    closure_log: Vec<(usize, usize)>,
    /// Closures from grown windows awaiting (or having had) confirmation.
    tentative: Vec<Tentative>,
    stats: SlamStats,
}

impl Slam {
    pub fn new(options: SlamOptions) -> Result<Slam> {
        crate::error::non_negative("loop_window_growth", options.loop_closure.window_growth)?;
        crate::error::non_negative("closure_outlier", options.closure_outlier)?;
        crate::error::non_negative("loop_max_drift_rate", options.loop_closure.max_drift_rate)?;
        crate::error::positive("grid_range", options.frontend.submap.grid_range)?;
        Ok(Slam {
            options,
            frontend: Frontend::new(options.frontend)?,
            graph: PoseGraph::new(),
            node_points: Vec::new(),
            node_scores: Vec::new(),
            scans: Vec::new(),
            bnb_cache: Vec::new(),
            pending_closures: 0,
            nodes_since_optimize: 0,
            node_path: Vec::new(),
            closure_log: Vec::new(),
            tentative: Vec::new(),
            stats: SlamStats::default(),
        })
    }

    /// Global pose of a local pose, through the latest graph node's correction.
    fn to_global(&self, local: &Pose2) -> Pose2 {
        match self.graph.nodes().len().min(self.frontend.nodes_local.len()) {
            0 => *local,
            n => {
                let last = n - 1;
                let correction = self.graph.nodes()[last].compose(&self.frontend.nodes_local[last].inverse());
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
    pub fn add_scan_with_odometry(&mut self, stamp: f64, points: &[[f64; 2]], odometry: Option<Pose2>) -> Result<Pose2> {
        if !stamp.is_finite() {
            return Err(crate::Error::NonFinite { what: "scan timestamp" });
        }
        let tracked = self.frontend.add(stamp, points, odometry.as_ref())?;
        self.stats.scans += 1;
        if let Some(node) = tracked.node {
            let global = self.to_global(&tracked.local);
            self.graph.add_node(global)?;
            if node == 0 {
                self.node_path.push(0.0);
            }
            if node > 0 {
                let z = self.frontend.nodes_local[node - 1].between(&tracked.local);
                let before = self.node_path.last().copied().unwrap_or(0.0);
                self.node_path.push(before + z.x.hypot(z.y));
                self.graph.add_edge(Edge::new(node - 1, node, z, information(self.options.odometry_sigma)))?;
            }
            self.node_points.push(points.to_vec());
            self.node_scores.push(tracked.score);
            self.nodes_since_optimize += 1;
            if self.options.loop_closure_enabled && node % self.options.loop_closure.every.max(1) == 0 {
                self.close_loops(node)?;
            }
            if self.pending_closures > 0 && self.nodes_since_optimize >= self.options.optimize_every {
                self.optimize(self.options.iterations)?;
            }
        }
        let node = self.frontend.nodes_local.len().saturating_sub(1);
        let relative = match self.frontend.nodes_local.get(node) {
            Some(n) => n.between(&tracked.local),
            None => Pose2::IDENTITY,
        };
        self.scans.push(ScanRecord { stamp, node, relative });
        Ok(self.to_global(&tracked.local))
    }

    /// Searches the finished submaps near `node` for closures.
    fn close_loops(&mut self, node: usize) -> Result<()> {
        let t0 = std::time::Instant::now();
        let lc = self.options.loop_closure;
        let here = self.graph.nodes()[node];
        let weak = self.node_scores[node] < lc.weak_tracking_score;
        // The finished submaps within reach, each with its window: the drift between a
        // submap and this node grows with the path since the last closure that ties this
        // stretch to the submap or to anything older.
        let mut candidates: Vec<(f64, usize, SearchWindow)> = (0..self.frontend.submaps.len())
            .filter_map(|s| {
                let submap = &self.frontend.submaps[s];
                if !submap.is_finished() || submap.anchor + lc.min_node_gap > node {
                    return None;
                }
                let anchor = self.graph.nodes()[submap.anchor];
                let d = (anchor.x - here.x).hypot(anchor.y - here.y);
                // Beyond the widest window's reach no path length can bring it in.
                if d > lc.max_distance + (lc.wide_window.linear - lc.window.linear).max(0.0) {
                    return None;
                }
                let window = lc.window_for(self.unclosed_path(submap.anchor, node), weak);
                (d <= lc.max_distance + (window.linear - lc.window.linear)).then_some((d, s, window))
            })
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // The nearest submaps, but at most one per pass through the place: submaps fewer
        // than `candidate_spacing` apart in time are near-duplicates of each other, and
        // the nearest few are usually all from the pass just made, while a revisit after
        // a long tour (and its drift) lies in a much older one.
        let mut jobs: Vec<(usize, SearchWindow)> = Vec::with_capacity(lc.max_candidates);
        for (_, s, window) in candidates {
            if jobs.len() >= lc.max_candidates {
                break;
            }
            if jobs.iter().all(|&(t, _)| t.abs_diff(s) >= lc.candidate_spacing) {
                jobs.push((s, window));
            }
        }
        for &(s, _) in &jobs {
            self.cache_target(s)?;
        }
        // The searches are independent: run them in parallel, add what they found in
        // candidate order (the same graph whatever the thread count).
        let found: Vec<Result<Option<loop_closure::Closure>>> = jobs
            .par_iter()
            .map(|&(s, window)| {
                let Some((_, target)) = self.bnb_cache.iter().find(|(k, _)| *k == s) else {
                    return Ok(None);
                };
                let submap = &self.frontend.submaps[s];
                let initial = self.graph.nodes()[submap.anchor].between(&here);
                loop_closure::search(&lc, submap, target, &self.node_points[node], &initial, window)
            })
            .collect();
        for ((s, window), result) in jobs.into_iter().zip(found) {
            self.stats.loop_searches += 1;
            let Some(c) = result? else { continue };
            let anchor = self.frontend.submaps[s].anchor;
            let beyond = !weak && !self.within_drift(anchor, node, &c.pose);
            self.stats.closures_beyond_drift += beyond as usize;
            let checked = lc.is_grown(&window) || lc.confirm_all;
            if !beyond && (!checked || lc.confirm_within == 0 || self.agrees_with_estimate(anchor, node, &c.pose)) {
                self.accept_closure(anchor, node, c.pose)?;
                continue;
            }
            // A closure that moves the node (one found in a grown window, or any with
            // `confirm_all`) waits for a second one, from another node, that agrees with it
            // through the tracking between the two nodes. One that moves it beyond the
            // drift allowed needs that second closure to be to another pass through the
            // place (anchors at least `min_node_gap` apart): a look-alike place repeats
            // within one pass (Freiburg 079's offices), a tracking error shows from every pass.
            self.tentative.retain(|t| t.node + lc.confirm_within >= node);
            let mut confirmed = false;
            for k in 0..self.tentative.len() {
                let t = self.tentative[k];
                if t.node == node || !self.agrees(&t, anchor, node, &c.pose) {
                    continue;
                }
                if (beyond || t.beyond) && t.anchor.abs_diff(anchor) < lc.min_node_gap {
                    continue;
                }
                confirmed = true;
                if !t.accepted {
                    self.tentative[k].accepted = true;
                    self.accept_closure(t.anchor, t.node, t.pose)?;
                }
            }
            if confirmed {
                self.accept_closure(anchor, node, c.pose)?;
            }
            self.tentative.push(Tentative { node, anchor, pose: c.pose, accepted: confirmed, beyond });
        }
        self.stats.loop_seconds += t0.elapsed().as_secs_f64();
        Ok(())
    }

    /// Adds a loop closure: node `node`'s pose `pose` in the frame of node `anchor`.
    fn accept_closure(&mut self, anchor: usize, node: usize, pose: Pose2) -> Result<()> {
        self.closure_log.push((anchor, node));
        let edge = Edge::new(anchor, node, pose, information(self.options.closure_sigma))
            .with_kernel(Robust::Huber(self.options.closure_kernel));
        self.graph.add_edge(edge)?;
        self.stats.loop_closures += 1;
        self.pending_closures += 1;
        Ok(())
    }

    /// Does a closure (node `node`'s pose `pose` in node `anchor`'s frame) agree with the
    /// current estimate within the confirmation tolerance? Then it moves nothing much and
    /// needs no confirmation.
    fn agrees_with_estimate(&self, anchor: usize, node: usize, pose: &Pose2) -> bool {
        let nodes = self.graph.nodes();
        self.within_confirm_tolerance(&nodes[anchor].between(&nodes[node]).between(pose))
    }

    /// Do tentative closure `t` and a closure of `node` (pose `pose` in the frame of node
    /// `anchor`) agree? Through the closures, `node` in `t.node`'s frame is
    /// `t.pose^-1 * (x_t.anchor^-1 x_anchor) * pose`; through tracking it is the local
    /// poses' relative pose, precise over the short stretch between them.
    fn agrees(&self, t: &Tentative, anchor: usize, node: usize, pose: &Pose2) -> bool {
        let nodes = self.graph.nodes();
        let via_closures = t.pose.inverse().compose(&nodes[t.anchor].between(&nodes[anchor])).compose(pose);
        let via_tracking = self.frontend.nodes_local[t.node].between(&self.frontend.nodes_local[node]);
        self.within_confirm_tolerance(&via_tracking.between(&via_closures))
    }

    /// Does a closure (node `node`'s pose `pose` in node `anchor`'s frame) move the node
    /// no farther from the current estimate than the drift since the last closure allows
    /// (`LoopClosureOptions::max_drift_rate`)?
    fn within_drift(&self, anchor: usize, node: usize, pose: &Pose2) -> bool {
        let lc = &self.options.loop_closure;
        if lc.max_drift_rate <= 0.0 {
            return true;
        }
        let nodes = self.graph.nodes();
        let d = nodes[anchor].between(&nodes[node]).between(pose);
        d.x.hypot(d.y) <= lc.confirm_tolerance[0] + lc.max_drift_rate * self.unclosed_path(anchor, node)
    }

    fn within_confirm_tolerance(&self, d: &Pose2) -> bool {
        let [linear, angular] = self.options.loop_closure.confirm_tolerance;
        d.x.hypot(d.y) <= linear && d.theta.abs() <= angular
    }

    /// Path length from node `anchor` to node `node` that no closure shortens: from the
    /// later of `anchor` and the last node closed to a submap anchored at or before
    /// `anchor` (an approximation of the graph distance that drift accumulates over).
    fn unclosed_path(&self, anchor: usize, node: usize) -> f64 {
        let from = self
            .closure_log
            .iter()
            .rev()
            .find(|(a, _)| *a <= anchor)
            .map_or(anchor, |&(_, n)| n.max(anchor));
        match (self.node_path.get(node), self.node_path.get(from)) {
            (Some(b), Some(a)) => (b - a).max(0.0),
            _ => 0.0,
        }
    }

    /// Puts submap `s`'s branch-and-bound target in the cache (most recently used last),
    /// building it if needed; the least recently used one is evicted beyond the capacity.
    fn cache_target(&mut self, s: usize) -> Result<()> {
        if let Some(i) = self.bnb_cache.iter().position(|(k, _)| *k == s) {
            let entry = self.bnb_cache.remove(i);
            self.bnb_cache.push(entry);
        } else {
            let target = self.frontend.submaps[s].bnb_target()?;
            // Room for every candidate of one search, which must all be cached at once.
            if self.bnb_cache.len() >= BNB_CACHE.max(self.options.loop_closure.max_candidates) {
                self.bnb_cache.remove(0);
            }
            self.bnb_cache.push((s, target));
        }
        Ok(())
    }

    fn optimize(&mut self, iterations: usize) -> Result<()> {
        if self.graph.nodes().len() < 2 {
            return Ok(());
        }
        // A fresh optimizer per call: nodes arrive between calls, so the structure cache
        // of a kept one would never be reused.
        let mut lm = LevenbergMarquardt::new(LmOptions { max_iterations: iterations, ..LmOptions::default() })?;
        let report = lm.optimize(&mut self.graph)?;
        self.stats.optimizations += 1;
        self.stats.optimize_seconds += report.seconds;
        self.pending_closures = 0;
        self.nodes_since_optimize = 0;
        Ok(())
    }

    /// Final optimization; call once after the last scan.
    pub fn finish(&mut self) -> Result<()> {
        // The last node closes its loop even off the `every` rhythm: a log often ends
        // where it began, after a stretch that nothing else corrects.
        let n = self.graph.nodes().len();
        if self.options.loop_closure_enabled && n > 0 && (n - 1) % self.options.loop_closure.every.max(1) != 0 {
            self.close_loops(n - 1)?;
        }
        if self.stats.loop_closures > 0 {
            self.optimize(self.options.final_iterations)?;
            let limit = self.options.closure_outlier;
            for _ in 0..if limit > 0.0 { 3 } else { 0 } {
                // Closures span at least `min_node_gap` nodes; tracking edges join neighbours.
                let removed = self.graph.remove_edges_where(|e, d2| e.to > e.from + 1 && d2 > limit * limit);
                if removed == 0 {
                    break;
                }
                self.stats.closures_removed += removed;
                self.optimize(self.options.final_iterations)?;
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

    pub fn graph(&self) -> &PoseGraph {
        &self.graph
    }

    pub fn stats(&self) -> SlamStats {
        let mut ms: Vec<f32> = self.frontend.match_seconds.iter().map(|s| s * 1000.0).collect();
        ms.sort_by(f32::total_cmp);
        // Nearest rank: the smallest value with at least q of the values at or below it.
        let quantile = |q: f64| match ms.len() {
            0 => 0.0,
            n => ms[((q * n as f64).ceil() as usize).clamp(1, n) - 1] as f64,
        };
        SlamStats {
            match_ms_median: quantile(0.5),
            match_ms_p90: quantile(0.9),
            nodes: self.graph.nodes().len(),
            submaps: self.frontend.submaps.len(),
            correlative_runs: self.frontend.correlative_runs,
            retries: self.frontend.retries,
            ..self.stats
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unclosed_path_starts_after_the_last_closure_at_or_before_the_anchor() {
        let mut slam = Slam::new(SlamOptions::default()).unwrap();
        slam.node_path = (0..100).map(|k| k as f64 * 0.5).collect();
        assert_eq!(slam.unclosed_path(10, 90), 40.0);
        slam.closure_log.push((5, 50)); // node 50 tied to a submap older than node 10
        assert_eq!(slam.unclosed_path(10, 90), 20.0);
        slam.closure_log.push((60, 80)); // anchored after 10: no shorter path from 10
        assert_eq!(slam.unclosed_path(10, 90), 20.0);
        assert_eq!(slam.unclosed_path(60, 90), 5.0);
        assert_eq!(slam.unclosed_path(10, 500), 0.0, "unknown node: no growth");
    }

    #[test]
    fn closures_may_not_move_a_node_beyond_the_drift_of_its_unclosed_path() {
        let mut slam = Slam::new(SlamOptions::default()).unwrap();
        for k in 0..100 {
            slam.graph.add_node(Pose2::new(k as f64 * 0.5, 0.0, 0.0)).unwrap();
        }
        slam.node_path = (0..100).map(|k| k as f64 * 0.5).collect();
        // Node 90 in node 10's frame is (40, 0); 40 m unclosed: at most 0.3 + 0.05 * 40 m off.
        assert!(slam.within_drift(10, 90, &Pose2::new(40.0, 0.0, 0.0)));
        assert!(slam.within_drift(10, 90, &Pose2::new(40.0, 2.25, 0.5)));
        assert!(!slam.within_drift(10, 90, &Pose2::new(42.35, 0.0, 0.0)));
        slam.closure_log.push((5, 80)); // node 80 tied to an older submap: 5 m unclosed
        assert!(slam.within_drift(10, 90, &Pose2::new(40.5, 0.0, 0.0)));
        assert!(!slam.within_drift(10, 90, &Pose2::new(40.6, 0.0, 0.0)));
        slam.options.loop_closure.max_drift_rate = 0.0; // no limit
        assert!(slam.within_drift(10, 90, &Pose2::new(100.0, 0.0, 0.0)));
    }

    #[test]
    fn closures_agree_through_the_tracking_between_them() {
        let mut slam = Slam::new(SlamOptions::default()).unwrap();
        // The old pass (nodes 0, 1) and the new one (nodes 2, 3); the new pass's local
        // poses are the truth shifted by a drift the closures must see through.
        let truth = [Pose2::new(0.0, 0.0, 0.0), Pose2::new(1.0, 0.0, 0.1), Pose2::new(0.2, 0.5, 3.0), Pose2::new(1.1, 0.4, 3.1)];
        let drift = Pose2::new(5.0, -3.0, 0.4);
        for (k, p) in truth.iter().enumerate() {
            let local = if k >= 2 { drift.compose(p) } else { *p };
            slam.graph.add_node(local).unwrap();
            slam.frontend.nodes_local.push(local);
        }
        let t = Tentative { node: 2, anchor: 0, pose: truth[0].between(&truth[2]), accepted: false, beyond: false };
        assert!(slam.agrees(&t, 1, 3, &truth[1].between(&truth[3])));
        let off = truth[1].between(&truth[3]).compose(&Pose2::new(0.4, 0.0, 0.0));
        assert!(!slam.agrees(&t, 1, 3, &off));
        let turned = truth[1].between(&truth[3]).compose(&Pose2::new(0.0, 0.0, 0.1));
        assert!(!slam.agrees(&t, 1, 3, &turned));
    }
}
