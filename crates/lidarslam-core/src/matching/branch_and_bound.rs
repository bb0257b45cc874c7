//! Exact branch-and-bound scan matching: Hess, Kohler, Rapp & Andor, "Real-Time Loop
//! Closure in 2D LIDAR SLAM", ICRA 2016, Sec. V.B-V.C, Algorithms 2 and 3.
//!
//! Returns the same candidate as the exhaustive search of `correlative.rs` (same
//! discretisation, same scores, same total order for ties, see `search.rs`), only faster.
//!
//! Steps:
//! 1. Discretise the window as the exhaustive search does (`search::prepare`).
//! 2. A node `(k, dx, dy, h)` stands for the leaves `(k, dx + i, dy + j)` with
//!    `0 <= i, j < 2^h` inside the window. Its bound is Equation (6) evaluated on the
//!    pyramid level `h` (`grid/pyramid.rs`): every point's cell value is at most the
//!    max of the block the node covers, so (sums of grid values being exact) the bound
//!    is >= the score of every leaf below. Leaves (`h = 0`) are scored on the grid
//!    itself, bit-identical to the exhaustive search.
//! 3. Roots: for every angle, nodes at the top level `h0` (the smallest `h` with
//!    `2^h >= 2 w_x + 1`, capped by the pyramid) tiling the window from `-w_x`.
//! 4. Algorithm 3 (depth first, best first): pop the most promising node; if it cannot
//!    beat the best leaf so far, drop it; a leaf becomes the best; an inner node is
//!    split into its (up to) four children at level `h - 1`, which are scored and
//!    pushed so that the most promising is popped next. The best leaf so far starts as
//!    the one a climb from the initial guess reaches (`seed.rs`): a real leaf, so the
//!    result is the same, but pruning starts from a good bound.
//! 5. Pruning keeps exactness with ties: a node is kept if its bound is greater than
//!    the best score, or equal to it while some leaf below could still win the
//!    tie-break (its `(|k|, min dx² + dy² over its box)` is not worse than the best's).
//!    Nothing is pruned by `min_score`, so the optimum is found even when it is below
//!    `min_score` (then `converged = false`), as in the exhaustive search.
//! 6. Scoring a child stops early, and the child is dropped, once the points summed so
//!    far plus the grid's maximum value for every point left fall below the best score:
//!    such a node would be pruned by step 5 anyway (strictly below: ties are kept).
//!
//! 7. With a motion prior (`BranchAndBoundOptions::prior`), every score is lowered by
//!    the cost of its offset `(d, θ)` from the initial guess ([`MotionPrior`]), as
//!    Cartographer's real-time correlative matcher weighs its candidates by their
//!    distance from the prediction (Hess et al. 2016, Sec. IV; Olson 2009, Sec. III). A
//!    node's bound is lowered by the smallest cost over its box (its angle is fixed;
//!    `min_d2` gives the nearest translation), so it still bounds every leaf below, and
//!    the result is the exhaustive optimum of the score minus the cost. The prior also
//!    prunes: far nodes' bounds are low.
//!
//! `iterations` counts the nodes scored (inner nodes and leaves, fully or until dropped).

use std::cmp::Ordering;

use crate::error::Result;
use crate::geometry::Pose2;
use crate::grid::cells::Cells;
use crate::grid::probability::ProbabilityGrid;
use crate::grid::pyramid::{LevelView, MaxPyramid};
use crate::matching::search::{self, Candidate, RotatedScan, SearchWindow};
use crate::matching::{MatchResult, ScanMatcher};

/// Pyramid depth Cartographer uses by default (blocks of up to 64 cells).
pub const DEFAULT_DEPTH: usize = 7;

/// Most root nodes of one search (step 3), all stored at once: 2^22 nodes of 56 bytes
/// are 224 MiB. The default loop-closure window has about 15 000.
pub const MAX_ROOTS: f64 = (1u64 << 22) as f64;

/// What branch and bound matches against: a grid and its pyramid, built once per submap.
#[derive(Clone, Debug)]
pub struct BranchAndBoundTarget {
    grid: ProbabilityGrid,
    pyramid: MaxPyramid,
    /// The largest value anywhere (cells and `unknown`), for step 6.
    max_value: f64,
}

impl BranchAndBoundTarget {
    /// Precomputes a `depth`-level pyramid over `grid` (see [`MaxPyramid::new`]).
    pub fn new(grid: ProbabilityGrid, depth: usize) -> Result<BranchAndBoundTarget> {
        let pyramid = MaxPyramid::new(&grid, depth)?;
        let max_value = grid.values().iter().fold(grid.unknown(), |m, &v| m.max(v)) as f64;
        Ok(BranchAndBoundTarget {
            grid,
            pyramid,
            max_value,
        })
    }

