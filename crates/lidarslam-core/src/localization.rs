//! Localization on a saved map (slam_toolbox's localization mode, AMCL's job): the
//! robot tracked on a fixed occupancy map, found on it when its pose is not known.
//!
//! Tracking is the frontend's (`frontend/`): the same prediction and ladder of searches,
//! against one submap that is the map ([`crate::submap::Submap::fixed`]), with nothing
//! inserted. The robot is found by a global search: branch and bound (Hess et al. 2016,
//! Sec. V) of the scan over the whole map at every heading on a coarse grid, in sectors
//! each searched for its own best (one best over all headings can be a look-alike that
//! fails verification while the truth lies at another heading); the best candidates
//! are verified at full resolution (the correlative search in a small window, then ICP)
//! and the best verified one is taken if its ICP score reaches `accept_score`. The
//! search runs for the first scan without a pose given, and again after the tracking
//! is lost (`lost_after` poor matches in a row, `frontend/lost.rs`); until it succeeds
//! the scans are reported unlocalized at the last pose.

use crate::error::{Error, Result};
use crate::frontend::{Frontend, FrontendOptions};
use crate::geometry::Pose2;
use crate::matching::branch_and_bound::{
    BranchAndBoundMatcher, BranchAndBoundOptions, BranchAndBoundTarget,
};
use crate::matching::correlative::{CorrelativeMatcher, CorrelativeOptions};
use crate::matching::icp::Icp;
use crate::matching::search::SearchWindow;
use crate::matching::ScanMatcher;
use crate::options::Angle;
use crate::submap::Submap;

crate::options! {
    /// Localization on a fixed map: the global search that finds the robot on it.
    pub struct LocalizationOptions {
        /// Poor matches in a row after which the robot is lost and searched for again.
        internal lost_after: usize = crate::frontend::LOST_AFTER => count_within(1, 1000);
        /// Cell of the global search's coarse grid, metres.
        internal cell_m: f64 = 0.1 => within(crate::options::MIN_CELL_M, crate::options::MAX_CELL_M);
        /// Pyramid depth of the coarse grid.
        internal pyramid_depth: usize = 7 => count_within(1, 16);
        /// Each sector of headings at most this wide is searched for its own best.
        internal sector_deg: Angle = Angle::degrees(30.0) => angle_within(1.0, 360.0);
        /// The scan's points the coarse search scores (every k-th of those in range).
        internal query_points: usize = 180 => count_within(10, 100_000);
        /// Returns beyond this range are left out of the coarse search, metres.
        internal query_range_m: f64 = 30.0 => positive;
        /// Minimum coarse score of a candidate.
        internal min_score: f64 = 0.5 => fraction;
        /// At most this many of the sectors' best candidates are verified.
        internal verified: usize = 4 => count_within(1, 64);
        /// A verified candidate is taken if ICP keeps at least this fraction of the
        /// scan's returns on the map.
        internal accept_score: f64 = 0.7 => fraction;
        /// While the robot is not found, the global search runs on every n-th scan
        /// (the first at once): it costs about a second on a building's map.
        internal search_every: usize = 10 => count_within(1, 100_000);
        /// Most cells of the map's grid (at the tracking's cell size): a map larger than
        /// this is refused rather than filling the memory (4 bytes a cell).
        internal max_cells: usize = 1 << 27 => count_within(1, 1 << 30);
    }
}

/// What the localizer did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LocalizationStats {
    pub scans: usize,
    /// Global searches run, and those that found the robot.
    pub global_searches: usize,
    pub found: usize,
    /// Times the tracking was lost (and the robot searched for again).
    pub lost: usize,
    /// Scans for which the robot's pose was not known (reported at the last pose).
    pub unlocalized: usize,
}

/// One scan's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Localized {
    pub pose: Pose2,
    /// The match's score (ICP inlier fraction); 0 when unlocalized.
    pub score: f64,
    /// The pose is known (tracked, or found by the global search at this scan).
    pub localized: bool,
    /// The global search found the robot at this scan.
    pub found: bool,
}

/// Tracks scans on a fixed map (see the module documentation).
pub struct Localizer {
    options: LocalizationOptions,
    frontend: Frontend,
    /// The map's occupied places, and their bounding box.
    bounds: [f64; 4],
    coarse: Option<BranchAndBoundTarget>,
    located: bool,
    last: Pose2,
    /// Scans since the last global search while not located.
    since_search: usize,
    stats: LocalizationStats,
}

