//! The machinery the exhaustive correlative search (`correlative.rs`) and the
//! branch-and-bound search (`branch_and_bound.rs`) share, after Hess, Kohler, Rapp &
//! Andor, "Real-Time Loop Closure in 2D LIDAR SLAM", ICRA 2016, Sec. V.A, and Olson,
//! "Real-time correlative scan matching", ICRA 2009.
//!
//! Steps:
//! 1. Angular step from the scan's farthest point `d_max` and the cell size `r`, so
//!    that one step moves no point by more than about one cell:
//!    `δθ = arccos(1 - r^2 / (2 d_max^2))`                                  (Equation (7))
//! 2. Window sizes in steps: `w_x = w_y = ceil(W_x / r)`, `w_θ = ceil(W_θ / δθ)` (Equation (8)).
//! 3. For each angle index `k in [-w_θ, w_θ]`, the scan rotated by
//!    `initial.theta + k δθ`, translated by the initial translation, and discretised
//!    to the grid's cells. Candidate `(k, dx, dy)` shifts those cells by `(dx, dy)`
//!    and stands for the pose `(x0 + dx r, y0 + dy r, θ0 + k δθ)`.
//! 4. Score of a candidate: the mean grid value over the shifted cells,
//!    `score = (1/n) Σ_i M(c_i + (dx, dy))`                                  (Equation (6))
//!    Grid values lie on a `2^-27` lattice (`grid/probability.rs`), so the `f64` sum is
//!    exact in any order: both searches get bit-identical scores however they add, and
//!    equal scores are true ties.
//! 5. One total order picks the best candidate, the same in both searches:
//!    highest score, then smallest `|k|`, then smallest `dx^2 + dy^2`, then smallest `k`,
//!    then smallest `dy`, then smallest `dx`. Ties thus go to the candidate closest
//!    to the initial guess, first in angle and then in translation.
//!
//! Result: `score` is the mean probability of step 4 (in `[0, 1]`); `iterations` is the
//! number of candidates (or branch-and-bound nodes) scored; `converged` is
//! `score >= min_score` (the best pose is returned either way); `covariance` is `None`.

use std::cmp::Ordering;
use std::f64::consts::PI;

use crate::error::{finite_points, non_negative, Error, Result};
use crate::geometry::{wrap_angle, Pose2};
use crate::grid::cells::Cells;
use crate::grid::probability::ProbabilityGrid;
use crate::matching::MatchResult;

/// Half-widths of the search around the initial guess.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchWindow {
    /// Metres, ± along each axis.
    pub linear: f64,
    /// Radians, ± (values above pi are treated as pi).
    pub angular: f64,
}

impl Default for SearchWindow {
    fn default() -> Self {
        SearchWindow {
            linear: 0.5,
            angular: 20f64.to_radians(),
        }
    }
}

/// Most points a scan may have: sums of that many lattice values stay exact in `f64`.
pub const MAX_POINTS: usize = 1 << 26;
/// Most translations per angle, `(2 w_x + 1)^2`: the exhaustive search keeps one `f64`
/// sum per translation of an angle in flight (2^24: 128 MiB per thread).
pub const MAX_TRANSLATIONS: u64 = 1 << 24;
/// Most stored cells over all rotated scans (angles x points; branch and bound keeps
/// them all, 16 bytes each: 2^25 is 512 MiB).
pub const MAX_ROTATED_CELLS: u64 = 1 << 25;
/// The work budget of one search, in grid lookups: the exhaustive search does
/// candidates x points of them, and branch and bound at least roots x points (what no
/// pruning avoids). 2^36 lookups take a minute or more of one core, far beyond any
/// search the system runs by default (the frontend's retry window: under 10^9).
pub const MAX_SEARCH_WORK: f64 = (1u64 << 36) as f64;

/// Equation (8) for the translations: `w_x = ceil(W_x / r)` cells each way.
fn linear_steps(linear: f64, resolution: f64) -> f64 {
    // The epsilon keeps e.g. 0.3 m at 20 cells/m at 6 steps, not 7.
    (linear * resolution - 1e-9).ceil().max(0.0)
}

/// Equation (8) for the angles: `w_θ = ceil(W_θ / δθ)` steps each way.
fn angular_steps(angular: f64, step: f64) -> f64 {
    if step.is_finite() && step > 0.0 {
        (angular.min(PI) / step - 1e-9).ceil().max(0.0)
    } else {
        0.0
    }
}

/// Candidates of a window per point of the scan, `(2 w_x + 1)^2 (2 w_θ + 1)`, for a grid
/// of `cell_size` metres and a scan reaching `max_range` metres (for option checks: the
/// real count depends on the scan).
pub fn candidates_per_point(window: &SearchWindow, cell_size: f64, max_range: f64) -> f64 {
    let side = 2.0 * linear_steps(window.linear, 1.0 / cell_size) + 1.0;
    let angles = 2.0 * angular_steps(window.angular, angular_step(cell_size, max_range)) + 1.0;
    side * side * angles
}

