//! The SLAM system: frontend tracking, loop closure, pose-graph optimization.
//!
//! `Slam::add_scan` tracks a scan and returns its pose; nodes and constraints go into
//! a pose graph (chain constraints from tracking, loop closures from
//! [`crate::loop_closure`]), re-optimized by Levenberg–Marquardt every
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

use std::sync::mpsc::{Receiver, Sender};
use std::sync::{Arc, OnceLock};
use std::time::Instant;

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

/// The minimum branch-and-bound and ICP scores of a search around a waiting global
/// closure's hypothesis (see [`LoopJob::Local`]): its query, the node's scan fused
/// with the nodes before it, covers more than the old pass saw, so it scores lower than
/// a single scan would (the hospital's confirming match: 0.598 and 0.875).
const HYPOTHESIS_MIN_SCORE: f64 = 0.5;
const HYPOTHESIS_MIN_ICP_SCORE: f64 = 0.6;

/// A background optimization's poses enter the graph this many search rounds after it started.
const OPTIMIZATION_LAG: usize = 2;

/// A submap's branch-and-bound target, built by the first search that needs it.
type BnbCell = Arc<OnceLock<Result<BranchAndBoundTarget>>>;
/// Work for the loop-closure thread.
type Job = Box<dyn FnOnce() + Send>;
/// What one node's searches found, in candidate order.
type Found = Vec<Result<Option<loop_closure::Closure>>>;

/// One search of a node against a finished submap.
enum LoopJob {
    /// In a window around the initial pose, on the submap's (cached) target. `fused`:
    /// around where a waiting global closure puts the node, with the node's scan fused
    /// with the nodes before it and the lower bar of `HYPOTHESIS_MIN_SCORE` (see
    /// [`Slam::hypotheses`]); otherwise around the current estimate, with its own scan.
    Local {
        bnb: BnbCell,
        window: SearchWindow,
        fused: bool,
    },
    /// Over the submap near its own path: its nodes' positions in its frame
    /// ([`loop_closure::global_search`]).
    Global { path: Vec<[f64; 2]> },
}

/// The loop-closure searches of one node. They run on a background thread while the
/// frontend tracks the next scans, and what they found enters the graph when the next
/// search node arrives (or at `finish`): a point fixed by the node count, so the result
/// does not depend on the threads' timing, and is the same with one thread (where the
/// searches run at once and wait).
struct LoopSearch {
    node: usize,
    weak: bool,
    /// (submap, window) of each search; no window: a global search.
    jobs: Vec<(usize, Option<SearchWindow>)>,
    pending: Pending<(Found, f64)>,
}

/// Work handed to the background thread: its result, once waited for.
enum Pending<T> {
    /// The result (or the work's panic) arrives here. (In a mutex only so that `Slam`
    /// is `Sync`, as Python's bindings need.)
    Running(std::sync::Mutex<Receiver<std::thread::Result<T>>>),
    /// Done on the caller's thread (one thread, or no background thread to be had).
    Done(T),
}

impl<T> Pending<T> {
    fn wait(self) -> Result<T> {
        match self {
            Pending::Done(v) => Ok(v),
            Pending::Running(rx) => match rx
                .into_inner()
                .map_err(|_| ())
                .and_then(|rx| rx.recv().map_err(|_| ()))
            {
                Ok(Ok(v)) => Ok(v),
                Ok(Err(panic)) => std::panic::resume_unwind(panic),
                Err(()) => Err(crate::Error::Numerical {
                    what: "the SLAM's background thread has ended".into(),
                }),
            },
        }
    }
}

/// A periodic optimization of a copy of the graph, running in the background; its
/// poses replace the graph's at search node `apply_at` (or at `finish`).
struct Optimization {
    apply_at: usize,
    /// The optimized poses of the copy's nodes, and the optimizer's seconds.
    pending: Pending<Result<(Vec<Pose2>, f64)>>,
}

/// The centroid of a scan's returns within `range` (robot frame); the origin if none.
fn view_centroid(points: &[[f64; 2]], range: f64) -> [f64; 2] {
    let r2 = range * range;
    crate::geometry::centroid(
        points
            .iter()
            .copied()
            .filter(|p| p[0] * p[0] + p[1] * p[1] <= r2),
    )
    .unwrap_or([0.0, 0.0])
}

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
    /// Global searches (one node against one far submap) and the closures they found
    /// that were accepted (see [`loop_closure::GlobalSearchOptions`]).
    pub global_searches: usize,
    pub global_closures: usize,
    /// Global closures dropped because another from the same node put it elsewhere.
    pub global_ambiguous: usize,
    /// Closures removed as outliers by the final optimization.
    pub closures_removed: usize,
    /// Closures found that move their node beyond the drift allowed (accepted only once
    /// a closure to another pass through the place agrees with them).
    pub closures_beyond_drift: usize,
    pub optimizations: usize,
    pub correlative_runs: usize,
    /// Scans the frontend searched again in its retry window.
    pub retries: usize,
    /// Scans given odometry that the frontend tracked again from the constant-velocity
    /// prediction (the odometry's matched poorly).
    pub odometry_fallbacks: usize,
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