impl Localizer {
    /// A localizer on the map whose occupied places are `points` (map frame, metres);
    /// `frontend`: the tracking's options (the SLAM's `[slam.frontend]`).
    pub fn new(
        points: Vec<[f64; 2]>,
        frontend: FrontendOptions,
        options: LocalizationOptions,
    ) -> Result<Localizer> {
        crate::options::Options::validate(&options, "localization")?;
        if points.len() < 3 {
            return Err(Error::EmptyScan {
                what: "the map (fewer than 3 occupied cells)",
            });
        }
        crate::error::finite_points("map points", &points)?;
        let bounds = crate::grid::bounding_box(points.iter().copied())?;
        let cells = ((bounds[2] - bounds[0]) / frontend.submap.cell_m + 1.0)
            * ((bounds[3] - bounds[1]) / frontend.submap.cell_m + 1.0);
        if cells > options.max_cells as f64 {
            return Err(Error::TooLarge {
                what: format!(
                    "a map of {:.0} x {:.0} m: {cells:.0} cells at {} m, more than the {} a localizer holds",
                    bounds[2] - bounds[0],
                    bounds[3] - bounds[1],
                    frontend.submap.cell_m,
                    options.max_cells
                ),
            });
        }
        let map = Submap::fixed(points, &frontend.submap)?;
        Ok(Localizer {
            options,
            frontend: Frontend::on_map(
                FrontendOptions {
                    lost_after: options.lost_after,
                    ..frontend
                },
                map,
            )?,
            bounds,
            coarse: None,
            located: false,
            last: Pose2::IDENTITY,
            since_search: usize::MAX,
            stats: LocalizationStats::default(),
        })
    }

    /// The robot is at `pose` now (an initial pose given by the user).
    pub fn set_pose(&mut self, stamp: f64, pose: Pose2) -> Result<()> {
        if !pose.is_finite() || !stamp.is_finite() {
            return Err(Error::NonFinite {
                what: "initial pose",
            });
        }
        self.frontend.place(stamp, pose);
        self.last = pose;
        self.located = true;
        Ok(())
    }

    pub fn stats(&self) -> LocalizationStats {
        self.stats
    }

