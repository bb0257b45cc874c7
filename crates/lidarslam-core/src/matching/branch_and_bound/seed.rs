//! Step 4's first bound: a leaf found by climbing from the initial guess.
//!
//! Algorithm 3 prunes a node once its bound cannot beat the best leaf found so far, and
//! until the first leaf it prunes nothing. Depth first from the most promising root, the
//! first leaf is reached through coarse bounds that are near 1 wherever a wall is within
//! a block, so it is often a mediocre one, and the search has to open many nodes before
//! it meets a leaf good enough to prune with. The initial guess, though, is usually near
//! the optimum (a loop closure searched around the current estimate, a scan around its
//! prediction). So before step 4 the search climbs from the guess's leaf `(0, 0, 0)`:
//! among the leaf's eight translational neighbours and its two angular ones, it moves to
//! the best, by the total order of `search.rs`, while that one beats it. The leaf where it
//! stops is a candidate of the window with its exact score (less the prior's cost, as
//! every leaf's), so taking it as the best so far changes nothing in what the search
//! returns: only where pruning starts.

use super::Node;
use crate::grid::cells::Cells;
use crate::matching::search::{self, Candidate, RotatedScan};

/// Most moves of one climb (each moves one cell or one angular step: 64 moves are 3.2 m
/// on 5 cm cells), so that its cost stays small beside the search's whatever the grid.
const MOST_MOVES: usize = 64;

/// The ten neighbours of a leaf: `(angle step, dx, dy)`.
const NEIGHBOURS: [(i64, i64, i64); 10] = [
    (0, 1, 0),
    (0, -1, 0),
    (0, 0, 1),
    (0, 0, -1),
    (0, 1, 1),
    (0, 1, -1),
    (0, -1, 1),
    (0, -1, -1),
    (1, 0, 0),
    (-1, 0, 0),
];

/// The climb over the leaves of the window `|dx|, |dy| <= w` and the angles of `scans`
/// (angle index `k` at `scans[k + w_θ]`, as `search::prepare` orders them), each scored
/// on `grid` less `cost`. Returns the leaf where it stops and the leaves it scored.
pub(super) fn climb<G: Cells>(
    grid: &G,
    scans: &[RotatedScan],
    w: i64,
    cost: impl Fn(&Node) -> f64,
) -> (Candidate, usize) {
    let wt = (scans.len() as i64 - 1) / 2;
    let leaf = |k: i64, dx: i64, dy: i64| {
        let i = (k + wt) as usize;
        let s = &scans[i];
        let first = Candidate {
            angle: s.angle,
            dx,
            dy,
            score: 0.0,
        };
        let mut node = Node::new(i, first, 0, w);
        node.first.score = search::score(grid, &s.cells, dx, dy) - cost(&node);
        node.first
    };
    // `angle` of a rotated scan is its index `k`.
    let mut here = leaf(0, 0, 0);
    let mut scored = 1;
    for _ in 0..MOST_MOVES {
        let mut next = here;
        for (dk, ox, oy) in NEIGHBOURS {
            let (k, dx, dy) = (here.angle + dk, here.dx + ox, here.dy + oy);
            if k.abs() > wt || dx.abs() > w || dy.abs() > w {
                continue;
            }
            scored += 1;
            let c = leaf(k, dx, dy);
            if c.beats(&next) {
                next = c;
            }
        }
        if next == here {
            break;
        }
        here = next;
    }
    (here, scored)
}