    pub fn grid(&self) -> &ProbabilityGrid {
        &self.grid
    }

    pub fn pyramid(&self) -> &MaxPyramid {
        &self.pyramid
    }
}

/// Options of the branch-and-bound matcher (the same meaning as the exhaustive one's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BranchAndBoundOptions {
    /// Search half-widths around the initial guess.
    pub window: SearchWindow,
    /// Below this best score the result is returned with `converged = false`.
    pub min_score: f64,
    /// Also prune every node whose bound is below `min_score` (Hess et al. 2016 do): much
    /// faster when most windows hold no match. The optimum is still exactly the
    /// exhaustive one whenever that reaches `min_score`; otherwise the result only
    /// says `converged = false`.
    pub prune_below_min_score: bool,
    /// Lower every candidate's score by the cost of a motion prior (step 7).
    pub prior: Option<MotionPrior>,
}

/// A prior on the offset `(d, θ)` from the initial guess (step 7): no cost up to
/// `flat_m` and `flat_rad`, a Gaussian's negative log beyond, in the units of the score,
/// `((d - flat_m)² / σ_t² + (|θ| - flat_rad)² / σ_θ²) / (2 n)`: the score is a mean over
/// the scan's points, and `n` is how many independent observations they count as. The
/// cost grows with `d` and `|θ|`, as step 7 needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionPrior {
    /// Offsets up to these cost nothing, metres...
    pub flat_m: f64,
    /// ...and radians.
    pub flat_rad: f64,
    /// Standard deviation beyond them, metres (> 0)...
    pub sigma_m: f64,
    /// ...and radians (> 0).
    pub sigma_rad: f64,
    /// `n`: the points' worth in independent observations (> 0).
    pub observations: f64,
}

impl MotionPrior {
    /// The cost of an offset of `d2` square metres and `theta` radians.
    pub fn cost(&self, d2: f64, theta: f64) -> f64 {
        let d = (d2.sqrt() - self.flat_m).max(0.0) / self.sigma_m;
        let t = (theta.abs() - self.flat_rad).max(0.0) / self.sigma_rad;
        0.5 * (d * d + t * t) / self.observations
    }

    /// The cost of `pose` seen from `initial`.
    pub fn cost_of(&self, initial: &Pose2, pose: &Pose2) -> f64 {
        let o = initial.between(pose);
        self.cost(o.x * o.x + o.y * o.y, o.theta)
    }
}

impl Default for BranchAndBoundOptions {
    fn default() -> Self {
        BranchAndBoundOptions {
            window: SearchWindow::default(),
            min_score: 0.5,
            prune_below_min_score: false,
            prior: None,
        }
    }
}

/// Branch-and-bound matcher: the exhaustive optimum, found by pruning.
#[derive(Clone, Copy, Debug, Default)]
pub struct BranchAndBoundMatcher {
    pub options: BranchAndBoundOptions,
}

/// A node of the search tree (step 2).
#[derive(Clone, Copy, Debug)]
struct Node {
    /// Index into the rotated scans.
    scan: usize,
    /// The candidate of its first leaf; `score` holds the bound.
    first: Candidate,
    level: usize,
    /// Smallest dx² + dy² over the node's leaves.
    min_d2: i64,
}

/// Smallest |v| over `lo ..= hi`.
fn min_abs(lo: i64, hi: i64) -> i64 {
    if lo <= 0 && hi >= 0 {
        0
    } else {
        lo.abs().min(hi.abs())
    }
}

impl Node {
    fn new(scan: usize, first: Candidate, level: usize, w: i64) -> Node {
        let last = |v: i64| (v + (1i64 << level) - 1).min(w);
        let (mx, my) = (
            min_abs(first.dx, last(first.dx)),
            min_abs(first.dy, last(first.dy)),
        );
        Node {
            scan,
            first,
            level,
            min_d2: mx * mx + my * my,
        }
    }

    /// Step 5: could a leaf below this node beat (or tie-break past) `best`?
    fn can_beat(&self, best: &Candidate) -> bool {
        match self.first.score.total_cmp(&best.score) {
            Ordering::Greater => true,
            Ordering::Less => false,
            Ordering::Equal => {
                (self.first.angle.abs(), self.min_d2)
                    <= (best.angle.abs(), best.dx * best.dx + best.dy * best.dy)
            }
        }
    }

