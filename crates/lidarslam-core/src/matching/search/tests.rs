//! Tests of the search machinery.

use super::*;
use crate::grid::probability::ProbabilityOptions;
use crate::grid::GridGeometry;
use crate::testing::{grid_options, Rng};

#[test]
fn angular_step_is_equation_seven() {
    // r = 5 cm, d_max = 10 m: the chord of one step at 10 m is one cell.
    let s = angular_step(0.05, 10.0);
    assert!((2.0 * 10.0 * (s / 2.0).sin() - 0.05).abs() < 1e-12, "{s}");
    assert!((s - 0.005).abs() < 1e-6);
    assert_eq!(angular_step(0.05, 0.0), PI);
    assert_eq!(angular_step(1.0, 0.4), PI);
    assert!((angular_step(1.0, 0.5) - PI).abs() < 1e-7);
}

#[test]
fn rotated_scans_are_discretised_at_every_angle() {
    let g = GridGeometry::new([-2.0, -2.0], 1.0, 4, 4).unwrap();
    let grid = ProbabilityGrid::new(g, ProbabilityOptions::default()).unwrap();
    // One point 1.5 m ahead: d_max = 1.5, δθ = arccos(1 - 1/4.5).
    let step = (1.0f64 - 1.0 / 4.5).acos();
    let window = SearchWindow {
        linear: 1.0,
        angular: step * 1.5,
    };
    let initial = Pose2::new(0.25, 0.25, 0.0);
    let (space, scans) = prepare(&grid, &[[1.5, 0.0]], &initial, &window).unwrap();
    assert_eq!((space.linear_steps, space.angular_steps), (1, 2));
    assert!((space.angular_step - step).abs() < 1e-15);
    assert_eq!(
        scans.iter().map(|s| s.angle).collect::<Vec<_>>(),
        vec![-2, -1, 0, 1, 2]
    );
    for s in &scans {
        let t = initial.theta + s.angle as f64 * step;
        let p = [0.25 + 1.5 * t.cos(), 0.25 + 1.5 * t.sin()];
        assert_eq!(
            s.cells,
            vec![((p[0] + 2.0).floor() as i64, (p[1] + 2.0).floor() as i64)]
        );
    }
    assert_eq!(scans[2].cells, vec![(3, 2)]);
    let c = Candidate {
        angle: 1,
        dx: -1,
        dy: 1,
        score: 0.5,
    };
    let pose = space.pose(&c);
    assert_eq!((pose.x, pose.y), (-0.75, 1.25));
    assert!((pose.theta - step).abs() < 1e-15);
    assert_eq!(space.translations(), 9);
    // 0.3 m at 20 cells/m is 6 steps, not 7 (0.3 * 20 = 6.000000000000001).
    let fine = ProbabilityGrid::new(
        GridGeometry::new([0.0, 0.0], 20.0, 4, 4).unwrap(),
        ProbabilityOptions::default(),
    )
    .unwrap();
    let (space, _) = prepare(
        &fine,
        &[[1.0, 0.0]],
        &Pose2::IDENTITY,
        &SearchWindow {
            linear: 0.3,
            angular: 0.0,
        },
    )
    .unwrap();
    assert_eq!((space.linear_steps, space.angular_steps), (6, 0));
}

#[test]
fn scores_are_mean_values() {
    let g = GridGeometry::new([0.0, 0.0], 1.0, 3, 1).unwrap();
    let opts = grid_options(0.0, 0.25);
    let grid = ProbabilityGrid::from_values(g, vec![0.5, 1.0, 0.75], opts).unwrap();
    let view = grid.view();
    assert_eq!(score(&view, &[(0, 0), (2, 0)], 0, 0), (0.5 + 0.75) / 2.0);
    assert_eq!(score(&view, &[(0, 0), (2, 0)], 1, 0), (1.0 + 0.25) / 2.0);
    assert_eq!(score(&view, &[(0, 0)], 0, 5), 0.25);
}

#[test]
fn sums_do_not_depend_on_order() {
    // Values spanning many magnitudes (down to 1e-9) still sum exactly: reversing or
    // shuffling the points gives bit-identical scores.
    let mut rng = Rng(17);
    let g = GridGeometry::new([0.0, 0.0], 1.0, 16, 16).unwrap();
    let values: Vec<f32> = (0..256)
        .map(|_| (rng.next() as f32).powi(1 + (rng.next() * 12.0) as i32))
        .collect();
    let grid = ProbabilityGrid::from_values(
        g,
        values,
        ProbabilityOptions {
            unknown: 0.01,
            ..Default::default()
        },
    )
    .unwrap();
    let view = grid.view();
    for _ in 0..50 {
        let mut cells: Vec<(i64, i64)> = (0..1 + (rng.next() * 300.0) as usize)
            .map(|_| {
                (
                    (rng.next() * 20.0) as i64 - 2,
                    (rng.next() * 20.0) as i64 - 2,
                )
            })
            .collect();
        let a = score(&view, &cells, 1, -1);
        let sequential = cells
            .iter()
            .map(|&(x, y)| view.get(x + 1, y - 1) as f64)
            .fold(0.0, |s, v| s + v)
            / cells.len() as f64;
        cells.reverse();
        let b = score(&view, &cells, 1, -1);
        let third = cells.len() / 3;
        cells.rotate_left(third);
        let c = score(&view, &cells, 1, -1);
        assert_eq!((a, b, c), (sequential, sequential, sequential));
    }
}

