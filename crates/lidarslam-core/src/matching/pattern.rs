//! The study's "pattern match" (Section III.A of the seed study), faithful and fast.
//!
//! Steps, as the study gives them:
//! 1. Rasterize each scan into a 0/1 matrix at `resolution` (cells per metre): a cell
//!    holding at least one return is 1, every other cell 0.
//! 2. Try every integer-cell displacement within `± search_distance` (a length in
//!    metres, per axis: the farthest the robot may move between two scans).
//! 3. Cost of a displacement = sum of |A - B| over the two matrices, with B the
//!    current scan's matrix shifted by the displacement and A the previous scan's.
//! 4. The displacement of minimum cost is the robot's motion; pose = previous pose + it.
//!
//! Translation only, as in the study. Interpretations we had to make, also in README:
//! - cells are `floor(p * resolution)` in the (heading-aligned) robot frame; matrices
//!   are unbounded (no cell is clipped by a matrix border), so the cost is exactly
//!   `|A| + |B| - 2 |A ∧ shift(B)|`;
//! - the window is a square of `S = floor(search_distance * resolution)` cells each way,
//!   centred on the initial guess (the study: no prediction, so zero);
//! - ties go to the smallest displacement (then smaller dy, then smaller dx), so the
//!   answer is unique and deterministic.
//!
//! Speed without changing the answer: since the cost is `|A| + |B| - 2 overlap`, only
//! the occupied cells of B need visiting. A is stored as bit-packed rows; for each
//! occupied cell of B and each dy, the window of 2S+1 bits of A's row is read a word
//! at a time and its set bits vote for their dx. Rows of the vote table are filled in
//! parallel (rayon); each is owned by one thread, so the result is deterministic.
//! [`naive_match`] is a direct transcription of the study's loops, kept as the reference.

use rayon::prelude::*;

use crate::error::{finite_points, non_negative, positive, Error, Result};
use crate::geometry::Pose2;
use crate::matching::{MatchResult, ScanMatcher};

/// Options of the pattern matcher.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatternOptions {
    /// Cells per metre of the 0/1 matrices.
    pub resolution: f64,
    /// Farthest displacement tried along each axis, metres.
    pub search_distance: f64,
}

impl Default for PatternOptions {
    fn default() -> Self {
        PatternOptions {
            resolution: 100.0,
            search_distance: 0.2,
        }
    }
}

/// Largest vote table we allow: (2S+1)^2 displacements.
const MAX_DISPLACEMENTS: u64 = 1 << 28;
/// Cell indices must stay far from i64 overflow.
const MAX_CELL: f64 = 1e12;

fn cells_of(points: &[[f64; 2]], resolution: f64, what: &'static str) -> Result<Vec<(i64, i64)>> {
    finite_points(what, points)?;
    let mut cells = Vec::with_capacity(points.len());
    for p in points {
        let (x, y) = ((p[0] * resolution).floor(), (p[1] * resolution).floor());
        if x.abs() > MAX_CELL || y.abs() > MAX_CELL {
            return Err(Error::TooLarge {
                what: format!("{what}: a point {p:?} far outside any sensible range"),
            });
        }
        cells.push((y as i64, x as i64));
    }
    cells.sort_unstable();
    cells.dedup();
    if cells.is_empty() {
        return Err(Error::EmptyScan { what });
    }
    Ok(cells)
}

/// The previous scan as a 0/1 matrix with bit-packed rows; only occupied rows are stored.
#[derive(Clone, Debug)]
pub struct PatternTarget {
    resolution: f64,
    x0: i64,
    y0: i64,
    words: usize,
    /// For each row `y - y0`, the index of its words in `bits`, or `u32::MAX` if empty.
    row_index: Vec<u32>,
    bits: Vec<u64>,
    count: usize,
}

