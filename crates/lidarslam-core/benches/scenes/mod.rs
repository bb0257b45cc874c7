//! Scenes shared by the benches and the `pattern_speed` example (one copy of each).
//!
//! `pattern_room`: a 10 m x 8 m room with two boxes and a pillar (the pattern-match
//! scene); `search_room`: the same with a slanted wall (the search, ICP and grid scene).
//! Scans are simulated exactly (no noise) with the core's ray caster.
#![allow(dead_code)] // each bench binary uses part of this module

use lidarslam_core::sim::World;
use lidarslam_core::Pose2;

fn walls_and_boxes() -> Vec<[f64; 4]> {
    let mut s = vec![
        [-5.0, -4.0, 5.0, -4.0],
        [5.0, -4.0, 5.0, 4.0],
        [5.0, 4.0, -5.0, 4.0],
        [-5.0, 4.0, -5.0, -4.0],
    ];
    for b in [[1.0, 1.0, 2.0, 1.8], [-3.0, -2.5, -2.2, -1.6]] {
        s.extend([
            [b[0], b[1], b[2], b[1]],
            [b[2], b[1], b[2], b[3]],
            [b[2], b[3], b[0], b[3]],
            [b[0], b[3], b[0], b[1]],
        ]);
    }
    s
}

/// 10 m x 8 m room, two boxes, a pillar at (3, -2).
pub fn pattern_room() -> World {
    World::new(walls_and_boxes(), vec![[3.0, -2.0, 0.3]]).expect("valid world")
}

/// [`pattern_room`] with a slanted wall.
pub fn search_room() -> World {
    let mut s = walls_and_boxes();
    s.push([-2.0, 2.0, -0.6, 3.1]);
    World::new(s, vec![[3.0, -2.0, 0.3]]).expect("valid world")
}

/// A 360-degree scan of `beams` beams from `pose` (points in the sensor frame).
pub use lidarslam_core::sim::scan_points as scan;

/// The pattern-match pair: 3600-beam scans (12 m range) from (0, 0) and (0.04, 0.013),
/// heading 0 (the study's matchers estimate translation only).
pub fn pattern_scans() -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let w = pattern_room();
    (
        scan(&w, &Pose2::IDENTITY, 3600, 12.0),
        scan(&w, &Pose2::new(0.04, 0.013, 0.0), 3600, 12.0),
    )
}

/// The pattern match's search distance in these benches, metres.
pub const PATTERN_SEARCH_DISTANCE: f64 = 0.1;
