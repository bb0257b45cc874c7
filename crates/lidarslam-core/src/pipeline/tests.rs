use super::*;
use crate::testing::{furnished_room, thread_pool as pool};

/// Two laps of a circle in a furnished room, scans every 3 cm: loops close.
fn two_laps(options: SlamOptions) -> (Vec<(f64, Pose2)>, SlamStats) {
    let (trajectory, stats, _) = two_laps_optimized_at(options, &[]);
    (trajectory, stats)
}

/// [`two_laps`] with [`Slam::optimize`] called after each scan count of `at`; also
/// returns the trajectory so far just before and just after each call.
#[allow(clippy::type_complexity)]
fn two_laps_optimized_at(
    options: SlamOptions,
    at: &[usize],
) -> (
    Vec<(f64, Pose2)>,
    SlamStats,
    Vec<(Vec<(f64, Pose2)>, Vec<(f64, Pose2)>)>,
) {
    use crate::sim::scan_points;
    let world = furnished_room(vec![[6.0, 4.5, 0.6], [10.0, 2.0, 0.3], [2.5, 7.5, 0.4]]);
    let mut slam = Slam::new(options).unwrap();
    let steps = 2 * 1000;
    let mut snapshots = Vec::new();
    for k in 0..steps {
        let a = k as f64 * std::f64::consts::TAU / 1000.0;
        let pose = Pose2::new(
            6.0 + 3.5 * a.cos(),
            4.5 + 2.5 * a.sin(),
            a + std::f64::consts::FRAC_PI_2,
        );
        slam.add_scan(k as f64 * 0.1, &scan_points(&world, &pose, 360, 20.0))
            .unwrap();
        if at.contains(&(k + 1)) {
            let before = slam.trajectory();
            slam.optimize().unwrap();
            snapshots.push((before, slam.trajectory()));
        }
    }
    slam.finish().unwrap();
    (slam.trajectory(), slam.stats(), snapshots)
}

#[test]
fn the_same_result_with_one_thread_and_with_background_searches() {
    let (one, stats_one) = pool(1).install(|| two_laps(SlamOptions::default()));
    let (two, stats_two) = pool(2).install(|| two_laps(SlamOptions::default()));
    assert!(
        stats_one.loop_closures > 5 && stats_one.optimizations > 2,
        "{stats_one:?}"
    );
    assert_eq!(format!("{one:?}"), format!("{two:?}"));
    assert_eq!(
        (stats_one.loop_closures, stats_one.loop_searches),
        (stats_two.loop_closures, stats_two.loop_searches)
    );
}

/// With the global search on (every 20th node, whatever the closures), the run is
/// still the same with one thread and with background searches, the searches run,
/// and the laps' loops close.
#[test]
fn the_global_search_is_deterministic_too() {
    let mut options = SlamOptions::default();
    // A local reach shorter than the room, so that the global search has submaps
    // beyond it.
    options.loop_closure.max_distance_m = 2.0;
    options.loop_closure.wide_window_m = options.loop_closure.window_m;
    options.loop_closure.wide_window_deg = options.loop_closure.window_deg;
    options.loop_closure.global = crate::loop_closure::GlobalSearchOptions {
        every: 20,
        after: 0,
        max_candidates: 8,
        ..options.loop_closure.global
    };
    let (one, stats_one) = pool(1).install(|| two_laps(options));
    let (two, stats_two) = pool(2).install(|| two_laps(options));
    assert!(
        stats_one.global_searches >= 5 && stats_one.global_closures >= 1,
        "{stats_one:?}"
    );
    assert!(stats_one.loop_closures > 5, "{stats_one:?}");
    assert_eq!(format!("{one:?}"), format!("{two:?}"));
    assert_eq!(
        (stats_one.global_searches, stats_one.global_closures),
        (stats_two.global_searches, stats_two.global_closures)
    );
}

#[test]
fn odometry_that_jumps_is_overcome() {
    // A straight drive through a furnished room at 5 cm per scan, with the log's
    // odometry right except at four scans, where it is 0.5 m ahead (an odometry
    // message attached at a wrong stamp): beyond the frontend's first two windows. The
    // ladder's wide searches or the constant-velocity fallback find the scan.
    use crate::sim::scan_points;
    let world = furnished_room(vec![[6.0, 6.5, 0.6], [9.0, 2.0, 0.3], [2.5, 7.5, 0.4]]);
    let mut options = SlamOptions::default();
    options.loop_closure.enabled = false;
    let mut slam = Slam::new(options).unwrap();
    let jumps = [40, 41, 90, 120];
    let mut worst: f64 = 0.0;
    for k in 0..150 {
        let truth = Pose2::new(2.0 + 0.05 * k as f64, 4.5, 0.0);
        let ahead = if jumps.contains(&k) { 0.5 } else { 0.0 };
        let odometry = Pose2::new(truth.x + ahead, truth.y, truth.theta);
        let pose = slam
            .add_scan_with_odometry(
                k as f64 * 0.1,
                &scan_points(&world, &truth, 360, 20.0),
                Some(odometry),
            )
            .unwrap();
        let start = Pose2::new(2.0, 4.5, 0.0);
        let d = start.between(&truth).between(&pose);
        worst = worst.max(d.x.hypot(d.y));
    }
    let stats = slam.stats();
    assert!(worst < 0.02, "worst tracking error {worst} m, {stats:?}");
    assert!(
        stats.odometry_fallbacks + stats.wide_searches >= jumps.len(),
        "{stats:?}"
    );
}

