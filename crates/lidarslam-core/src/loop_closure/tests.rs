use super::*;
use crate::options::Angle;
use crate::sim::{scan_points, World};
use crate::submap::{LoopTarget, Submap, SubmapOptions};

/// The tests' furnished room (no symmetry to alias).
fn room() -> World {
    crate::testing::furnished_room(vec![[6.0, 4.5, 0.6], [10.0, 2.0, 0.3], [2.5, 7.5, 0.4]])
}

/// A finished submap of scans along a short drive, anchored at the first pose.
fn submap_of(world: &World, poses: &[Pose2]) -> LoopTarget {
    submap_scanned(world, poses, |w, p| scan_points(w, p, 360, 20.0))
}

/// [`submap_of`] with the scans `scan` takes at each pose.
fn submap_scanned(
    world: &World,
    poses: &[Pose2],
    scan: impl Fn(&World, &Pose2) -> Vec<[f64; 2]>,
) -> LoopTarget {
    let mut submap = Submap::new(0, Pose2::IDENTITY, &SubmapOptions::default()).unwrap();
    for p in poses {
        submap
            .insert(&poses[0].between(p), &scan(world, p))
            .unwrap();
    }
    submap.finish().unwrap();
    submap.loop_target().unwrap()
}

/// A submap of a short drive through the furnished room, and a node 5 m from its
/// anchor: its pose in the submap's frame, its scan and its global query.
struct FarNode {
    target: LoopTarget,
    truth: Pose2,
    points: Vec<[f64; 2]>,
    query: Vec<[f64; 2]>,
}

fn far_node() -> FarNode {
    let world = room();
    let poses: Vec<Pose2> = (0..30)
        .map(|k| Pose2::new(2.5 + 0.25 * k as f64, 3.0 + 0.05 * k as f64, 0.1))
        .collect();
    let target = submap_of(&world, &poses);
    let truth_world = Pose2::new(8.0, 4.0, 2.2);
    let points = scan_points(&world, &truth_world, 360, 20.0);
    let query = global_query(&[(Pose2::IDENTITY, &points[..])], 30.0, 0.2);
    FarNode {
        target,
        truth: poses[0].between(&truth_world),
        points,
        query,
    }
}

/// `pose` within `linear` metres and `degrees` of `truth`.
fn assert_near(pose: &Pose2, truth: &Pose2, linear: f64, degrees: f64) {
    let d = truth.between(pose);
    assert!(
        d.x.hypot(d.y) < linear && d.theta.abs() < degrees.to_radians(),
        "{pose:?} against {truth:?}"
    );
}

/// A corridor 40 m long with niches and pillars along it (nothing repeats).
fn corridor() -> World {
    let mut segments = Vec::new();
    // Walls at y = 0 and y = 3, each broken by niches 0.5 m deep.
    for (y, out, niches) in [
        (
            0.0,
            -0.5,
            [
                (-8.5, 1.2),
                (-3.0, 0.8),
                (3.5, 1.5),
                (11.0, 1.0),
                (17.5, 0.9),
            ],
        ),
        (
            3.0,
            0.5,
            [
                (-6.0, 1.0),
                (0.5, 1.3),
                (7.0, 0.9),
                (13.5, 1.6),
                (20.0, 1.1),
            ],
        ),
    ] {
        let mut x = -12.0;
        for (start, width) in niches {
            segments.push([x, y, start, y]);
            segments.push([start, y, start, y + out]);
            segments.push([start, y + out, start + width, y + out]);
            segments.push([start + width, y + out, start + width, y]);
            x = start + width;
        }
        segments.push([x, y, 28.0, y]);
    }
    segments.push([-12.0, 0.0, -12.0, 3.0]);
    segments.push([28.0, 0.0, 28.0, 3.0]);
    World::new(
        segments,
        vec![
            [-5.0, 0.6, 0.2],
            [1.8, 2.3, 0.25],
            [3.0, 0.8, 0.15],
            [9.0, 0.7, 0.3],
            [15.0, 2.2, 0.2],
        ],
    )
    .unwrap()
}

/// A lidar that looks ahead (180 degrees), as the Freiburg hospital's.
fn ahead(world: &World, pose: &Pose2) -> Vec<[f64; 2]> {
    scan_points(world, pose, 720, 20.0)
        .into_iter()
        .filter(|p| p[0] > 0.0)
        .collect()
}

