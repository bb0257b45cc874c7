//! Tests of the edge model and the optimizer on graphs with independently known optima.

#![allow(clippy::needless_range_loop)] // matrix code indexes by row and column

use super::*;
use crate::geometry::wrap_angle;
use crate::testing::Rng;
use std::f64::consts::PI;

/// A random pose within `±t` metres on each axis, any heading.
fn random_pose(rng: &mut Rng, t: f64) -> Pose2 {
    Pose2::new(rng.uniform(-t, t), rng.uniform(-t, t), rng.uniform(-PI, PI))
}

const INFO: Mat3 = [[100.0, 5.0, -2.0], [5.0, 80.0, 3.0], [-2.0, 3.0, 400.0]];

#[test]
fn jacobians_match_numerical_differentiation() {
    let mut rng = Rng(7);
    let h = 1e-6;
    for _ in 0..200 {
        let (xi, xj, z) = (
            random_pose(&mut rng, 10.0),
            random_pose(&mut rng, 10.0),
            random_pose(&mut rng, 3.0),
        );
        let (a, b) = edge_jacobians(&xi, &xj, &z);
        for (which, jac) in [(0, a), (1, b)] {
            for c in 0..3 {
                let shifted = |s: f64| {
                    let mut p = [xi, xj];
                    let q = &mut p[which];
                    match c {
                        0 => q.x += s,
                        1 => q.y += s,
                        _ => q.theta += s,
                    }
                    edge_error(&p[0], &p[1], &z)
                };
                let (ep, em) = (shifted(h), shifted(-h));
                for r in 0..3 {
                    let d = if r == 2 {
                        wrap_angle(ep[r] - em[r])
                    } else {
                        ep[r] - em[r]
                    };
                    let numeric = d / (2.0 * h);
                    assert!(
                        (numeric - jac[r][c]).abs() < 1e-6,
                        "d e{r} / d x{which}{c}: {numeric} vs {}",
                        jac[r][c]
                    );
                }
            }
        }
    }
}

#[test]
fn edge_error_is_t2v_of_the_composition() {
    let mut rng = Rng(11);
    for _ in 0..100 {
        let (xi, xj, z) = (
            random_pose(&mut rng, 10.0),
            random_pose(&mut rng, 10.0),
            random_pose(&mut rng, 3.0),
        );
        let d = z.inverse().compose(&xi.inverse().compose(&xj));
        let e = edge_error(&xi, &xj, &z);
        assert!((e[0] - d.x).abs() < 1e-9 && (e[1] - d.y).abs() < 1e-9);
        assert!(wrap_angle(e[2] - d.theta).abs() < 1e-12 && e[2] >= -PI && e[2] < PI);
    }
}

#[test]
fn robust_kernels() {
    let huber = Robust::Huber(2.0);
    assert_eq!(huber.rho(3.0), 3.0);
    assert!((huber.rho(16.0) - (2.0 * 2.0 * 4.0 - 4.0)).abs() < 1e-12);
    assert_eq!(huber.weight(16.0), 0.5);
    let cauchy = Robust::Cauchy(1.0);
    assert!((cauchy.rho(1.0) - 2f64.ln()).abs() < 1e-15);
    assert_eq!(cauchy.weight(1.0), 0.5);
    // rho' is the derivative of rho.
    for k in [Robust::None, huber, cauchy] {
        for s in [0.5, 3.0, 10.0, 100.0] {
            let d = (k.rho(s + 1e-6) - k.rho(s - 1e-6)) / 2e-6;
            assert!((d - k.weight(s)).abs() < 1e-6);
        }
    }
    let mut g = PoseGraph::new();
    assert!(g.set_kernel_all(Robust::Cauchy(0.0)).is_err());
    assert!(g.set_kernel_all(Robust::Huber(f64::NAN)).is_err());
}