#[test]
fn non_finite_points_are_errors_near_or_far() {
    let mut slam = Slam::new(SlamOptions::default()).unwrap();
    for bad in [[f64::NAN, 0.0], [0.0, f64::INFINITY], [1e300 * 1e300, 1.0]] {
        let scan = [[1.0, 0.0], [0.0, 1.0], bad];
        assert_eq!(
            slam.add_scan(0.0, &scan),
            Err(crate::Error::NonFinite { what: "scan point" })
        );
    }
    assert_eq!(slam.stats().scans, 0);
}

/// A sparse drive: one and a half laps of an ellipse in the furnished room with scans
/// 0.5-1.2 m and up to 40 degrees apart at random (a low scan rate, a hand-carried
/// sensor swinging), without loop closure. Returns the worst position error.
fn sparse_drive(options: SlamOptions) -> f64 {
    use crate::sim::scan_points;
    use crate::testing::Rng;
    let world = furnished_room(vec![[6.0, 4.5, 0.6], [10.0, 2.0, 0.3], [2.5, 7.5, 0.4]]);
    let mut slam = Slam::new(options).unwrap();
    let mut rng = Rng(17);
    let (mut a, mut worst, mut start) = (0.0f64, 0.0f64, None);
    for k in 0..36 {
        let truth = Pose2::new(
            6.0 + 3.5 * a.cos(),
            4.5 + 2.5 * a.sin(),
            a + std::f64::consts::FRAC_PI_2 + rng.uniform(-0.2, 0.2),
        );
        let pose = slam
            .add_scan(k as f64, &scan_points(&world, &truth, 360, 20.0))
            .unwrap();
        let first = *start.get_or_insert(truth);
        let d = first.between(&truth).between(&pose);
        worst = worst.max(d.x.hypot(d.y));
        a += rng.uniform(0.15, 0.35);
    }
    worst
}

#[test]
fn a_sparse_drive_is_tracked_by_the_wide_searches_and_lost_without() {
    let mut options = SlamOptions::default();
    options.loop_closure.enabled = false;
    let with = sparse_drive(options);
    options.frontend.wide_window_m = 0.0;
    let without = sparse_drive(options);
    assert!(with < 0.05, "worst error {with} m with the wide searches");
    assert!(
        without > 0.3,
        "worst error {without} m without: the drive is too easy"
    );
}

/// The worst position error of a trajectory of [`two_laps`] against its truth (in the
/// frame of the first pose).
fn worst_error_of_two_laps(trajectory: &[(f64, Pose2)]) -> f64 {
    let truth = |k: usize| {
        let a = k as f64 * std::f64::consts::TAU / 1000.0;
        Pose2::new(
            6.0 + 3.5 * a.cos(),
            4.5 + 2.5 * a.sin(),
            a + std::f64::consts::FRAC_PI_2,
        )
    };
    let first = truth(0);
    trajectory
        .iter()
        .enumerate()
        .map(|(k, (_, pose))| {
            let d = first.between(&truth(k)).between(pose);
            d.x.hypot(d.y)
        })
        .fold(0.0, f64::max)
}

/// A drift of 3 degrees per metre and 2 % of scale injected into the chain (about 60
/// degrees and half a metre per lap) bends the laps by metres without loop closure;
/// with it, the map must come back to within centimetres of the truth.
///
/// A limit on how far a closure may move its node (5 % of the path since the last
/// closure, until the fifteenth session) held back every one of these (5.4 m).
#[test]
fn injected_drift_is_undone_by_loop_closure() {
    let mut options = SlamOptions::default();
    options.pose_graph.inject_drift_deg_per_m = 3.0;
    options.pose_graph.inject_scale = 0.02;
    options.loop_closure.enabled = false;
    let (open, _) = two_laps(options);
    let drifted = worst_error_of_two_laps(&open);
    options.loop_closure.enabled = true;
    let (closed, stats) = two_laps(options);
    let corrected = worst_error_of_two_laps(&closed);
    assert!(drifted > 2.0, "the injection drifts only {drifted} m");
    assert!(
        corrected < 0.1,
        "worst error {corrected} m after loop closure, {stats:?}"
    );
}