/// A loop closure found in a grown window: node `node`'s pose in node `anchor`'s frame.
#[derive(Clone, Copy, Debug)]
struct Tentative {
    node: usize,
    anchor: usize,
    pose: Pose2,
    accepted: bool,
    /// It moves its node beyond the drift allowed (see `within_drift`).
    beyond: bool,
    /// Found by the global search.
    global: bool,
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
    bnb_cache: Vec<(usize, BnbCell)>,
    /// The searches of the last search node, until the next one (or `finish`).
    loop_search: Option<LoopSearch>,
    /// The background thread that runs the searches (started with the first search;
    /// ends when the `Slam` is dropped).
    worker: Option<Sender<Job>>,
    /// The periodic optimization running in the background, if any.
    optimization: Option<Optimization>,
    pending_closures: usize,
    nodes_since_optimize: usize,
    /// Path length (metres, along the nodes) from the first node to each node.
    node_path: Vec<f64>,
    /// Accepted closures as (submap anchor node, node), in the order found.
    closure_log: Vec<(usize, usize)>,
    /// Closures from grown windows awaiting (or having had) confirmation.
    tentative: Vec<Tentative>,
    /// The anchor of the last submap the global search took in turn.
    global_cursor: usize,
    stats: SlamStats,
}

impl Slam {
    pub fn new(options: SlamOptions) -> Result<Slam> {
        crate::error::non_negative("loop_window_growth", options.loop_closure.window_growth)?;
        crate::error::non_negative("closure_outlier", options.closure_outlier)?;
        crate::error::non_negative("loop_max_drift_rate", options.loop_closure.max_drift_rate)?;
        // Score bars are fractions (of points, or of a grid's mean value).
        let lc = &options.loop_closure;
        for (name, value) in [
            ("loop_min_seen", lc.min_seen),
            ("loop_min_score", lc.min_score),
            ("loop_wide_min_score", lc.wide_min_score),
            ("loop_min_icp_score", lc.min_icp_score),
            ("weak_tracking_score", lc.weak_tracking_score),
            ("global_min_score", lc.global.min_score),
            ("global_verify_min_score", lc.global.verify_min_score),
            (
                "global_verify_min_icp_score",
                lc.global.verify_min_icp_score,
            ),
        ] {
            crate::error::fraction(name, value)?;
        }
        crate::error::positive("grid_range", options.frontend.submap.grid_range)?;
        crate::error::non_negative(
            "global_path_margin",
            options.loop_closure.global.path_margin,
        )?;
        Ok(Slam {
            options,
            frontend: Frontend::new(options.frontend)?,
            graph: PoseGraph::new(),
            node_points: Vec::new(),
            node_scores: Vec::new(),
            scans: Vec::new(),
            bnb_cache: Vec::new(),
            loop_search: None,
            worker: None,
            optimization: None,
            pending_closures: 0,
            nodes_since_optimize: 0,
            node_path: Vec::new(),
            closure_log: Vec::new(),
            tentative: Vec::new(),
            global_cursor: 0,
            stats: SlamStats::default(),
        })
    }

