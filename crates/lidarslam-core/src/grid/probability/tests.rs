//! Tests of the probability grid.

use super::*;
use crate::testing::{grid_options, Rng};

fn opts(sigma: f64) -> ProbabilityOptions {
    grid_options(sigma, 0.1)
}

#[test]
fn values_are_quantized() {
    assert_eq!(quantize(0.1), 0.1);
    assert_eq!(quantize(0.9), 0.9);
    assert_eq!(quantize(1.0), 1.0);
    assert_eq!(quantize(0.0), 0.0);
    assert_eq!(quantize(1e-10), 0.0);
    assert_eq!(quantize(1e-8) as f64, VALUE_QUANTUM);
    let g = GridGeometry::new([0.0, 0.0], 1.0, 2, 1).unwrap();
    let grid = ProbabilityGrid::from_values(g, vec![0.3, 1.2e-8], opts(0.0)).unwrap();
    assert_eq!(grid.values(), &[0.3, (2.0 * VALUE_QUANTUM) as f32]);
}

#[test]
fn hits_without_kernel_mark_only_their_cells() {
    let g = GridGeometry::new([0.0, 0.0], 1.0, 4, 3).unwrap();
    let mut grid = ProbabilityGrid::new(g, opts(0.0)).unwrap();
    grid.insert_points(&Pose2::IDENTITY, &[[1.5, 1.5], [3.2, 0.1]])
        .unwrap();
    assert_eq!(grid.value((1, 1)), 1.0);
    assert_eq!(grid.value((3, 0)), 1.0);
    assert_eq!(grid.value((0, 0)), 0.1);
    assert_eq!(grid.value((-1, 0)), 0.1);
    assert_eq!(grid.value((4, 0)), 0.1);
    assert_eq!(grid.value_at([1.99, 1.0]), 1.0);
    assert_eq!((grid.width(), grid.height()), (4, 3));
}

#[test]
fn kernel_values_follow_the_kernel() {
    // One hit at the centre of cell (3, 3) of a 1 m grid, sigma 1 m: radius 3 cells.
    let g = GridGeometry::new([0.0, 0.0], 1.0, 7, 7).unwrap();
    let mut grid = ProbabilityGrid::new(g, opts(1.0)).unwrap();
    grid.insert_points(&Pose2::IDENTITY, &[[3.5, 3.5]]).unwrap();
    let expect = |d2: f64| (0.1f32 as f64 + (1.0 - 0.1f32 as f64) * (-d2 / 2.0).exp()) as f32;
    assert_eq!(grid.value((3, 3)), 1.0);
    assert_eq!(grid.value((4, 3)), expect(1.0));
    assert_eq!(grid.value((4, 4)), expect(2.0));
    assert_eq!(grid.value((6, 3)), expect(9.0));
    // (6, 5) is at distance^2 = 13 > 9: outside the truncated kernel.
    assert_eq!(grid.value((6, 5)), 0.1);
    // A second hit next to it keeps the maximum.
    grid.insert_points(&Pose2::IDENTITY, &[[4.5, 3.5]]).unwrap();
    assert_eq!(grid.value((4, 3)), 1.0);
    assert_eq!(grid.value((3, 3)), 1.0);
    assert_eq!(grid.value((5, 3)), expect(1.0));
}

#[test]
fn pose_moves_points_into_the_world() {
    let g = GridGeometry::new([0.0, 0.0], 10.0, 20, 20).unwrap();
    let mut grid = ProbabilityGrid::new(g, opts(0.0)).unwrap();
    grid.insert_points(
        &Pose2::new(1.0, 0.5, std::f64::consts::FRAC_PI_2),
        &[[0.5, 0.0]],
    )
    .unwrap();
    // (0.5, 0) rotated a quarter turn is (0, 0.5); plus (1, 0.5) -> (1.0, 1.0) + tiny rounding.
    let c = grid.cell_of([1.0 + 1e-9, 1.0 + 1e-9]).unwrap();
    assert_eq!(grid.value(c), 1.0);
}