/// A kidnapping: one lap and a third of the furnished room (scans 3 cm apart), then the
/// robot is carried between two scans 0.4 laps ahead along its path (about 5 m, turned
/// by 144 degrees) and goes on for another lap. Returns the worst position error of the
/// scans after the kidnap, once the frontend has had the scans it holds back to say it
/// is lost (`frontend/lost.rs`), and the stats.
fn kidnapped(options: SlamOptions) -> (f64, SlamStats) {
    use crate::sim::scan_points;
    let world = furnished_room(vec![[6.0, 4.5, 0.6], [10.0, 2.0, 0.3], [2.5, 7.5, 0.4]]);
    let mut slam = Slam::new(options).unwrap();
    let (kidnap, skipped, steps) = (1300, 400, 2300);
    let truth = |k: usize| {
        let a = (if k < kidnap { k } else { k + skipped }) as f64 * std::f64::consts::TAU / 1000.0;
        Pose2::new(
            6.0 + 3.5 * a.cos(),
            4.5 + 2.5 * a.sin(),
            a + std::f64::consts::FRAC_PI_2,
        )
    };
    for k in 0..steps {
        slam.add_scan(k as f64 * 0.1, &scan_points(&world, &truth(k), 360, 20.0))
            .unwrap();
    }
    slam.finish().unwrap();
    let first = truth(0);
    let worst = slam
        .trajectory()
        .iter()
        .enumerate()
        .skip(kidnap + crate::frontend::LOST_AFTER)
        .map(|(k, (_, pose))| {
            let d = first.between(&truth(k)).between(pose);
            d.x.hypot(d.y)
        })
        .fold(0.0, f64::max);
    (worst, slam.stats())
}

/// The kidnapped robot is found lost once, and re-localized: the map of the scans after
/// the kidnap is tied to the old one by the global search, to within centimetres of the
/// truth (tracked on from where it was carried from, it is metres off).
#[test]
fn a_kidnapped_robot_is_found_lost_and_relocalized() {
    let mut options = SlamOptions::default();
    options.frontend.lost_after = crate::frontend::LOST_AFTER;
    let (worst, stats) = kidnapped(options);
    assert_eq!(stats.lost, 1, "{stats:?}");
    assert_eq!(stats.held_scans, crate::frontend::LOST_AFTER, "{stats:?}");
    assert!(
        worst < 0.05,
        "worst error {worst} m after the kidnap, {stats:?}"
    );
}

/// `optimize` in the middle of a run corrects the map so far at once (the drift of
/// [`injected_drift_is_undone_by_loop_closure`], after a lap and a half), the run goes on
/// after it, and the result is still the same with one thread and with two.
#[test]
fn optimize_mid_run_corrects_the_map_so_far_and_the_run_goes_on() {
    let mut options = SlamOptions::default();
    options.pose_graph.inject_drift_deg_per_m = 3.0;
    options.pose_graph.inject_scale = 0.02;
    let at = [1500];
    let (one, stats, snapshots) = pool(1).install(|| two_laps_optimized_at(options, &at));
    let (two, _, _) = pool(2).install(|| two_laps_optimized_at(options, &at));
    assert_eq!(format!("{one:?}"), format!("{two:?}"));
    let (before, after) = &snapshots[0];
    let (before, after) = (
        worst_error_of_two_laps(before),
        worst_error_of_two_laps(after),
    );
    assert!(
        after < 0.1,
        "worst error {after} m after optimize (before: {before} m)"
    );
    assert!(
        before > 2.0 * after,
        "optimize changed little: {before} m -> {after} m"
    );
    assert!(worst_error_of_two_laps(&one) < 0.1, "{stats:?}");
}

/// The closure budget (`loop_closure/budget.rs`): a submap that an agreeing closure tied
/// within the last few metres of path is not searched again. On the two laps it spares
/// most searches of the second lap, and the laps close as well as with every candidate
/// searched.
#[test]
fn a_place_just_tied_is_not_searched_again() {
    let mut options = SlamOptions::default();
    options.loop_closure.tied_path_m = 0.0;
    let (all, every) = two_laps(options);
    let (budget, stats) = two_laps(SlamOptions::default());
    let (e_all, e_budget) = (
        worst_error_of_two_laps(&all),
        worst_error_of_two_laps(&budget),
    );
    assert_eq!(every.loop_searches_spared, 0);
    assert!(
        (stats.loop_searches as f64) < 0.8 * every.loop_searches as f64,
        "{} searches with the budget, {} without",
        stats.loop_searches,
        every.loop_searches
    );
    // A spared search keeps its slot: the searches planned are about as many.
    let planned = (stats.loop_searches + stats.loop_searches_spared) as f64;
    assert!(
        (planned - every.loop_searches as f64).abs() <= 0.05 * every.loop_searches as f64,
        "{planned} planned with the budget, {} without: {stats:?}",
        every.loop_searches
    );
    assert!(stats.loop_closures > 5, "{stats:?}");
    assert!(
        e_budget < 0.05,
        "worst error {e_budget} m (every candidate: {e_all} m)"
    );
}
