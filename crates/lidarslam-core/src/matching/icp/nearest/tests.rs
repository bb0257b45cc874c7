//! Tests of the nearest-point searches, against brute force; the point sets and fans
//! are shared with ICP's tests.

use super::*;
use crate::geometry::Pose2;
use crate::testing::{room, scan, Rng};

/// Point sets for the search tests: uniform, on lines (like scans), on a coarse grid
/// (many equal distances) and with duplicates; sizes across the leaf size.
pub fn point_sets() -> Vec<Vec<[f64; 2]>> {
    let mut rng = Rng(77);
    let mut cases = Vec::new();
    for n in [1, 2, 7, 8, 9, 17, 100, 1000] {
        cases.push(
            (0..n)
                .map(|_| [rng.uniform(-5.0, 5.0), rng.uniform(-3.0, 3.0)])
                .collect(),
        );
    }
    cases.push(
        (0..300)
            .map(|i| [0.01 * i as f64, 2.0 - 0.003 * i as f64])
            .collect(),
    );
    cases.push(scan(&room(), &Pose2::new(0.3, -0.2, 0.4), 720, 20.0));
    cases.push(
        (0..400)
            .map(|i| [(i % 20) as f64 * 0.1, (i / 20) as f64 * 0.1])
            .collect(),
    );
    let mut dup: Vec<[f64; 2]> = (0..50)
        .map(|i| [(i % 5) as f64, 0.5 * (i % 3) as f64])
        .collect();
    dup.extend(vec![[1.0, 1.0]; 30]);
    cases.push(dup);
    cases
}

/// Scans in sensor order (fans): full circles and partial ones, both turning ways,
/// from inside and outside the room, with whole-centimetre ranges (equal distances),
/// and a few points only.
pub fn fans() -> Vec<Vec<[f64; 2]>> {
    let world = room();
    let mut out = Vec::new();
    for (k, pose) in [
        Pose2::new(0.3, -0.2, 0.4),
        Pose2::new(-4.0, 3.5, 2.0),
        Pose2::new(3.9, -3.0, -0.7),
    ]
    .iter()
    .enumerate()
    {
        let full = scan(&world, pose, 720, 20.0);
        // Whole centimetres, as Intel's ranges are.
        let cm: Vec<[f64; 2]> = full
            .iter()
            .map(|p| {
                let (r, a) = (p[0].hypot(p[1]), p[1].atan2(p[0]));
                let r = (r * 100.0).round() / 100.0;
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        // 180 degrees of it (Intel's field of view), and every third beam of 270.
        let half: Vec<[f64; 2]> = full[180..540].to_vec();
        let sparse: Vec<[f64; 2]> = full[90..630].iter().step_by(3).copied().collect();
        let mut reversed = cm.clone();
        reversed.reverse();
        out.extend([full, cm, half, sparse, reversed]);
        if k == 0 {
            out.push(vec![[1.0, 0.0], [0.0, 1.0], [-1.0, 0.2]]);
            out.push(vec![[1.0, 0.0], [0.0, 2.0], [-3.0, 0.0], [0.0, -4.0]]);
        }
    }
    out
}

fn d2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1])
}

/// The `k` points of `points` nearest to `q` within `max_d2`, by brute force: sorted
/// by distance, then index (a stable sort of the index order).
fn brute(points: &[[f64; 2]], q: [f64; 2], k: usize, max_d2: f64) -> Vec<(f64, u32)> {
    let mut all: Vec<(f64, u32)> = points
        .iter()
        .enumerate()
        .map(|(i, &p)| (d2(q, p), i as u32))
        .filter(|e| e.0 <= max_d2)
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    all.truncate(k);
    all
}

/// Queries around `points`: uniform over their box and beyond, and the points
/// themselves and points near them (at and between the points, as ICP asks).
fn queries(rng: &mut Rng, points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut q: Vec<[f64; 2]> = (0..100)
        .map(|_| [rng.uniform(-8.0, 8.0), rng.uniform(-6.0, 6.0)])
        .collect();
    q.extend(points.iter().copied().take(100));
    let step = (points.len() / 100).max(1);
    q.extend(
        points
            .iter()
            .step_by(step)
            .map(|p| [p[0] + 0.05 * rng.gaussian(), p[1] + 0.05 * rng.gaussian()]),
    );
    q.push([0.0, 0.0]);
    q
}

/// `nearest_n::<N>` of `nn` equals brute force on `points` (in `nn`'s slots: `index`).
fn check_n<T: Nearest, const N: usize>(
    nn: &T,
    index: impl Fn(usize) -> u32,
    points: &[[f64; 2]],
    q: [f64; 2],
    max_d2: f64,
    hint: usize,
) {
    let got = nn.nearest_n::<N>(q, max_d2, hint);
    let want = brute(points, q, N, max_d2);
    let found: Vec<(f64, u32)> = got
        .iter()
        .filter(|f| f.is_some())
        .map(|f| (f.d2, f.index))
        .collect();
    assert_eq!(
        found, want,
        "N = {N}, q = {q:?}, max_d2 = {max_d2}, hint = {hint}"
    );
    for f in &got {
        if f.is_some() {
            assert_eq!(index(f.slot as usize), f.index);
            assert_eq!(d2(q, nn.points()[f.slot as usize]), f.d2);
        } else {
            assert_eq!(*f, none_within(max_d2));
        }
    }
}