#[test]
fn graph_rejects_bad_edges() {
    let mut g = PoseGraph::new();
    g.add_node(Pose2::IDENTITY).unwrap();
    g.add_node(Pose2::new(1.0, 0.0, 0.0)).unwrap();
    assert!(g.add_node(Pose2::new(f64::NAN, 0.0, 0.0)).is_err());
    let m = Pose2::new(1.0, 0.0, 0.0);
    assert!(g.add_edge(Edge::new(0, 2, m, INFO)).is_err());
    assert!(g
        .add_edge(Edge::new(0, 1, Pose2::new(f64::INFINITY, 0.0, 0.0), INFO))
        .is_err());
    let mut asym = INFO;
    asym[0][1] = 1.0;
    assert!(g.add_edge(Edge::new(0, 1, m, asym)).is_err());
    assert!(g
        .add_edge(Edge::new(
            0,
            1,
            m,
            [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
        ))
        .is_err());
    assert!(g
        .add_edge(Edge::new(0, 1, m, INFO).with_kernel(Robust::Huber(-1.0)))
        .is_err());
    assert!(g.set_fixed(5, true).is_err());
    assert_eq!(g.add_edge(Edge::new(0, 1, m, INFO)).unwrap(), 0);
    assert!(g.chi2() < 1e-30);
    g.nodes_mut()[1].y = f64::NAN;
    assert!(matches!(
        g.optimize(&OptimizerOptions::default()),
        Err(Error::NonFinite { .. })
    ));
}

/// The square 0 -> 1 -> 2 -> 3 -> 0 of side 1 (turning left at each corner) plus a diagonal.
fn square_truth() -> Vec<Pose2> {
    vec![
        Pose2::new(0.0, 0.0, 0.0),
        Pose2::new(1.0, 0.0, PI / 2.0),
        Pose2::new(1.0, 1.0, -PI),
        Pose2::new(0.0, 1.0, -PI / 2.0),
    ]
}

fn graph_from(truth: &[Pose2], pairs: &[(usize, usize)], init: &[Pose2]) -> PoseGraph {
    let mut g = PoseGraph::new();
    for p in init {
        g.add_node(*p).unwrap();
    }
    for &(i, j) in pairs {
        g.add_edge(Edge::new(i, j, truth[i].between(&truth[j]), INFO))
            .unwrap();
    }
    g
}

const SQUARE_EDGES: [(usize, usize); 5] = [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)];

const BOTH_METHODS_BOTH_SCALINGS: [(Method, Damping); 4] = [
    (Method::Dogleg, Damping::Diagonal),
    (Method::Dogleg, Damping::Identity),
    (Method::LevenbergMarquardt, Damping::Diagonal),
    (Method::LevenbergMarquardt, Damping::Identity),
];

#[test]
fn consistent_square_reaches_zero_chi2_at_the_truth() {
    let truth = square_truth();
    let init = [
        truth[0],
        Pose2::new(1.3, -0.2, 1.2),
        Pose2::new(0.7, 1.4, 2.8),
        Pose2::new(-0.3, 0.8, -1.2),
    ];
    for (method, damping) in BOTH_METHODS_BOTH_SCALINGS {
        let mut g = graph_from(&truth, &SQUARE_EDGES, &init);
        let report = g
            .optimize(&OptimizerOptions {
                method,
                damping,
                ..OptimizerOptions::default()
            })
            .unwrap();
        assert!(report.converged, "{report:?}");
        assert!(report.initial_chi2 > 100.0);
        assert!(report.final_chi2 < 1e-16, "{report:?}");
        for (p, t) in g.nodes().iter().zip(&truth) {
            assert!(
                (p.x - t.x).abs() < 1e-9
                    && (p.y - t.y).abs() < 1e-9
                    && wrap_angle(p.theta - t.theta).abs() < 1e-9
            );
        }
    }
}

/// Cholesky factor `U` with `m = U^T U`, to whiten residuals.
fn upper_cholesky(m: &Mat3) -> Mat3 {
    let mut u = [[0.0; 3]; 3];
    for i in 0..3 {
        let s: f64 = (0..i).map(|k| u[k][i] * u[k][i]).sum();
        u[i][i] = (m[i][i] - s).sqrt();
        for j in i + 1..3 {
            let s: f64 = (0..i).map(|k| u[k][i] * u[k][j]).sum();
            u[i][j] = (m[i][j] - s) / u[i][i];
        }
    }
    u
}

