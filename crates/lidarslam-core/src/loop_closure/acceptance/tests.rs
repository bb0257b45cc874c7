use super::*;
use crate::frontend::FrontendOptions;
use crate::loop_closure::LoopClosureOptions;
use crate::map_store::MapStore;

fn closer() -> LoopCloser {
    LoopCloser::new(LoopClosureOptions::default(), &FrontendOptions::default())
}

/// A map of `poses` as nodes (no submaps, no points); returns it and the poses as
/// the graph's estimate.
fn map_of(poses: &[Pose2]) -> (MapStore, Vec<Pose2>) {
    let mut map = MapStore::default();
    for p in poses {
        map.push_node(*p, Vec::new(), 1.0);
    }
    (map, poses.to_vec())
}

/// 100 nodes 0.5 m apart along x.
fn straight() -> (MapStore, Vec<Pose2>) {
    let poses: Vec<Pose2> = (0..100)
        .map(|k| Pose2::new(k as f64 * 0.5, 0.0, 0.0))
        .collect();
    map_of(&poses)
}

#[test]
fn unclosed_path_starts_after_the_last_closure_at_or_before_the_anchor() {
    let mut lc = closer();
    let (map, _) = straight();
    assert_eq!(lc.unclosed_path(&map, 10, 90), 40.0);
    lc.closure_log.push((5, 50)); // node 50 tied to a submap older than node 10
    assert_eq!(lc.unclosed_path(&map, 10, 90), 20.0);
    lc.closure_log.push((60, 80)); // anchored after 10: no shorter path from 10
    assert_eq!(lc.unclosed_path(&map, 10, 90), 20.0);
    assert_eq!(lc.unclosed_path(&map, 60, 90), 5.0);
    assert_eq!(
        lc.unclosed_path(&map, 10, 500),
        0.0,
        "unknown node: no growth"
    );
}

#[test]
fn closures_agree_through_the_tracking_between_them() {
    let lc = closer();
    // The old pass (nodes 0, 1) and the new one (nodes 2, 3); the new pass's local
    // poses are the truth shifted by a drift the closures must see through.
    let truth = [
        Pose2::new(0.0, 0.0, 0.0),
        Pose2::new(1.0, 0.0, 0.1),
        Pose2::new(0.2, 0.5, 3.0),
        Pose2::new(1.1, 0.4, 3.1),
    ];
    let drift = Pose2::new(5.0, -3.0, 0.4);
    let local: Vec<Pose2> = truth
        .iter()
        .enumerate()
        .map(|(k, p)| if k >= 2 { drift.compose(p) } else { *p })
        .collect();
    let (map, estimate) = map_of(&local);
    let state = State {
        estimate: &estimate,
        map: &map,
    };
    let t = Tentative {
        node: 2,
        anchor: 0,
        pose: truth[0].between(&truth[2]),
        accepted: false,
        global: false,
    };
    assert!(lc.agrees(state, &t, 1, 3, &truth[1].between(&truth[3])));
    let off = truth[1]
        .between(&truth[3])
        .compose(&Pose2::new(0.4, 0.0, 0.0));
    assert!(!lc.agrees(state, &t, 1, 3, &off));
    let turned = truth[1]
        .between(&truth[3])
        .compose(&Pose2::new(0.0, 0.0, 0.1));
    assert!(!lc.agrees(state, &t, 1, 3, &turned));
}