    /// Exploration order (only speed depends on it): higher bound, then the tie-break
    /// preferences of its most favourable leaf. `Greater` = explore first.
    fn promise(&self, other: &Node) -> Ordering {
        self.first
            .score
            .total_cmp(&other.first.score)
            .then(other.first.angle.abs().cmp(&self.first.angle.abs()))
            .then(other.min_d2.cmp(&self.min_d2))
            .then(other.first.angle.cmp(&self.first.angle))
            .then(other.first.dy.cmp(&self.first.dy))
            .then(other.first.dx.cmp(&self.first.dx))
    }
}

/// Equation (6) on `view`, or `None` once the score is sure to end below `floor`: after
/// each block of points, the sum so far plus `vmax` for every point left bounds the total.
/// Sums of grid values are exact (`grid/probability.rs`), so the partial sums are too, and
/// a finished score equals `search::score`'s bit for bit.
fn bounded_score<V: Cells>(
    view: &V,
    cells: &[(i64, i64)],
    dx: i64,
    dy: i64,
    vmax: f64,
    floor: f64,
) -> Option<f64> {
    const BLOCK: usize = 32;
    let n = cells.len() as f64;
    let mut sum = 0.0f64;
    let mut done = 0usize;
    for block in cells.chunks(BLOCK) {
        let mut acc = [0.0f64; 4];
        let mut quads = block.chunks_exact(4);
        for q in &mut quads {
            for (a, &(x, y)) in acc.iter_mut().zip(q) {
                *a += view.value(x + dx, y + dy) as f64;
            }
        }
        for (a, &(x, y)) in acc.iter_mut().zip(quads.remainder()) {
            *a += view.value(x + dx, y + dy) as f64;
        }
        sum += (acc[0] + acc[1]) + (acc[2] + acc[3]);
        done += block.len();
        if (sum + (cells.len() - done) as f64 * vmax) / n < floor {
            return None;
        }
    }
    Some(sum / n)
}

impl ScanMatcher for BranchAndBoundMatcher {
    type Target = BranchAndBoundTarget;

    /// Score: mean grid value over the scan's cells at the best pose (Equation (6)),
    /// identical to [`crate::matching::correlative::CorrelativeMatcher`]'s.
    fn match_scan(
        &self,
        target: &BranchAndBoundTarget,
        scan: &[[f64; 2]],
        initial: &Pose2,
    ) -> Result<MatchResult> {
        self.search(target, scan, initial, true)
    }
}