/// A pass the other way round along a corridor is found by scoring only the points
/// where the old pass saw (`min_seen`), and not without: the node looks back along
/// the corridor, half of its points beyond where the old pass looked.
#[test]
fn a_pass_the_other_way_round_is_scored_where_the_old_pass_saw() {
    let world = corridor();
    let poses: Vec<Pose2> = (0..30)
        .map(|k| Pose2::new(2.0 + 0.2 * k as f64, 1.5, 0.0))
        .collect();
    let target = submap_scanned(&world, &poses, ahead);
    let bnb = target.build_bnb().unwrap();
    let truth_world = Pose2::new(3.6, 1.4, std::f64::consts::PI - 0.05);
    let truth = poses[0].between(&truth_world);
    let points = ahead(&world, &truth_world);
    let initial = truth.compose(&Pose2::new(0.6, -0.4, 4f64.to_radians()));
    let seen = LoopClosureOptions::default();
    assert!(seen.min_seen > 0.0);
    let plain = LoopClosureOptions {
        min_seen: 0.0,
        ..seen
    };
    let window = plain.window();
    let fraction = |pose: &Pose2, points: &[[f64; 2]]| {
        points
            .iter()
            .filter(|p| target.seen.contains(pose.transform_point(**p)))
            .count() as f64
            / points.len() as f64
    };
    let f = fraction(&truth, &points);
    assert!(f > 0.4 && f < 0.7, "{f}");
    assert!(search(&plain, &target, &bnb, &points, &initial, window)
        .unwrap()
        .is_none());
    let found = search(&seen, &target, &bnb, &points, &initial, window)
        .unwrap()
        .expect("a closure");
    assert_near(&found.pose, &truth, 0.05, 1.0);
    assert!(found.score >= seen.min_score && found.icp_score >= seen.min_icp_score);
    // Looking back from before the old pass's start, the node sees almost nothing
    // the old pass saw: too little to score.
    let before_world = Pose2::new(0.5, 1.5, std::f64::consts::PI);
    let before = poses[0].between(&before_world);
    let points = ahead(&world, &before_world);
    assert!(fraction(&before, &points) < 0.1);
    assert!(search(&seen, &target, &bnb, &points, &before, window)
        .unwrap()
        .is_none());
}

/// A node that turned round looks back over the west of the room, which a submap of a
/// drive east with a lidar looking ahead saw only in part. Its coarse candidate is
/// verified with the node's own scan as a local closure is, scored where the submap saw,
/// and the global search finds it from an estimate turned 115 degrees. Verified over all
/// of its points (the old verification: every point counting, a bar of 0.55), it ends on
/// a look-alike instead.
#[test]
fn the_global_search_verifies_where_the_submap_saw() {
    let world = room();
    let poses: Vec<Pose2> = (0..30)
        .map(|k| Pose2::new(2.5 + 0.25 * k as f64, 3.0 + 0.05 * k as f64, 0.1))
        .collect();
    let target = submap_scanned(&world, &poses, ahead);
    let truth_world = Pose2::new(5.0, 4.0, std::f64::consts::PI - 0.2);
    let truth = poses[0].between(&truth_world);
    let points = ahead(&world, &truth_world);
    // The query: the node's scan fused with one from before it turned round.
    let before_world = Pose2::new(5.2, 4.0, 0.1);
    let before = ahead(&world, &before_world);
    let query = global_query(
        &[(before_world, &before[..]), (truth_world, &points[..])],
        30.0,
        0.2,
    );
    let estimate = truth.theta + 2.0;
    let options = LoopClosureOptions::default();
    let found = global_search(&options, &target, &query, &points, estimate, &[])
        .unwrap()
        .expect("a closure");
    assert_near(&found.pose, &truth, 0.05, 1.0);
    let every_point = LoopClosureOptions {
        min_seen: 0.0,
        min_score: 0.55,
        wide_min_score: 0.55,
        ..options
    };
    let other = global_search(&every_point, &target, &query, &points, estimate, &[]).unwrap();
    assert!(
        other.is_none_or(|c| truth.between(&c.pose).x.hypot(truth.between(&c.pose).y) > 0.5),
        "{other:?}"
    );
}

/// A node 5 m away and turned 110 degrees from where the estimate puts it (far
/// beyond any local window) is found, at the exact pose, by the global search over
/// every heading, and not when the heading window leaves the truth out.
#[test]
fn the_global_search_finds_a_node_whatever_the_estimate() {
    let FarNode {
        target,
        truth,
        points,
        query,
    } = far_node();
    assert!(query.len() < points.len() && !query.is_empty());
    let estimate = truth.theta + 110f64.to_radians();
    let options = LoopClosureOptions::default();
    let found = global_search(&options, &target, &query, &points, estimate, &[])
        .unwrap()
        .expect("a closure");
    assert_near(&found.pose, &truth, 0.03, 0.5);
    let narrow = LoopClosureOptions {
        global: GlobalSearchOptions {
            heading_window_deg: Angle::degrees(45.0),
            ..options.global
        },
        ..options
    };
    let missed = global_search(&narrow, &target, &query, &points, estimate, &[]).unwrap();
    assert!(
        missed.is_none_or(|c| truth.between(&c.pose).x.hypot(truth.between(&c.pose).y) > 0.5),
        "{missed:?}"
    );
}

