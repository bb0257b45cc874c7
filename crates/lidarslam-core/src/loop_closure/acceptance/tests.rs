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
    (MapStore::of_poses(poses), poses.to_vec())
}

/// `n` nodes 0.5 m apart along x.
fn straight(n: usize) -> (MapStore, Vec<Pose2>) {
    let poses: Vec<Pose2> = (0..n)
        .map(|k| Pose2::new(k as f64 * 0.5, 0.0, 0.0))
        .collect();
    map_of(&poses)
}

#[test]
fn unclosed_path_starts_after_the_last_closure_at_or_before_the_anchor() {
    let mut lc = closer();
    let (map, _) = straight(100);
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
        agreed: false,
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

/// Node `n`'s closure to node 0 on a straight line: the truth, or moved by `wrong` in
/// node 0's frame (a look-alike place); accepted or waiting.
fn to_start(map: &MapStore, n: usize, wrong: Option<Pose2>, accepted: bool) -> Tentative {
    let truth = map.nodes_local()[0].between(&map.nodes_local()[n]);
    Tentative {
        node: n,
        anchor: 0,
        pose: wrong.map_or(truth, |w| w.compose(&truth)),
        accepted,
        global: true,
        agreed: false,
    }
}

/// A closer holding node 255's wrong closure to node 0 (a look-alike 10 m and 1 rad
/// off), waiting, and node 260's: a pair that agrees through the tracking between them.
fn a_wrong_pair(map: &MapStore) -> (LoopCloser, Tentative) {
    let wrong = Some(Pose2::new(10.0, 0.0, 1.0));
    let mut lc = closer();
    lc.tentative.push(to_start(map, 255, wrong, false));
    (lc, to_start(map, 260, wrong, false))
}

#[test]
fn a_consistent_pair_loses_to_a_larger_set_of_accepted_closures_it_contradicts() {
    let (map, estimate) = straight(300);
    let state = State {
        estimate: &estimate,
        map: &map,
    };
    let (mut lc, c) = a_wrong_pair(&map);
    assert_eq!(
        lc.consistent_set(state, &c),
        Decision::Accept(vec![0], vec![])
    );
    // Two accepted closures of nodes nearby put the robot elsewhere: a tie, not enough.
    lc.tentative.push(to_start(&map, 200, None, true));
    lc.tentative.push(to_start(&map, 205, None, true));
    assert_eq!(lc.consistent_set(state, &c), Decision::Contradicted);
    // One accepted closure: the pair is the larger set, and the closure it contradicts
    // is to leave the graph.
    lc.tentative.pop();
    assert_eq!(
        lc.consistent_set(state, &c),
        Decision::Accept(vec![0], vec![1])
    );
    // Two accepted closures of one node, to neighbouring submaps, are one view of the
    // place: the pair of two nodes wins against them.
    let to_next = Tentative {
        anchor: 1,
        pose: map.nodes_local()[1].between(&map.nodes_local()[200]),
        ..to_start(&map, 200, None, true)
    };
    lc.tentative.push(to_next);
    assert_eq!(
        lc.consistent_set(state, &c),
        Decision::Accept(vec![0], vec![1, 2])
    );
    lc.tentative.pop();
    // Accepted closures of nodes farther back than `confirm_within` from the pair are
    // not its rivals.
    lc.tentative.pop();
    lc.tentative.push(to_start(&map, 120, None, true));
    lc.tentative.push(to_start(&map, 125, None, true));
    assert_eq!(
        lc.consistent_set(state, &c),
        Decision::Accept(vec![0], vec![])
    );
}

#[test]
fn a_closure_correcting_drift_is_no_contradiction_of_closures_tied_only_by_tracking() {
    let (map, estimate) = straight(300);
    let state = State {
        estimate: &estimate,
        map: &map,
    };
    let mut lc = closer();
    // Accepted closures of nodes 200 and 205 to node 100, and a pair of node 255 and
    // 260 to node 0 that the estimate says is 2 m off: drift over the 50 m of tracking
    // from node 0 to node 100 that no closure ties.
    let drift = Some(Pose2::new(2.0, 0.0, 0.05));
    for n in [200, 205] {
        let t = to_start(&map, n, None, true);
        lc.tentative.push(Tentative {
            anchor: 100,
            pose: estimate[100].between(&estimate[n]),
            ..t
        });
    }
    lc.tentative.push(to_start(&map, 255, drift, false));
    let c = to_start(&map, 260, drift, false);
    assert_eq!(
        lc.consistent_set(state, &c),
        Decision::Accept(vec![2], vec![])
    );
    // A closure tying node 0 to node 100 (node 101's, to node 0) that the estimate does
    // not reflect yet changes nothing; once an optimization has put it in, they contradict.
    lc.closure_log.push((0, 101));
    assert_eq!(
        lc.consistent_set(state, &c),
        Decision::Accept(vec![2], vec![])
    );
    lc.estimate_reflects(1);
    assert_eq!(lc.consistent_set(state, &c), Decision::Contradicted);
}

#[test]
fn closures_that_agreed_with_the_estimate_outvote_a_pair_that_contradicts_them() {
    let (map, estimate) = straight(300);
    let state = State {
        estimate: &estimate,
        map: &map,
    };
    let (mut lc, c) = a_wrong_pair(&map);
    // Closures of nodes 200 and 205 that agreed with the estimate, accepted as `decide`
    // accepts them: in the graph at once, and kept as evidence.
    let mut out = Vec::new();
    for n in [200, 205] {
        let t = to_start(&map, n, None, true);
        lc.accept_agreeing(&mut out, t.anchor, t.node, t.pose);
    }
    assert_eq!(out.len(), 2);
    assert_eq!(lc.consistent_set(state, &c), Decision::Contradicted);
    // They confirm nothing: a closure waiting near them still waits for a partner.
    assert_eq!(
        lc.consistent_set(state, &to_start(&map, 210, None, false)),
        Decision::Wait
    );
    // Against one of them the pair is the larger set, and the closure it contradicts
    // is to leave the graph.
    lc.tentative.pop();
    assert_eq!(
        lc.consistent_set(state, &c),
        Decision::Accept(vec![0], vec![1])
    );
}
