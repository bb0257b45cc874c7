//! Exhaustive correlative scan matching over `(x, y, theta)` on a probability grid
//! (Olson, "Real-time correlative scan matching", ICRA 2009, Sec. III-IV; the
//! discretisation of Hess et al. 2016, Sec. V.A, see `search.rs`).
//!
//! Steps:
//! 1. Discretise the window: angle step from Equation (7), translations at the grid's
//!    resolution (`search::prepare`).
//! 2. For each angle (in parallel, each angle owned by one task), for each `dy`, add
//!    each scan point's row slice of the grid to a running sum over all `dx` at once
//!    (Olson's "sliding" evaluation of a lookup table: one pass over contiguous memory
//!    per point and row). Sums of grid values are exact, so every candidate's score
//!    equals `search::score` bit for bit (Equation (6)).
//! 3. Keep the best candidate of each angle, then the best of those, by the total order
//!    of `search.rs` (highest score, then smallest |k|, then smallest dx² + dy², then k,
//!    dy, dx). The order is total, so the parallel result is deterministic.
//! 4. Result from `search::finish`: `converged` iff the best score >= `min_score`.

use rayon::prelude::*;

use crate::error::Result;
use crate::geometry::Pose2;
use crate::grid::cells::CellView;
use crate::grid::probability::ProbabilityGrid;
use crate::matching::search::{self, Candidate, RotatedScan, SearchWindow};
use crate::matching::{MatchResult, ScanMatcher};

/// Options of the exhaustive correlative matcher.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CorrelativeOptions {
    /// Search half-widths around the initial guess.
    pub window: SearchWindow,
    /// Below this best score the result is returned with `converged = false`.
    pub min_score: f64,
}

impl Default for CorrelativeOptions {
    fn default() -> Self {
        CorrelativeOptions {
            window: SearchWindow::default(),
            min_score: 0.5,
        }
    }
}

/// Exhaustive correlative matcher (exact on the discretised window).
#[derive(Clone, Copy, Debug, Default)]
pub struct CorrelativeMatcher {
    pub options: CorrelativeOptions,
}

/// Adds `view`'s cells `(x_lo + j, y)` for `j in 0..acc.len()` to `acc[j]`.
#[inline]
fn accumulate_row(view: &CellView<'_>, y: i64, x_lo: i64, acc: &mut [f64]) {
    let outside = view.outside as f64;
    let Some(row) = view.row(y) else {
        acc.iter_mut().for_each(|a| *a += outside);
        return;
    };
    let len = acc.len() as i64;
    let first = (view.x0 - x_lo).clamp(0, len) as usize;
    let end = (view.x0 + view.width as i64 - x_lo).clamp(first as i64, len) as usize;
    let (left, rest) = acc.split_at_mut(first);
    let (mid, right) = rest.split_at_mut(end - first);
    left.iter_mut().for_each(|a| *a += outside);
    if !mid.is_empty() {
        let start = (x_lo + first as i64 - view.x0) as usize;
        let len = mid.len();
        mid.iter_mut()
            .zip(&row[start..start + len])
            .for_each(|(a, v)| *a += *v as f64);
    }
    right.iter_mut().for_each(|a| *a += outside);
}