/// A dense Gauss-Newton with numerical Jacobians of the whitened residuals: independent of
/// the analytic Jacobians and of the sparse machinery. Returns the optimized poses.
fn dense_gauss_newton(g: &PoseGraph, iterations: usize) -> Vec<Pose2> {
    let free: Vec<usize> = (0..g.nodes().len()).filter(|&i| !g.is_fixed(i)).collect();
    let n = 3 * free.len();
    let mut x = g.nodes().to_vec();
    let whitened = |x: &[Pose2]| -> Vec<f64> {
        g.edges()
            .iter()
            .flat_map(|e| {
                let r = edge_error(&x[e.from], &x[e.to], &e.measurement);
                let u = upper_cholesky(&e.information);
                [0, 1, 2].map(|i| (i..3).map(|j| u[i][j] * r[j]).sum::<f64>())
            })
            .collect()
    };
    for _ in 0..iterations {
        let r0 = whitened(&x);
        let mut jac = vec![vec![0.0; n]; r0.len()];
        for col in 0..n {
            let (node, k) = (free[col / 3], col % 3);
            let eval = |s: f64| {
                let mut y = x.clone();
                match k {
                    0 => y[node].x += s,
                    1 => y[node].y += s,
                    _ => y[node].theta += s,
                }
                whitened(&y)
            };
            let (rp, rm) = (eval(1e-6), eval(-1e-6));
            // (The residuals stay far from the angle wrap here, so plain differences are fine.)
            for r in 0..r0.len() {
                jac[r][col] = (rp[r] - rm[r]) / 2e-6;
            }
        }
        // Normal equations, then Gaussian elimination with partial pivoting.
        let mut a = vec![vec![0.0; n + 1]; n];
        for (r, row) in jac.iter().enumerate() {
            for i in 0..n {
                for j in 0..n {
                    a[i][j] += row[i] * row[j];
                }
                a[i][n] -= row[i] * r0[r];
            }
        }
        for c in 0..n {
            let p = (c..n)
                .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
                .unwrap();
            a.swap(c, p);
            for r in c + 1..n {
                let f = a[r][c] / a[c][c];
                for k in c..=n {
                    a[r][k] -= f * a[c][k];
                }
            }
        }
        let mut d = vec![0.0; n];
        for c in (0..n).rev() {
            d[c] = (a[c][n] - (c + 1..n).map(|k| a[c][k] * d[k]).sum::<f64>()) / a[c][c];
        }
        for (col, &node) in free.iter().enumerate() {
            let p = &mut x[node];
            *p = Pose2::new(
                p.x + d[3 * col],
                p.y + d[3 * col + 1],
                wrap_angle(p.theta + d[3 * col + 2]),
            );
        }
    }
    x
}

fn chi2_at(g: &PoseGraph, x: &[Pose2]) -> f64 {
    let mut h = g.clone();
    h.nodes_mut().copy_from_slice(x);
    h.chi2()
}

/// A noisy ring of `n` nodes with loop closures every `loop_every` nodes.
fn noisy_ring(n: usize, loop_every: usize, noise: f64, seed: u64) -> (PoseGraph, Vec<Pose2>) {
    let mut rng = Rng(seed);
    let truth: Vec<Pose2> = (0..n)
        .map(|k| {
            let a = 2.0 * PI * k as f64 / n as f64;
            Pose2::new(5.0 * a.cos(), 5.0 * a.sin(), wrap_angle(a + PI / 2.0))
        })
        .collect();
    let mut g = PoseGraph::new();
    g.add_node(truth[0]).unwrap(); // fixed: the optimum of a consistent graph is the truth
    for t in &truth[1..] {
        g.add_node(Pose2::new(
            t.x + rng.uniform(-0.3, 0.3),
            t.y + rng.uniform(-0.3, 0.3),
            t.theta + rng.uniform(-0.2, 0.2),
        ))
        .unwrap();
    }
    let mut pairs: Vec<(usize, usize)> = (0..n).map(|k| (k, (k + 1) % n)).collect();
    pairs.extend((0..n).step_by(loop_every).map(|k| (k, (k + n / 2) % n)));
    for (i, j) in pairs {
        let z = truth[i].between(&truth[j]);
        let z = Pose2::new(
            z.x + rng.uniform(-noise, noise),
            z.y + rng.uniform(-noise, noise),
            z.theta + rng.uniform(-noise, noise),
        );
        g.add_edge(Edge::new(i, j, z, INFO)).unwrap();
    }
    (g, truth)
}

#[test]
fn inconsistent_graph_matches_dense_gauss_newton() {
    let graphs = [(1, noisy_ring(12, 3, 0.05, 1).0), (2, graph_noisy_square())];
    for ((seed, g0), (method, damping)) in graphs
        .iter()
        .flat_map(|c| BOTH_METHODS_BOTH_SCALINGS.map(|m| (c, m)))
    {
        let mut g = g0.clone();
        let report = g
            .optimize(&OptimizerOptions {
                method,
                damping,
                ..OptimizerOptions::default()
            })
            .unwrap();
        assert!(report.converged, "seed {seed}: {report:?}");
        assert!(report.final_chi2 > 1e-3, "the graph should be inconsistent");
        // Gradient of chi2, numerically, at the solution: ~0 relative to its scale.
        let x = g.nodes().to_vec();
        let mut worst = 0.0f64;
        for i in (0..x.len()).filter(|&i| !g.is_fixed(i)) {
            for k in 0..3 {
                let at = |s: f64| {
                    let mut y = x.clone();
                    match k {
                        0 => y[i].x += s,
                        1 => y[i].y += s,
                        _ => y[i].theta += s,
                    }
                    chi2_at(&g, &y)
                };
                worst = worst.max(((at(1e-6) - at(-1e-6)) / 2e-6).abs());
            }
        }
        assert!(worst < 1e-4, "seed {seed}: gradient {worst}");
        let reference = dense_gauss_newton(g0, 30);
        let chi2_ref = chi2_at(g0, &reference);
        assert!(
            (report.final_chi2 - chi2_ref).abs() <= 1e-9 * chi2_ref,
            "{} vs {chi2_ref}",
            report.final_chi2
        );
        for (p, q) in x.iter().zip(&reference) {
            assert!(
                (p.x - q.x).abs() < 1e-7
                    && (p.y - q.y).abs() < 1e-7
                    && wrap_angle(p.theta - q.theta).abs() < 1e-7
            );
        }
    }
}

