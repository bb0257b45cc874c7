//! Tests of the ICP target (its lines, scan-ordered or on a tree, extended) and of the
//! kept correspondences.

use super::nearest::{self, Fan, KdTree2};
use super::tests::{icp, jitter, random_cases};
use super::*;
use crate::testing::{room, scan, Rng};

#[test]
fn kept_correspondences_equal_fresh_searches() {
    // Random walks of a scan point over each point set, in steps from 0.1 mm to 20 cm,
    // every 7th step snapped to a 5 cm grid (exact ties on the grid case): at every step
    // the kept correspondence is what a fresh search bounded by max_d finds.
    // Over k-d trees and fans (scans in sensor order).
    fn walks<T: Nearest>(nn: &T, rng: &mut Rng, counts: &mut (usize, usize)) {
        for max_d in [0.05, 0.3, 1.0] {
            for _ in 0..10 {
                let mut c = Correspondence::UNKNOWN;
                let mut q = [rng.uniform(-5.0, 5.0), rng.uniform(-3.0, 3.0)];
                for step in 0..60 {
                    let scale = 10f64.powf(rng.uniform(-4.0, -0.7));
                    q = [q[0] + scale * rng.gaussian(), q[1] + scale * rng.gaussian()];
                    if step % 7 == 6 {
                        q = [(q[0] / 0.05).round() * 0.05, (q[1] / 0.05).round() * 0.05];
                    }
                    let before = c.q;
                    let hint = (rng.next() * nn.points().len() as f64) as usize;
                    let got = c.nearest(nn, q, max_d, max_d * max_d, 2.0 * max_d, hint);
                    if c.q == before {
                        counts.1 += 1
                    } else {
                        counts.0 += 1
                    }
                    let [fresh] = nn.nearest_n::<1>(q, max_d * max_d, 0);
                    assert_eq!(
                        got,
                        fresh.is_some().then_some(fresh.slot as usize),
                        "q = {q:?}, max_d = {max_d}"
                    );
                }
            }
        }
    }
    let mut rng = Rng(80);
    let (mut trees, mut fans) = ((0, 0), (0, 0));
    for points in nearest::tests::point_sets()
        .into_iter()
        .chain(nearest::tests::fans())
    {
        walks(&KdTree2::new(&points), &mut rng, &mut trees);
        if let Some(fan) = Fan::new(&points) {
            walks(&fan, &mut rng, &mut fans);
        }
    }
    for (searched, kept) in [trees, fans] {
        assert!(
            kept > 1000 && searched > 1000,
            "kept {kept}, searched {searched}: both paths tested"
        );
    }
}

/// A target extended by new points (some among the old ones' order, some after) has
/// the lines, to the bit, of one built afresh: random points, points on a 5 cm
/// lattice (many exactly equal distances), and far sparse ones, several rounds.
#[test]
fn extended_targets_equal_fresh_ones() {
    let mut rng = Rng(12);
    for case in 0..6 {
        let point = |rng: &mut Rng| {
            let p = [rng.uniform(-4.0, 4.0), rng.uniform(-3.0, 3.0)];
            match case % 3 {
                0 => p,
                1 => [(p[0] / 0.05).round() * 0.05, (p[1] / 0.05).round() * 0.05],
                _ => [p[0] * 8.0, p[1] * 8.0],
            }
        };
        let neighbours = [5, 3, 9][case % 3];
        let (mut near, mut far): (Vec<[f64; 2]>, Vec<[f64; 2]>) = (
            (0..300).map(|_| point(&mut rng)).collect(),
            (0..40).map(|_| point(&mut rng)).collect(),
        );
        let all = |near: &[[f64; 2]], far: &[[f64; 2]]| [near, far].concat();
        let mut target = IcpTarget::new(&all(&near, &far), neighbours).unwrap();
        for _ in 0..5 {
            let (on, of) = (near.len(), far.len());
            near.extend((0..25).map(|_| point(&mut rng)));
            far.extend((0..3).map(|_| point(&mut rng)));
            let points = all(&near, &far);
            let n = near.len();
            let extended = target
                .extended(&points, neighbours, |i| match i {
                    _ if i < on => Some(i),
                    _ if i >= n && i < n + of => Some(on + i - n),
                    _ => None,
                })
                .unwrap();
            let fresh = IcpTarget::new(&points, neighbours).unwrap();
            assert_eq!(extended.points(), fresh.points());
            for i in 0..points.len() {
                let (a, b) = (extended.normal(i), fresh.normal(i));
                assert_eq!(
                    a.map(|v| v.map(f64::to_bits)),
                    b.map(|v| v.map(f64::to_bits)),
                    "case {case}, point {i}"
                );
            }
            assert_eq!(extended.kth_d2, fresh.kth_d2);
            target = extended;
        }
    }
}