fn check_all<T: Nearest>(
    nn: &T,
    index: impl Fn(usize) -> u32 + Copy,
    points: &[[f64; 2]],
    rng: &mut Rng,
) {
    let mut found = Vec::new();
    for q in queries(rng, points) {
        let hint = (rng.next() * (points.len() + 2) as f64) as usize; // sometimes out of range
        for max_d2 in [f64::INFINITY, 0.01, 0.25, 1.0] {
            check_n::<T, 1>(nn, index, points, q, max_d2, hint);
            check_n::<T, 3>(nn, index, points, q, max_d2, hint);
        }
        check_n::<T, 2>(nn, index, points, q, f64::INFINITY, hint);
        check_n::<T, 5>(nn, index, points, q, f64::INFINITY, hint);
        check_n::<T, 8>(nn, index, points, q, f64::INFINITY, hint);
        for k in [1, 9, 20] {
            nn.nearest_k(q, k, hint, &mut found);
            let got: Vec<(f64, u32)> = found.iter().map(|f| (f.d2, f.index)).collect();
            assert_eq!(
                got,
                brute(points, q, k, f64::INFINITY),
                "k = {k}, q = {q:?}"
            );
        }
        // The bound is inclusive.
        let [best] = nn.nearest_n::<1>(q, f64::INFINITY, hint);
        assert_eq!(nn.nearest_n::<1>(q, best.d2, hint), [best]);
        if best.d2 > 0.0 {
            let below = f64::from_bits(best.d2.to_bits() - 1);
            assert_eq!(nn.nearest_n::<1>(q, below, hint), [none_within(below)]);
        }
    }
}

#[test]
fn tree_equals_brute_force() {
    let mut rng = Rng(78);
    for points in point_sets().into_iter().chain(fans()) {
        let tree = KdTree2::new(&points);
        assert!(tree
            .index
            .iter()
            .enumerate()
            .all(|(s, &i)| tree.points[s] == points[i as usize]));
        check_all(&tree, |s| tree.index[s], &points, &mut rng);
    }
}

#[test]
fn fan_equals_brute_force() {
    let mut rng = Rng(79);
    for points in fans() {
        let fan = Fan::new(&points)
            .unwrap_or_else(|| panic!("a fan: {} points from {:?}", points.len(), points[0]));
        check_all(&fan, |s| s as u32, &points, &mut rng);
    }
}

#[test]
fn fan_from_the_hint_of_icp_equals_brute_force() {
    // Random walks of a query near each fan, started from the last nearest point as
    // ICP does (the fan's searches that look at fewest points).
    let mut rng = Rng(80);
    for points in fans() {
        let fan = Fan::new(&points).unwrap();
        let mut hint = 0;
        for start in points.iter().step_by(7) {
            let mut q = *start;
            for _ in 0..10 {
                q = [q[0] + 0.03 * rng.gaussian(), q[1] + 0.03 * rng.gaussian()];
                check_n::<Fan, 3>(&fan, |s| s as u32, &points, q, 1.0, hint);
                hint = fan.nearest_n::<1>(q, f64::INFINITY, hint)[0].slot as usize;
            }
        }
    }
}

#[test]
fn only_fans_are_fans() {
    // Random points, a grid (with the origin), duplicates; a line is a fan.
    let sets = point_sets();
    for p in sets
        .iter()
        .filter(|p| p.len() >= 7 && p.len() != 300 && p.len() != 720)
    {
        assert!(Fan::new(p).is_none(), "{} points", p.len());
    }
    assert!(
        Fan::new(&sets.iter().find(|p| p.len() == 300).unwrap()[..]).is_some(),
        "a line"
    );
    let mut fan = fans()[0].clone();
    assert!(Fan::new(&fan).is_some());
    fan.swap(10, 11); // one step backwards
    assert!(Fan::new(&fan).is_none());
    let mut fan = fans()[0].clone();
    fan[10] = [0.0, 0.0]; // a point at the origin
    assert!(Fan::new(&fan).is_none());
    let mut fan = fans()[0].clone();
    let again = fan[..20].to_vec(); // more than a full circle
    fan.extend(again);
    assert!(Fan::new(&fan).is_none());
    let mut fan = fans()[0].clone();
    fan.insert(11, fan[10]); // a repeated point
    assert!(Fan::new(&fan).is_none());
    let huge: Vec<[f64; 2]> = fans()[0]
        .iter()
        .map(|p| [p[0] * 1e150, p[1] * 1e150])
        .collect();
    assert!(Fan::new(&huge).is_none(), "products would overflow");
    // A circle of points closed on itself (the last point at the first's angle).
    let mut circle: Vec<[f64; 2]> = (0..36)
        .map(|i| [(i as f64 * 0.1745).cos(), (i as f64 * 0.1745).sin()])
        .collect();
    assert!(Fan::new(&circle).is_some());
    circle.push([2.0, 0.0]);
    assert!(Fan::new(&circle).is_none());
    assert!(Fan::new(&[[1.0, 0.0], [0.0, 1.0]]).is_none(), "too few");
}
