//! Tests of branch and bound: against the exhaustive search, ties, pruning, recovery.

use super::*;
use crate::error::Error;
use crate::grid::probability::ProbabilityOptions;
use crate::grid::GridGeometry;
use crate::matching::correlative::CorrelativeMatcher;
use crate::testing::{
    assert_recovers_random_poses, corridor, grid_options, matchers, one_hit_grid, outline, room,
    scan, Rng,
};

/// The exhaustive search and branch and bound over `±linear`, `±angular`.
fn options(
    linear: f64,
    angular: f64,
    min_score: f64,
) -> (CorrelativeMatcher, BranchAndBoundMatcher) {
    matchers(SearchWindow { linear, angular }, min_score)
}

/// Both searches on one case: pose and score must be identical, and equal to a plain
/// loop over every candidate with `search::score`. Returns the result and how many
/// candidates tie for the best score.
fn same(
    grid: &ProbabilityGrid,
    depth: usize,
    scan: &[[f64; 2]],
    initial: &Pose2,
    linear: f64,
    angular: f64,
) -> (MatchResult, usize) {
    let (ex, bb) = options(linear, angular, 0.5);
    let target = BranchAndBoundTarget::new(grid.clone(), depth).unwrap();
    let a = ex.match_scan(grid, scan, initial).unwrap();
    let b = bb.match_scan(&target, scan, initial).unwrap();
    assert_eq!(
        (a.pose, a.score, a.converged),
        (b.pose, b.score, b.converged),
        "depth {depth}, initial {initial:?}"
    );
    let mut all = Vec::new();
    let window = SearchWindow { linear, angular };
    let space = search::for_each_candidate(grid, scan, initial, &window, |c| all.push(c)).unwrap();
    let best = all
        .iter()
        .copied()
        .reduce(|x, y| if y.beats(&x) { y } else { x })
        .unwrap();
    assert_eq!((space.pose(&best), best.score), (a.pose, a.score));
    assert_eq!(a.iterations, all.len());
    (b, all.iter().filter(|c| c.score == best.score).count())
}

#[test]
fn hand_built_grid_tie() {
    // 4 x 3 grid of 1 m cells, one hit at (1, 1); points in cells (0, 0) and (2, 0):
    // (+1, +1) and (-1, +1) tie at 0.55; the smaller dx wins in both searches.
    let grid = one_hit_grid();
    for depth in 1..=4 {
        let (r, ties) = same(
            &grid,
            depth,
            &[[0.5, 0.5], [2.5, 0.5]],
            &Pose2::IDENTITY,
            1.0,
            0.0,
        );
        assert_eq!(ties, 2);
        assert_eq!((r.pose.x, r.pose.y), (-1.0, 1.0));
        assert_eq!(r.score, (1.0f32 as f64 + 0.1f32 as f64) / 2.0);
    }
}

