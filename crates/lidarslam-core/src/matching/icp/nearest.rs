//! Exact nearest-neighbour search over an ICP target's points, two ways with one answer:
//!
//! - [`KdTree2`]: a 2-d tree, for any point set (a submap's fused points).
//! - [`Fan`]: for points in angular order about the origin, as a scan is in its sensor
//!   frame (Censi's PLICP walks the reference scan in this order). A search starts at a
//!   hint (the target point found last time, or the query's own index) and walks along
//!   the scan both ways; a walk stops once the angle it has turned proves every point
//!   beyond farther than the worst kept one (a point at angle `α` from the query `x`,
//!   seen from the origin, is at least `|x| sin α` from it, and `|x|` past 90 degrees).
//!   No tree to build, and a few points looked at per query.
//!
//! Both return the `N` points nearest to the query among those within a squared distance,
//! ordered by (squared distance, original index) — equal distances go to the lower
//! index, so the answer depends neither on the structure nor on how it was built (real
//! scans have many equal distances: Intel's ranges are in whole centimetres and its beams
//! symmetric).

/// A point found by a search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Found {
    /// Squared distance from the query.
    pub d2: f64,
    /// Original index.
    pub index: u32,
    /// Slot in the structure's point order ([`NO_SLOT`]: none).
    pub slot: u32,
}

/// The slot of "none found".
pub(super) const NO_SLOT: u32 = u32::MAX;

impl Found {
    pub fn is_some(&self) -> bool {
        self.slot != NO_SLOT
    }
}

/// "None found" within a squared distance `max_d2`: any point at most that far comes before it.
pub(super) const fn none_within(max_d2: f64) -> Found {
    Found {
        d2: max_d2,
        index: u32::MAX,
        slot: NO_SLOT,
    }
}

/// The search order: nearer first, then the lower original index.
#[inline(always)]
pub(super) fn before(a: &Found, b: &Found) -> bool {
    a.d2 < b.d2 || (a.d2 == b.d2 && a.index < b.index)
}

/// What a search keeps: the best points offered so far.
pub(super) trait SearchState {
    fn offer(&mut self, e: Found);
    /// Squared distance beyond which nothing more can be kept.
    fn worst(&self) -> f64;
}

/// Keeps the best `best.len()` points in order (started as [`none_within`] entries).
#[inline(always)]
fn offer_sorted(best: &mut [Found], e: Found) {
    let last = best.len() - 1;
    if before(&e, &best[last]) {
        // Insertion from the back (there are few).
        let mut at = last;
        while at > 0 && before(&e, &best[at - 1]) {
            best[at] = best[at - 1];
            at -= 1;
        }
        best[at] = e;
    }
}

/// The best `k` (k-nearest, `k` known at run time).
impl SearchState for [Found] {
    fn offer(&mut self, e: Found) {
        offer_sorted(self, e);
    }

    fn worst(&self) -> f64 {
        self[self.len() - 1].d2
    }
}

/// The best `N` (the nearest, the two nearest: searches compiled for their size).
impl<const N: usize> SearchState for [Found; N] {
    #[inline(always)]
    fn offer(&mut self, e: Found) {
        offer_sorted(self, e);
    }

    #[inline(always)]
    fn worst(&self) -> f64 {
        self[N - 1].d2
    }
}

/// An exact nearest-neighbour structure over points stored in its own order ("slots").
pub(super) trait Nearest {
    /// The points in slot order.
    fn points(&self) -> &[[f64; 2]];

    /// Offers `state` every point that may be within its `worst()` squared distance of
    /// `q` (and maybe others); `hint` is a slot near `q`, if the caller knows one (any
    /// slot, or anything out of range, is correct).
    fn search<S: SearchState + ?Sized>(&self, q: [f64; 2], hint: usize, state: &mut S);

