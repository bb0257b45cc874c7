//! A stop request (`interrupt::request`) makes long work return `Error::Interrupted`.
//!
//! The request is process-wide, so these tests live in their own test binary (their
//! own process: the unit tests' searches never see it) and take turns through `LOCK`,
//! each clearing the request before it lets go.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use lidarslam_core::grid::probability::{ProbabilityGrid, ProbabilityOptions};
use lidarslam_core::grid::GridGeometry;
use lidarslam_core::interrupt;
use lidarslam_core::matching::search::SearchWindow;
use lidarslam_core::matching::ScanMatcher;
use lidarslam_core::pose_graph::{Edge, Optimizer, OptimizerOptions, PoseGraph};
use lidarslam_core::{Error, Pose2};

static LOCK: Mutex<()> = Mutex::new(());

fn turn() -> std::sync::MutexGuard<'static, ()> {
    let guard = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    interrupt::clear(); // a test that panicked mid-request leaves it set
    guard
}

/// A scan of `n` points on a circle of `r` metres.
fn circle(n: usize, r: f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / n as f64;
            [r * a.cos(), r * a.sin()]
        })
        .collect()
}

/// A chain of `n` nodes with a loop closure every 10 nodes, started far from its optimum.
fn graph(n: usize) -> PoseGraph {
    let mut g = PoseGraph::new();
    let info = [[100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 1000.0]];
    for i in 0..n {
        g.add_node(Pose2::new(i as f64 * 1.3, (i as f64).sin(), 0.1 * i as f64))
            .unwrap();
    }
    for i in 1..n {
        g.add_edge(Edge::new(i - 1, i, Pose2::new(1.0, 0.0, 0.05), info))
            .unwrap();
    }
    for i in (10..n).step_by(10) {
        g.add_edge(Edge::new(i - 10, i, Pose2::new(0.0, 0.5, 0.0), info))
            .unwrap();
    }
    g
}

#[test]
fn a_requested_stop_interrupts_searches_optimization_and_ray_casting() {
    let _turn = turn();
    let g = GridGeometry::new([-10.0, -10.0], 20.0, 400, 400).unwrap();
    let grid = ProbabilityGrid::new(g, ProbabilityOptions::default()).unwrap();
    let scan = circle(200, 5.0);
    let window = SearchWindow {
        linear: 0.5,
        angular: 0.5,
    };
    let (exhaustive, bnb) = lidarslam_core::testing::matchers(window, 0.5);
    let target =
        lidarslam_core::matching::branch_and_bound::BranchAndBoundTarget::new(grid.clone(), 7)
            .unwrap();
    let mut pg = graph(200);
    let world = lidarslam_core::sim::World::new(vec![[-5.0, -5.0, 5.0, -5.0]], vec![]).unwrap();
    let poses = vec![Pose2::IDENTITY; 100];

    interrupt::request();
    assert!(interrupt::requested());
    let id = Pose2::IDENTITY;
    assert_eq!(
        exhaustive.match_scan(&grid, &scan, &id).unwrap_err(),
        Error::Interrupted
    );
    assert_eq!(
        bnb.match_scan(&target, &scan, &id).unwrap_err(),
        Error::Interrupted
    );
    let mut lm = Optimizer::new(OptimizerOptions::with_iterations(50)).unwrap();
    assert_eq!(lm.optimize(&mut pg).unwrap_err(), Error::Interrupted);
    assert_eq!(
        lidarslam_core::sim::scan_many(&world, &poses, &[0.0, 1.0], 10.0).unwrap_err(),
        Error::Interrupted
    );
    interrupt::clear();

    // Cleared, the same work runs.
    assert!(exhaustive.match_scan(&grid, &scan, &id).is_ok());
    assert!(bnb.match_scan(&target, &scan, &id).is_ok());
    assert!(lm.optimize(&mut pg).is_ok());
}

#[test]
fn a_stop_requested_from_another_thread_ends_a_long_search_promptly() {
    let _turn = turn();
    // 6561 translations x 1131 angles x 2000 points: 1.5e10 lookups, many seconds
    // uninterrupted; an angle is a few milliseconds.
    let g = GridGeometry::new([-10.0, -10.0], 20.0, 400, 400).unwrap();
    let grid = ProbabilityGrid::new(g, ProbabilityOptions::default()).unwrap();
    let scan = circle(2000, 9.0);
    let window = SearchWindow {
        linear: 2.0,
        angular: std::f64::consts::PI,
    };
    let (exhaustive, _) = lidarslam_core::testing::matchers(window, 0.5);
    let requester = std::thread::spawn(|| {
        std::thread::sleep(Duration::from_millis(200));
        let t = Instant::now();
        interrupt::request();
        t
    });
    let r = exhaustive.match_scan(&grid, &scan, &Pose2::IDENTITY);
    let done = Instant::now();
    let requested = requester.join().unwrap();
    interrupt::clear();
    assert_eq!(r.unwrap_err(), Error::Interrupted);
    // Generous for a loaded machine.
    assert!(
        done - requested < Duration::from_secs(5),
        "{:?}",
        done - requested
    );
}