#[test]
fn equals_exhaustive_on_random_cases() {
    // 120 random grids and scans: random values, binary hits (many ties), an all-unknown
    // grid (all ties), and scans reaching outside the grid; depths 1 to 7.
    let mut rng = Rng(2016);
    let mut tied = 0;
    for case in 0..120 {
        let res = [1.0, 2.0, 5.0, 10.0][case % 4];
        let (w, h) = (
            2 + (rng.next() * 30.0) as usize,
            2 + (rng.next() * 30.0) as usize,
        );
        let g =
            GridGeometry::new([rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)], res, w, h).unwrap();
        let opts = grid_options(0.0, 0.1);
        let grid = match case % 3 {
            0 => {
                let values: Vec<f32> = (0..w * h).map(|_| rng.next() as f32).collect();
                ProbabilityGrid::from_values(g, values, opts).unwrap()
            }
            1 => {
                let mut grid = ProbabilityGrid::new(g, opts).unwrap();
                let n = (rng.next() * 10.0) as usize;
                let geo = grid.geometry();
                let span = [w as f64 / res, h as f64 / res];
                let hits: Vec<[f64; 2]> = (0..n)
                    .map(|_| {
                        [
                            geo.origin[0] + rng.uniform(0.0, span[0]),
                            geo.origin[1] + rng.uniform(0.0, span[1]),
                        ]
                    })
                    .collect();
                grid.insert_points(&Pose2::IDENTITY, &hits).unwrap();
                grid
            }
            _ => {
                let sigma = rng.uniform(0.0, 2.0 / res);
                let mut grid =
                    ProbabilityGrid::new(g, ProbabilityOptions { sigma, ..opts }).unwrap();
                let geo = grid.geometry();
                let hits: Vec<[f64; 2]> = (0..20)
                    .map(|_| {
                        [
                            geo.origin[0] + rng.uniform(0.0, 2.0),
                            geo.origin[1] + rng.uniform(0.0, 2.0),
                        ]
                    })
                    .collect();
                grid.insert_points(&Pose2::IDENTITY, &hits).unwrap();
                grid
            }
        };
        let geo = grid.geometry();
        let centre = [
            geo.origin[0] + w as f64 / res / 2.0,
            geo.origin[1] + h as f64 / res / 2.0,
        ];
        let n = 1 + (rng.next() * 12.0) as usize;
        let scan: Vec<[f64; 2]> = (0..n)
            .map(|_| {
                [
                    rng.uniform(-2.0, 2.0) / res * 4.0,
                    rng.uniform(-2.0, 2.0) / res * 4.0,
                ]
            })
            .collect();
        let initial = Pose2::new(
            centre[0] + rng.uniform(-1.0, 1.0),
            centre[1] + rng.uniform(-1.0, 1.0),
            rng.uniform(-3.0, 3.0),
        );
        let linear = rng.uniform(0.0, 12.0) / res;
        let angular = rng.uniform(0.0, 0.6);
        let depth = 1 + case % 7;
        let (_, ties) = same(&grid, depth, &scan, &initial, linear, angular);
        tied += (ties > 1) as usize;
    }
    assert!(tied >= 30, "only {tied} cases with ties");
}

#[test]
fn equals_exhaustive_with_ties_in_a_corridor() {
    // A corridor along x: every shift along it scores the same; both searches must
    // pick the same one (the initial guess's), and agree on the rest of the pose.
    let world = corridor();
    let pts: Vec<[f64; 2]> = (0..=800)
        .flat_map(|i| {
            [
                [-20.0 + i as f64 * 0.05, -1.0],
                [-20.0 + i as f64 * 0.05, 1.0],
            ]
        })
        .collect();
    let grid = ProbabilityGrid::from_points(
        &pts,
        10.0,
        ProbabilityOptions {
            sigma: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    let mut rng = Rng(3);
    for case in 0..20 {
        let truth = Pose2::new(
            rng.uniform(-2.0, 2.0),
            rng.uniform(-0.3, 0.3),
            rng.uniform(-0.1, 0.1),
        );
        let s = scan(&world, &truth, 90, 4.0);
        let initial = Pose2::new(
            truth.x + rng.uniform(-0.2, 0.2),
            truth.y + rng.uniform(-0.2, 0.2),
            truth.theta,
        );
        let (r, ties) = same(
            &grid,
            1 + case % 7,
            &s,
            &initial,
            0.3,
            if case % 2 == 0 { 0.0 } else { 0.05 },
        );
        assert!(ties > 1, "case {case}: the corridor should tie along x");
        assert!(
            (r.pose.y - truth.y).abs() <= 0.1 + 1e-9,
            "case {case}: {:?} vs {truth:?}",
            r.pose
        );
    }
    // Exactly symmetric: points on both walls, the initial guess in the middle; the
    // match is ambiguous along x and the tie goes to dx = 0.
    let s: Vec<[f64; 2]> = (0..40)
        .flat_map(|i| {
            [
                [-1.0 + i as f64 * 0.05, -1.0],
                [-1.0 + i as f64 * 0.05, 1.0],
            ]
        })
        .collect();
    let (r, ties) = same(&grid, 5, &s, &Pose2::new(0.02, 0.0, 0.0), 0.5, 0.0);
    assert_eq!(ties, 11);
    assert_eq!(r.pose.x, 0.02);
}

#[test]
fn pruning_below_min_score_keeps_every_optimum_that_reaches_it() {
    // Random poses and guesses, some far enough off that the window holds no match:
    // with pruning, a result at or above min_score is exactly the exhaustive one
    // (pose, score), and a case the exhaustive search scores below it stays unconverged.
    let world = room();
    let res = 20.0;
    let grid =
        ProbabilityGrid::from_points(&outline(&world, 0.01), res, ProbabilityOptions::default())
            .unwrap();
    let target = BranchAndBoundTarget::new(grid.clone(), DEFAULT_DEPTH).unwrap();
    let window = SearchWindow {
        linear: 0.6,
        angular: 15f64.to_radians(),
    };
    let (ex, plain) = matchers(window, 0.7);
    let pruned = BranchAndBoundMatcher {
        options: BranchAndBoundOptions {
            prune_below_min_score: true,
            prior: None,
            ..plain.options
        },
    };
    let mut rng = Rng(5);
    let (mut matched, mut missed) = (0, 0);
    for case in 0..40 {
        let truth = Pose2::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-3.1, 3.1),
        );
        let off = if case % 2 == 0 { 0.4 } else { 1.5 };
        let initial = Pose2::new(
            truth.x + rng.uniform(-off, off),
            truth.y + rng.uniform(-off, off),
            truth.theta,
        );
        let s = scan(&world, &truth, 360, 20.0);
        let a = ex.match_scan(&grid, &s, &initial).unwrap();
        let b = pruned.match_scan(&target, &s, &initial).unwrap();
        let c = plain.match_scan(&target, &s, &initial).unwrap();
        assert!(
            b.iterations <= c.iterations,
            "case {case}: pruning scored more nodes"
        );
        if a.converged {
            matched += 1;
            assert_eq!((a.pose, a.score), (b.pose, b.score), "case {case}");
            assert!(b.converged);
        } else {
            missed += 1;
            assert!(!b.converged, "case {case}");
        }
    }
    assert!(
        matched >= 10 && missed >= 3,
        "matched {matched}, missed {missed}"
    );
}

