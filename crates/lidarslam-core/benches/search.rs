//! Exhaustive correlative search vs branch and bound (same optimum), and ICP.
//!
//! Scene: a 10 m x 8 m room with two boxes, a slanted wall and a pillar; a 5 cm
//! probability grid built from five 1440-beam scans; a 360-beam scan matched in a
//! window of ±1 m, ±30 degrees (the loop-closure scale), and by the exhaustive search
//! in the frontend's window of ±0.15 m, ±10 degrees. Pyramid build: the 7-level
//! branch-and-bound target over that grid. ICP: two 720-beam scans 0.15 m and
//! 3 degrees apart. Scenes in `lidarslam_core::testing`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use lidarslam_core::grid::probability::{ProbabilityGrid, ProbabilityOptions};
use lidarslam_core::matching::branch_and_bound::{
    BranchAndBoundMatcher, BranchAndBoundOptions, BranchAndBoundTarget, DEFAULT_DEPTH,
};
use lidarslam_core::matching::correlative::{CorrelativeMatcher, CorrelativeOptions};
use lidarslam_core::matching::icp::{Icp, IcpMetric, IcpOptions, IcpTarget, DEFAULT_NEIGHBOURS};
use lidarslam_core::matching::search::{self, SearchWindow};
use lidarslam_core::matching::ScanMatcher;
use lidarslam_core::testing::{self, scan};
use lidarslam_core::Pose2;

fn searches(c: &mut Criterion) {
    let world = testing::room();
    let map = testing::five_view_map(&world);
    let grid = ProbabilityGrid::from_points(&map, 20.0, ProbabilityOptions::default()).unwrap();
    let truth = Pose2::new(0.4, -0.3, 0.2);
    let s = scan(&world, &truth, 360, 20.0);
    let initial = Pose2::new(-0.2, 0.3, 0.2 + 25f64.to_radians());
    let window = SearchWindow {
        linear: 1.0,
        angular: 30f64.to_radians(),
    };
    let (exhaustive, bnb) = testing::matchers(window, 0.5);
    // As loop closure runs it: nodes whose bound is below the minimum score are pruned
    // (the optimum is the same whenever it reaches that score, as here).
    let pruned = BranchAndBoundMatcher {
        options: BranchAndBoundOptions {
            prune_below_min_score: true,
            prior: None,
            ..bnb.options
        },
    };
    let target = BranchAndBoundTarget::new(grid.clone(), DEFAULT_DEPTH).unwrap();
    let (a, b) = (
        exhaustive.match_scan(&grid, &s, &initial).unwrap(),
        bnb.match_scan(&target, &s, &initial).unwrap(),
    );
    assert_eq!((a.pose, a.score), (b.pose, b.score));
    let p = pruned.match_scan(&target, &s, &initial).unwrap();
    assert_eq!((a.pose, a.score), (p.pose, p.score));
    eprintln!(
        "grid {} x {}, scan {} points; exhaustive scored {} candidates, branch and bound {} nodes ({} pruned below the minimum score); pose {:?} (truth {truth:?})",
        grid.width(),
        grid.height(),
        s.len(),
        a.iterations,
        b.iterations,
        p.iterations,
        b.pose
    );
    let mut g = c.benchmark_group("search_1m_30deg_5cm");
    g.sample_size(10);
    g.bench_function("correlative", |bench| {
        bench.iter(|| {
            exhaustive
                .match_scan(black_box(&grid), black_box(&s), &initial)
                .unwrap()
        })
    });
    // The plain exhaustive search (Olson 2009's baseline): every candidate scored on its
    // own, one lookup per point, instead of the correlative matcher's row sums.
    let per_candidate = |grid: &ProbabilityGrid, scan: &[[f64; 2]], initial: &Pose2| {
        let (space, best) =
            search::best_candidate(grid, scan, initial, &exhaustive.options.window).unwrap();
        (space.pose(&best), best.score)
    };
    assert_eq!(per_candidate(&grid, &s, &initial), (a.pose, a.score));
    g.bench_function("exhaustive_per_candidate", |bench| {
        bench.iter(|| per_candidate(black_box(&grid), black_box(&s), &initial))
    });
    g.bench_function("branch_and_bound", |bench| {
        bench.iter(|| {
            bnb.match_scan(black_box(&target), black_box(&s), &initial)
                .unwrap()
        })
    });
    g.bench_function("branch_and_bound_pruned_below_min_score", |bench| {
        bench.iter(|| {
            pruned
                .match_scan(black_box(&target), black_box(&s), &initial)
                .unwrap()
        })
    });
    g.bench_function("pyramid_build", |bench| {
        bench.iter(|| BranchAndBoundTarget::new(black_box(grid.clone()), DEFAULT_DEPTH).unwrap())
    });
    g.finish();
    // The frontend's search: a small window around a good prediction.
    let frontend = CorrelativeMatcher {
        options: CorrelativeOptions {
            window: SearchWindow {
                linear: 0.15,
                angular: 10f64.to_radians(),
            },
            min_score: 0.5,
        },
    };
    let near = Pose2::new(
        truth.x + 0.06,
        truth.y - 0.04,
        truth.theta + 3f64.to_radians(),
    );
    let mut g = c.benchmark_group("search_0.15m_10deg_5cm");
    g.sample_size(20);
    g.bench_function("correlative", |bench| {
        bench.iter(|| {
            frontend
                .match_scan(black_box(&grid), black_box(&s), &near)
                .unwrap()
        })
    });
    g.finish();
}

fn icp(c: &mut Criterion) {
    let world = testing::room();
    let target_points = scan(&world, &Pose2::IDENTITY, 720, 20.0);
    let s = scan(&world, &Pose2::new(0.1, -0.1, 3f64.to_radians()), 720, 20.0);
    let target = IcpTarget::new(&target_points, DEFAULT_NEIGHBOURS).unwrap();
    let mut g = c.benchmark_group("icp_720_beams");
    for metric in [IcpMetric::PointToLine, IcpMetric::PointToPoint] {
        let m = Icp {
            options: IcpOptions {
                metric,
                ..Default::default()
            },
        };
        let r = m.match_scan(&target, &s, &Pose2::IDENTITY).unwrap();
        eprintln!("{metric:?}: {} iterations, pose {:?}", r.iterations, r.pose);
        g.bench_function(format!("{metric:?}"), |bench| {
            bench.iter(|| {
                m.match_scan(&target, black_box(&s), &Pose2::IDENTITY)
                    .unwrap()
            })
        });
    }
    g.bench_function("target_build", |bench| {
        bench.iter(|| IcpTarget::new(black_box(&target_points), DEFAULT_NEIGHBOURS).unwrap())
    });
    g.finish();
}

criterion_group!(benches, searches, icp);
criterion_main!(benches);
