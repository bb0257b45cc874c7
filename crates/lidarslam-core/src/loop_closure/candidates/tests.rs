use super::*;
use crate::frontend::FrontendOptions;
use crate::loop_closure::LoopClosureOptions;
use crate::map_store::MapStore;
use crate::submap::{Submap, SubmapOptions};

/// An out-and-back path: 101 nodes 0.5 m apart along x, then back 2 m to the side, so
/// that node 200 ends beside node 0 after 100 m of travel; a finished submap anchored
/// at every 20th node (a short wall ahead of it). Returns the map and its estimate.
fn out_and_back() -> (MapStore, Vec<Pose2>) {
    let estimate: Vec<Pose2> = (0..=200usize)
        .map(|k| {
            if k <= 100 {
                Pose2::new(0.5 * k as f64, 0.0, 0.0)
            } else {
                Pose2::new(0.5 * (200 - k) as f64, 2.0, std::f64::consts::PI)
            }
        })
        .collect();
    let mut map = MapStore::of_poses(&estimate);
    let wall: Vec<[f64; 2]> = (0..20).map(|i| [1.5, -0.5 + 0.05 * i as f64]).collect();
    for anchor in (0..=140).step_by(20) {
        let mut submap = Submap::new(anchor, estimate[anchor], &SubmapOptions::default()).unwrap();
        submap.insert(&Pose2::IDENTITY, &wall).unwrap();
        submap.finish().unwrap();
        map.push_submap(submap);
    }
    (map, estimate)
}

#[test]
fn a_submap_searched_locally_in_the_widest_window_is_searched_globally_too() {
    let (map, estimate) = out_and_back();
    let state = State {
        estimate: &estimate,
        map: &map,
    };
    let options = LoopClosureOptions::default();
    let lc = LoopCloser::new(options, &FrontendOptions::default());
    let node = 200;
    assert!(lc.global_due(node));
    // Submap 0 lies 2 m from the node, within the local reach: the local search covers
    // it, and the global search leaves it to that search...
    let base = (0, Some(options.window()));
    assert!(!lc.global_candidates(state, node, &[base]).contains(&0));
    assert!(!lc.global_candidates(state, node, &[]).contains(&0));
    // ...unless that search's window is the widest, which the drift of 100 m of
    // unclosed path may exceed: then it is a global candidate, first in line.
    let widest = (0, Some(options.wide_window()));
    let chosen = lc.global_candidates(state, node, &[widest]);
    assert_eq!(chosen.first(), Some(&0), "{chosen:?}");
}