#[test]
fn recovers_fifty_random_poses_with_a_wide_window() {
    // The room's exact outline as the map, scans from random poses; window ±1 m,
    // ±30 degrees at 5 cm. Tolerance: one cell per axis and two angular steps (see the
    // correlative test; the worst case here is 1.46 steps, case 18).
    let world = room();
    let res = 20.0;
    let map_points = outline(&world, 0.01);
    let grid =
        ProbabilityGrid::from_points(&map_points, res, ProbabilityOptions::default()).unwrap();
    let target = BranchAndBoundTarget::new(grid, DEFAULT_DEPTH).unwrap();
    let (_, m) = options(1.0, 30f64.to_radians(), 0.5);
    assert_recovers_random_poses(
        &world,
        res,
        77,
        (0.9, 28f64.to_radians()),
        0.85,
        |s, initial| m.match_scan(&target, s, initial).unwrap(),
    );
}

#[test]
fn equals_exhaustive_on_room_scans() {
    let world = room();
    let res = 10.0;
    let map_points = scan(&world, &Pose2::IDENTITY, 1440, 20.0);
    let grid = ProbabilityGrid::from_points(
        &map_points,
        res,
        ProbabilityOptions {
            sigma: 0.1,
            ..Default::default()
        },
    )
    .unwrap();
    let mut rng = Rng(8);
    for case in 0..10 {
        let truth = Pose2::new(
            rng.uniform(-0.5, 0.5),
            rng.uniform(-0.5, 0.5),
            rng.uniform(-0.3, 0.3),
        );
        let s = scan(&world, &truth, 180, 20.0);
        same(&grid, 1 + case % 7, &s, &Pose2::IDENTITY, 0.6, 0.35);
    }
}