#[test]
fn grows_and_keeps_cells_in_place() {
    let g = GridGeometry::new([0.0, 0.0], 10.0, 10, 10).unwrap();
    let mut grid = ProbabilityGrid::new(
        g,
        ProbabilityOptions {
            margin: 0.2,
            ..opts(0.1)
        },
    )
    .unwrap();
    grid.insert_points(&Pose2::IDENTITY, &[[0.55, 0.55]])
        .unwrap();
    let before: Vec<(usize, f32)> = grid
        .values()
        .iter()
        .copied()
        .enumerate()
        .filter(|(_, v)| *v > 0.1)
        .collect();
    let snapshot: Vec<([f64; 2], f32)> = before
        .iter()
        .map(|&(i, v)| {
            let geo = grid.geometry();
            let (x, y) = ((i % geo.width) as f64, (i / geo.width) as f64);
            (
                [
                    geo.origin[0] + (x + 0.5) / 10.0,
                    geo.origin[1] + (y + 0.5) / 10.0,
                ],
                v,
            )
        })
        .collect();
    // Far to the lower left and upper right: both sides grow.
    grid.insert_points(&Pose2::IDENTITY, &[[-3.05, -2.05], [4.05, 3.05]])
        .unwrap();
    let geo = grid.geometry();
    assert!(
        geo.origin[0] <= -3.05 - 0.3 + 1e-9 && geo.origin[1] <= -2.05 - 0.3 + 1e-9,
        "{geo:?}"
    );
    assert!(geo.origin[0] + geo.width as f64 / 10.0 >= 4.05 + 0.3);
    for (p, v) in snapshot {
        assert_eq!(grid.value_at(p), v, "at {p:?}");
    }
    assert_eq!(grid.value_at([-3.05, -2.05]), 1.0);
    assert_eq!(grid.value_at([4.05, 3.05]), 1.0);
    // Growing is amortized: a small step past the edge grows by half the size.
    let w = grid.width();
    let edge = geo.origin[0] + geo.width as f64 / 10.0;
    grid.insert_points(&Pose2::IDENTITY, &[[edge - 0.25, 0.0]])
        .unwrap();
    assert!(grid.width() >= w + w / 2, "{} vs {w}", grid.width());
}

#[test]
fn from_points_covers_with_margin() {
    let pts = [[0.0, 0.0], [2.0, 1.0]];
    let grid = ProbabilityGrid::from_points(&pts, 20.0, ProbabilityOptions::default()).unwrap();
    assert_eq!(grid.value_at([0.0, 0.0]), 1.0);
    assert_eq!(grid.value_at([2.0, 1.0]), 1.0);
    let geo = grid.geometry();
    assert!(geo.origin[0] <= -1.15 && geo.origin[1] <= -1.15);
    // Kernel halfway: 1 sigma away (one cell at 20 cells/m, sigma 5 cm) -> exp(-1/2).
    let v = grid.value_at([0.05, 0.0]) as f64;
    assert!((v - (0.1 + 0.9 * (-0.5f64).exp())).abs() < 1e-6, "{v}");
}

#[test]
fn from_occupancy_uses_probabilities() {
    let g = GridGeometry::new([0.0, 0.0], 10.0, 30, 10).unwrap();
    let mut occ = OccupancyGrid::new(g, 0.7, 0.4, 0.98).unwrap();
    occ.insert(&Pose2::new(0.05, 0.55, 0.0), &[[2.0, 0.0]])
        .unwrap();
    let probs = occ.probabilities();
    let grid = ProbabilityGrid::from_occupancy(
        &occ,
        ProbabilityOptions {
            sigma: 0.0,
            ..opts(0.0)
        },
    )
    .unwrap();
    for (i, (&p, &v)) in probs.iter().zip(grid.values()).enumerate() {
        if p.is_nan() {
            assert_eq!(v, 0.1, "cell {i}");
        } else {
            assert_eq!(v, p, "cell {i}");
        }
    }
    // With a kernel, the wall's probability 0.7 spreads to its neighbours.
    let blurred = ProbabilityGrid::from_occupancy(&occ, opts(0.1)).unwrap();
    let expect = (0.1f32 as f64 + (0.7f32 as f64 - 0.1f32 as f64) * (-0.5f64).exp()) as f32;
    let wall = probs[5 * 30 + 20];
    assert!((wall - 0.7).abs() < 1e-6);
    let expect_wall_side = (0.1f32 as f64 + (wall as f64 - 0.1f32 as f64) * (-0.5f64).exp()) as f32;
    assert!((expect - expect_wall_side).abs() < 1e-6);
    assert_eq!(blurred.value((20, 6)), expect_wall_side);
    assert_eq!(blurred.value((20, 5)), wall);
}

