//! Tests of ICP's matching: the prior, the solves, poses recovered with and without
//! noise, degenerate and bad inputs. The target's and the correspondences' tests are in
//! `tests_target.rs`.

use super::cholesky::cholesky;
use super::prior::translation_prior;
use super::*;
use crate::testing::voxel_downsample;
use crate::testing::{room, scan, Rng};

pub(super) fn icp(metric: IcpMetric) -> Icp {
    Icp {
        options: IcpOptions {
            metric,
            ..Default::default()
        },
    }
}

#[test]
fn the_translation_prior_fades_along_observed_directions() {
    // Without fading: w I.
    let h = [[50.0, 20.0, 0.0], [20.0, 10.0, 0.0], [0.0, 0.0, 1.0]];
    assert_eq!(translation_prior(&h, 10.0, 0.0), [[10.0, 0.0], [0.0, 10.0]]);
    // A corridor along (cos a, sin a): no information along it, 200 per m² across.
    for a in [0.0f64, 0.3, 1.2, -2.0, std::f64::consts::FRAC_PI_2] {
        let (u, n) = ([a.cos(), a.sin()], [-a.sin(), a.cos()]);
        let h = [
            [200.0 * n[0] * n[0], 200.0 * n[0] * n[1], 0.0],
            [200.0 * n[1] * n[0], 200.0 * n[1] * n[1], 0.0],
            [0.0, 0.0, 5.0],
        ];
        let p = translation_prior(&h, 10.0, 3.0);
        let along = |v: [f64; 2]| {
            let pv = [
                p[0][0] * v[0] + p[0][1] * v[1],
                p[1][0] * v[0] + p[1][1] * v[1],
            ];
            (pv[0] * v[0] + pv[1] * v[1], pv[0] * v[1] - pv[1] * v[0])
        };
        // Full weight along the axis, 10 * 3 / 203 across; both are eigenvectors.
        let (wa, ca) = along(u);
        let (wn, cn) = along(n);
        assert!(
            (wa - 10.0).abs() < 1e-9 && ca.abs() < 1e-9,
            "a {a}: {wa} {ca}"
        );
        assert!(
            (wn - 30.0 / 203.0).abs() < 1e-9 && cn.abs() < 1e-9,
            "a {a}: {wn} {cn}"
        );
        assert!((p[0][1] - p[1][0]).abs() < 1e-12);
    }
    // Isotropic information: isotropic prior of w * fade / (fade + λ).
    let p = translation_prior(
        &[[7.0, 0.0, 0.0], [0.0, 7.0, 0.0], [0.0, 0.0, 1.0]],
        10.0,
        3.0,
    );
    assert_eq!(p, [[3.0, 0.0], [0.0, 3.0]]);
}

#[test]
fn a_faded_prior_still_pins_a_corridor_s_axis() {
    // A featureless corridor: the scan fixes y and the heading, not x. From a guess
    // 0.2 m off along the axis and 0.1 m across, with the prior on the guess: x stays
    // at the guess (the faded prior keeps its full weight there) and y is the truth's.
    let world = crate::testing::corridor();
    let target = IcpTarget::new(
        &scan(&world, &Pose2::IDENTITY, 720, 15.0),
        DEFAULT_NEIGHBOURS,
    )
    .unwrap();
    let truth = Pose2::new(0.0, 0.3, 0.02);
    let points = scan(&world, &truth, 720, 15.0);
    let initial = Pose2::new(0.2, 0.2, 0.0);
    let icp = Icp {
        options: IcpOptions {
            prior_translation: 10.0,
            prior_rotation: 1.0,
            prior_fade: 3.0,
            ..Default::default()
        },
    };
    let r = icp.match_scan(&target, &points, &initial).unwrap();
    assert!((r.pose.x - initial.x).abs() < 0.01, "{:?}", r.pose);
    assert!(
        (r.pose.y - truth.y).abs() < 0.005 && (r.pose.theta - truth.theta).abs() < 0.002,
        "{:?}",
        r.pose
    );
}