#[test]
fn bad_inputs_are_errors() {
    let g = GridGeometry::new([0.0, 0.0], 1.0, 3, 3).unwrap();
    let grid = ProbabilityGrid::new(g, ProbabilityOptions::default()).unwrap();
    assert!(matches!(
        BranchAndBoundTarget::new(grid.clone(), 0),
        Err(Error::InvalidParameter { .. })
    ));
    let target = BranchAndBoundTarget::new(grid, 3).unwrap();
    let m = BranchAndBoundMatcher::default();
    assert!(matches!(
        m.match_scan(&target, &[], &Pose2::IDENTITY),
        Err(Error::EmptyScan { .. })
    ));
    assert!(matches!(
        m.match_scan(&target, &[[f64::INFINITY, 0.0]], &Pose2::IDENTITY),
        Err(Error::NonFinite { .. })
    ));
    assert!(m
        .match_scan(&target, &[[0.0, 0.0]], &Pose2::new(0.0, 0.0, f64::NAN))
        .is_err());
    let (_, bad) = options(f64::NAN, 0.0, 0.5);
    assert!(bad
        .match_scan(&target, &[[0.0, 0.0]], &Pose2::IDENTITY)
        .is_err());
    let (_, bad) = options(0.1, 0.0, f64::NAN);
    assert!(bad
        .match_scan(&target, &[[0.0, 0.0]], &Pose2::IDENTITY)
        .is_err());
}

/// With a motion prior, branch and bound returns the optimum of score minus cost over
/// every candidate (a plain loop), on room scans from random offsets, with and without
/// flat parts of the prior, at every depth; and the prior changes the answer where the
/// data alone pick a candidate farther away.
#[test]
fn prior_equals_exhaustive_of_score_minus_cost() {
    let world = room();
    let res = 10.0;
    let map = outline(&world, 0.02);
    let grid = ProbabilityGrid::from_points(&map, res, ProbabilityOptions::default()).unwrap();
    let mut rng = Rng(2023);
    let mut moved = 0;
    for case in 0..14 {
        let truth = Pose2::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-0.5, 0.5),
        );
        let points: Vec<[f64; 2]> = scan(&world, &truth, 60, 20.0);
        let initial = Pose2::new(
            truth.x + rng.uniform(-0.4, 0.4),
            truth.y + rng.uniform(-0.4, 0.4),
            truth.theta + rng.uniform(-0.2, 0.2),
        );
        let prior = MotionPrior {
            flat_m: [0.0, 0.1, 0.3][case % 3],
            flat_rad: [0.0, 0.05, 0.2][case % 3],
            sigma_m: rng.uniform(0.05, 0.5),
            sigma_rad: rng.uniform(0.05, 0.5),
            observations: rng.uniform(0.05, 2.0),
        };
        let window = SearchWindow {
            linear: 0.6,
            angular: 0.4,
        };
        let target = BranchAndBoundTarget::new(grid.clone(), 1 + case % 7).unwrap();
        let found = BranchAndBoundMatcher {
            options: BranchAndBoundOptions {
                window,
                min_score: 0.0,
                prune_below_min_score: false,
                prior: Some(prior),
            },
        }
        .match_scan(&target, &points, &initial)
        .unwrap();
        let space = search::prepare_space(&grid, &points, &initial, &window).unwrap();
        let (mut best, mut plain): (Option<Candidate>, Option<Candidate>) = (None, None);
        search::for_each_candidate(&grid, &points, &initial, &window, |c| {
            if plain.is_none_or(|b| c.beats(&b)) {
                plain = Some(c);
            }
            let d2 = (c.dx * c.dx + c.dy * c.dy) as f64 / (res * res);
            let c = Candidate {
                score: c.score - prior.cost(d2, c.angle as f64 * space.angular_step),
                ..c
            };
            if best.is_none_or(|b| c.beats(&b)) {
                best = Some(c);
            }
        })
        .unwrap();
        let best = best.unwrap();
        assert_eq!(found.pose, space.pose(&best), "case {case}");
        assert!((found.score - best.score).abs() < 1e-12, "case {case}");
        moved += (space.pose(&plain.unwrap()) != found.pose) as usize;
    }
    assert!(
        moved >= 3,
        "the prior changed the optimum in only {moved} cases"
    );
}