    /// The `N` points nearest to `q` among those with a squared distance of at most
    /// `max_d2`, nearest first; a missing one is [`none_within`]`(max_d2)`.
    #[inline]
    fn nearest_n<const N: usize>(&self, q: [f64; 2], max_d2: f64, hint: usize) -> [Found; N] {
        let mut best = [none_within(max_d2); N];
        self.search(q, hint, &mut best);
        best
    }

    /// The `k` points nearest to `q`, nearest first, into `out` (fewer if there are fewer).
    fn nearest_k(&self, q: [f64; 2], k: usize, hint: usize, out: &mut Vec<Found>) {
        out.clear();
        if k > 0 {
            out.resize(k, none_within(f64::INFINITY));
            self.search(q, hint, out.as_mut_slice());
            out.retain(Found::is_some);
        }
    }

    /// Squared distance from `q` to the point in `slot`.
    #[inline(always)]
    fn d2(&self, slot: usize, q: [f64; 2]) -> f64 {
        let p = self.points()[slot];
        (q[0] - p[0]) * (q[0] - p[0]) + (q[1] - p[1]) * (q[1] - p[1])
    }
}

/// Most points in one leaf of [`KdTree2`].
const LEAF_SIZE: usize = 8;

/// A 2-d tree for exact nearest-neighbour queries. The points are stored reordered
/// ("slots"), each leaf a contiguous run of at most [`LEAF_SIZE`] of them; nodes are in
/// preorder, so the left child of node `i` is `i + 1`. Each split halves its points at
/// the median along the axis of the larger extent.
pub(super) struct KdTree2 {
    /// Points in slot order.
    points: Vec<[f64; 2]>,
    /// The original index of each slot.
    pub index: Vec<u32>,
    nodes: Vec<Node>,
}

#[derive(Clone, Copy)]
enum Node {
    /// Slots `start..end`.
    Leaf { start: u32, end: u32 },
    /// Points with `p[axis] <= value` on the left (node + 1), `>= value` on the right.
    Split { axis: u8, value: f64, right: u32 },
}

impl KdTree2 {
    /// The tree over `points` (finite, fewer than 2^32).
    pub fn new(points: &[[f64; 2]]) -> KdTree2 {
        let mut items: Vec<([f64; 2], u32)> = points
            .iter()
            .enumerate()
            .map(|(i, &p)| (p, i as u32))
            .collect();
        let mut nodes = Vec::with_capacity(2 * points.len() / LEAF_SIZE + 1);
        Self::build(&mut nodes, &mut items, 0);
        let (points, index) = items.into_iter().unzip();
        KdTree2 {
            points,
            index,
            nodes,
        }
    }

