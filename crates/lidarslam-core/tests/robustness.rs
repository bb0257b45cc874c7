//! Property tests of the public entry points on arbitrary values (NaN, infinities,
//! huge, tiny, empty): each returns `Ok` or `Err`, never panics, never hangs. Sizes are
//! kept small so that the suite stays quick.

use lidarslam_core::grid::probability::{ProbabilityGrid, ProbabilityOptions};
use lidarslam_core::grid::GridGeometry;
use lidarslam_core::matching::branch_and_bound::BranchAndBoundTarget;
use lidarslam_core::matching::icp::{Icp, IcpOptions, IcpTarget};
use lidarslam_core::matching::search::SearchWindow;
use lidarslam_core::matching::ScanMatcher;
use lidarslam_core::pipeline::{Slam, SlamOptions};
use lidarslam_core::pose_graph::{g2o, Edge, Optimizer, OptimizerOptions, PoseGraph};
use lidarslam_core::Pose2;
use proptest::prelude::*;

/// Mostly ordinary values, often the ones that break arithmetic.
fn value(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => lo..hi,
        1 => prop::sample::select(vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.0,
            -0.0,
            1e300,
            -1e300,
            1e-300,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            1e9,
        ]),
    ]
}

fn points(max: usize) -> impl Strategy<Value = Vec<[f64; 2]>> {
    prop::collection::vec([value(-20.0, 20.0), value(-20.0, 20.0)], 0..max)
}

/// Finite points: near (a room) or far (huge but finite coordinates).
fn finite_points(max: usize) -> impl Strategy<Value = Vec<[f64; 2]>> {
    prop_oneof![
        prop::collection::vec([-8.0f64..8.0, -8.0f64..8.0], 0..max),
        prop::collection::vec([-1e7f64..1e7, -1e7f64..1e7], 0..max),
    ]
}

fn pose() -> impl Strategy<Value = Pose2> {
    (value(-5.0, 5.0), value(-5.0, 5.0), value(-4.0, 4.0)).prop_map(|(x, y, t)| Pose2::new(x, y, t))
}

fn window() -> impl Strategy<Value = SearchWindow> {
    (value(0.0, 0.4), value(0.0, 0.4))
        .prop_map(|(linear, angular)| SearchWindow { linear, angular })
}

/// A 10 m x 10 m grid at 10 cells per metre with a few walls.
fn grid() -> ProbabilityGrid {
    let g = GridGeometry::new([-5.0, -5.0], 10.0, 100, 100).unwrap();
    let mut grid = ProbabilityGrid::new(g, ProbabilityOptions::default()).unwrap();
    let wall: Vec<[f64; 2]> = (0..80).map(|i| [-4.0 + 0.1 * i as f64, 3.0]).collect();
    grid.insert_points(&Pose2::IDENTITY, &wall).unwrap();
    grid
}