#[test]
fn cholesky_solves_and_inverts() {
    let a = [[4.0, 2.0, 0.6], [2.0, 5.0, 1.0], [0.6, 1.0, 3.0]];
    let l = cholesky(&a).unwrap();
    let x = solve(&l, [1.0, 2.0, 3.0]);
    for r in 0..3 {
        let ax: f64 = (0..3).map(|c| a[r][c] * x[c]).sum();
        assert!((ax - [1.0, 2.0, 3.0][r]).abs() < 1e-12);
    }
    assert!(cholesky(&[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).is_none());
    assert!(factor(&[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).is_some());
}

#[test]
fn point_to_point_one_step_on_exact_pairs() {
    // Three points moved by a pure translation: one Gauss-Newton step is exact.
    let target = IcpTarget::new(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], 2).unwrap();
    let scan = [[-0.1, -0.05], [0.9, -0.05], [-0.1, 0.95]];
    let m = Icp {
        options: IcpOptions {
            metric: IcpMetric::PointToPoint,
            kernel: RobustKernel::None,
            ..Default::default()
        },
    };
    let r = m.match_scan(&target, &scan, &Pose2::IDENTITY).unwrap();
    assert!(
        (r.pose.x - 0.1).abs() < 1e-12
            && (r.pose.y - 0.05).abs() < 1e-12
            && r.pose.theta.abs() < 1e-12,
        "{:?}",
        r.pose
    );
    assert!(r.converged && r.score == 1.0);
    assert!(r.iterations <= 3);
}

/// 50 random poses within ±0.3 m and ±8 degrees of the initial guess (identity).
pub(super) fn random_cases(seed: u64) -> Vec<Pose2> {
    let mut rng = Rng(seed);
    (0..50)
        .map(|_| {
            Pose2::new(
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
                rng.uniform(-8f64.to_radians(), 8f64.to_radians()),
            )
        })
        .collect()
}

/// Matches the scan `scan_of(truth)` from the identity for each of `truths` (in order),
/// asserts each pose within `metres` and `degrees` of its truth, and returns the results.
fn assert_recovers(
    m: &Icp,
    target: &IcpTarget,
    truths: Vec<Pose2>,
    mut scan_of: impl FnMut(&Pose2) -> Vec<[f64; 2]>,
    (metres, degrees): (f64, f64),
) -> Vec<MatchResult> {
    let mut results = Vec::with_capacity(truths.len());
    for (case, truth) in truths.into_iter().enumerate() {
        let s = scan_of(&truth);
        let r = m.match_scan(target, &s, &Pose2::IDENTITY).unwrap();
        let (ex, ey, et) = (
            r.pose.x - truth.x,
            r.pose.y - truth.y,
            wrap_angle(r.pose.theta - truth.theta),
        );
        assert!(
            ex.hypot(ey) < metres && et.abs() < degrees.to_radians(),
            "case {case}: {:?} vs {truth:?}",
            r.pose
        );
        results.push(r);
    }
    results
}

#[test]
fn point_to_line_recovers_fifty_poses_noise_free() {
    // Target: a scan from the origin; scan: a new scan from the true pose (different
    // samples of the same walls). Tolerance: 1 mm and 0.05 degrees.
    let world = room();
    let target = IcpTarget::new(
        &scan(&world, &Pose2::IDENTITY, 720, 20.0),
        DEFAULT_NEIGHBOURS,
    )
    .unwrap();
    let m = icp(IcpMetric::PointToLine);
    let results = assert_recovers(
        &m,
        &target,
        random_cases(1),
        |truth| scan(&world, truth, 720, 20.0),
        (1e-3, 0.05),
    );
    for (case, r) in results.iter().enumerate() {
        assert!(r.converged, "case {case}");
        assert!(r.score > 0.9, "case {case}: {}", r.score);
        let cov = r.covariance.unwrap();
        assert!(cov[0][0] > 0.0 && cov[1][1] > 0.0 && cov[2][2] > 0.0);
    }
}

#[test]
fn point_to_point_recovers_fifty_poses_noise_free() {
    // Point-to-point is exact when the scan holds the target's own points (moved): the
    // target scan, voxel-filtered at 10 cm, seen from the true pose. (Unfiltered, the
    // 1 cm spacing of near returns lets nearest neighbours lock onto the wrong
    // neighbour: up to 9 mm / 0.44 deg off here; point-to-line has no such problem.)
    // Tolerance: 1 mm, 0.05 degrees.
    let world = room();
    let points = voxel_downsample(&scan(&world, &Pose2::IDENTITY, 720, 20.0), 0.1);
    let target = IcpTarget::new(&points, DEFAULT_NEIGHBOURS).unwrap();
    let m = icp(IcpMetric::PointToPoint);
    let results = assert_recovers(
        &m,
        &target,
        random_cases(2),
        |truth| truth.inverse().transform_points(&points),
        (1e-3, 0.05),
    );
    for (case, r) in results.iter().enumerate() {
        assert!(r.converged && r.score == 1.0, "case {case}");
    }
}

/// Adds Gaussian noise of `sd` metres along each point's range.
pub(super) fn jitter(rng: &mut Rng, points: &[[f64; 2]], sd: f64) -> Vec<[f64; 2]> {
    points
        .iter()
        .map(|p| {
            let r = p[0].hypot(p[1]);
            let k = (r + sd * rng.gaussian()) / r;
            [p[0] * k, p[1] * k]
        })
        .collect()
}

#[test]
fn point_to_line_within_millimetres_with_one_centimetre_noise() {
    // 1 cm range noise on both scans, new samples from each pose. Tolerance: 3 mm, 0.1 degrees.
    let world = room();
    let mut rng = Rng(9);
    let target = IcpTarget::new(
        &jitter(&mut rng, &scan(&world, &Pose2::IDENTITY, 720, 20.0), 0.01),
        DEFAULT_NEIGHBOURS,
    )
    .unwrap();
    let m = icp(IcpMetric::PointToLine);
    assert_recovers(
        &m,
        &target,
        random_cases(3),
        |truth| jitter(&mut rng, &scan(&world, truth, 720, 20.0), 0.01),
        (3e-3, 0.1),
    );
}

#[test]
fn point_to_point_within_millimetres_with_one_centimetre_noise() {
    // The voxel-filtered target and scan of the same points, each with its own 1 cm range
    // noise; Huber kernel (the redescending Cauchy can stall in a local minimum from
    // 0.3 m away). Tolerance: 3 mm, 0.05 degrees.
    let world = room();
    let mut rng = Rng(10);
    let points = voxel_downsample(&scan(&world, &Pose2::IDENTITY, 720, 20.0), 0.1);
    let target = IcpTarget::new(&jitter(&mut rng, &points, 0.01), DEFAULT_NEIGHBOURS).unwrap();
    let m = Icp {
        options: IcpOptions {
            metric: IcpMetric::PointToPoint,
            kernel: RobustKernel::Huber,
            ..Default::default()
        },
    };
    assert_recovers(
        &m,
        &target,
        random_cases(4),
        |truth| {
            truth
                .inverse()
                .transform_points(&jitter(&mut rng, &points, 0.01))
        },
        (3e-3, 0.05),
    );
}

#[test]
fn corridor_is_degenerate_but_does_not_fail() {
    // Two parallel walls: point-to-line cannot see motion along them. No error, no
    // NaN, the across-corridor offset is found, and the covariance says x is unknown.
    let walls: Vec<[f64; 2]> = (0..200)
        .flat_map(|i| {
            [
                [-5.0 + i as f64 * 0.05, -1.0],
                [-5.0 + i as f64 * 0.05, 1.0],
            ]
        })
        .collect();
    let target = IcpTarget::new(&walls, DEFAULT_NEIGHBOURS).unwrap();
    // Moved by 0.1 m across, with ±1 mm alternating so the residual variance is not zero.
    let s: Vec<[f64; 2]> = walls
        .iter()
        .filter(|p| p[0].abs() < 3.0)
        .enumerate()
        .map(|(i, p)| [p[0], p[1] - 0.1 + if i % 4 < 2 { 1e-3 } else { -1e-3 }])
        .collect();
    let r = icp(IcpMetric::PointToLine)
        .match_scan(&target, &s, &Pose2::IDENTITY)
        .unwrap();
    assert!(r.pose.is_finite());
    assert!(
        (r.pose.y - 0.1).abs() < 1e-4 && r.pose.x == 0.0,
        "{:?}",
        r.pose
    );
    let cov = r.covariance.unwrap();
    assert!(cov[1][1] > 0.0 && cov[0][0] > 1e3 * cov[1][1], "{cov:?}");
}

#[test]
fn duplicate_target_points_are_fine() {
    // Many copies of a few points: no panic; lines where neighbours differ, none where they coincide.
    let mut pts = vec![[0.0, 0.0]; 500];
    pts.extend(vec![[1.0, 0.0]; 500]);
    let target = IcpTarget::new(&pts, DEFAULT_NEIGHBOURS).unwrap();
    assert_eq!(target.normal(0), None);
    let r = Icp::default()
        .match_scan(&target, &[[0.05, 0.02], [1.05, 0.02]], &Pose2::IDENTITY)
        .unwrap();
    assert!(
        r.pose.is_finite() && (r.pose.x + 0.05).abs() < 1e-6 && (r.pose.y + 0.02).abs() < 1e-6,
        "{:?}",
        r.pose
    );
}

#[test]
fn far_scan_has_no_correspondences() {
    let target = IcpTarget::new(&[[0.0, 0.0], [1.0, 0.0]], 2).unwrap();
    let r = Icp::default()
        .match_scan(&target, &[[100.0, 100.0]], &Pose2::IDENTITY)
        .unwrap();
    assert_eq!(
        (r.score, r.iterations, r.converged, r.covariance),
        (0.0, 0, false, None)
    );
    assert_eq!(r.pose, Pose2::IDENTITY);
}

#[test]
fn bad_inputs_are_errors() {
    let p = [[0.0, 0.0], [1.0, 0.0]];
    assert!(matches!(
        IcpTarget::new(&[], 5),
        Err(Error::EmptyScan { .. })
    ));
    assert!(matches!(
        IcpTarget::new(&[[f64::NAN, 0.0]], 5),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        IcpTarget::new(&p, 1),
        Err(Error::InvalidParameter { .. })
    ));
    let target = IcpTarget::new(&p, 2).unwrap();
    let m = Icp::default();
    assert!(matches!(
        m.match_scan(&target, &[], &Pose2::IDENTITY),
        Err(Error::EmptyScan { .. })
    ));
    assert!(matches!(
        m.match_scan(&target, &[[0.0, f64::NAN]], &Pose2::IDENTITY),
        Err(Error::NonFinite { .. })
    ));
    assert!(m
        .match_scan(&target, &p, &Pose2::new(f64::NAN, 0.0, 0.0))
        .is_err());
    for o in [
        IcpOptions {
            kernel_scale_m: 0.0,
            ..Default::default()
        },
        IcpOptions {
            max_correspondence_m: -1.0,
            ..Default::default()
        },
        IcpOptions {
            translation_tolerance_m: f64::NAN,
            ..Default::default()
        },
        IcpOptions {
            rotation_tolerance_rad: 0.0,
            ..Default::default()
        },
    ] {
        assert!(matches!(
            Icp { options: o }.match_scan(&target, &p, &Pose2::IDENTITY),
            Err(Error::InvalidOption { .. })
        ));
    }
    let r = Icp {
        options: IcpOptions {
            max_iterations: 0,
            ..Default::default()
        },
    }
    .match_scan(&target, &p, &Pose2::IDENTITY)
    .unwrap();
    assert_eq!((r.iterations, r.converged), (0, false));
}