fn graph_noisy_square() -> PoseGraph {
    let truth = square_truth();
    let mut g = graph_from(&truth, &SQUARE_EDGES, &truth);
    // Perturb two measurements so no pose set satisfies all edges.
    let e = &mut g.edges[3];
    e.measurement.x += 0.1;
    e.measurement.theta += 0.05;
    g.edges[4].measurement.y -= 0.07;
    g
}

#[test]
fn robust_kernel_down_weights_a_wrong_loop_closure() {
    let (clean, truth) = noisy_ring(16, 4, 0.0, 3);
    let n_ring = 16;
    let mut with_outlier = clean.clone();
    let outlier = with_outlier
        .add_edge(Edge::new(2, 9, Pose2::new(4.0, -3.0, 2.0), INFO))
        .unwrap();
    let error_to_truth = |g: &PoseGraph| {
        g.nodes()
            .iter()
            .zip(&truth)
            .fold(0.0f64, |m, (p, t)| m.max((p.x - t.x).hypot(p.y - t.y)))
    };
    let opts = OptimizerOptions {
        max_iterations: 300,
        ..OptimizerOptions::default()
    };
    let mut plain = with_outlier.clone();
    plain.optimize(&opts).unwrap();
    // Without a kernel the outlier drags the poses by metres.
    let e_plain = error_to_truth(&plain);
    assert!(e_plain > 1.0, "{e_plain}");

    // Cauchy on every edge: the optimum stays by the clean graph's optimum (the truth).
    let mut cauchy = with_outlier.clone();
    cauchy.set_kernel_all(Robust::Cauchy(1.0)).unwrap();
    let report = cauchy.optimize(&opts).unwrap();
    assert!(report.converged && report.final_cost < report.initial_cost);
    assert!(
        error_to_truth(&cauchy) < 0.01,
        "Cauchy: {} (plain {e_plain})",
        error_to_truth(&cauchy)
    );

    // Huber on the loop closures only (odometry edges unrobustified, the usual practice): its
    // influence is bounded but not zero, so a small pull remains (0.18 m here).
    let mut huber = with_outlier.clone();
    for k in n_ring..=outlier {
        huber.set_kernel(k, Robust::Huber(1.0)).unwrap();
    }
    let report = huber.optimize(&opts).unwrap();
    assert!(report.converged);
    assert!(
        error_to_truth(&huber) < 0.1 * e_plain,
        "Huber: {} (plain {e_plain})",
        error_to_truth(&huber)
    );
}

#[test]
fn optimization_is_deterministic_and_cache_reuse_changes_nothing() {
    let (g0, _) = noisy_ring(60, 5, 0.05, 9);
    let bits = |g: &PoseGraph| -> Vec<u64> {
        g.nodes()
            .iter()
            .flat_map(|p| [p.x.to_bits(), p.y.to_bits(), p.theta.to_bits()])
            .collect()
    };
    let (mut a, mut b) = (g0.clone(), g0.clone());
    let ra = a.optimize(&OptimizerOptions::default()).unwrap();
    let rb = b.optimize(&OptimizerOptions::default()).unwrap();
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(ra.final_chi2.to_bits(), rb.final_chi2.to_bits());
    assert_eq!(ra.iterations, rb.iterations);

    // Same structure: the cached symbolic factorization is reused, with identical results.
    let mut lm = Optimizer::new(OptimizerOptions::default()).unwrap();
    let mut c = g0.clone();
    assert!(!lm.optimize(&mut c).unwrap().reused_symbolic);
    let mut d = g0.clone();
    let rd = lm.optimize(&mut d).unwrap();
    assert!(rd.reused_symbolic);
    assert_eq!(bits(&d), bits(&a));

    // Adding an edge changes the structure: rebuilt; re-running is a warm start.
    d.add_edge(Edge::new(3, 40, Pose2::new(0.5, 0.2, 0.1), INFO))
        .unwrap();
    let re = lm.optimize(&mut d).unwrap();
    assert!(!re.reused_symbolic && re.converged);
    let rf = lm.optimize(&mut d).unwrap();
    assert!(rf.reused_symbolic && rf.iterations <= 2, "{rf:?}");
}