/// Step 2 for one angle: its best candidate. The sums of all `(2w + 1)^2` translations
/// are kept at once, point by point: each point adds its `2w + 1` row slices, straight
/// from the grid when the slices lie inside it (the common case), through
/// [`accumulate_row`]'s clamping when not.
fn best_at_angle(view: &CellView<'_>, scan: &RotatedScan, w: i64) -> Candidate {
    let n = scan.cells.len() as f64;
    let side = (2 * w + 1) as usize;
    let mut acc = vec![0.0f64; side * side];
    // The common window sizes with their row length known at compile time (unrolled
    // adds, no loop per row); the same sums in the same order as the general loop.
    match side {
        3 => add_points::<3>(view, scan, w, &mut acc),
        5 => add_points::<5>(view, scan, w, &mut acc),
        7 => add_points::<7>(view, scan, w, &mut acc),
        9 => add_points::<9>(view, scan, w, &mut acc),
        11 => add_points::<11>(view, scan, w, &mut acc),
        13 => add_points::<13>(view, scan, w, &mut acc),
        _ => {
            for &(x, y) in &scan.cells {
                add_point(view, x, y, w, side, &mut acc);
            }
        }
    }
    let mut best: Option<Candidate> = None;
    for (sums, dy) in acc.chunks_exact(side).zip(-w..=w) {
        for (j, sum) in sums.iter().enumerate() {
            let c = Candidate {
                angle: scan.angle,
                dx: j as i64 - w,
                dy,
                score: sum / n,
            };
            if best.is_none_or(|b| c.beats(&b)) {
                best = Some(c);
            }
        }
    }
    best.unwrap_or(Candidate {
        angle: scan.angle,
        dx: 0,
        dy: 0,
        score: 0.0,
    })
}

/// Adds the `(2w + 1)^2` cells around `(x, y)` to `acc` (row `dy + w`, column `dx + w`).
#[inline]
fn add_point(view: &CellView<'_>, x: i64, y: i64, w: i64, side: usize, acc: &mut [f64]) {
    let (x_min, x_max) = (view.x0, view.x0 + view.width as i64);
    let x_lo = x - w;
    let inside = x_lo >= x_min && x + w < x_max;
    for (sums, dy) in acc.chunks_exact_mut(side).zip(-w..=w) {
        match view.row(y + dy) {
            Some(row) if inside => {
                let start = (x_lo - x_min) as usize;
                sums.iter_mut()
                    .zip(&row[start..start + side])
                    .for_each(|(a, v)| *a += *v as f64);
            }
            _ => accumulate_row(view, y + dy, x_lo, sums),
        }
    }
}

/// [`add_point`] for every cell of `scan`, with `S = 2w + 1` fixed: a point whose whole
/// block lies inside the grid adds `S` contiguous slices of `S` values, one row apart.
fn add_points<const S: usize>(view: &CellView<'_>, scan: &RotatedScan, w: i64, acc: &mut [f64]) {
    debug_assert_eq!(S as i64, 2 * w + 1);
    let (x_min, y_min) = (view.x0, view.y0);
    let (x_max, y_max) = (x_min + view.width as i64, y_min + view.height as i64);
    for &(x, y) in &scan.cells {
        if x - w >= x_min && x + w < x_max && y - w >= y_min && y + w < y_max {
            let mut start = (y - w - y_min) as usize * view.width + (x - w - x_min) as usize;
            for sums in acc.chunks_exact_mut(S) {
                let block = &view.data[start..start + S];
                sums.iter_mut()
                    .zip(block)
                    .for_each(|(a, v)| *a += *v as f64);
                start += view.width;
            }
        } else {
            add_point(view, x, y, w, S, acc);
        }
    }
}

impl ScanMatcher for CorrelativeMatcher {
    type Target = ProbabilityGrid;