impl PatternTarget {
    /// Rasterizes `points` (metres, robot frame) at `resolution` cells per metre.
    pub fn new(points: &[[f64; 2]], resolution: f64) -> Result<PatternTarget> {
        let resolution = positive("resolution", resolution)?;
        let cells = cells_of(points, resolution, "previous scan")?;
        let (y0, y1) = (cells[0].0, cells[cells.len() - 1].0);
        let x0 = cells.iter().map(|c| c.1).min().unwrap_or(0);
        let x1 = cells.iter().map(|c| c.1).max().unwrap_or(0);
        let rows = (y1 - y0 + 1) as u64;
        let words = ((x1 - x0) as u64 / 64 + 1) as usize;
        if rows > 1 << 31 || (words as u64) * (cells.len() as u64) > 1 << 31 {
            return Err(Error::TooLarge {
                what: format!("a {rows}-row pattern matrix"),
            });
        }
        let mut row_index = vec![u32::MAX; rows as usize];
        let mut bits: Vec<u64> = Vec::new();
        for &(y, x) in &cells {
            let r = (y - y0) as usize;
            if row_index[r] == u32::MAX {
                row_index[r] = (bits.len() / words) as u32;
                bits.resize(bits.len() + words, 0);
            }
            let xi = (x - x0) as usize;
            bits[row_index[r] as usize * words + xi / 64] |= 1 << (xi % 64);
        }
        Ok(PatternTarget {
            resolution,
            x0,
            y0,
            words,
            row_index,
            bits,
            count: cells.len(),
        })
    }

    /// Number of occupied cells, |A|.
    pub fn count(&self) -> usize {
        self.count
    }

    fn row(&self, y: i64) -> Option<&[u64]> {
        let r = y - self.y0;
        if r < 0 || r as usize >= self.row_index.len() {
            return None;
        }
        match self.row_index[r as usize] {
            u32::MAX => None,
            i => Some(&self.bits[i as usize * self.words..(i as usize + 1) * self.words]),
        }
    }

    /// Adds 1 to `votes[x - lo]` for every occupied x in `[lo, lo + votes.len())` of row `y`.
    fn vote_row(&self, y: i64, lo: i64, votes: &mut [u32]) {
        let Some(row) = self.row(y) else { return };
        let hi = lo + votes.len() as i64 - 1;
        let (a, b) = (
            (lo - self.x0).max(0),
            (hi - self.x0).min(self.words as i64 * 64 - 1),
        );
        if a > b {
            return;
        }
        let (a, b) = (a as usize, b as usize);
        for w in a / 64..=b / 64 {
            let mut word = row[w];
            if w == a / 64 {
                word &= u64::MAX << (a % 64);
            }
            if w == b / 64 && b % 64 != 63 {
                word &= (1u64 << (b % 64 + 1)) - 1;
            }
            while word != 0 {
                let x = (w * 64 + word.trailing_zeros() as usize) as i64 + self.x0;
                votes[(x - lo) as usize] += 1;
                word &= word - 1;
            }
        }
    }
}

/// The search the study describes, given the window half-width `s` in cells and its centre.
struct Window {
    s: i64,
    cx: i64,
    cy: i64,
}

impl Window {
    fn new(opts: &PatternOptions, initial: &Pose2) -> Result<Window> {
        let resolution = positive("resolution", opts.resolution)?;
        let sd = non_negative("search_distance", opts.search_distance)?;
        let s = (sd * resolution + 1e-9).floor();
        let side = 2.0 * s + 1.0;
        if side * side > MAX_DISPLACEMENTS as f64 {
            return Err(Error::TooLarge {
                what: format!("a pattern search of {side} x {side} displacements (search_distance * resolution too large)"),
            });
        }
        if !initial.is_finite() {
            return Err(Error::NonFinite {
                what: "initial pose",
            });
        }
        Ok(Window {
            s: s as i64,
            cx: (initial.x * resolution).round() as i64,
            cy: (initial.y * resolution).round() as i64,
        })
    }

    fn side(&self) -> usize {
        (2 * self.s + 1) as usize
    }

