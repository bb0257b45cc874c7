//! Which closures agree with each other: the pairwise test and the largest mutually
//! consistent set (pairwise consistency maximization, Mangelson et al., ICRA 2018).
//!
//! Two closures are consistent when the cycle they form with the tracking between their
//! nodes and the map between their anchors closes (`LoopCloser::agrees`); a set of
//! closures is accepted together only if every pair of it is, and of two sets that
//! contradict each other the larger wins: one look-alike place can give a consistent pair
//! of wrong closures (two nearby nodes see the same wrong match), but it contradicts the
//! closures the robot's other nodes around it made to the right place.
//!
//! The map between two anchors is only as good as the closures that tie them: two anchors
//! that only a long stretch of tracking joins are as far apart as drift has made them.
//! [`tied_distance`] is that stretch's length (tracking's path, with every accepted
//! closure a shortcut of length zero); the test's tolerance grows with it.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};

use crate::map_store::MapStore;

/// At most this many calls of the clique search's recursion per search: exact for the
/// handful of closures of one window, bounded whatever the graph (then the largest
/// clique found so far; the same every run).
const CLIQUE_BUDGET: usize = 20_000;

/// The largest clique of the graph on vertices `0..n` whose edges are `adjacent(i, j)`
/// (symmetric, asked for i < j only). Bron–Kerbosch with pivoting (Tomita et al. 2006),
/// over bitsets: exact within [`CLIQUE_BUDGET`]. Vertices in increasing order; of cliques
/// of equal size, the first found.
pub(crate) fn largest_clique(n: usize, adjacent: impl Fn(usize, usize) -> bool) -> Vec<usize> {
    let words = n.div_ceil(64);
    let mut neighbours = vec![vec![0u64; words]; n];
    for i in 0..n {
        for j in i + 1..n {
            if adjacent(i, j) {
                neighbours[i][j / 64] |= 1 << (j % 64);
                neighbours[j][i / 64] |= 1 << (i % 64);
            }
        }
    }
    let mut all = vec![0u64; words];
    for v in 0..n {
        all[v / 64] |= 1 << (v % 64);
    }
    let mut search = Clique {
        neighbours: &neighbours,
        best: Vec::new(),
        calls: 0,
    };
    search.expand(&mut Vec::new(), all, vec![0u64; words]);
    search.best
}

struct Clique<'a> {
    neighbours: &'a [Vec<u64>],
    best: Vec<usize>,
    calls: usize,
}

impl Clique<'_> {
    fn expand(&mut self, clique: &mut Vec<usize>, candidates: Vec<u64>, excluded: Vec<u64>) {
        self.calls += 1;
        let left = count(&candidates);
        if left == 0 {
            if excluded.iter().all(|&w| w == 0) && clique.len() > self.best.len() {
                self.best = clique.clone();
                self.best.sort_unstable();
            }
            return;
        }
        if clique.len() + left <= self.best.len() || self.calls > CLIQUE_BUDGET {
            return;
        }
        // Pivot: the vertex of candidates ∪ excluded with the most neighbours among the
        // candidates; only candidates it does not neighbour need branching.
        let pivot = members(&candidates)
            .chain(members(&excluded))
            .max_by_key(|&u| (count(&and(&candidates, &self.neighbours[u])), Reverse(u)))
            .expect("candidates is not empty");
        let mut candidates = candidates;
        let mut excluded = excluded;
        let branch: Vec<usize> = members(&candidates)
            .filter(|&v| self.neighbours[pivot][v / 64] >> (v % 64) & 1 == 0)
            .collect();
        for v in branch {
            clique.push(v);
            let n = &self.neighbours[v];
            self.expand(clique, and(&candidates, n), and(&excluded, n));
            clique.pop();
            candidates[v / 64] &= !(1 << (v % 64));
            excluded[v / 64] |= 1 << (v % 64);
        }
    }
}

fn count(set: &[u64]) -> usize {
    set.iter().map(|w| w.count_ones() as usize).sum()
}

fn and(a: &[u64], b: &[u64]) -> Vec<u64> {
    a.iter().zip(b).map(|(x, y)| x & y).collect()
}

fn members(set: &[u64]) -> impl Iterator<Item = usize> + '_ {
    set.iter().enumerate().flat_map(|(w, &bits)| {
        (0..64)
            .filter(move |b| bits >> b & 1 == 1)
            .map(move |b| w * 64 + b)
    })
}

/// The length of tracking between nodes `a` and `b` that accepted closures do not
/// shorten: the shortest path from one to the other along the chain of nodes (edges as
/// long as the path travelled between them, `MapStore::path_to`), where each closure of
/// `closures` ((anchor, node) pairs) is an edge of length zero. Nodes the map does not
/// know count as no distance.
pub(crate) fn tied_distance(
    map: &MapStore,
    closures: &[(usize, usize)],
    a: usize,
    b: usize,
) -> f64 {
    let path = |n: usize| map.path_to(n);
    let (Some(pa), Some(pb)) = (path(a), path(b)) else {
        return 0.0;
    };
    // The chain between key nodes (the closures' ends, a and b) in path order, joined by
    // the closures: Dijkstra on that small graph.
    let mut keys: Vec<(usize, f64)> = closures
        .iter()
        .flat_map(|&(x, y)| [x, y])
        .chain([a, b])
        .filter_map(|n| path(n).map(|p| (n, p)))
        .collect();
    keys.sort_by_key(|k| k.0);
    keys.dedup_by_key(|k| k.0);
    let index: BTreeMap<usize, usize> = keys.iter().enumerate().map(|(i, k)| (k.0, i)).collect();
    let mut jumps: Vec<Vec<usize>> = vec![Vec::new(); keys.len()];
    for &(x, y) in closures {
        if let (Some(&i), Some(&j)) = (index.get(&x), index.get(&y)) {
            jumps[i].push(j);
            jumps[j].push(i);
        }
    }
    let (start, goal) = (index[&a], index[&b]);
    let mut best = vec![f64::INFINITY; keys.len()];
    best[start] = 0.0;
    let mut heap = BinaryHeap::from([(Reverse(Ordered(0.0)), start)]);
    while let Some((Reverse(Ordered(d)), i)) = heap.pop() {
        if i == goal {
            return d;
        }
        if d > best[i] {
            continue;
        }
        let chain = [i.checked_sub(1), (i + 1 < keys.len()).then_some(i + 1)];
        let steps = chain
            .into_iter()
            .flatten()
            .map(|j| (j, (keys[j].1 - keys[i].1).abs()))
            .chain(jumps[i].iter().map(|&j| (j, 0.0)));
        for (j, w) in steps {
            if d + w < best[j] {
                best[j] = d + w;
                heap.push((Reverse(Ordered(d + w)), j));
            }
        }
    }
    (pb - pa).abs()
}

/// A path length, ordered (never NaN: sums of `MapStore` path lengths).
#[derive(Clone, Copy, PartialEq)]
struct Ordered(f64);

impl Eq for Ordered {}

impl PartialOrd for Ordered {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Ordered {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

#[cfg(test)]
mod tests;