    /// Score: mean grid value over the scan's cells at the best pose (Equation (6)).
    fn match_scan(
        &self,
        target: &ProbabilityGrid,
        scan: &[[f64; 2]],
        initial: &Pose2,
    ) -> Result<MatchResult> {
        let min_score = search::check_min_score(self.options.min_score)?;
        let space = search::prepare_space(target, scan, initial, &self.options.window)?;
        let view = target.view();
        let w = space.linear_steps;
        // Each task rotates its own angle's scan (step 3) and searches it.
        let wt = space.angular_steps;
        let candidates = space.translations() as f64 * (2 * wt + 1) as f64;
        search::check_work(candidates * scan.len() as f64, || {
            format!(
                "a correlative search of {} translations x {} angles x {} points",
                space.translations(),
                2 * wt + 1,
                scan.len()
            )
        })?;
        let per_angle: Vec<Result<Candidate>> = (-wt..=wt)
            .into_par_iter()
            .map(|k| {
                crate::interrupt::check()?;
                Ok(best_at_angle(
                    &view,
                    &search::rotate(target, scan, &space, k)?,
                    w,
                ))
            })
            .collect();
        let mut best: Option<Candidate> = None;
        for c in per_angle {
            let c = c?; // the first failing angle's error, whatever the thread count
            if best.is_none_or(|b| c.beats(&b)) {
                best = Some(c);
            }
        }
        let best = best.expect("at least one angle");
        Ok(search::finish(
            &space,
            &best,
            space.translations() * (2 * wt + 1) as usize,
            min_score,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;
    use crate::grid::probability::ProbabilityOptions;
    use crate::grid::GridGeometry;
    use crate::matching::search::score;
    use crate::testing::{
        assert_recovers_random_poses, five_view_map, one_hit_grid, random_grid, room, Rng,
    };

    fn matcher(linear: f64, angular: f64, min_score: f64) -> CorrelativeMatcher {
        CorrelativeMatcher {
            options: CorrelativeOptions {
                window: SearchWindow { linear, angular },
                min_score,
            },
        }
    }

    #[test]
    fn hand_built_grid_known_scores() {
        let grid = one_hit_grid();
        // One point in cell (0, 0): the hit is one step up and right.
        let r = matcher(1.0, 0.0, 0.5)
            .match_scan(&grid, &[[0.5, 0.5]], &Pose2::IDENTITY)
            .unwrap();
        assert_eq!((r.pose.x, r.pose.y, r.pose.theta), (1.0, 1.0, 0.0));
        assert_eq!(r.score, 1.0);
        assert_eq!(r.iterations, 9);
        assert!(r.converged && r.covariance.is_none());
        // Points in cells (0, 0) and (2, 0): shifts (+1, +1) and (-1, +1) both score
        // (1.0 + 0.1) / 2; the tie goes to the smaller dx.
        let r = matcher(1.0, 0.0, 0.6)
            .match_scan(&grid, &[[0.5, 0.5], [2.5, 0.5]], &Pose2::IDENTITY)
            .unwrap();
        assert_eq!((r.pose.x, r.pose.y), (-1.0, 1.0));
        assert_eq!(r.score, (1.0f32 as f64 + 0.1f32 as f64) / 2.0);
        assert!(!r.converged, "below min_score, still returned");
        // Nothing to find: every candidate scores `unknown`; the tie goes to the initial guess.
        let r = matcher(1.0, 0.0, 0.5)
            .match_scan(&grid, &[[10.5, 10.5]], &Pose2::new(0.25, 0.0, 0.5))
            .unwrap();
        assert_eq!((r.pose.x, r.pose.y, r.pose.theta), (0.25, 0.0, 0.5));
        assert_eq!(r.score, 0.1f32 as f64);
    }

    #[test]
    fn rows_equal_scalar_scores() {
        // The row-sliced sums equal search::score for every candidate, including rows and
        // columns that leave the grid on either side.
        let mut rng = Rng(5);
        let g = GridGeometry::new([0.0, 0.0], 1.0, 7, 5).unwrap();
        let grid = random_grid(&mut rng, g, 0.3);
        let view = grid.view();
        let scan = RotatedScan {
            angle: 0,
            cells: vec![(0, 0), (6, 4), (3, 2), (-2, 1), (9, 3), (3, -4)],
        };
        let w = 4;
        let mut acc = vec![0.0; 9];
        for dy in -w..=w {
            acc.iter_mut().for_each(|a| *a = 0.0);
            for &(x, y) in &scan.cells {
                accumulate_row(&view, y + dy, x - w, &mut acc);
            }
            for (j, s) in acc.iter().enumerate() {
                assert_eq!(
                    s / 6.0,
                    score(&view, &scan.cells, j as i64 - w, dy),
                    "dy {dy} dx {}",
                    j as i64 - w
                );
            }
        }
    }

    #[test]
    fn the_search_equals_a_per_candidate_search() {
        // The row-sliced sums of every angle, in parallel: the optimum must equal a
        // per-candidate search with `search::score` bit for bit, on a grid of random
        // values, with points near and far (many angles) and windows that leave the grid
        // on every side.
        let mut rng = Rng(11);
        let g = GridGeometry::new([-2.0, -1.5], 10.0, 40, 30).unwrap();
        let grid = random_grid(&mut rng, g, 0.2);
        for case in 0..12 {
            let n = 5 + case * 7;
            let scan: Vec<[f64; 2]> = (0..n)
                .map(|i| {
                    let (a, r) = (
                        rng.uniform(-3.1, 3.1),
                        if i == 0 { 3.0 } else { rng.uniform(0.05, 2.5) },
                    );
                    [r * a.cos(), r * a.sin()]
                })
                .collect();
            let initial = Pose2::new(
                rng.uniform(-2.0, 2.0),
                rng.uniform(-1.5, 1.5),
                rng.uniform(-3.1, 3.1),
            );
            let window = SearchWindow {
                linear: [0.1, 0.3, 0.5, 0.7][case % 4],
                angular: 1.5,
            };
            let r = matcher(window.linear, window.angular, 0.0)
                .match_scan(&grid, &scan, &initial)
                .unwrap();
            let (space, best) = search::best_candidate(&grid, &scan, &initial, &window).unwrap();
            assert!(
                space.angular_steps > 40,
                "case {case}: {} steps",
                space.angular_steps
            );
            let pose = space.pose(&best);
            assert_eq!(
                (r.pose.x, r.pose.y, r.pose.theta, r.score),
                (pose.x, pose.y, pose.theta, best.score),
                "case {case}"
            );
        }
    }

    #[test]
    fn recovers_fifty_random_poses() {
        // Map: the room seen from five places; scans from random poses within the window.
        // Tolerance: one cell (5 cm) per axis (the search resolves the cell, not the place
        // within it) and two angular steps of Equation (7) (a step moves the farthest point
        // one cell, nearer points less, so rotation is resolved more coarsely; the worst
        // case here is 0.83 steps, 1.46 in the wider branch-and-bound test).
        let world = room();
        let res = 20.0;
        let map_points = five_view_map(&world);
        let grid =
            ProbabilityGrid::from_points(&map_points, res, ProbabilityOptions::default()).unwrap();
        let m = matcher(0.3, 8f64.to_radians(), 0.5);
        assert_recovers_random_poses(
            &world,
            res,
            42,
            (0.25, 7f64.to_radians()),
            0.8,
            |s, initial| m.match_scan(&grid, s, initial).unwrap(),
        );
    }

    #[test]
    fn bad_inputs_are_errors() {
        let grid = one_hit_grid();
        let m = CorrelativeMatcher::default();
        assert!(matches!(
            m.match_scan(&grid, &[], &Pose2::IDENTITY),
            Err(Error::EmptyScan { .. })
        ));
        assert!(matches!(
            m.match_scan(&grid, &[[0.0, f64::NAN]], &Pose2::IDENTITY),
            Err(Error::NonFinite { .. })
        ));
        assert!(m
            .match_scan(&grid, &[[0.0, 0.0]], &Pose2::new(f64::NAN, 0.0, 0.0))
            .is_err());
        assert!(matcher(-0.1, 0.0, 0.5)
            .match_scan(&grid, &[[0.0, 0.0]], &Pose2::IDENTITY)
            .is_err());
        assert!(matcher(0.1, 0.0, f64::NAN)
            .match_scan(&grid, &[[0.0, 0.0]], &Pose2::IDENTITY)
            .is_err());
        // A point at the sensor only: one angle, and no panic.
        let r = matcher(1.0, 1.0, 0.5)
            .match_scan(&grid, &[[0.0, 0.0]], &Pose2::new(0.5, 0.5, 0.0))
            .unwrap();
        assert_eq!((r.pose.x, r.pose.y), (1.5, 1.5));
    }
}