    /// Global pose of a local pose, through the latest graph node's correction.
    fn to_global(&self, local: &Pose2) -> Pose2 {
        match self
            .graph
            .nodes()
            .len()
            .min(self.frontend.nodes_local.len())
        {
            0 => *local,
            n => {
                let last = n - 1;
                let correction =
                    self.graph.nodes()[last].compose(&self.frontend.nodes_local[last].inverse());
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
        // Checked here, once: a NaN is neither near nor far (see `SubmapOptions::grid_range`).
        if points.iter().flatten().any(|v| !v.is_finite()) {
            return Err(crate::Error::NonFinite { what: "scan point" });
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
                self.graph.add_edge(Edge::new(
                    node - 1,
                    node,
                    z,
                    information(self.options.odometry_sigma),
                ))?;
            }
            self.node_points.push(points.to_vec());
            self.node_scores.push(tracked.score);
            self.nodes_since_optimize += 1;
            if self.options.loop_closure_enabled
                && node % self.options.loop_closure.every.max(1) == 0
            {
                self.close_loops(node)?;
            }
        }
        let node = self.frontend.nodes_local.len().saturating_sub(1);
        let relative = match self.frontend.nodes_local.get(node) {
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
        if self
            .optimization
            .as_ref()
            .is_some_and(|o| node >= o.apply_at)
        {
            let done = self.optimization.take().expect("checked");
            self.apply_optimization(done)?;
        }
        if let Some(previous) = self.loop_search.take() {
            self.collect_loops(previous)?;
        }
        let search = self.start_loops(node)?;
        self.loop_search = Some(search);
        if self.optimization.is_none()
            && self.pending_closures > 0
            && self.nodes_since_optimize >= self.options.optimize_every
        {
            self.start_optimization(
                node + OPTIMIZATION_LAG * self.options.loop_closure.every.max(1),
            );
        }
        Ok(())
    }

    /// Starts the optimization of a copy of the graph (see [`Slam::close_loops`]).
    fn start_optimization(&mut self, apply_at: usize) {
        let t0 = Instant::now();
        let mut copy = self.graph.clone();
        let options = LmOptions {
            max_iterations: self.options.iterations,
            ..LmOptions::default()
        };
        let pending = self.submit(move || -> Result<(Vec<Pose2>, f64)> {
            let report = LevenbergMarquardt::new(options)?.optimize(&mut copy)?;
            Ok((copy.nodes().to_vec(), report.seconds))
        });
        self.optimization = Some(Optimization { apply_at, pending });
        self.pending_closures = 0;
        self.nodes_since_optimize = 0;
        self.stats.optimize_seconds += t0.elapsed().as_secs_f64();
    }

    /// Waits for a background optimization and puts its poses into the graph: the
    /// copy's nodes take its optimized poses, and nodes added since move rigidly with
    /// the copy's last node.
    fn apply_optimization(&mut self, optimization: Optimization) -> Result<()> {
        let t0 = Instant::now();
        let (poses, seconds) = optimization.pending.wait()??;
        let n = poses.len();
        let nodes = self.graph.nodes_mut();
        if n > 0 && n <= nodes.len() {
            let correction = poses[n - 1].compose(&nodes[n - 1].inverse());
            nodes[..n].copy_from_slice(&poses);
            for p in &mut nodes[n..] {
                *p = correction.compose(p);
            }
        }
        self.stats.optimizations += 1;
        self.stats.optimize_run_seconds += seconds;
        self.stats.optimize_seconds += t0.elapsed().as_secs_f64();
        Ok(())
    }

    /// Starts the searches of the finished submaps near `node`: candidates and windows
    /// from the current estimate, the searches themselves on a background thread that
    /// owns (shares) all it reads.
    fn start_loops(&mut self, node: usize) -> Result<LoopSearch> {
        let t0 = Instant::now();
        let lc = self.options.loop_closure;
        let here = self.graph.nodes()[node];
        let weak = self.node_scores[node] < lc.weak_tracking_score;
        // The finished submaps within reach, each with its window: the drift between a
        // submap and this node grows with the path since the last closure that ties this
        // stretch to the submap or to anything older.
        let mut candidates: Vec<(f64, usize, SearchWindow)> = (0..self.frontend.submaps.len())
            .filter_map(|s| {
                let submap = &self.frontend.submaps[s];
                if !self.searchable(s, node) {
                    return None;
                }
                let anchor = self.graph.nodes()[submap.anchor];
                let d = (anchor.x - here.x).hypot(anchor.y - here.y);
                // Beyond the widest window's reach no path length can bring it in.
                if d > lc.reach() {
                    return None;
                }
                let window = lc.window_for(self.unclosed_path(submap.anchor, node), weak);
                (d <= lc.max_distance + (window.linear - lc.window.linear))
                    .then_some((d, s, window))
            })
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // The nearest submaps, but at most one per pass through the place: submaps fewer
        // than `candidate_spacing` apart in time are near-duplicates of each other, and
        // the nearest few are usually all from the pass just made, while a revisit after
        // a long tour (and its drift) lies in a much older one.
        let mut jobs: Vec<(usize, Option<SearchWindow>)> = Vec::with_capacity(lc.max_candidates);
        for (_, s, window) in candidates {
            if jobs.len() >= lc.max_candidates {
                break;
            }
            if jobs
                .iter()
                .all(|&(t, _)| t.abs_diff(s) >= lc.candidate_spacing)
            {
                jobs.push((s, Some(window)));
            }
        }
        let mut heres = vec![here; jobs.len()];
        let base = jobs.len();
        // Where waiting global closures say the node is: the nearest submaps there are
        // searched in the base window, around that pose. If the closure was right, the
        // node matches them, and that closure confirms it.
        let hypotheses = self.hypotheses(node);
        let view = if hypotheses.is_empty() {
            [0.0, 0.0]
        } else {
            view_centroid(
                &self.node_points[node],
                self.options.frontend.submap.grid_range,
            )
        };
        for h in hypotheses {
            // Submaps that saw what the node sees: their points' centroid near the node's
            // (a pass the other way round is anchored tens of metres off).
            let seen = h.transform_point(view);
            let mut near: Vec<(f64, usize)> = (0..self.frontend.submaps.len())
                .filter_map(|s| {
                    let submap = &self.frontend.submaps[s];
                    if !self.searchable(s, node) || jobs.iter().any(|&(t, _)| t == s) {
                        return None;
                    }
                    let c =
                        self.graph.nodes()[submap.anchor].transform_point(submap.view_centroid()?);
                    let d = (c[0] - seen[0]).hypot(c[1] - seen[1]);
                    (d <= lc.max_distance).then_some((d, s))
                })
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for (_, s) in near.into_iter().take(lc.max_candidates) {
                jobs.push((s, Some(lc.window)));
                heres.push(h);
            }
        }
        let locals = jobs.len();
        let hypothesis_jobs = base..locals;
        let global = self.global_candidates(node, &jobs);
        if let Some(&last) = global.last() {
            self.global_cursor = self.frontend.submaps[last].anchor;
        }
        jobs.extend(global.iter().map(|&s| (s, None)));
        heres.resize(jobs.len(), here);
        let mut work = Vec::with_capacity(jobs.len());
        for (k, (&(s, window), here)) in jobs.iter().zip(&heres).enumerate() {
            let submap = &self.frontend.submaps[s];
            let target = submap.loop_target().ok_or(crate::Error::EmptyScan {
                what: "finished submap points",
            })?;
            let initial = self.graph.nodes()[submap.anchor].between(here);
            let kind = match window {
                Some(window) => LoopJob::Local {
                    bnb: self.cache_target(s),
                    window,
                    fused: hypothesis_jobs.contains(&k),
                },
                None => {
                    // The submap's nodes relative to its anchor, from the graph's estimate
                    // (its points are in the tracking's frame: the two differ by what the
                    // optimization bent within one submap, centimetres against the margin).
                    let a = self.graph.nodes()[submap.anchor];
                    let last = (submap.anchor + self.options.frontend.scans_per_submap)
                        .min(self.graph.nodes().len());
                    LoopJob::Global {
                        path: self.graph.nodes()[submap.anchor..last]
                            .iter()
                            .map(|n| {
                                let q = a.between(n);
                                [q.x, q.y]
                            })
                            .collect(),
                    }
                }
            };
            work.push((target, initial, kind));
        }
        let points = self.node_points[node].clone();
        let fuse = |resolution: f64| {
            let first = (node + 1).saturating_sub(lc.global.query_nodes.max(1));
            let nodes: Vec<(Pose2, &[[f64; 2]])> = (first..=node)
                .map(|k| (self.frontend.nodes_local[k], &self.node_points[k][..]))
                .collect();
            loop_closure::global_query(&nodes, self.options.frontend.submap.grid_range, resolution)
        };
        let query = if jobs.len() > locals {
            fuse(lc.global.resolution)
        } else {
            Vec::new()
        };
        let fused_points = if hypothesis_jobs.is_empty() {
            Vec::new()
        } else {
            fuse(self.options.frontend.submap.voxel)
        };
        // The fused scans reach beyond what the old pass saw: a lower bar in the small
        // window around one hypothesis.
        let relaxed = LoopClosureOptions {
            min_score: HYPOTHESIS_MIN_SCORE,
            wide_min_score: HYPOTHESIS_MIN_SCORE,
            min_icp_score: HYPOTHESIS_MIN_ICP_SCORE,
            // The fused scans reach beyond what the old pass saw by design, and the bar
            // is low for it; scoring only where it saw on top confirmed wrong global
            // closures on the hospital (a 96 m one among them).
            min_seen: 0.0,
            ..lc
        };
        // The searches are independent: run them in parallel; what they found is added
        // in candidate order (the same graph whatever the thread count and timing).
        let run = move || {
            let t0 = Instant::now();
            let found: Found = work
                .par_iter()
                .map(|(target, initial, kind)| match kind {
                    LoopJob::Local { bnb, window, fused } => {
                        let bnb = bnb
                            .get_or_init(|| target.build_bnb())
                            .as_ref()
                            .map_err(Clone::clone)?;
                        let (options, scan) = if *fused {
                            (&relaxed, &fused_points)
                        } else {
                            (&lc, &points)
                        };
                        loop_closure::search(options, target, bnb, scan, initial, *window)
                    }
                    LoopJob::Global { path } => loop_closure::global_search(
                        &lc,
                        target,
                        &query,
                        &points,
                        initial.theta,
                        path,
                    ),
                })
                .collect();
            (found, t0.elapsed().as_secs_f64())
        };
        let pending = self.submit(run);
        self.stats.loop_seconds += t0.elapsed().as_secs_f64();
        Ok(LoopSearch {
            node,
            weak,
            jobs,
            pending,
        })
    }

    /// The finished submaps node `node` is searched against globally, if it is due
    /// (see [`loop_closure::GlobalSearchOptions`]): beyond the local searches `jobs` and
    /// the local reach, within it plus the drift the unclosed path allows, anchors at
    /// least `spacing` apart; first those near waiting global closures, then the others
    /// in turns after `global_cursor`, at most `max_candidates`.
    fn global_candidates(
        &mut self,
        node: usize,
        jobs: &[(usize, Option<SearchWindow>)],
    ) -> Vec<usize> {
        let lc = &self.options.loop_closure;
        let g = &lc.global;
        let last_closed = self.closure_log.iter().map(|&(_, n)| n).max();
        if g.every == 0
            || g.max_candidates == 0
            || node % g.every != 0
            || node < last_closed.unwrap_or(0) + g.after
        {
            return Vec::new();
        }
        let here = self.graph.nodes()[node];
        let reach = lc.reach();
        // Submaps are in anchor order.
        let candidates = (0..self.frontend.submaps.len()).filter(|&s| {
            let submap = &self.frontend.submaps[s];
            if !self.searchable(s, node) || jobs.iter().any(|&(t, _)| t == s) {
                return false;
            }
            let anchor = self.graph.nodes()[submap.anchor];
            let d = (anchor.x - here.x).hypot(anchor.y - here.y);
            d > reach && d <= reach + g.drift_rate * self.unclosed_path(submap.anchor, node)
        });
        // One submap per place: in anchor order, each at least `spacing` from those kept.
        let anchor_of = |s: usize| self.graph.nodes()[self.frontend.submaps[s].anchor];
        let mut spaced: Vec<usize> = Vec::new();
        for s in candidates {
            let a = anchor_of(s);
            if spaced.iter().all(|&t| {
                let b = anchor_of(t);
                (a.x - b.x).hypot(a.y - b.y) >= g.spacing
            }) {
                spaced.push(s);
            }
        }
        // First the places of global closures still waiting for confirmation, then the
        // rest in turns: each search takes the next `max_candidates` (the estimate is
        // too far off to say which are near).
        let waiting: Vec<Pose2> = self
            .waiting_global(node)
            .map(|t| self.graph.nodes()[t.anchor])
            .collect();
        let near_waiting = |s: usize| {
            let a = anchor_of(s);
            waiting
                .iter()
                .any(|b| (a.x - b.x).hypot(a.y - b.y) < 2.0 * g.spacing)
        };
        let mut chosen: Vec<usize> = spaced
            .iter()
            .copied()
            .filter(|&s| near_waiting(s))
            .collect();
        chosen.truncate(g.max_candidates);
        let rest: Vec<usize> = spaced
            .iter()
            .copied()
            .filter(|&s| !near_waiting(s))
            .collect();
        if !rest.is_empty() {
            // `rest` is in anchor order: go on after the last anchor searched.
            let start = rest
                .iter()
                .position(|&s| self.frontend.submaps[s].anchor > self.global_cursor)
                .unwrap_or(0);
            let take = (g.max_candidates - chosen.len()).min(rest.len());
            chosen.extend((0..take).map(|k| rest[(start + k) % rest.len()]));
        }
        chosen
    }

    /// Can node `node` be searched against submap `s`? Finished, and anchored at least
    /// `min_node_gap` nodes before it.
    fn searchable(&self, s: usize, node: usize) -> bool {
        let submap = &self.frontend.submaps[s];
        submap.is_finished() && submap.anchor + self.options.loop_closure.min_node_gap <= node
    }

    /// The global closures from nodes before `node` still waiting for confirmation
    /// (within `confirm_within` nodes of it).
    fn waiting_global(&self, node: usize) -> impl Iterator<Item = &Tentative> {
        let within = self.options.loop_closure.confirm_within;
        self.tentative
            .iter()
            .filter(move |t| t.global && !t.accepted && t.node < node && t.node + within >= node)
    }

    /// The global poses of node `node` that the global closures waiting for confirmation
    /// give it (through the tracking since their nodes).
    fn hypotheses(&self, node: usize) -> Vec<Pose2> {
        self.waiting_global(node)
            .map(|t| {
                let local = &self.frontend.nodes_local;
                self.graph.nodes()[t.anchor]
                    .compose(&t.pose)
                    .compose(&local[t.node].between(&local[node]))
            })
            .collect()
    }

    /// Runs `work` on the background thread (started the first time; it ends when the
    /// `Slam` is dropped), or here with one thread or if no thread can be had.
    fn submit<T: Send + 'static>(
        &mut self,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> Pending<T> {
        if rayon::current_num_threads() <= 1 {
            return Pending::Done(work());
        }
        if self.worker.is_none() {
            let (tx, rx) = std::sync::mpsc::channel::<Job>();
            let spawned = std::thread::Builder::new()
                .name("lidarslam-background".into())
                .spawn(move || {
                    for job in rx {
                        job();
                    }
                });
            self.worker = spawned.ok().map(|_| tx);
        }
        let Some(worker) = &self.worker else {
            return Pending::Done(work());
        };
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        // The thread lives as long as `worker` and catches the work's panics, so the send
        // cannot fail; if it did, the work would be dropped with its sender and `wait`
        // would report that the thread has ended.
        let _ = worker.send(Box::new(move || {
            let _ = tx.send(std::panic::catch_unwind(std::panic::AssertUnwindSafe(work)));
        }));
        Pending::Running(std::sync::Mutex::new(rx))
    }

    /// Waits for a search started by [`Slam::start_loops`] and adds what it found.
    fn collect_loops(&mut self, search: LoopSearch) -> Result<()> {
        let t0 = Instant::now();
        let LoopSearch {
            node,
            weak,
            jobs,
            pending,
        } = search;
        let (found, seconds) = pending.wait()?;
        self.stats.loop_search_seconds += seconds;
        let lc = self.options.loop_closure;
        // Where each global closure puts the node; if two disagree, the place is ambiguous
        // (a look-alike room or corridor elsewhere) and none is kept.
        let placed: Vec<Pose2> = jobs
            .iter()
            .zip(&found)
            .filter_map(|(&(s, window), result)| match (window, result) {
                (None, Ok(Some(c))) => {
                    Some(self.graph.nodes()[self.frontend.submaps[s].anchor].compose(&c.pose))
                }
                _ => None,
            })
            .collect();
        let ambiguous = placed.iter().any(|a| {
            placed
                .iter()
                .any(|b| !self.within_confirm_tolerance(&a.between(b)))
        });
        for ((s, window), result) in jobs.into_iter().zip(found) {
            let global = window.is_none();
            if global {
                self.stats.global_searches += 1;
            } else {
                self.stats.loop_searches += 1;
            }
            let Some(c) = result? else { continue };
            if global && ambiguous {
                self.stats.global_ambiguous += 1;
                continue;
            }
            let anchor = self.frontend.submaps[s].anchor;
            let beyond = global || (!weak && !self.within_drift(anchor, node, &c.pose));
            self.stats.closures_beyond_drift += beyond as usize;
            let checked = window.is_none_or(|w| lc.is_grown(&w)) || lc.confirm_all;
            if !beyond
                && (!checked
                    || lc.confirm_within == 0
                    || self.agrees_with_estimate(anchor, node, &c.pose))
            {
                self.accept_closure(anchor, node, c.pose)?;
                continue;
            }
            // A closure that moves the node (one found in a grown window, or any with
            // `confirm_all`) waits for a second one, from another node, that agrees with it
            // through the tracking between the two nodes. One that moves it beyond the
            // drift allowed needs that second closure to be to another pass through the
            // place (anchors at least `min_node_gap` apart): a look-alike place repeats
            // within one pass (Freiburg 079's offices), a tracking error shows from every pass.
            // A global closure is confirmed by any later one that agrees (the return of a
            // long loop may pass only one earlier pass).
            self.tentative
                .retain(|t| t.node + lc.confirm_within >= node);
            let mut confirmed = false;
            for k in 0..self.tentative.len() {
                let t = self.tentative[k];
                if t.node == node || !self.agrees(&t, anchor, node, &c.pose) {
                    continue;
                }
                if (beyond || t.beyond)
                    && !(global || t.global)
                    && t.anchor.abs_diff(anchor) < lc.min_node_gap
                {
                    continue;
                }
                confirmed = true;
                if !t.accepted {
                    self.tentative[k].accepted = true;
                    self.stats.global_closures += t.global as usize;
                    self.accept_closure(t.anchor, t.node, t.pose)?;
                }
            }
            if confirmed {
                self.stats.global_closures += global as usize;
                self.accept_closure(anchor, node, c.pose)?;
            }
            self.tentative.push(Tentative {
                node,
                anchor,
                pose: c.pose,
                accepted: confirmed,
                beyond,
                global,
            });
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
        let via_closures = t
            .pose
            .inverse()
            .compose(&nodes[t.anchor].between(&nodes[anchor]))
            .compose(pose);
        let via_tracking =
            self.frontend.nodes_local[t.node].between(&self.frontend.nodes_local[node]);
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
        d.x.hypot(d.y)
            <= lc.confirm_tolerance[0] + lc.max_drift_rate * self.unclosed_path(anchor, node)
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

    /// Submap `s`'s branch-and-bound target from the cache (most recently used last),
    /// a new empty cell if it is not there (the search that needs it builds it); the
    /// least recently used one is evicted beyond the capacity (a search holding it keeps it).
    fn cache_target(&mut self, s: usize) -> BnbCell {
        if let Some(i) = self.bnb_cache.iter().position(|(k, _)| *k == s) {
            let entry = self.bnb_cache.remove(i);
            self.bnb_cache.push(entry);
        } else {
            if self.bnb_cache.len() >= BNB_CACHE.max(self.options.loop_closure.max_candidates) {
                self.bnb_cache.remove(0);
            }
            self.bnb_cache.push((s, Arc::new(OnceLock::new())));
        }
        Arc::clone(&self.bnb_cache.last().expect("just pushed").1)
    }

    fn optimize(&mut self, iterations: usize) -> Result<()> {
        if self.graph.nodes().len() < 2 {
            return Ok(());
        }
        // A fresh optimizer per call: nodes arrive between calls, so the structure cache
        // of a kept one would never be reused.
        let mut lm = LevenbergMarquardt::new(LmOptions {
            max_iterations: iterations,
            ..LmOptions::default()
        })?;
        let report = lm.optimize(&mut self.graph)?;
        self.stats.optimizations += 1;
        self.stats.optimize_seconds += report.seconds;
        self.stats.optimize_run_seconds += report.seconds;
        self.pending_closures = 0;
        self.nodes_since_optimize = 0;
        Ok(())
    }

    /// Final optimization; call once after the last scan.
    pub fn finish(&mut self) -> Result<()> {
        if let Some(running) = self.optimization.take() {
            self.apply_optimization(running)?;
        }
        // The last node closes its loop even off the `every` rhythm: a log often ends
        // where it began, after a stretch that nothing else corrects.
        if let Some(previous) = self.loop_search.take() {
            self.collect_loops(previous)?;
        }
        let n = self.graph.nodes().len();
        if self.options.loop_closure_enabled
            && n > 0
            && (n - 1) % self.options.loop_closure.every.max(1) != 0
        {
            let last = self.start_loops(n - 1)?;
            self.collect_loops(last)?;
        }
        if self.stats.loop_closures > 0 {
            self.optimize(self.options.final_iterations)?;
            let limit = self.options.closure_outlier;
            for _ in 0..if limit > 0.0 { 3 } else { 0 } {
                // Closures span at least `min_node_gap` nodes; tracking edges join neighbours.
                let removed = self
                    .graph
                    .remove_edges_where(|e, d2| e.to > e.from + 1 && d2 > limit * limit);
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
        let mut ms: Vec<f32> = self
            .frontend
            .match_seconds
            .iter()
            .map(|s| s * 1000.0)
            .collect();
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
            odometry_fallbacks: self.frontend.odometry_fallbacks,
            ..self.stats
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A 12 m x 9 m room with three partition walls and the given round pillars.
    pub(crate) fn furnished_room(pillars: Vec<[f64; 3]>) -> crate::sim::World {
        let walls = vec![
            [0.0, 0.0, 12.0, 0.0],
            [12.0, 0.0, 12.0, 9.0],
            [12.0, 9.0, 0.0, 9.0],
            [0.0, 9.0, 0.0, 0.0],
            [4.0, 0.0, 4.0, 2.5],
            [8.0, 9.0, 8.5, 6.0],
            [0.0, 5.0, 1.5, 5.5],
        ];
        crate::sim::World::new(walls, pillars).unwrap()
    }

    /// Two laps of a circle in a furnished room, scans every 3 cm: loops close.
    fn two_laps(options: SlamOptions) -> (Vec<(f64, Pose2)>, SlamStats) {
        use crate::sim::scan_points;
        let world = furnished_room(vec![[6.0, 4.5, 0.6], [10.0, 2.0, 0.3], [2.5, 7.5, 0.4]]);
        let mut slam = Slam::new(options).unwrap();
        let steps = 2 * 1000;
        for k in 0..steps {
            let a = k as f64 * std::f64::consts::TAU / 1000.0;
            let pose = Pose2::new(
                6.0 + 3.5 * a.cos(),
                4.5 + 2.5 * a.sin(),
                a + std::f64::consts::FRAC_PI_2,
            );
            slam.add_scan(k as f64 * 0.1, &scan_points(&world, &pose, 360, 20.0))
                .unwrap();
        }
        slam.finish().unwrap();
        (slam.trajectory(), slam.stats())
    }

    fn pool(n: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    }

    #[test]
    fn the_same_result_with_one_thread_and_with_background_searches() {
        let (one, stats_one) = pool(1).install(|| two_laps(SlamOptions::default()));
        let (two, stats_two) = pool(2).install(|| two_laps(SlamOptions::default()));
        assert!(
            stats_one.loop_closures > 5 && stats_one.optimizations > 2,
            "{stats_one:?}"
        );
        assert_eq!(format!("{one:?}"), format!("{two:?}"));
        assert_eq!(
            (stats_one.loop_closures, stats_one.loop_searches),
            (stats_two.loop_closures, stats_two.loop_searches)
        );
    }

    /// With the global search on (every 20th node, whatever the closures), the run is
    /// still the same with one thread and with background searches, the searches run,
    /// and the laps' loops close.
    #[test]
    fn the_global_search_is_deterministic_too() {
        let mut options = SlamOptions::default();
        // A local reach shorter than the room, so that the global search has submaps
        // beyond it.
        options.loop_closure.max_distance = 2.0;
        options.loop_closure.wide_window = options.loop_closure.window;
        options.loop_closure.global = loop_closure::GlobalSearchOptions {
            every: 20,
            after: 0,
            max_candidates: 8,
            ..options.loop_closure.global
        };
        let (one, stats_one) = pool(1).install(|| two_laps(options));
        let (two, stats_two) = pool(2).install(|| two_laps(options));
        assert!(
            stats_one.global_searches >= 5 && stats_one.global_closures >= 1,
            "{stats_one:?}"
        );
        assert!(stats_one.loop_closures > 5, "{stats_one:?}");
        assert_eq!(format!("{one:?}"), format!("{two:?}"));
        assert_eq!(
            (stats_one.global_searches, stats_one.global_closures),
            (stats_two.global_searches, stats_two.global_closures)
        );
    }

    #[test]
    fn odometry_that_jumps_falls_back_to_the_constant_velocity_prediction() {
        // A straight drive through a furnished room at 5 cm per scan, with the log's
        // odometry right except at four scans, where it is 0.5 m ahead (an odometry
        // message attached at a wrong stamp): beyond the frontend's windows.
        use crate::sim::scan_points;
        let world = furnished_room(vec![[6.0, 6.5, 0.6], [9.0, 2.0, 0.3], [2.5, 7.5, 0.4]]);
        let options = SlamOptions {
            loop_closure_enabled: false,
            ..SlamOptions::default()
        };
        let mut slam = Slam::new(options).unwrap();
        let jumps = [40, 41, 90, 120];
        let mut worst: f64 = 0.0;
        for k in 0..150 {
            let truth = Pose2::new(2.0 + 0.05 * k as f64, 4.5, 0.0);
            let ahead = if jumps.contains(&k) { 0.5 } else { 0.0 };
            let odometry = Pose2::new(truth.x + ahead, truth.y, truth.theta);
            let pose = slam
                .add_scan_with_odometry(
                    k as f64 * 0.1,
                    &scan_points(&world, &truth, 360, 20.0),
                    Some(odometry),
                )
                .unwrap();
            let start = Pose2::new(2.0, 4.5, 0.0);
            let d = start.between(&truth).between(&pose);
            worst = worst.max(d.x.hypot(d.y));
        }
        let stats = slam.stats();
        assert!(worst < 0.02, "worst tracking error {worst} m, {stats:?}");
        assert!(stats.odometry_fallbacks >= jumps.len(), "{stats:?}");
    }

    #[test]
    fn non_finite_points_are_errors_near_or_far() {
        let mut slam = Slam::new(SlamOptions::default()).unwrap();
        for bad in [[f64::NAN, 0.0], [0.0, f64::INFINITY], [1e300 * 1e300, 1.0]] {
            let scan = [[1.0, 0.0], [0.0, 1.0], bad];
            assert_eq!(
                slam.add_scan(0.0, &scan),
                Err(crate::Error::NonFinite { what: "scan point" })
            );
        }
        assert_eq!(slam.stats().scans, 0);
    }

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
            slam.graph
                .add_node(Pose2::new(k as f64 * 0.5, 0.0, 0.0))
                .unwrap();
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
        let truth = [
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(1.0, 0.0, 0.1),
            Pose2::new(0.2, 0.5, 3.0),
            Pose2::new(1.1, 0.4, 3.1),
        ];
        let drift = Pose2::new(5.0, -3.0, 0.4);
        for (k, p) in truth.iter().enumerate() {
            let local = if k >= 2 { drift.compose(p) } else { *p };
            slam.graph.add_node(local).unwrap();
            slam.frontend.nodes_local.push(local);
        }
        let t = Tentative {
            node: 2,
            anchor: 0,
            pose: truth[0].between(&truth[2]),
            accepted: false,
            beyond: false,
            global: false,
        };
        assert!(slam.agrees(&t, 1, 3, &truth[1].between(&truth[3])));
        let off = truth[1]
            .between(&truth[3])
            .compose(&Pose2::new(0.4, 0.0, 0.0));
        assert!(!slam.agrees(&t, 1, 3, &off));
        let turned = truth[1]
            .between(&truth[3])
            .compose(&Pose2::new(0.0, 0.0, 0.1));
        assert!(!slam.agrees(&t, 1, 3, &turned));
    }
}