impl BranchAndBoundMatcher {
    /// [`ScanMatcher::match_scan`], with or without the seed of step 4 (the tests compare
    /// the two).
    fn search(
        &self,
        target: &BranchAndBoundTarget,
        scan: &[[f64; 2]],
        initial: &Pose2,
        seeded: bool,
    ) -> Result<MatchResult> {
        let min_score = search::check_min_score(self.options.min_score)?;
        let (space, scans) = search::prepare(&target.grid, scan, initial, &self.options.window)?;
        let w = space.linear_steps;
        let levels: Vec<LevelView<'_>> = (0..target.pyramid.levels())
            .filter_map(|h| target.pyramid.level(h))
            .collect();
        let grid_view = target.grid.view();
        // Equation (6) on level `h` (leaves on the grid itself), stopping below `floor`;
        // the match picks the level's storage once per node, not per point.
        let level_score = |h: usize, s: &RotatedScan, dx: i64, dy: i64, vmax: f64, floor: f64| {
            if h == 0 {
                return bounded_score(&grid_view, &s.cells, dx, dy, vmax, floor);
            }
            match &levels[h] {
                LevelView::Values(v) => bounded_score(v, &s.cells, dx, dy, vmax, floor),
                LevelView::Codes(v) => bounded_score(v, &s.cells, dx, dy, vmax, floor),
            }
        };
        let mut top = 0;
        while (1i64 << top) < 2 * w + 1 && top + 1 < levels.len() {
            top += 1;
        }
        let vmax = target.max_value;
        // Step 7: the smallest prior cost over a node's box (0 without a prior, and
        // `score - 0.0` is `score` exactly).
        let (res, step) = (space.resolution, space.angular_step);
        let prior = self.options.prior;
        let cost = |n: &Node| {
            prior.map_or(0.0, |p| {
                p.cost(n.min_d2 as f64 / (res * res), n.first.angle as f64 * step)
            })
        };
        let bound = |s: &RotatedScan, dx: i64, dy: i64, h: usize| match (h, &levels[h]) {
            (0, _) => search::score(&grid_view, &s.cells, dx, dy),
            (_, LevelView::Values(v)) => search::score(v, &s.cells, dx, dy),
            (_, LevelView::Codes(v)) => search::score(v, &s.cells, dx, dy),
        };
        // Step 3: roots. They are all stored and scored whatever the grid, so they are
        // what bounds the search's memory and its least work.
        let stride = 1i64 << top;
        let per_axis = (2 * w + 1 + stride - 1) / stride;
        let roots = (per_axis * per_axis) as f64 * scans.len() as f64;
        if roots > MAX_ROOTS {
            return Err(crate::Error::TooLarge {
                what: format!(
                    "a branch-and-bound search of {per_axis} x {per_axis} x {} roots (at most \
                     {MAX_ROOTS}: a smaller window, a coarser cell or a deeper pyramid)",
                    scans.len()
                ),
            });
        }
        search::check_work(roots * scan.len() as f64, || {
            format!(
                "a branch-and-bound search of {roots} roots x {} points",
                scan.len()
            )
        })?;
        let mut stack: Vec<Node> = Vec::with_capacity(roots as usize);
        for (i, s) in scans.iter().enumerate() {
            crate::interrupt::check()?;
            for dy in (-w..=w).step_by(stride as usize) {
                for dx in (-w..=w).step_by(stride as usize) {
                    let c = Candidate {
                        angle: s.angle,
                        dx,
                        dy,
                        score: bound(s, dx, dy, top),
                    };
                    let mut node = Node::new(i, c, top, w);
                    node.first.score -= cost(&node);
                    stack.push(node);
                }
            }
        }
        let mut evaluated = stack.len();
        stack.sort_by(|a, b| a.promise(b));
        // Step 4: Algorithm 3.
        let mut best: Option<Candidate> = None;
        let mut children: Vec<Node> = Vec::with_capacity(4);
        let prune_floor = if self.options.prune_below_min_score {
            min_score
        } else {
            f64::NEG_INFINITY
        };
        if seeded {
            let (leaf, scored) = seed::climb(&grid_view, &scans, w, cost);
            evaluated += scored;
            // Below the floor the search would not keep it (and reports no optimum).
            if leaf.score >= prune_floor {
                best = Some(leaf);
            }
        }
        let mut popped = 0u32;
        while let Some(node) = stack.pop() {
            // A stop request is honoured every 1024 nodes (well under a millisecond).
            popped = popped.wrapping_add(1);
            if popped % 1024 == 0 {
                crate::interrupt::check()?;
            }
            if node.first.score < prune_floor || best.is_some_and(|b| !node.can_beat(&b)) {
                continue;
            }
            if node.level == 0 {
                if best.is_none_or(|b| node.first.beats(&b)) {
                    best = Some(node.first);
                }
                continue;
            }
            let h = node.level - 1;
            let half = 1i64 << h;
            let s = &scans[node.scan];
            children.clear();
            for (ox, oy) in [(0, 0), (half, 0), (0, half), (half, half)] {
                let (dx, dy) = (node.first.dx + ox, node.first.dy + oy);
                if dx > w || dy > w {
                    continue;
                }
                evaluated += 1;
                let first = Candidate {
                    angle: s.angle,
                    dx,
                    dy,
                    score: 0.0,
                };
                let mut child = Node::new(node.scan, first, h, w);
                let cost = cost(&child);
                // Step 6: a child sure to score below the best leaf is dropped unfinished
                // (with a prior, the floor of its score before the cost, lowered by 1e-12
                // so that rounding cannot drop a tie).
                let floor = best.map_or(f64::NEG_INFINITY, |b| {
                    if prior.is_some() {
                        b.score + cost - 1e-12
                    } else {
                        b.score
                    }
                });
                if let Some(score) = level_score(h, s, dx, dy, vmax, floor) {
                    child.first.score = score - cost;
                    children.push(child);
                }
            }
            children.sort_by(|a, b| a.promise(b));
            stack.extend_from_slice(&children);
        }
        // The first leaf popped always becomes `best`, and the stack always leads to one.
        let best = best.unwrap_or(Candidate {
            angle: 0,
            dx: 0,
            dy: 0,
            score: search::score(&grid_view, &scans[0].cells, 0, 0),
        });
        Ok(search::finish(&space, &best, evaluated, min_score))
    }
}

mod seed;
#[cfg(test)]
mod tests;