/// The target of `points` on a k-d tree, even if they are a scan in sensor order.
fn tree_target(points: &[[f64; 2]], neighbours: usize) -> IcpTarget {
    IcpTarget::with_index(points, neighbours, Index::tree(points))
}

#[test]
fn scan_ordered_targets_have_the_tree_s_lines() {
    // Every scan of the fan cases, each neighbour count, both ways of searching: the
    // same line at every point, bit for bit (same neighbours in the same order).
    for points in nearest::tests::fans() {
        for k in [2, 3, 5, 8, 12] {
            let fan = IcpTarget::new(&points, k).unwrap();
            assert!(fan.scan_ordered());
            let tree = tree_target(&points, k);
            assert!(!tree.scan_ordered());
            for i in 0..points.len() {
                assert_eq!(fan.normal(i), tree.normal(i), "k = {k}, point {i}");
            }
        }
    }
    // Not in order: the tree.
    let scan = &nearest::tests::fans()[0];
    let shuffled: Vec<[f64; 2]> = scan
        .iter()
        .step_by(7)
        .chain(scan.iter().skip(3).step_by(7))
        .copied()
        .collect();
    assert!(!IcpTarget::new(&shuffled, DEFAULT_NEIGHBOURS)
        .unwrap()
        .scan_ordered());
}

#[test]
fn scan_ordered_targets_match_as_the_tree_does() {
    // Noisy scans of the room with whole-centimetre ranges, matched from the identity
    // against a scan-ordered target and the same points on a tree: identical results.
    let world = room();
    let mut rng = Rng(81);
    let cm = |p: &[[f64; 2]]| -> Vec<[f64; 2]> {
        p.iter()
            .map(|p| {
                let (r, a) = ((p[0].hypot(p[1]) * 100.0).round() / 100.0, p[1].atan2(p[0]));
                [r * a.cos(), r * a.sin()]
            })
            .collect()
    };
    let points = cm(&jitter(
        &mut rng,
        &scan(&world, &Pose2::IDENTITY, 360, 20.0),
        0.01,
    ));
    let (fan, tree) = (
        IcpTarget::new(&points, DEFAULT_NEIGHBOURS).unwrap(),
        tree_target(&points, DEFAULT_NEIGHBOURS),
    );
    assert!(fan.scan_ordered());
    for metric in [IcpMetric::PointToLine, IcpMetric::PointToPoint] {
        for truth in random_cases(5) {
            let s = cm(&jitter(&mut rng, &scan(&world, &truth, 360, 20.0), 0.01));
            let m = icp(metric);
            assert_eq!(
                m.match_scan(&fan, &s, &Pose2::IDENTITY).unwrap(),
                m.match_scan(&tree, &s, &Pose2::IDENTITY).unwrap()
            );
        }
    }
}

#[test]
fn pca_normals_of_lines() {
    let t = IcpTarget::new(
        &[
            [0.0, 1.0],
            [1.0, 1.0],
            [2.0, 1.0],
            [3.0, 1.0],
            [4.0, 1.0],
            [5.0, 1.0],
        ],
        3,
    )
    .unwrap();
    for i in 0..6 {
        let n = t.normal(i).unwrap();
        assert!(
            n[0].abs() < 1e-12 && (n[1].abs() - 1.0).abs() < 1e-12,
            "{n:?}"
        );
    }
    let diag: Vec<[f64; 2]> = (0..10).map(|i| [i as f64, 2.0 * i as f64]).collect();
    let t = IcpTarget::new(&diag, 5).unwrap();
    let n = t.normal(4).unwrap();
    assert!((n[0] * 1.0 + n[1] * 2.0).abs() < 1e-12 && (n[0].hypot(n[1]) - 1.0).abs() < 1e-12);
    let t = IcpTarget::new(&[[1.0, 1.0], [1.0, 1.0]], 5).unwrap();
    assert_eq!(t.normal(0), None);
    assert_eq!(t.normal(5), None);
}