/// Refuses a search of `lookups` grid lookups beyond [`MAX_SEARCH_WORK`]; `what`
/// describes its sizes for the error.
pub fn check_work(lookups: f64, what: impl FnOnce() -> String) -> Result<()> {
    if lookups <= MAX_SEARCH_WORK {
        Ok(())
    } else {
        Err(Error::TooLarge {
            what: format!(
                "{} ({lookups:.3e} grid lookups, at most {MAX_SEARCH_WORK:.3e}: a smaller \
                 window or a coarser cell)",
                what()
            ),
        })
    }
}

/// Equation (7): the angular step that moves a point at `max_range` metres by about
/// one cell of `cell_size` metres; pi when the scan is too short to need more than one angle.
pub fn angular_step(cell_size: f64, max_range: f64) -> f64 {
    if !(max_range > 0.0 && cell_size > 0.0) {
        return PI;
    }
    // arccos(1 - r^2 / (2 d^2)) = 2 arcsin(r / (2 d)): the same angle, without the
    // cancellation of 1 - tiny for long ranges.
    let half_chord = cell_size / (2.0 * max_range);
    if half_chord >= 1.0 {
        PI
    } else {
        2.0 * half_chord.asin()
    }
}

/// The discretised search space of one match.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchSpace {
    pub initial: Pose2,
    /// Cells per metre of the grid searched.
    pub resolution: f64,
    /// `δθ`, radians (Equation (7)).
    pub angular_step: f64,
    /// `w_x = w_y`: translations run over `[-w_x, w_x]` cells on each axis.
    pub linear_steps: i64,
    /// `w_θ`: angle indices run over `[-w_θ, w_θ]`.
    pub angular_steps: i64,
}

impl SearchSpace {
    /// Heading of angle index `k` (not wrapped; the pose reports it wrapped).
    pub fn theta(&self, k: i64) -> f64 {
        self.initial.theta + k as f64 * self.angular_step
    }

    /// The pose a candidate stands for.
    pub fn pose(&self, c: &Candidate) -> Pose2 {
        Pose2::new(
            self.initial.x + c.dx as f64 / self.resolution,
            self.initial.y + c.dy as f64 / self.resolution,
            wrap_angle(self.theta(c.angle)),
        )
    }

    /// Number of translations per angle.
    pub fn translations(&self) -> usize {
        let side = (2 * self.linear_steps + 1) as usize;
        side * side
    }
}

/// The scan at one angle, discretised (step 3).
#[derive(Clone, Debug, PartialEq)]
pub struct RotatedScan {
    /// Angle index `k`.
    pub angle: i64,
    /// Grid cells of the rotated, translated points, in scan order.
    pub cells: Vec<(i64, i64)>,
}

/// A scored candidate `(k, dx, dy)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    pub angle: i64,
    pub dx: i64,
    pub dy: i64,
    pub score: f64,
}

impl Candidate {
    /// The total order of step 5: `Greater` means `self` is the better candidate.
    pub fn rank(&self, other: &Candidate) -> Ordering {
        self.score
            .total_cmp(&other.score)
            .then(other.angle.abs().cmp(&self.angle.abs()))
            .then(
                (other.dx * other.dx + other.dy * other.dy)
                    .cmp(&(self.dx * self.dx + self.dy * self.dy)),
            )
            .then(other.angle.cmp(&self.angle))
            .then(other.dy.cmp(&self.dy))
            .then(other.dx.cmp(&self.dx))
    }

    /// Is `self` strictly better than `other` in the total order?
    pub fn beats(&self, other: &Candidate) -> bool {
        self.rank(other) == Ordering::Greater
    }
}

/// Equation (6): mean of `view` over `cells` shifted by `(dx, dy)`. Four running sums
/// (to keep the adder busy); exact, hence equal to any other order, for values on the
/// grid's lattice and at most [`MAX_POINTS`] cells.
#[inline]
pub fn score<V: Cells>(view: &V, cells: &[(i64, i64)], dx: i64, dy: i64) -> f64 {
    let mut acc = [0.0f64; 4];
    let mut quads = cells.chunks_exact(4);
    for q in &mut quads {
        for (a, &(x, y)) in acc.iter_mut().zip(q) {
            *a += view.value(x + dx, y + dy) as f64;
        }
    }
    for (a, &(x, y)) in acc.iter_mut().zip(quads.remainder()) {
        *a += view.value(x + dx, y + dy) as f64;
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) / cells.len() as f64
}

/// Steps 1-3: validates everything and discretises the scan at every angle.
pub fn prepare(
    grid: &ProbabilityGrid,
    scan: &[[f64; 2]],
    initial: &Pose2,
    window: &SearchWindow,
) -> Result<(SearchSpace, Vec<RotatedScan>)> {
    let space = prepare_space(grid, scan, initial, window)?;
    let scans = (-space.angular_steps..=space.angular_steps)
        .map(|k| rotate(grid, scan, &space, k))
        .collect::<Result<_>>()?;
    Ok((space, scans))
}

