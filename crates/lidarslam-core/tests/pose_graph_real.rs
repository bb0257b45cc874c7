//! Pose-graph optimization on the public benchmark graphs of `../shared/data/posegraphs`.
//!
//! The data directory is `$LIDARSLAM_DATA`, else `<workspace>/../shared/data`; every test
//! prints a reason and passes when the file is absent.
//!
//! Reference optima (chi2 = sum e^T Omega e with g2o's EDGE_SE2 error, first vertex fixed)
//! come from GTSAM 4.3 Levenberg-Marquardt on the same objective (a CustomFactor with the
//! g2o error, `benchmarks/gtsam_oracle.py`), started from the files' initial values. Each
//! is also reached from a second start (the odometry chain), so they are not artefacts of
//! one initial guess.

mod pose_graph_real {
    use lidarslam_core::pose_graph::{g2o, Edge, Optimizer, OptimizerOptions, PoseGraph};
    use std::path::PathBuf;

    fn data_file(rel: &str) -> Option<PathBuf> {
        let dir = std::env::var_os("LIDARSLAM_DATA")
            .map(PathBuf::from)
            .unwrap_or_else(|| {
                PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
            });
        let path = dir.join("posegraphs").join(rel);
        if path.is_file() {
            Some(path)
        } else {
            println!(
                "skipped: {} not found (set LIDARSLAM_DATA to the shared data directory)",
                path.display()
            );
            None
        }
    }