    /// Appends the nodes of `items` (slots `start..`) in preorder, reordering `items`.
    fn build(nodes: &mut Vec<Node>, items: &mut [([f64; 2], u32)], start: usize) {
        if items.len() <= LEAF_SIZE {
            nodes.push(Node::Leaf {
                start: start as u32,
                end: (start + items.len()) as u32,
            });
            return;
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for (p, _) in items.iter() {
            for a in 0..2 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let axis = usize::from(hi[1] - lo[1] > hi[0] - lo[0]);
        let mid = items.len() / 2;
        items.select_nth_unstable_by(mid, |a, b| a.0[axis].total_cmp(&b.0[axis]));
        let value = items[mid].0[axis];
        let me = nodes.len();
        nodes.push(Node::Split {
            axis: axis as u8,
            value,
            right: 0,
        });
        let (left, right) = items.split_at_mut(mid);
        Self::build(nodes, left, start);
        let right_node = nodes.len() as u32;
        Self::build(nodes, right, start + mid);
        nodes[me] = Node::Split {
            axis: axis as u8,
            value,
            right: right_node,
        };
    }

    /// Offers `state` every point of the leaves under `node` that may hold one within its
    /// `worst()` squared distance, the nearer side of each split first.
    fn search_from<S: SearchState + ?Sized>(&self, node: usize, q: [f64; 2], state: &mut S) {
        match self.nodes[node] {
            Node::Leaf { start, end } => {
                for s in start as usize..end as usize {
                    let d = self.d2(s, q);
                    if d <= state.worst() {
                        state.offer(Found {
                            d2: d,
                            index: self.index[s],
                            slot: s as u32,
                        });
                    }
                }
            }
            Node::Split { axis, value, right } => {
                let diff = q[axis as usize] - value;
                let (near, far) = if diff < 0.0 {
                    (node + 1, right as usize)
                } else {
                    (right as usize, node + 1)
                };
                self.search_from(near, q, state);
                // `<=`: a point exactly as far may still win on its index.
                if diff * diff <= state.worst() {
                    self.search_from(far, q, state);
                }
            }
        }
    }
}

impl Nearest for KdTree2 {
    fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// (The tree needs no hint.)
    fn search<S: SearchState + ?Sized>(&self, q: [f64; 2], _hint: usize, state: &mut S) {
        self.search_from(0, q, state);
    }
}

/// Relative margin of the [`Fan`]'s bounds, far above rounding: a bound decides only when
/// it holds by this much (a point it cannot decide is looked at).
const FAN_MARGIN: f64 = 1e-9;

/// Absolute margin of the cross and dot products of the [`Fan`], relative to the
/// products of the points' L1 norms (the rounding error is below 1e-15 of that).
const FAN_EPSILON: f64 = 1e-12;

/// Points in strictly monotone angular order about the origin, turning less than a full
/// circle from the first to the last (a scan in its sensor frame): the angle `α` from a
/// query `x` to a point `p`, seen from the origin, bounds their distance below,
/// `|x - p| >= |x| sin α` for `α <= 90°` (the distance from `x` to the ray through `p`)
/// and `|x - p| >= |x|` beyond. Along the scan, the angle from `x` grows in both
/// directions away from `x`'s direction, and so does this bound.
///
/// A search walks from a starting slot both ways, alternating, and offers each point
/// it reaches. A walk is *armed* once it reaches a point clearly on its side of `x` (it
/// may start on the other side, between `x` and the start); an armed walk stops at the
/// first point whose bound exceeds the worst kept distance — every point beyond it, up to
/// the half-turn, is at least as far — or that is past the half-turn (the other walk
/// covers what lies there). A walk that is not armed never stops; the search also ends
/// when the walks meet. Which points are looked at depends on the start, the answer
/// does not.
///
/// (Why it is exact: when both walks have stopped, the forward one has reached a point
/// on its side and the backward one a point on the other, so `x`'s direction lies
/// between them among the points looked at; the points not looked at then run, in scan
/// order, from the forward stop to the backward stop with the angle from `x` growing,
/// each within the half-turn of one of the stops and so bounded by it.)
pub(super) struct Fan {
    points: Vec<[f64; 2]>,
    /// `(|p|^2, |p_x| + |p_y|)` of each point.
    norms: Vec<[f64; 2]>,
    /// 1 if the angle grows with the index (counter-clockwise), -1 if it falls.
    turn: f64,
}

/// A walk of a [`Fan`] search.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Walk {
    /// Not yet on its side of the query: looks at every point.
    Crossing,
    Armed,
    Stopped,
}

impl Fan {
    /// The fan of `points` if they are in strictly monotone angular order about the
    /// origin (each step turning clearly more than nothing and less than a half-turn, all
    /// the same way) and turn less than a full circle from the first to the last; at least
    /// three points, none at the origin, coordinates below 1e150 (their products finite).
    pub fn new(points: &[[f64; 2]]) -> Option<Fan> {
        if points.len() < 3
            || !points
                .iter()
                .all(|p| p[0].abs() < 1e150 && p[1].abs() < 1e150)
        {
            return None;
        }
        let cross = |a: [f64; 2], b: [f64; 2]| a[0] * b[1] - a[1] * b[0];
        let l1 = |a: [f64; 2]| a[0].abs() + a[1].abs();
        let turn = if cross(points[0], points[1]) > 0.0 {
            1.0
        } else {
            -1.0
        };
        let first = points[0];
        let mut past_half = false;
        for w in points.windows(2) {
            let (a, b) = (w[0], w[1]);
            // A clear step the same way (a thousand times the margin of the searches).
            if !(turn * cross(a, b) > 1e3 * FAN_EPSILON * l1(a) * l1(b)) {
                return None;
            }
            // The angle from the first point: up to a half-turn (cross > 0 or about 0 at
            // 180 degrees), then clearly beyond it and short of the full circle (cross < 0).
            let c = turn * cross(first, b);
            let e = FAN_EPSILON * l1(first) * l1(b);
            if past_half || c < -e {
                if c >= -e {
                    return None;
                }
                past_half = true;
            } else if c <= e && first[0] * b[0] + first[1] * b[1] >= 0.0 {
                return None; // back at the first point's direction
            }
        }
        let norms = points
            .iter()
            .map(|&p| [p[0] * p[0] + p[1] * p[1], l1(p)])
            .collect();
        Some(Fan {
            points: points.to_vec(),
            norms,
            turn,
        })
    }