/// `cases` cases from a fixed seed, so that every run tries the same inputs (the
/// project's tests are exact and seeded; `PROPTEST_RNG_SEED` is ignored, to explore other
/// seeds change SEED here), with no failure files written into the source tree.
fn seeded(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: proptest::test_runner::RngSeed::Fixed(SEED),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

const SEED: u64 = 19;

proptest! {
    #![proptest_config(seeded(128))]

    #[test]
    fn searches_never_panic(scan in prop_oneof![points(24), prop::collection::vec([-30.0f64..30.0, -30.0f64..30.0], 0..24)], initial in pose(), window in window(), min_score in value(0.0, 1.0)) {
        let grid = grid();
        let (exhaustive, bnb) = lidarslam_core::testing::matchers(window, min_score);
        let _ = exhaustive.match_scan(&grid, &scan, &initial);
        let target = BranchAndBoundTarget::new(grid, 4).unwrap();
        let _ = bnb.match_scan(&target, &scan, &initial);
    }

    #[test]
    fn point_to_line_icp_never_panics(target in prop_oneof![points(40), finite_points(40)], scan in prop_oneof![points(24), finite_points(24)], initial in pose(), neighbours in 0usize..8) {
        if let Ok(t) = IcpTarget::new(&target, neighbours) {
            let icp = Icp { options: IcpOptions { max_iterations: 20, ..IcpOptions::default() } };
            let _ = icp.match_scan(&t, &scan, &initial);
            let _ = icp.match_with_prior(&t, &scan, &initial, &initial);
        }
    }

    #[test]
    fn the_optimizer_never_panics(
        nodes in prop::collection::vec(pose(), 0..8),
        edges in prop::collection::vec((0usize..9, 0usize..9, pose(), value(-1.0, 1e3)), 0..12),
    ) {
        let mut g = PoseGraph::new();
        for p in nodes {
            let _ = g.add_node(p);
        }
        for (i, j, m, w) in edges {
            let info = [[w, 0.0, 0.0], [0.0, w, 0.0], [0.0, 0.0, w]];
            let _ = g.add_edge(Edge::new(i, j, m, info));
        }
        let mut lm = Optimizer::new(OptimizerOptions::with_iterations(20)).unwrap();
        let _ = lm.optimize(&mut g);
    }

    #[test]
    fn the_g2o_parser_never_panics_on_text(lines in prop::collection::vec(
        (prop::sample::select(vec!["VERTEX_SE2", "EDGE_SE2", "VERTEX2", "EDGE2", "FIX", "FOO", "#", "VERTEX_SE3:QUAT", ""]),
         prop::collection::vec(prop_oneof![
             (0u64..6).prop_map(|v| v.to_string()),
             value(-10.0, 10.0).prop_map(|v| v.to_string()),
             Just("-1".to_string()), Just("x".to_string()), Just("18446744073709551616".to_string()),
         ], 0..13)),
        0..12,
    )) {
        let text: String = lines.iter().map(|(tag, f)| format!("{tag} {}\n", f.join(" "))).collect();
        if let Ok(mut g) = g2o::parse(&text) {
            let mut lm = Optimizer::new(OptimizerOptions::with_iterations(10)).unwrap();
            let _ = lm.optimize(&mut g.graph);
            let _ = g2o::write(&g.graph, Some(&g.ids));
        }
        let _ = g2o::parse_strict(&text);
    }

    #[test]
    fn the_g2o_parser_never_panics_on_bytes(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let _ = g2o::parse(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn the_options_loader_never_panics(entries in prop::collection::vec((
        // Public keys, and two internal ones (refused, whatever their value).
        prop::sample::select(vec![
            "max_range_m", "frontend.window_m", "frontend.window_deg", "frontend.wide_window_m",
            "frontend.wide_window_deg", "frontend.min_rotation_deg", "frontend.max_interval_s",
            "frontend.scans_per_submap", "frontend.submap.cell_m", "frontend.submap.grid_range_m",
            "loop_closure.every", "loop_closure.max_distance_m", "loop_closure.global.every",
            "loop_closure.global.places", "pose_graph.tracking_sigma_deg",
            "pose_graph.inject_scale", "frontend.prediction", "frontend.submap.margin_m",
            "frontend.icp.max_iterations",
        ]),
        prop_oneof![
            value(-1e3, 1e3).prop_map(toml::Value::Float),
            any::<i64>().prop_map(toml::Value::Integer),
            any::<bool>().prop_map(toml::Value::Boolean),
            "[a-z_]{0,8}".prop_map(toml::Value::String),
        ],
    ), 0..6)) {
        let mut table = toml::Table::new();
        for (path, v) in entries {
            let keys: Vec<&str> = path.split('.').collect();
            let mut t = &mut table;
            for k in &keys[..keys.len() - 1] {
                let entry = t.entry(k.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
                match entry {
                    toml::Value::Table(inner) => t = inner,
                    _ => return Ok(()),
                }
            }
            t.insert(keys[keys.len() - 1].to_string(), v);
        }
        if let Ok(o) = lidarslam_core::options::from_toml_table::<SlamOptions>(&table, "slam") {
            prop_assert!(Slam::new(o).is_ok());
        }
    }
}

proptest! {
    #![proptest_config(seeded(32))]

    #[test]
    fn the_slam_never_panics(scans in prop::collection::vec(
        (value(0.0, 100.0), prop_oneof![points(40), finite_points(200)]),
        0..6,
    )) {
        let mut slam = Slam::new(SlamOptions::default()).unwrap();
        for (stamp, scan) in scans {
            let _ = slam.add_scan(stamp, &scan);
        }
        let _ = slam.finish();
        let _ = slam.trajectory();
    }
}

/// Found by `the_slam_never_panics`: a log whose first scan is empty (a lidar warming
/// up) panicked on the next scan, which had no submap to be matched against.
#[test]
fn a_log_that_starts_with_empty_scans_is_tracked() {
    let mut slam = Slam::new(SlamOptions::default()).unwrap();
    let wall: Vec<[f64; 2]> = (0..200)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 200.0;
            [4.0 * a.cos() + 0.5 * (3.0 * a).cos(), 3.0 * a.sin()]
        })
        .collect();
    slam.add_scan(0.0, &[]).unwrap();
    slam.add_scan(0.1, &[]).unwrap();
    for k in 0..5 {
        let moved: Vec<[f64; 2]> = wall
            .iter()
            .map(|p| [p[0] - 0.02 * k as f64, p[1]])
            .collect();
        slam.add_scan(0.2 + 0.1 * k as f64, &moved).unwrap();
    }
    slam.finish().unwrap();
    let t = slam.trajectory();
    assert_eq!(t.len(), 7);
    assert!((t[6].1.x - 0.08).abs() < 0.02, "{:?}", t[6].1);
}