    /// Picks the minimum cost; ties to the smallest |d|^2, then dy, then dx.
    fn best(&self, cost_of: impl Fn(usize, usize) -> i64) -> (i64, i64, i64) {
        let n = self.side();
        let mut best: Option<(i64, i64, i64, i64)> = None; // (cost, |e|^2, dy, dx)
        for iy in 0..n {
            for ix in 0..n {
                let (dy, dx) = (self.cy + iy as i64 - self.s, self.cx + ix as i64 - self.s);
                let key = (cost_of(iy, ix), dx * dx + dy * dy, dy, dx);
                if best.is_none_or(|b| key < b) {
                    best = Some(key);
                }
            }
        }
        let (cost, _, dy, dx) = best.unwrap_or((0, 0, 0, 0));
        (cost, dx, dy)
    }
}

fn rotated(scan: &[[f64; 2]], theta: f64) -> Vec<[f64; 2]> {
    Pose2::new(0.0, 0.0, theta).transform_points(scan)
}

fn result(
    opts: &PatternOptions,
    w: &Window,
    cost: i64,
    dx: i64,
    dy: i64,
    na: usize,
    nb: usize,
    theta: f64,
) -> MatchResult {
    let total = (na + nb) as f64;
    MatchResult {
        pose: Pose2::new(
            dx as f64 / opts.resolution,
            dy as f64 / opts.resolution,
            theta,
        ),
        score: 1.0 - cost as f64 / total,
        iterations: w.side() * w.side(),
        converged: true,
        covariance: None,
    }
}

/// The study's pattern matcher (fast, exact).
#[derive(Clone, Copy, Debug, Default)]
pub struct PatternMatcher {
    pub options: PatternOptions,
}

impl ScanMatcher for PatternMatcher {
    type Target = PatternTarget;

    /// Score: `1 - cost / (|A| + |B|)`, i.e. `2 |A ∧ B| / (|A| + |B|)`.
    /// The scan is rotated by `initial.theta`; only translation is searched.
    fn match_scan(
        &self,
        target: &PatternTarget,
        scan: &[[f64; 2]],
        initial: &Pose2,
    ) -> Result<MatchResult> {
        let opts = &self.options;
        if (target.resolution - opts.resolution).abs() > 0.0 {
            return Err(Error::InvalidParameter {
                name: "resolution",
                reason: format!(
                    "target built at {} cells/m, matcher set to {}",
                    target.resolution, opts.resolution
                ),
            });
        }
        let w = Window::new(opts, initial)?;
        let cells = cells_of(
            &rotated(scan, initial.theta),
            opts.resolution,
            "current scan",
        )?;
        let n = w.side();
        let mut votes = vec![0u32; n * n];
        votes.par_chunks_mut(n).enumerate().for_each(|(iy, row)| {
            let dy = w.cy + iy as i64 - w.s;
            for &(y, x) in &cells {
                target.vote_row(y + dy, x + w.cx - w.s, row);
            }
        });
        let (na, nb) = (target.count as i64, cells.len() as i64);
        let (cost, dx, dy) = w.best(|iy, ix| na + nb - 2 * votes[iy * n + ix] as i64);
        Ok(result(
            opts,
            &w,
            cost,
            dx,
            dy,
            target.count,
            cells.len(),
            initial.theta,
        ))
    }
}

/// Convenience: matches the current scan against the previous one.
pub fn pattern_match(
    opts: &PatternOptions,
    previous: &[[f64; 2]],
    current: &[[f64; 2]],
    initial: &Pose2,
) -> Result<MatchResult> {
    let target = PatternTarget::new(previous, opts.resolution)?;
    PatternMatcher { options: *opts }.match_scan(&target, current, initial)
}