#[test]
fn a_search_with_too_many_roots_is_refused_before_it_starts() {
    use crate::grid::probability::ProbabilityGrid;
    // 1 cm cells, a 20 m window at every heading: 63^2 roots per angle x 6285 angles.
    let g = GridGeometry::new([-2.0, -2.0], 100.0, 400, 400).unwrap();
    let grid = ProbabilityGrid::new(g, ProbabilityOptions::default()).unwrap();
    let target = BranchAndBoundTarget::new(grid, DEFAULT_DEPTH).unwrap();
    let scan: Vec<[f64; 2]> = (0..100)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 100.0;
            [10.0 * a.cos(), 10.0 * a.sin()]
        })
        .collect();
    let window = SearchWindow {
        linear: 20.0,
        angular: std::f64::consts::PI,
    };
    let (_, bnb) = crate::testing::matchers(window, 0.5);
    let err = bnb
        .match_scan(&target, &scan, &Pose2::IDENTITY)
        .unwrap_err();
    assert!(
        err.to_string().starts_with(
            "too large: a branch-and-bound search of 63 x 63 x 6285 roots (at most 4194304"
        ),
        "{err}"
    );
}

#[test]
fn the_seed_changes_the_work_not_the_result() {
    // Step 4's seed (`seed.rs`): with and without it, the same optimum from every guess,
    // with and without pruning below `min_score` (a floor above the seed's score, too).
    // The scene is a loop closure's: a map seen from two places with clutter in it, a
    // scan with noise and stray returns scoring well below 1, guesses near the truth (as
    // an estimate is once loops are closed) in a window of ±1 m, ±30 degrees. There the
    // first leaf depth first is sometimes a poor one, and then the seed saves most of
    // the work (three times fewer nodes in two of these cases).
    let world = room();
    let res = 20.0;
    let mut rng = Rng(1607);
    let mut map = Vec::new();
    for p in [Pose2::new(0.0, 0.0, 0.0), Pose2::new(-2.5, -2.0, 2.0)] {
        map.extend(p.transform_points(&scan(&world, &p, 360, 20.0)));
    }
    map.extend((0..150).map(|_| [rng.uniform(-5.0, 5.0), rng.uniform(-4.0, 4.0)]));
    let grid = ProbabilityGrid::from_points(&map, res, ProbabilityOptions::default()).unwrap();
    let target = BranchAndBoundTarget::new(grid, DEFAULT_DEPTH).unwrap();
    let (mut seeded, mut plain) = (0, 0);
    for case in 0..24 {
        let truth = Pose2::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-0.5, 0.5),
        );
        let points: Vec<[f64; 2]> = scan(&world, &truth, 180, 20.0)
            .into_iter()
            .map(|p| {
                if rng.next() < 0.25 {
                    [rng.uniform(-4.0, 4.0), rng.uniform(-4.0, 4.0)]
                } else {
                    [
                        p[0] + rng.uniform(-0.03, 0.03),
                        p[1] + rng.uniform(-0.03, 0.03),
                    ]
                }
            })
            .collect();
        let near = case % 4 != 3;
        let off = if near { 0.1 } else { 0.8 };
        let initial = Pose2::new(
            truth.x + rng.uniform(-off, off),
            truth.y + rng.uniform(-off, off),
            truth.theta + rng.uniform(-off, off) / 4.0,
        );
        let matcher = BranchAndBoundMatcher {
            options: BranchAndBoundOptions {
                window: SearchWindow {
                    linear: 1.0,
                    angular: 30f64.to_radians(),
                },
                min_score: [0.5, 0.5, 0.99][case % 3],
                prune_below_min_score: case % 2 == 0,
                prior: None,
            },
        };
        let a = matcher.search(&target, &points, &initial, true).unwrap();
        let b = matcher.search(&target, &points, &initial, false).unwrap();
        assert_eq!(
            (a.pose, a.score, a.converged),
            (b.pose, b.score, b.converged),
            "case {case}"
        );
        if near {
            seeded += a.iterations;
            plain += b.iterations;
        }
    }
    assert!(
        (seeded as f64) < 0.9 * plain as f64,
        "seeded {seeded} nodes, unseeded {plain}"
    );
}