    fn relative(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    /// Optimizes, with the default options, from the file's poses and from the odometry
    /// chain; both must reach `optimum` in at most `at_most` iterations (GTSAM's count from
    /// the file's poses where it reaches that optimum, else the default cap).
    fn reaches(rel: &str, optimum: f64, tolerance: f64, at_most: usize) {
        let Some(path) = data_file(rel) else { return };
        let file = g2o::read(&path).unwrap();
        let options = OptimizerOptions::default();
        for start in ["file", "chain"] {
            let mut graph = file.graph.clone();
            if start == "chain" {
                graph.initialize_from_edges();
            }
            let report = graph.optimize(&options).unwrap();
            println!(
                "{rel} from {start}: {} nodes, {} edges, chi2 {:.6e} -> {:.12e} in {} iterations ({} accepted), {:.3} s",
                graph.nodes().len(),
                graph.edges().len(),
                report.initial_chi2,
                report.final_chi2,
                report.iterations,
                report.accepted,
                report.seconds
            );
            assert!(report.converged, "{rel} from {start}: {report:?}");
            assert!(
                report.iterations <= at_most,
                "{rel} from {start}: {report:?}"
            );
            assert!((report.final_chi2 - graph.chi2()).abs() <= 1e-12 * optimum);
            // Lower is fine (a better optimum); higher by more than the tolerance is not.
            assert!(
                report.final_chi2 <= optimum * (1.0 + tolerance),
                "{rel} from {start}: chi2 {} vs reference {optimum} (relative {:.2e})",
                report.final_chi2,
                relative(report.final_chi2, optimum)
            );
        }
    }

    #[test]
    fn intel_se_sync() {
        reaches("se-sync/intel.g2o", 45.00469581060358, 1e-8, 100);
    }

    #[test]
    fn m3500_carlone() {
        reaches("carlone/input_M3500_g2o.g2o", 137.9129509360392, 1e-8, 100);
    }

    #[test]
    fn manhattan_edges_only() {
        let Some(path) = data_file("se-sync/manhattan.g2o") else {
            return;
        };
        let file = g2o::read(&path).unwrap();
        assert!(file.initialized_from_edges);
        assert_eq!(
            (file.graph.nodes().len(), file.graph.edges().len()),
            (3500, 5453)
        );
        assert_eq!(file.ids, (0..3500).collect::<Vec<u64>>());
        reaches("se-sync/manhattan.g2o", 3549.036796334186, 1e-8, 100);
    }

    #[test]
    fn mit_se_sync() {
        // GTSAM's Levenberg-Marquardt: 31 iterations. (Ours with Nielsen's damping stalls
        // at chi2 2335.8 after 100; the dogleg growing its radius above rho = 3/4, the
        // textbook's threshold, instead of 1/2: 51.)
        reaches("se-sync/MIT.g2o", 770.6635017902513, 1e-8, 31);
    }

    /// Carlone's INTEL has information entries up to 2.7e12 on pure-rotation edges, which makes
    /// it badly conditioned: GTSAM's LM makes no step from the given guess (and is still at
    /// chi2 2.8e5 after 2000 iterations with an unbounded lambda). Our Marquardt-scaled LM gets
    /// there in ~580 iterations, the dogleg in under 20; GTSAM started from our result finds
    /// no descent (0 iterations), so the reference is our own value, a stationary point
    /// reached from both starts.
    #[test]
    fn intel_carlone_ill_conditioned() {
        reaches("carlone/input_INTEL_g2o.g2o", 215.83023494616, 1e-8, 100);
    }

    #[test]
    fn fr079_toro() {
        reaches("carlone/FR079_P_toro.graph", 37.59911592378, 1e-8, 100);
    }

    #[test]
    fn real_file_round_trips_bitwise() {
        let Some(path) = data_file("se-sync/intel.g2o") else {
            return;
        };
        let file = g2o::read(&path).unwrap();
        let text = g2o::write(&file.graph, Some(&file.ids)).unwrap();
        let back = g2o::parse(&text).unwrap();
        assert_eq!(back.graph, file.graph);
        assert_eq!(back.ids, file.ids);
    }

    #[test]
    fn m3500_is_deterministic() {
        let Some(path) = data_file("carlone/input_M3500_g2o.g2o") else {
            return;
        };
        let file = g2o::read(&path).unwrap();
        let (mut a, mut b) = (file.graph.clone(), file.graph.clone());
        a.optimize(&OptimizerOptions::default()).unwrap();
        b.optimize(&OptimizerOptions::default()).unwrap();
        let bits = |g: &PoseGraph| -> Vec<u64> {
            g.nodes()
                .iter()
                .flat_map(|p| [p.x.to_bits(), p.y.to_bits(), p.theta.to_bits()])
                .collect()
        };
        assert_eq!(bits(&a), bits(&b));
    }

    /// Grows intel.g2o in two halves, re-optimizing after each: the second solve starts warm and
    /// lands on the batch optimum.
    #[test]
    fn intel_incremental_matches_batch() {
        let Some(path) = data_file("se-sync/intel.g2o") else {
            return;
        };
        let full = g2o::read(&path).unwrap().graph;
        let n = full.nodes().len();
        let mut lm = Optimizer::new(OptimizerOptions::default()).unwrap();
        let mut graph = PoseGraph::new();
        let mut next_edge = 0;
        let mut edges: Vec<Edge> = full.edges().to_vec();
        edges.sort_by_key(|e| e.from.max(e.to)); // an edge becomes available with its later node
        for end in [n / 2, n] {
            while graph.nodes().len() < end {
                // New node: the previous one composed with the odometry edge k-1 -> k.
                let k = graph.nodes().len();
                let pose = match full.edges().iter().find(|e| e.from + 1 == k && e.to == k) {
                    Some(e) if k > 0 => graph.nodes()[k - 1].compose(&e.measurement),
                    _ => full.nodes()[k],
                };
                graph.add_node(pose).unwrap();
            }
            while next_edge < edges.len() && edges[next_edge].from.max(edges[next_edge].to) < end {
                graph.add_edge(edges[next_edge]).unwrap();
                next_edge += 1;
            }
            let report = lm.optimize(&mut graph).unwrap();
            println!("intel incremental up to node {end}: {report:?}");
            assert!(report.converged);
        }
        let again = lm.optimize(&mut graph).unwrap();
        assert!(again.reused_symbolic && again.iterations <= 2, "{again:?}");
        assert!(
            relative(graph.chi2(), 45.00469581060358) < 1e-8,
            "{}",
            graph.chi2()
        );
    }
}