/// Steps 1-2: validates everything and discretises the window (no scan is rotated yet;
/// see [`rotate`]).
pub fn prepare_space(
    grid: &ProbabilityGrid,
    scan: &[[f64; 2]],
    initial: &Pose2,
    window: &SearchWindow,
) -> Result<SearchSpace> {
    finite_points("scan", scan)?;
    if scan.is_empty() {
        return Err(Error::EmptyScan { what: "scan" });
    }
    if scan.len() > MAX_POINTS {
        return Err(Error::TooLarge {
            what: format!("a scan of {} points (at most {MAX_POINTS})", scan.len()),
        });
    }
    if !initial.is_finite() {
        return Err(Error::NonFinite {
            what: "initial pose",
        });
    }
    let linear = non_negative("window.linear", window.linear)?;
    let angular = non_negative("window.angular", window.angular)?.min(PI);
    let resolution = grid.resolution();
    let cell = 1.0 / resolution;
    let d_max = scan.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
    let step = angular_step(cell, d_max);
    // Equation (8).
    let wx = linear_steps(linear, resolution);
    let side = 2.0 * wx + 1.0;
    if side * side > MAX_TRANSLATIONS as f64 {
        return Err(Error::TooLarge {
            what: format!(
                "a search of {side} x {side} translations per angle (at most \
                 {MAX_TRANSLATIONS})"
            ),
        });
    }
    let wt = angular_steps(angular, step);
    let angles = 2.0 * wt + 1.0;
    if angles * scan.len() as f64 > MAX_ROTATED_CELLS as f64 {
        return Err(Error::TooLarge {
            what: format!(
                "{angles} angles x {} points (at most {MAX_ROTATED_CELLS} rotated points: \
                 a finer angular step than sensible)",
                scan.len()
            ),
        });
    }
    Ok(SearchSpace {
        initial: *initial,
        resolution,
        angular_step: step,
        linear_steps: wx as i64,
        angular_steps: wt as i64,
    })
}

/// Step 3 for angle index `k`: the scan's cells rotated to `space.theta(k)` about the
/// initial position (the same cells as `Pose2::transform_points` then `cell_of`).
pub fn rotate(
    grid: &ProbabilityGrid,
    scan: &[[f64; 2]],
    space: &SearchSpace,
    k: i64,
) -> Result<RotatedScan> {
    let (x, y) = (space.initial.x, space.initial.y);
    let (s, c) = space.theta(k).sin_cos();
    Ok(RotatedScan {
        angle: k,
        cells: grid.cells_of_rotated([x, y], s, c, scan)?,
    })
}

/// The plain exhaustive search (Olson 2009's baseline): every candidate of the
/// discretised window scored on its own with [`score`], passed to `visit` in angle,
/// `dy`, `dx` order. The reference the fast searches are tested and benchmarked against.
pub fn for_each_candidate(
    grid: &ProbabilityGrid,
    scan: &[[f64; 2]],
    initial: &Pose2,
    window: &SearchWindow,
    mut visit: impl FnMut(Candidate),
) -> Result<SearchSpace> {
    let space = prepare_space(grid, scan, initial, window)?;
    let (view, w) = (grid.view(), space.linear_steps);
    let angles = 2 * space.angular_steps + 1;
    check_work(
        space.translations() as f64 * angles as f64 * scan.len() as f64,
        || {
            format!(
                "an exhaustive search of {} translations x {angles} angles",
                space.translations()
            )
        },
    )?;
    for k in -space.angular_steps..=space.angular_steps {
        crate::interrupt::check()?;
        let cells = rotate(grid, scan, &space, k)?.cells;
        for dy in -w..=w {
            for dx in -w..=w {
                visit(Candidate {
                    angle: k,
                    dx,
                    dy,
                    score: score(&view, &cells, dx, dy),
                });
            }
        }
    }
    Ok(space)
}

/// The best candidate of [`for_each_candidate`] by the total order ([`Candidate::beats`]),
/// and the search space.
pub fn best_candidate(
    grid: &ProbabilityGrid,
    scan: &[[f64; 2]],
    initial: &Pose2,
    window: &SearchWindow,
) -> Result<(SearchSpace, Candidate)> {
    let mut best: Option<Candidate> = None;
    let space = for_each_candidate(grid, scan, initial, window, |c| {
        if best.is_none_or(|b| c.beats(&b)) {
            best = Some(c);
        }
    })?;
    Ok((space, best.expect("a window has at least one candidate")))
}

/// The shared result: the best candidate's pose and score; `converged` if it reaches `min_score`.
pub fn finish(
    space: &SearchSpace,
    best: &Candidate,
    evaluated: usize,
    min_score: f64,
) -> MatchResult {
    MatchResult {
        pose: space.pose(best),
        score: best.score,
        iterations: evaluated,
        converged: best.score >= min_score,
        covariance: None,
    }
}

/// Checks `min_score` is a number.
pub(crate) fn check_min_score(min_score: f64) -> Result<f64> {
    if min_score.is_nan() {
        Err(Error::InvalidParameter {
            name: "min_score",
            reason: "must not be NaN".into(),
        })
    } else {
        Ok(min_score)
    }
}

#[cfg(test)]
mod tests;