/// The search looks for the node near the submap's own path: found with a path
/// that passes 1 m from it, not with one 11 m off (the window, the square on the
/// path's box grown by `path_margin_m`, then holds only the room's west end), and found
/// again with that path when the margin is 0 (the whole extent).
#[test]
fn the_global_search_keeps_to_the_submaps_path() {
    let FarNode {
        target,
        truth,
        points,
        query,
    } = far_node();
    let estimate = truth.theta + 110f64.to_radians();
    let options = LoopClosureOptions::default();
    // A short path through (truth.x - dx, truth.y + dy).
    let path = |dx: f64, dy: f64| -> Vec<[f64; 2]> {
        (0..5)
            .map(|k| [truth.x - dx - 1.0 + 0.5 * k as f64, truth.y + dy])
            .collect()
    };
    let is_truth = |c: &Option<Closure>| {
        c.is_some_and(|c| {
            let d = truth.between(&c.pose);
            d.x.hypot(d.y) < 0.03 && d.theta.abs() < 0.5f64.to_radians()
        })
    };
    let near = global_search(
        &options,
        &target,
        &query,
        &points,
        estimate,
        &path(0.0, 1.0),
    );
    assert!(is_truth(near.as_ref().unwrap()), "{near:?}");
    let far = path(options.global.path_margin_m + 6.0, 0.0);
    let off = global_search(&options, &target, &query, &points, estimate, &far).unwrap();
    assert!(!is_truth(&off), "{off:?}");
    let whole = LoopClosureOptions {
        global: GlobalSearchOptions {
            path_margin_m: 0.0,
            ..options.global
        },
        ..options
    };
    let again = global_search(&whole, &target, &query, &points, estimate, &far).unwrap();
    assert!(is_truth(&again), "{again:?}");
}

/// The places of the submap's path lead to the node however far the estimate is: the
/// best place's signature puts the node within the place search's window of the truth,
/// and the search from there finds it exactly; from 4 m off it does not.
#[test]
fn the_best_place_leads_the_place_search_to_the_node() {
    let FarNode {
        target,
        truth,
        points,
        query,
    } = far_node();
    let options = LoopClosureOptions::default();
    // The submap's path: far_node's drive, in its anchor's frame.
    let path: Vec<[f64; 2]> = (0..30)
        .map(|k| Pose2::new(0.0, 0.0, -0.1).transform_point([0.25 * k as f64, 0.05 * k as f64]))
        .collect();
    let places = place::places_of(0, target.points(), &path, place::SPACING_M, place::RADIUS_M);
    assert!(places.len() >= 6, "{}", places.len());
    let signature = place::QuerySignature::new(query.iter().copied(), place::RADIUS_M);
    let (m, best) = places
        .iter()
        .filter_map(|p| Some((signature.compare(p)?, p)))
        .max_by(|a, b| a.0.score.total_cmp(&b.0.score))
        .expect("a place");
    assert!(m.score >= place::MIN_SCORE, "{m:?}");
    let window = place::window();
    let centre = Pose2::new(best.centre.x, best.centre.y, m.heading);
    let d = truth.between(&centre);
    assert!(
        d.x.hypot(d.y) <= window.linear && d.theta.abs() <= window.angular,
        "{d:?}"
    );
    let fine = target.build_bnb().unwrap();
    let found = place_search(&options, &target, &fine, &query, &points, &centre, window)
        .unwrap()
        .expect("a closure");
    assert_near(&found.pose, &truth, 0.03, 0.5);
    let off = Pose2::new(truth.x + 4.0, truth.y, truth.theta);
    let missed = place_search(&options, &target, &fine, &query, &points, &off, window).unwrap();
    assert!(
        missed.is_none_or(|c| truth.between(&c.pose).x.hypot(truth.between(&c.pose).y) > 0.5),
        "{missed:?}"
    );
}

#[test]
fn the_global_query_fuses_nodes_in_the_last_frame_one_point_per_cell() {
    let a = [[1.0, 0.0], [1.05, 0.02], [40.0, 0.0]];
    let b = [[0.5, 0.0]];
    let nodes = [
        (Pose2::new(0.0, 0.0, 0.0), &a[..]),
        (Pose2::new(0.5, 0.0, 0.0), &b[..]),
    ];
    let q = global_query(&nodes, 30.0, 0.2);
    // b's point at 0.5 ahead of the last node is a's 1.0 and 1.05 (one cell, b's
    // first), the 40 m return is beyond the grid range.
    assert_eq!(q, vec![[0.5, 0.0]]);
    assert!(global_query(&[], 30.0, 0.2).is_empty());
}

#[test]
fn window_grows_with_travel_up_to_the_wide_window() {
    let o = LoopClosureOptions {
        window_m: 2.0,
        window_deg: Angle::radians(0.5),
        wide_window_m: 5.0,
        wide_window_deg: Angle::radians(0.8),
        window_growth: 0.05,
        ..LoopClosureOptions::default()
    };
    assert_eq!(o.window_for(0.0, false), o.window());
    let w = o.window_for(30.0, false); // 2 + 1.5 m: halfway
    assert!(
        (w.linear - 3.5).abs() < 1e-12 && (w.angular - 0.65).abs() < 1e-12,
        "{w:?}"
    );
    assert_eq!(o.window_for(1000.0, false), o.wide_window());
    assert_eq!(o.window_for(0.0, true), o.wide_window());
    let fixed = LoopClosureOptions {
        window_growth: 0.0,
        ..o
    };
    assert_eq!(fixed.window_for(1000.0, false), o.window());
}