    /// Localizes one scan (`points` in the robot frame, metres).
    pub fn add_scan(&mut self, stamp: f64, points: &[[f64; 2]]) -> Result<Localized> {
        if !stamp.is_finite() || points.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite { what: "scan" });
        }
        self.stats.scans += 1;
        if self.located {
            let tracked = self.frontend.add(stamp, points, None)?;
            if !tracked.lost {
                // A held scan (a poor match, `frontend/lost.rs`) is not localized: the
                // tracking goes on from the last good one.
                if tracked.held {
                    self.stats.unlocalized += 1;
                } else {
                    self.last = tracked.local;
                }
                return Ok(Localized {
                    pose: tracked.local,
                    score: tracked.score,
                    localized: !tracked.held,
                    found: false,
                });
            }
            self.stats.lost += 1;
            self.located = false;
            self.since_search = usize::MAX; // searched for at once
        }
        // While the robot is not found, the global search (the costliest step) runs on
        // every `search_every`-th scan only.
        self.since_search = self.since_search.saturating_add(1);
        if !points.is_empty() && self.since_search >= self.options.search_every {
            self.since_search = 0;
            if let Some((pose, score)) = self.search(points)? {
                self.stats.found += 1;
                self.frontend.place(stamp, pose);
                self.last = pose;
                self.located = true;
                return Ok(Localized {
                    pose,
                    score,
                    localized: true,
                    found: true,
                });
            }
        }
        if !self.located {
            self.stats.unlocalized += 1;
        }
        Ok(Localized {
            pose: self.last,
            score: 0.0,
            localized: self.located,
            found: false,
        })
    }

    /// The global search for a scan (see the module documentation): the best verified
    /// pose and its ICP score, if one reaches `accept_score`.
    fn search(&mut self, points: &[[f64; 2]]) -> Result<Option<(Pose2, f64)>> {
        self.stats.global_searches += 1;
        let o = self.options;
        let near: Vec<[f64; 2]> = points
            .iter()
            .copied()
            .filter(|p| p[0].hypot(p[1]) <= o.query_range_m)
            .collect();
        let near = if near.len() >= 20 {
            near
        } else {
            points.to_vec()
        };
        let stride = near.len().div_ceil(o.query_points).max(1);
        let query: Vec<[f64; 2]> = near.iter().step_by(stride).copied().collect();
        let submap_options = self.frontend.options().submap;
        let icp = Icp {
            options: self.frontend.options().icp,
        };
        if self.coarse.is_none() {
            let map = self.frontend.fixed_map_mut();
            self.coarse = Some(map.coarse_bnb_target_at_depth(o.cell_m, o.pyramid_depth)?);
        }
        let coarse = self.coarse.as_ref().expect("just built");
        let b = self.bounds;
        let sectors = (360.0 / o.sector_deg.deg()).ceil().max(1.0) as usize;
        let half = std::f64::consts::PI / sectors as f64;
        let mut hits = Vec::new();
        for k in 0..sectors {
            let centre = Pose2::new(
                0.5 * (b[0] + b[2]),
                0.5 * (b[1] + b[3]),
                -std::f64::consts::PI + (2 * k + 1) as f64 * half,
            );
            let window = SearchWindow {
                linear: 0.5 * (b[2] - b[0]).max(b[3] - b[1]),
                angular: half,
            };
            let found = BranchAndBoundMatcher {
                options: BranchAndBoundOptions {
                    window,
                    min_score: o.min_score,
                    prune_below_min_score: true,
                    prior: None,
                },
            }
            .match_scan(coarse, &query, &centre)?;
            if found.converged {
                hits.push(found);
            }
        }
        hits.sort_by(|a, b| b.score.total_cmp(&a.score));
        let map = self.frontend.fixed_map_mut();
        map.icp_target()?;
        let grid = map.grid().ok_or(Error::Internal {
            what: "a fixed map without its grid".into(),
        })?;
        let icp_target = map.built_icp_target().ok_or(Error::Internal {
            what: "a fixed map without its ICP target".into(),
        })?;
        let fine = CorrelativeMatcher {
            options: CorrelativeOptions {
                window: SearchWindow {
                    linear: 2.0 * o.cell_m.max(submap_options.cell_m),
                    angular: 3f64.to_radians(),
                },
                min_score: 0.0,
            },
        };
        let mut best: Option<(Pose2, f64)> = None;
        for hit in hits.iter().take(o.verified) {
            let m = fine.match_scan(grid, &near, &hit.pose)?;
            let refined = icp.match_scan(icp_target, points, &m.pose)?;
            if refined.converged && best.is_none_or(|(_, s)| refined.score > s) {
                best = Some((refined.pose, refined.score));
            }
        }
        Ok(best.filter(|&(_, s)| s >= o.accept_score))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scan_points;
    use crate::testing::furnished_room;

    fn lap_pose(k: usize) -> Pose2 {
        let a = k as f64 * std::f64::consts::TAU / 1000.0;
        Pose2::new(
            6.0 + 3.5 * a.cos(),
            4.5 + 2.5 * a.sin(),
            a + std::f64::consts::FRAC_PI_2,
        )
    }

    /// The room's map: the returns of scans from a ring of poses, the first in each
    /// 5 cm cell (on the walls: the room's walls lie on cell boundaries, where cell
    /// centres would move them by half a cell).
    fn room_map() -> Vec<[f64; 2]> {
        let world = furnished_room(vec![[6.0, 4.5, 0.6], [10.0, 2.0, 0.3], [2.5, 7.5, 0.4]]);
        let mut cells = std::collections::BTreeMap::new();
        for k in (0..1000).step_by(50) {
            let p = lap_pose(k);
            for q in p.transform_points(&scan_points(&world, &p, 720, 20.0)) {
                let cell = ((q[0] / 0.05).floor() as i64, (q[1] / 0.05).floor() as i64);
                cells.entry(cell).or_insert(q);
            }
        }
        cells.into_values().collect()
    }

    /// No initial pose: the first scan is found by the global search, the lap is
    /// tracked on the map; then the robot is carried 0.4 laps on (5 m, 144 degrees) and
    /// is lost, searched for and found again.
    #[test]
    fn a_robot_is_found_on_the_map_tracked_and_found_again_after_a_kidnap() {
        let world = furnished_room(vec![[6.0, 4.5, 0.6], [10.0, 2.0, 0.3], [2.5, 7.5, 0.4]]);
        let mut localizer = Localizer::new(
            room_map(),
            FrontendOptions::default(),
            LocalizationOptions::default(),
        )
        .unwrap();
        let mut worst: f64 = 0.0;
        let mut wrong = 0;
        let steps: Vec<usize> = (0..600).chain(1000..1400).collect();
        for (i, &k) in steps.iter().enumerate() {
            let truth = lap_pose(k);
            let out = localizer
                .add_scan(i as f64 * 0.1, &scan_points(&world, &truth, 360, 20.0))
                .unwrap();
            let d = truth.between(&out.pose);
            let e = d.x.hypot(d.y);
            if out.localized {
                worst = worst.max(if i < 600 || i > 600 + LOST_WINDOW {
                    e
                } else {
                    0.0
                });
            } else {
                wrong += 1;
            }
            assert!(
                i != 0 || (out.found && e < 0.05),
                "first scan: {out:?}, truth {truth:?}"
            );
        }
        let stats = localizer.stats();
        assert!(worst < 0.01, "worst error {worst} m, {stats:?}");
        assert_eq!((stats.lost, stats.found), (1, 2), "{stats:?}");
        assert!(wrong <= LOST_WINDOW, "{wrong} scans unlocalized, {stats:?}");
    }

    /// The scans after a kidnap until the tracking says it is lost and finds the robot.
    const LOST_WINDOW: usize = crate::frontend::LOST_AFTER + 2;

    #[test]
    fn a_map_of_nothing_is_an_error() {
        assert!(Localizer::new(
            vec![[0.0, 0.0]],
            FrontendOptions::default(),
            LocalizationOptions::default()
        )
        .is_err());
        assert!(Localizer::new(
            vec![[f64::NAN, 0.0]; 5],
            FrontendOptions::default(),
            LocalizationOptions::default()
        )
        .is_err());
    }
}