#[test]
fn degenerate_graphs_do_not_fail() {
    let opts = OptimizerOptions::default();
    let mut empty = PoseGraph::new();
    let r = empty.optimize(&opts).unwrap();
    assert_eq!((r.iterations, r.final_chi2), (0, 0.0));

    // All fixed; a free node with no edge; a self-loop; no fixed node at all.
    let truth = square_truth();
    let mut g = graph_from(&truth, &SQUARE_EDGES, &truth);
    for i in 0..4 {
        g.set_fixed(i, true).unwrap();
    }
    let r = g.optimize(&opts).unwrap();
    assert_eq!(r.termination, Termination::NothingToOptimize);

    let init = [
        truth[0],
        Pose2::new(1.2, 0.1, 1.4),
        Pose2::new(0.9, 1.1, 3.0),
        Pose2::new(0.1, 0.9, -1.4),
    ];
    let mut g = graph_from(&truth, &SQUARE_EDGES, &init);
    g.add_node(Pose2::new(7.0, 7.0, 0.0)).unwrap();
    g.add_edge(Edge::new(2, 2, Pose2::new(0.1, 0.0, 0.0), INFO))
        .unwrap();
    let r = g.optimize(&opts).unwrap();
    assert!(r.converged, "{r:?}");
    assert_eq!(g.nodes()[4], Pose2::new(7.0, 7.0, 0.0));
    let self_loop = quadratic_form(
        &INFO,
        &edge_error(&g.nodes()[2], &g.nodes()[2], &Pose2::new(0.1, 0.0, 0.0)),
    );
    assert!((r.final_chi2 - self_loop).abs() < 1e-9);

    let mut free = graph_from(&truth, &SQUARE_EDGES, &init);
    free.clear_fixed();
    let r = free.optimize(&opts).unwrap();
    assert!(r.final_chi2 < 1e-12, "{r:?}");

    assert!(Optimizer::new(OptimizerOptions { tau: 0.0, ..opts }).is_err());
    assert!(Optimizer::new(OptimizerOptions {
        relative_cost_tolerance: f64::NAN,
        ..opts
    })
    .is_err());
}

#[test]
fn initialize_from_edges_satisfies_a_tree() {
    let (mut g, truth) = noisy_ring(10, 100, 0.0, 5); // 10 ring edges + 1 loop closure
    g.initialize_from_edges();
    // The chain satisfies its edges exactly; with noise-free measurements the last ring edge
    // and the loop closure are satisfied too, and node 0 (fixed) kept its pose.
    assert!(g.chi2() < 1e-18, "{}", g.chi2());
    assert_eq!(g.nodes()[0], truth[0]);
    g.clear_fixed();
    g.initialize_from_edges();
    assert_eq!(g.nodes()[0], Pose2::IDENTITY);
}

#[test]
fn remove_edges_where_sees_the_mahalanobis_error() {
    let mut g = PoseGraph::new();
    for x in [0.0, 1.0, 2.0] {
        g.add_node(Pose2::new(x, 0.0, 0.0)).unwrap();
    }
    let info = [[100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 100.0]];
    g.add_edge(Edge::new(0, 1, Pose2::new(1.0, 0.0, 0.0), info))
        .unwrap(); // exact
    g.add_edge(Edge::new(1, 2, Pose2::new(1.0, 0.2, 0.0), info))
        .unwrap(); // 0.2 m off: d2 = 4
    g.add_edge(Edge::new(0, 2, Pose2::new(2.0, 0.0, 0.1), info))
        .unwrap(); // 0.1 rad off: d2 = 1
    let mut seen = Vec::new();
    let removed = g.remove_edges_where(|e, d2| {
        seen.push((e.from, e.to, d2));
        d2 > 2.0
    });
    assert_eq!(removed, 1);
    assert_eq!(
        g.edges().iter().map(|e| (e.from, e.to)).collect::<Vec<_>>(),
        vec![(0, 1), (0, 2)]
    );
    assert!(
        (seen[0].2).abs() < 1e-12
            && (seen[1].2 - 4.0).abs() < 1e-9
            && (seen[2].2 - 1.0).abs() < 1e-9,
        "{seen:?}"
    );
}
