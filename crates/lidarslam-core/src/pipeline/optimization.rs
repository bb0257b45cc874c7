//! When the pose graph is optimized: periodically in the background once closures have
//! arrived, and at the end, with the closures that still disagree with the graph removed.
//!
//! A periodic optimization runs on a copy of the graph; its poses replace the graph's
//! at a search node fixed when it started (`apply_at`), and nodes added meanwhile move
//! rigidly with the copy's last node. The result never depends on timing.

use std::time::Instant;

use super::executor::{Background, Pending};
use super::stats::SlamStats;
use crate::error::Result;
use crate::geometry::Pose2;
use crate::pose_graph::optimizer::{Optimizer, OptimizerOptions};
use crate::pose_graph::PoseGraph;

/// A periodic optimization of a copy of the graph, running in the background; its
/// poses replace the graph's at search node `apply_at` (or at `finish`).
struct Running {
    apply_at: usize,
    /// The closures in the graph when it started (the first this many accepted).
    closures: usize,
    /// The optimized poses of the copy's nodes, and the optimizer's seconds.
    pending: Pending<Result<(Vec<Pose2>, f64)>>,
}

/// The optimization schedule: what has arrived since the last optimization, and the
/// one running.
#[derive(Default)]
pub(crate) struct Schedule {
    running: Option<Running>,
    /// Closures added since the last optimization started.
    pending_closures: usize,
    nodes_since_optimize: usize,
    /// The graph's poses reflect the first this many closures: those of the last
    /// optimization whose poses were put into it.
    absorbed: usize,
}

impl Schedule {
    pub(crate) fn node_added(&mut self) {
        self.nodes_since_optimize += 1;
    }

    pub(crate) fn closure_added(&mut self) {
        self.pending_closures += 1;
    }

    /// Is an optimization running in the background?
    pub(crate) fn running(&self) -> bool {
        self.running.is_some()
    }

    /// How many of the accepted closures (the first, in order) the graph's poses reflect.
    pub(crate) fn absorbed(&self) -> usize {
        self.absorbed
    }

    /// Puts a running optimization's poses into `graph` if they are due at search node
    /// `node` (or whenever `node` is `None`: at the end).
    pub(crate) fn apply_due(
        &mut self,
        node: Option<usize>,
        graph: &mut PoseGraph,
        stats: &mut SlamStats,
    ) -> Result<()> {
        if self
            .running
            .as_ref()
            .is_some_and(|o| node.is_none_or(|n| n >= o.apply_at))
        {
            let done = self.running.take().expect("checked");
            self.absorbed = done.closures;
            apply(done, graph, stats)?;
        }
        Ok(())
    }

    /// Starts the optimization of a copy of `graph` if none is running, closures have
    /// arrived and `every` nodes have passed; its poses apply at search node `apply_at`.
    /// `closures`: how many closures the graph holds.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn start_if_due(
        &mut self,
        every: usize,
        closures: usize,
        iterations: usize,
        apply_at: usize,
        graph: &PoseGraph,
        background: &mut Background,
        stats: &mut SlamStats,
    ) {
        if self.running.is_some() || self.pending_closures == 0 || self.nodes_since_optimize < every
        {
            return;
        }
        let t0 = Instant::now();
        let mut copy = graph.clone();
        let options = OptimizerOptions::with_iterations(iterations);
        let pending = background.submit(move || -> Result<(Vec<Pose2>, f64)> {
            let report = Optimizer::new(options)?.optimize(&mut copy)?;
            Ok((copy.nodes().to_vec(), report.seconds))
        });
        self.running = Some(Running {
            apply_at,
            closures,
            pending,
        });
        self.pending_closures = 0;
        self.nodes_since_optimize = 0;
        stats.optimize_seconds += t0.elapsed().as_secs_f64();
    }

    /// The graph's poses now reflect the first `closures` accepted closures (an
    /// optimization of the whole graph has run here).
    pub(crate) fn reflect(&mut self, closures: usize) {
        self.absorbed = closures;
    }

    /// Optimizes `graph` here and now, with at most `iterations` optimizer iterations.
    pub(crate) fn optimize_now(
        &mut self,
        graph: &mut PoseGraph,
        iterations: usize,
        stats: &mut SlamStats,
    ) -> Result<()> {
        if graph.nodes().len() < 2 {
            return Ok(());
        }
        // A fresh optimizer per call: nodes arrive between calls, so the structure cache
        // of a kept one would never be reused.
        let mut optimizer = Optimizer::new(OptimizerOptions::with_iterations(iterations))?;
        let report = optimizer.optimize(graph)?;
        stats.optimizations += 1;
        stats.optimize_seconds += report.seconds;
        stats.optimize_run_seconds += report.seconds;
        self.pending_closures = 0;
        self.nodes_since_optimize = 0;
        Ok(())
    }
}

/// Waits for a background optimization and puts its poses into the graph: the copy's
/// nodes take its optimized poses, and nodes added since move rigidly with the copy's
/// last node.
fn apply(running: Running, graph: &mut PoseGraph, stats: &mut SlamStats) -> Result<()> {
    let t0 = Instant::now();
    let (poses, seconds) = running.pending.wait()??;
    let n = poses.len();
    let nodes = graph.nodes_mut();
    if n > 0 && n <= nodes.len() {
        let correction = poses[n - 1].compose(&nodes[n - 1].inverse());
        nodes[..n].copy_from_slice(&poses);
        for p in &mut nodes[n..] {
            *p = correction.compose(p);
        }
    }
    stats.optimizations += 1;
    stats.optimize_run_seconds += seconds;
    stats.optimize_seconds += t0.elapsed().as_secs_f64();
    Ok(())
}