/// A direct transcription of the study's loops, the reference [`PatternMatcher`] must equal:
/// two dense 0/1 matrices over a box that holds every shift, and for each displacement
/// the sum of |A - shift(B)| over every cell. O(displacements x cells): for tests and benches.
pub fn naive_match(
    opts: &PatternOptions,
    previous: &[[f64; 2]],
    current: &[[f64; 2]],
    initial: &Pose2,
) -> Result<MatchResult> {
    let resolution = positive("resolution", opts.resolution)?;
    let w = Window::new(opts, initial)?;
    let a = cells_of(previous, resolution, "previous scan")?;
    let b = cells_of(&rotated(current, initial.theta), resolution, "current scan")?;
    // Box: A, and B moved to the window centre, both grown by S on every side.
    let all = a
        .iter()
        .copied()
        .chain(b.iter().map(|&(y, x)| (y + w.cy, x + w.cx)));
    let (mut y0, mut y1, mut x0, mut x1) = (i64::MAX, i64::MIN, i64::MAX, i64::MIN);
    for (y, x) in all {
        (y0, y1, x0, x1) = (y0.min(y), y1.max(y), x0.min(x), x1.max(x));
    }
    let (y0, x0) = (y0 - w.s, x0 - w.s);
    let (h, wd) = ((y1 + w.s - y0 + 1) as usize, (x1 + w.s - x0 + 1) as usize);
    if (h as u64) * (wd as u64) > 1 << 32 {
        return Err(Error::TooLarge {
            what: format!("a dense {h} x {wd} matrix"),
        });
    }
    let mut ma = vec![0u8; h * wd];
    for &(y, x) in &a {
        ma[(y - y0) as usize * wd + (x - x0) as usize] = 1;
    }
    let mut mb = vec![0u8; h * wd];
    let n = w.side();
    let mut costs = vec![0i64; n * n];
    for iy in 0..n {
        for ix in 0..n {
            let (dy, dx) = (w.cy + iy as i64 - w.s, w.cx + ix as i64 - w.s);
            mb.iter_mut().for_each(|v| *v = 0);
            for &(y, x) in &b {
                mb[(y + dy - y0) as usize * wd + (x + dx - x0) as usize] = 1;
            }
            costs[iy * n + ix] = ma
                .iter()
                .zip(&mb)
                .map(|(p, q)| (*p as i64 - *q as i64).abs())
                .sum();
        }
    }
    let (cost, dx, dy) = w.best(|iy, ix| costs[iy * n + ix]);
    Ok(result(
        opts,
        &w,
        cost,
        dx,
        dy,
        a.len(),
        b.len(),
        initial.theta,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::testing::Rng;

    fn room_scan(px: f64, py: f64, n: usize) -> Vec<[f64; 2]> {
        // Points on the walls of a 6 m x 4 m room centred at the origin, seen from (px, py).
        let mut pts = Vec::new();
        for k in 0..n {
            let t = k as f64 / n as f64;
            pts.push([-3.0 + 6.0 * t - px, -2.0 - py]);
            pts.push([-3.0 + 6.0 * t - px, 2.0 - py]);
            pts.push([-3.0 - px, -2.0 + 4.0 * t - py]);
            pts.push([3.0 - px, -2.0 + 4.0 * t - py]);
            pts.push([0.7 + 0.3 * t - px, 0.5 + 0.9 * t - py]);
        }
        pts
    }

    #[test]
    fn hand_built_costs() {
        // A = {(0,0), (1,0)} cells; B = {(0,0)}: best shift (0,0) or (+1,0) both cost 1;
        // the tie goes to the smaller displacement.
        let opts = PatternOptions {
            resolution: 1.0,
            search_distance: 2.0,
        };
        let a = [[0.5, 0.5], [1.5, 0.5]];
        let b = [[0.5, 0.5]];
        let r = pattern_match(&opts, &a, &b, &Pose2::IDENTITY).unwrap();
        assert_eq!((r.pose.x, r.pose.y), (0.0, 0.0));
        assert!((r.score - (1.0 - 1.0 / 3.0)).abs() < 1e-12);
        assert_eq!(r.iterations, 25);
        // Moving B's point to (-1.5, 0.5) makes (+2, 0) and (+3, 0) cost 1; +3 is outside S = 2.
        let r = pattern_match(&opts, &a, &[[-1.5, 0.5]], &Pose2::IDENTITY).unwrap();
        assert_eq!((r.pose.x, r.pose.y), (2.0, 0.0));
    }

    #[test]
    fn recovers_known_displacement_within_one_cell() {
        let mut rng = Rng(7);
        for res in [20.0, 50.0, 100.0] {
            let opts = PatternOptions {
                resolution: res,
                search_distance: 0.25,
            };
            for _ in 0..10 {
                let (dx, dy) = (rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2));
                let prev = room_scan(0.0, 0.0, 200);
                let cur = room_scan(dx, dy, 200);
                let r = pattern_match(&opts, &prev, &cur, &Pose2::IDENTITY).unwrap();
                assert!(
                    (r.pose.x - dx).abs() <= 1.0 / res + 1e-12,
                    "res {res}: {} vs {dx}",
                    r.pose.x
                );
                assert!(
                    (r.pose.y - dy).abs() <= 1.0 / res + 1e-12,
                    "res {res}: {} vs {dy}",
                    r.pose.y
                );
            }
        }
    }

    #[test]
    fn fast_equals_naive_on_random_cases() {
        let mut rng = Rng(2024);
        for case in 0..60 {
            let res = [5.0, 10.0, 20.0, 37.5][case % 4];
            let opts = PatternOptions {
                resolution: res,
                search_distance: rng.uniform(0.0, 0.6),
            };
            let n = 1 + (rng.next() * 40.0) as usize;
            let prev: Vec<[f64; 2]> = (0..n)
                .map(|_| [rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0)])
                .collect();
            let m = 1 + (rng.next() * 40.0) as usize;
            let cur: Vec<[f64; 2]> = (0..m)
                .map(|_| [rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0)])
                .collect();
            let init = if case % 3 == 0 {
                Pose2::new(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 0.0)
            } else {
                Pose2::IDENTITY
            };
            let fast = pattern_match(&opts, &prev, &cur, &init).unwrap();
            let naive = naive_match(&opts, &prev, &cur, &init).unwrap();
            assert_eq!(fast, naive, "case {case}");
        }
    }

    #[test]
    fn fast_equals_naive_on_scans() {
        let mut rng = Rng(99);
        for _ in 0..5 {
            let opts = PatternOptions {
                resolution: 40.0,
                search_distance: 0.2,
            };
            let (dx, dy) = (rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15));
            let prev = room_scan(0.0, 0.0, 60);
            let cur = room_scan(dx, dy, 60);
            let fast = pattern_match(&opts, &prev, &cur, &Pose2::IDENTITY).unwrap();
            assert_eq!(
                fast,
                naive_match(&opts, &prev, &cur, &Pose2::IDENTITY).unwrap()
            );
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let opts = PatternOptions {
            resolution: 10.0,
            search_distance: 0.1,
        };
        let p = [[0.0, 0.0]];
        assert!(matches!(
            pattern_match(&opts, &[], &p, &Pose2::IDENTITY),
            Err(Error::EmptyScan { .. })
        ));
        assert!(matches!(
            pattern_match(&opts, &p, &[[f64::NAN, 0.0]], &Pose2::IDENTITY),
            Err(Error::NonFinite { .. })
        ));
        let bad = PatternOptions {
            resolution: -1.0,
            ..opts
        };
        assert!(matches!(
            pattern_match(&bad, &p, &p, &Pose2::IDENTITY),
            Err(Error::InvalidParameter { .. })
        ));
        let huge = PatternOptions {
            resolution: 1e6,
            search_distance: 100.0,
        };
        assert!(matches!(
            pattern_match(&huge, &p, &p, &Pose2::IDENTITY),
            Err(Error::TooLarge { .. })
        ));
        assert!(pattern_match(&opts, &[[1e300, 0.0]], &p, &Pose2::IDENTITY).is_err());
    }
}