#[test]
fn rotated_cells_are_cell_of_every_point() {
    // Against cell_of point by point: random points and angles, points on cell
    // borders (exact and one ulp off), negative zero, and the lattice bound.
    let mut rng = Rng(11);
    let mut grid = ProbabilityGrid::new(
        GridGeometry::new([-3.3, 1.7], 20.0, 40, 30).unwrap(),
        opts(0.05),
    )
    .unwrap();
    grid.insert_points(&Pose2::IDENTITY, &[[-9.0, -4.0], [8.0, 6.0]])
        .unwrap(); // grown: offset != 0
    let mut points: Vec<[f64; 2]> = (0..500)
        .map(|_| [rng.uniform(-40.0, 40.0), rng.uniform(-40.0, 40.0)])
        .collect();
    for k in -60..60 {
        let v = k as f64 * 0.05 - 3.3;
        points.extend([
            [v, 1.7],
            [f64::from_bits(v.to_bits() + 1), 0.0],
            [f64::from_bits(v.to_bits() - 1), -0.0],
        ]);
    }
    points.extend([[0.0, -0.0], [-0.0, 0.0], [1e-300, -1e-300], [-0.025, 0.025]]);
    let check = |t: [f64; 2], theta: f64, pts: &[[f64; 2]]| {
        let (s, c) = theta.sin_cos();
        let expected: Result<Vec<_>> = pts
            .iter()
            .map(|p| grid.cell_of([t[0] + c * p[0] - s * p[1], t[1] + s * p[0] + c * p[1]]))
            .collect();
        let got = grid.cells_of_rotated(t, s, c, pts);
        assert_eq!(
            format!("{got:?}"),
            format!("{expected:?}"),
            "t {t:?} theta {theta}"
        );
    };
    check([0.0, 0.0], 0.0, &points);
    for _ in 0..50 {
        check(
            [rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0)],
            rng.uniform(-3.2, 3.2),
            &points,
        );
    }
    // At and beyond the bound of 2^40 cells, non-finite points: the errors of cell_of.
    let edge = MAX_CELL_COORD / 20.0 - 3.3;
    for bad in [
        [edge, 0.0],
        [edge + 0.01, 0.0],
        [-edge - 6.6, 0.0],
        [1e300, 0.0],
        [f64::NAN, 0.0],
        [0.0, f64::INFINITY],
    ] {
        check([0.0, 0.0], 0.0, &[[1.0, 1.0], bad, [f64::NAN, 0.0]]);
    }
    check([0.0, 0.0], 0.3, &[]);
}

#[test]
fn bad_inputs_are_errors() {
    let g = GridGeometry::new([0.0, 0.0], 1.0, 3, 3).unwrap();
    for bad in [
        ProbabilityOptions {
            sigma: -1.0,
            ..opts(0.0)
        },
        ProbabilityOptions {
            sigma: f64::NAN,
            ..opts(0.0)
        },
        ProbabilityOptions {
            unknown: 1.5,
            ..opts(0.0)
        },
        ProbabilityOptions {
            hit: 0.05,
            ..opts(0.0)
        },
        ProbabilityOptions {
            margin: -1.0,
            ..opts(0.0)
        },
    ] {
        assert!(
            matches!(
                ProbabilityGrid::new(g, bad),
                Err(Error::InvalidParameter { .. })
            ),
            "{bad:?}"
        );
    }
    let bad_geo = GridGeometry {
        origin: [0.0, 0.0],
        resolution: 0.0,
        width: 3,
        height: 3,
    };
    assert!(ProbabilityGrid::new(bad_geo, opts(0.0)).is_err());
    let bad_geo = GridGeometry {
        origin: [0.0, 0.0],
        resolution: 1.0,
        width: 0,
        height: 3,
    };
    assert!(ProbabilityGrid::new(bad_geo, opts(0.0)).is_err());
    assert!(ProbabilityGrid::new(
        g,
        ProbabilityOptions {
            sigma: 1e6,
            ..opts(0.0)
        }
    )
    .is_err());
    assert!(matches!(
        ProbabilityGrid::from_points(&[], 1.0, opts(0.0)),
        Err(Error::EmptyScan { .. })
    ));
    assert!(ProbabilityGrid::from_points(&[[0.0, 0.0]], -1.0, opts(0.0)).is_err());
    let mut grid = ProbabilityGrid::new(g, opts(0.0)).unwrap();
    assert!(matches!(
        grid.insert_points(&Pose2::IDENTITY, &[[f64::NAN, 0.0]]),
        Err(Error::NonFinite { .. })
    ));
    assert!(grid
        .insert_points(&Pose2::new(f64::INFINITY, 0.0, 0.0), &[[0.0, 0.0]])
        .is_err());
    assert!(matches!(
        grid.insert_points(&Pose2::IDENTITY, &[[1e300, 0.0]]),
        Err(Error::TooLarge { .. })
    ));
    assert!(matches!(
        grid.insert_points(&Pose2::IDENTITY, &[[1e6, 1e6]]),
        Err(Error::TooLarge { .. })
    ));
    assert_eq!((grid.width(), grid.height()), (3, 3));
    assert!(ProbabilityGrid::from_values(g, vec![0.5; 8], opts(0.0)).is_err());
    assert!(ProbabilityGrid::from_values(g, vec![f32::NAN; 9], opts(0.0)).is_err());
    assert!(ProbabilityGrid::from_values(g, vec![1.5; 9], opts(0.0)).is_err());
    assert!(ProbabilityGrid::from_values(g, vec![0.5; 9], opts(0.0)).is_ok());
    assert_eq!(grid.value_at([f64::NAN, 0.0]), 0.1);
    assert!(grid.cell_of([f64::NAN, 0.0]).is_err());
}