    /// Does the walk `walk` (turning `turn` away from `x`) end at slot `j`, given the worst
    /// kept squared distance? Arms the walk. `x_norms`: `|x|^2, FAN_EPSILON (|x_x| + |x_y|)`.
    #[inline(always)]
    fn ends(
        &self,
        x: [f64; 2],
        x_norms: [f64; 2],
        j: usize,
        turn: f64,
        walk: &mut Walk,
        worst: f64,
    ) -> bool {
        let p = self.points[j];
        let [r2, l1] = self.norms[j];
        // Products of x and p within `e` of their exact values.
        let e = x_norms[1] * l1;
        let c = turn * (x[0] * p[1] - x[1] * p[0]);
        if c > e {
            // On this walk's side, before the half-turn.
            *walk = Walk::Armed;
            let bound = worst * (1.0 + FAN_MARGIN);
            let s = c - e;
            // |x| sin(angle) = cross / |p|; beyond 90 degrees, |x|.
            s * s > bound * r2 || (x_norms[0] > bound && x[0] * p[0] + x[1] * p[1] < -e)
        } else {
            // Past the half-turn (the other walk's side) once armed; else undecided.
            *walk == Walk::Armed && c < -e
        }
    }
}

impl Nearest for Fan {
    fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    fn search<S: SearchState + ?Sized>(&self, x: [f64; 2], hint: usize, state: &mut S) {
        let n = self.points.len();
        let x_norms = [
            x[0] * x[0] + x[1] * x[1],
            FAN_EPSILON * (x[0].abs() + x[1].abs()),
        ];
        let offer = |state: &mut S, j: usize| {
            let d = self.d2(j, x);
            if d <= state.worst() {
                state.offer(Found {
                    d2: d,
                    index: j as u32,
                    slot: j as u32,
                });
            }
        };
        // The next slots of the forward and backward walks, and how many are not looked at.
        let mut f = if hint < n { hint } else { 0 };
        let mut b = if f == 0 { n - 1 } else { f - 1 };
        let mut left = n;
        let (mut forward, mut backward) = (Walk::Crossing, Walk::Crossing);
        while left > 0 {
            if forward != Walk::Stopped {
                if self.ends(x, x_norms, f, self.turn, &mut forward, state.worst()) {
                    forward = Walk::Stopped;
                } else {
                    offer(state, f);
                    f = if f + 1 == n { 0 } else { f + 1 };
                    left -= 1;
                }
            }
            if backward != Walk::Stopped && left > 0 {
                if self.ends(x, x_norms, b, -self.turn, &mut backward, state.worst()) {
                    backward = Walk::Stopped;
                } else {
                    offer(state, b);
                    b = if b == 0 { n - 1 } else { b - 1 };
                    left -= 1;
                }
            }
            if forward == Walk::Stopped && backward == Walk::Stopped {
                break;
            }
        }
    }
}

#[cfg(test)]
pub(super) mod tests;