#[test]
fn total_order_prefers_score_then_small_moves() {
    let c = |angle, dx, dy, score| Candidate {
        angle,
        dx,
        dy,
        score,
    };
    assert!(c(3, 5, 5, 0.6).beats(&c(0, 0, 0, 0.5)));
    assert!(c(0, 5, 5, 0.5).beats(&c(1, 0, 0, 0.5)));
    assert!(c(-1, 0, 0, 0.5).beats(&c(1, 0, 0, 0.5)));
    assert!(c(1, 0, 0, 0.5).beats(&c(-1, 1, 0, 0.5)));
    assert!(c(1, 1, 0, 0.5).beats(&c(1, 1, 1, 0.5)));
    assert!(c(1, 0, -1, 0.5).beats(&c(1, 0, 1, 0.5)));
    assert!(c(1, -1, 0, 0.5).beats(&c(1, 0, 1, 0.5)));
    assert!(c(1, -1, 0, 0.5).beats(&c(1, 1, 0, 0.5)));
    assert!(!c(1, 1, 0, 0.5).beats(&c(1, 1, 0, 0.5)));
}

#[test]
fn bad_inputs_are_errors() {
    let g = GridGeometry::new([0.0, 0.0], 10.0, 4, 4).unwrap();
    let grid = ProbabilityGrid::new(g, ProbabilityOptions::default()).unwrap();
    let w = SearchWindow::default();
    let p = [[1.0, 0.0]];
    let id = Pose2::IDENTITY;
    assert!(matches!(
        prepare(&grid, &[], &id, &w),
        Err(Error::EmptyScan { .. })
    ));
    assert!(matches!(
        prepare(&grid, &[[f64::NAN, 0.0]], &id, &w),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        prepare(&grid, &p, &Pose2::new(0.0, f64::NAN, 0.0), &w),
        Err(Error::NonFinite { .. })
    ));
    for bad in [
        SearchWindow { linear: -1.0, ..w },
        SearchWindow {
            angular: f64::NAN,
            ..w
        },
        SearchWindow {
            linear: f64::INFINITY,
            ..w
        },
    ] {
        assert!(
            matches!(
                prepare(&grid, &p, &id, &bad),
                Err(Error::InvalidParameter { .. })
            ),
            "{bad:?}"
        );
    }
    assert!(matches!(
        prepare(&grid, &p, &id, &SearchWindow { linear: 1e6, ..w }),
        Err(Error::TooLarge { .. })
    ));
    assert!(matches!(
        prepare(
            &grid,
            &[[1e7, 0.0]],
            &id,
            &SearchWindow {
                linear: 0.0,
                angular: 3.0
            }
        ),
        Err(Error::TooLarge { .. })
    ));
    assert!(prepare(
        &grid,
        &[[1e300, 0.0]],
        &id,
        &SearchWindow {
            linear: 0.0,
            angular: 0.0
        }
    )
    .is_err());
    assert!(check_min_score(f64::NAN).is_err());
}

#[test]
fn a_search_beyond_the_work_budget_is_refused_before_it_starts() {
    use crate::matching::ScanMatcher;
    // 0.1 m cells, a 400-point scan 20 m out: a 20 m window at every heading is
    // 401^2 translations x about 1260 angles x 400 points, 8e10 lookups.
    let g = GridGeometry::new([-20.0, -20.0], 10.0, 400, 400).unwrap();
    let grid = ProbabilityGrid::new(g, ProbabilityOptions::default()).unwrap();
    let scan: Vec<[f64; 2]> = (0..400)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 400.0;
            [20.0 * a.cos(), 20.0 * a.sin()]
        })
        .collect();
    let window = SearchWindow {
        linear: 20.0,
        angular: std::f64::consts::PI,
    };
    let (exhaustive, _) = crate::testing::matchers(window, 0.5);
    let err = exhaustive
        .match_scan(&grid, &scan, &Pose2::IDENTITY)
        .unwrap_err();
    let text = err.to_string();
    assert!(
        matches!(err, Error::TooLarge { .. })
            && text.starts_with("too large: a correlative search of 160801 translations x")
            && text.contains("at most 6.872e10"),
        "{text}"
    );
    let err = best_candidate(&grid, &scan, &Pose2::IDENTITY, &window).unwrap_err();
    assert!(matches!(err, Error::TooLarge { .. }), "{err}");
    // Per angle: the translations' sums alone would need too much memory.
    let wide = SearchWindow {
        linear: 500.0,
        angular: 0.0,
    };
    let err = prepare_space(&grid, &scan, &Pose2::IDENTITY, &wide).unwrap_err();
    assert!(
        err.to_string()
            .contains("translations per angle (at most 16777216)"),
        "{err}"
    );
}
