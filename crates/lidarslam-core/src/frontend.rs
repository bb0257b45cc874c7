//! Odometry-free local tracking (the "local SLAM" of Hess et al. 2016, Sec. IV).
//!
//! For each scan:
//! 1. Predict its pose by constant velocity (no odometry): the last scan-to-scan
//!    motion repeated. When the caller gives odometry (asked for explicitly), the
//!    prediction is the odometry's motion since the previous scan instead. Per scan,
//!    not per second, by default: lidars scan at a fixed rate, while log timestamps can
//!    be bursty (the Intel log has thousands of consecutive scans stamped 1 ms apart),
//!    which would turn a time-scaled velocity into wild predictions.
//!    `Prediction::PerSecond` scales by the time gap instead.
//! 2. Match it against the older of the (up to two) active submaps: an exhaustive
//!    correlative search (Olson 2009) in a small window around the prediction
//!    (`window_m`, `window_deg`), then point-to-line ICP (Censi 2008) against the
//!    submap's fused points, held toward the prediction by a prior
//!    (`icp.prior_translation`, `icp.prior_rotation`: it pins what the scan cannot
//!    see, such as a corridor's axis; `icp.prior_fade` fades it where the scan does
//!    see). With `correlative = Fallback` the search runs only when ICP from the
//!    prediction scores below `icp_min_score`. A match scoring below
//!    `retry_below_score` is searched again in the wider retry window (a sudden turn
//!    the prediction missed: the hospital log turns up to 21 degrees between scans) and
//!    the better-scoring match is kept. With odometry, a match scoring below
//!    `retry_below_score` whose odometry prediction lies outside the window of the
//!    constant-velocity one is tracked again from the latter, which wins if it scores
//!    better by `odometry_fallback_margin`: a log's odometry can be attached at a wrong
//!    stamp (the Intel bag's bursty IPC stamps), and the ICP prior would hold a
//!    corridor's axis to it.
//! 3. Motion filter: the scan becomes a pose-graph node only if it moved or turned
//!    enough since the last node (or enough time passed); nodes are inserted into the
//!    active submaps. A new submap starts when the newest holds half its scans; the
//!    oldest is finished (frozen, ready for loop closure) when it holds them all.

use crate::error::Result;
use crate::geometry::{wrap_angle, Pose2};
use crate::map_store::MapStore;
use crate::matching::correlative::{CorrelativeMatcher, CorrelativeOptions};
use crate::matching::icp::{Icp, IcpOptions};
use crate::matching::search::SearchWindow;
use crate::matching::ScanMatcher;
use crate::options::Angle;
use crate::submap::{Submap, SubmapOptions};

/// When the frontend runs its correlative search.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Correlative {
    /// Before every refinement.
    Always,
    /// Only when ICP from the prediction scores below `icp_min_score`.
    Fallback,
}

/// How the constant-velocity prediction uses time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Prediction {
    /// The last motion, once per scan (timestamps ignored).
    PerScan,
    /// The last motion per second, times the time gap (gaps under 10 ms are ignored).
    PerSecond,
}

crate::option_enum!(Correlative, Prediction);

crate::options! {
    /// Odometry-free tracking: prediction, scan-to-submap matching, the motion filter.
    pub struct FrontendOptions {
        /// Constant-velocity prediction: per_scan (the last motion once per scan: robust
        /// to bursty timestamps) or per_second (scaled by the time gap).
        pub prediction: Prediction = Prediction::PerScan;
        /// When the correlative search runs: always (before every ICP refinement) or
        /// fallback (only when ICP from the prediction scores below `icp_min_score`).
        pub correlative: Correlative = Correlative::Always;
        /// Correlative search window around the prediction, metres (each way)...
        pub window_m: f64 = 0.15 => non_negative;
        /// ...and degrees (each way).
        pub window_deg: Angle = Angle::degrees(10.0) => angle_up_to(180.0);
        /// The correlative search uses only returns within this range, metres (ICP uses all).
        pub search_range_m: f64 = 1000.0 => positive_or_inf;
        /// Below this ICP score (fraction of points matched) the correlative search runs
        /// (with `correlative = "fallback"`; above 1: always).
        pub icp_min_score: f64 = 0.7 => non_negative;
        /// A match scoring below this is searched again in the retry window (a turn or a
        /// jump the prediction missed); the better of the two is kept (0 = never, above
        /// 1 = always).
        pub retry_below_score: f64 = 0.9 => non_negative;
        /// Retry window, metres (each way)...
        pub retry_window_m: f64 = 0.3 => non_negative;
        /// ...and degrees (each way).
        pub retry_window_deg: Angle = Angle::degrees(25.0) => angle_up_to(180.0);
        /// With odometry: how much better (in score) the match from the constant-velocity
        /// prediction must be to replace the one from the odometry's. Measured on the
        /// three logs with odometry (BENCHMARKS.md): 0 swapped good odometry away on the
        /// hospital; 0.05 improved every run there.
        pub odometry_fallback_margin: f64 = 0.05 => fraction;
        /// Motion filter: a scan becomes a node after this much translation, metres...
        pub min_translation_m: f64 = 0.1 => finite;
        /// ...or this much rotation, degrees...
        pub min_rotation_deg: Angle = Angle::degrees(2.0) => angle_up_to(360.0);
        /// ...or this much time, seconds.
        pub max_interval_s: f64 = 5.0 => non_negative_or_inf;
        /// Nodes per submap.
        pub scans_per_submap: usize = 40 => count_within(2, 100_000);
        /// Submaps: grids, fused points, range.
        pub submap: SubmapOptions = SubmapOptions::default();
        /// ICP refinement of each scan against its submap, held toward the prediction.
        pub icp: IcpOptions = IcpOptions {
            max_correspondence_m: 0.3,
            kernel_scale_m: 0.05,
            prior_translation: 10.0,
            prior_rotation: 1.0,
            prior_fade: 3.0,
            ..IcpOptions::default()
        };
    }
}

impl FrontendOptions {
    /// The correlative search window.
    pub fn window(&self) -> SearchWindow {
        SearchWindow {
            linear: self.window_m,
            angular: self.window_deg.rad(),
        }
    }

    /// The retry window.
    pub fn retry_window(&self) -> SearchWindow {
        SearchWindow {
            linear: self.retry_window_m,
            angular: self.retry_window_deg.rad(),
        }
    }
}

/// What the frontend did with one scan.
#[derive(Clone, Copy, Debug)]
pub struct Tracked {
    /// Pose in the local (frontend) frame.
    pub local: Pose2,
    /// The node this scan became, if the motion filter let it through.
    pub node: Option<usize>,
    /// Match score (ICP inlier fraction), 1 for the first scan.
    pub score: f64,
}

/// Counters of what the frontend did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrontendStats {
    /// Scans that needed the correlative search.
    pub correlative_runs: usize,
    /// Scans searched again in the retry window.
    pub retries: usize,
    /// Scans (with odometry) tracked again from the constant-velocity prediction.
    pub odometry_fallbacks: usize,
}

/// Local tracking against submaps.
pub struct Frontend {
    options: FrontendOptions,
    /// The submaps and nodes made so far.
    map: MapStore,
    /// The active submaps (at most two), oldest first.
    active: Vec<usize>,
    last: Option<(f64, Pose2)>,
    /// Last motion (x, y, theta in the robot frame), per scan or per second.
    velocity: [f64; 3],
    last_node_stamp: f64,
    /// Odometry of the previous scan, when the caller gives odometry.
    last_odometry: Option<Pose2>,
    stats: FrontendStats,
    /// Wall time of each scan-to-submap match (step 2), seconds.
    match_seconds: Vec<f32>,
}

fn scale(v: [f64; 3], dt: f64) -> Pose2 {
    Pose2::new(v[0] * dt, v[1] * dt, wrap_angle(v[2] * dt))
}

impl Frontend {
    pub fn new(options: FrontendOptions) -> Result<Frontend> {
        crate::options::Options::validate(&options, "slam.frontend")?;
        Ok(Frontend {
            options,
            map: MapStore::default(),
            active: Vec::new(),
            last: None,
            velocity: [0.0; 3],
            last_node_stamp: f64::NEG_INFINITY,
            last_odometry: None,
            stats: FrontendStats::default(),
            match_seconds: Vec::new(),
        })
    }

    /// The submaps and nodes made so far.
    pub fn map(&self) -> &MapStore {
        &self.map
    }

    pub fn stats(&self) -> FrontendStats {
        self.stats
    }

    /// Wall time of each scan-to-submap match (step 2), seconds.
    pub fn match_seconds(&self) -> &[f32] {
        &self.match_seconds
    }

    /// Step 2: the scan's pose in the local frame, its score, and whether its search
    /// missed (ICP left the searched window's optimum: the pose lies outside the window).
    fn track(&mut self, points: &[[f64; 2]], predicted: &Pose2) -> Result<(Pose2, f64, bool)> {
        let o = self.options;
        let target = self.active[0];
        let submap = self.map.submap_mut(target);
        let anchor = submap.anchor_local;
        let initial = anchor.between(predicted);
        let icp = Icp { options: o.icp };
        // Does `m` stay within `linear` metres and `angular` radians of `from`?
        let near = |m: &Pose2, from: &Pose2, linear: f64, angular: f64| {
            let d = from.between(m);
            d.x.hypot(d.y) <= linear && d.theta.abs() <= angular
        };
        let direct = icp.match_scan(submap.icp_target()?, points, &initial)?;
        let direct_ok = direct.converged
            && direct.score >= o.icp_min_score
            && near(&direct.pose, &initial, o.window_m, o.window_deg.rad());
        if direct_ok && o.correlative == Correlative::Fallback {
            return Ok((anchor.compose(&direct.pose), direct.score, false));
        }
        self.stats.correlative_runs += 1;
        let submap = &self.map.submaps()[target];
        let grid = submap.grid().ok_or(crate::Error::EmptyScan {
            what: "active submap grid",
        })?;
        // The search uses the returns within `search_range_m` (and the grid's range: no
        // farther one is in the grid): far points would shrink its angular step (Hess et
        // al. 2016, eq. 7) and multiply its cost; ICP uses them all.
        // (`hypot`, not the grids' squared test `geometry::within`: the two can round
        // differently for a return at the range itself, and this one is measured so.)
        let range = o.search_range_m.min(submap.grid_range());
        let near_points: Vec<[f64; 2]> = points
            .iter()
            .copied()
            .filter(|p| p[0].hypot(p[1]) <= range)
            .collect();
        // With fewer near returns than a wall's worth (20), the search keeps them all:
        // too few points would make its score meaningless, and then the cost is small.
        let search_points = if near_points.len() >= 20 {
            &near_points[..]
        } else {
            points
        };
        let icp_target = submap.built_icp_target().ok_or(crate::Error::EmptyScan {
            what: "active submap points",
        })?;
        // Correlative search in `window`, then ICP held toward the prediction; the
        // refinement may not leave the cell and angular step the search resolved.
        let search_and_refine = |window: SearchWindow| -> Result<(Pose2, f64, bool)> {
            let search = CorrelativeMatcher {
                options: CorrelativeOptions {
                    window,
                    min_score: 0.0,
                },
            };
            let coarse = search.match_scan(grid, search_points, &initial)?;
            let refined = icp.match_with_prior(icp_target, points, &coarse.pose, &initial)?;
            // Two cells and two degrees: a little more than the search's own resolution
            // (one cell, and an angular step of about a degree at the submaps' ranges),
            // so that a refinement within the optimum's basin is kept.
            let cell = 2.0 * o.submap.cell_m;
            if near(&refined.pose, &coarse.pose, cell, 2f64.to_radians()) {
                Ok((refined.pose, refined.score, false))
            } else {
                // The refinement left the window's optimum: the window missed the scan's pose.
                Ok((coarse.pose, refined.score, true))
            }
        };
        let (best, refined_score, missed) = search_and_refine(o.window())?;
        let mut score = refined_score.max(if direct_ok { direct.score } else { 0.0 });
        let (mut pose, mut missed) = if direct_ok && direct.score > refined_score {
            (direct.pose, false)
        } else {
            (best, missed)
        };
        let retry = score < o.retry_below_score;
        if retry {
            let (wide, wide_score, wide_missed) = search_and_refine(o.retry_window())?;
            if wide_score > score {
                (pose, score, missed) = (wide, wide_score, wide_missed);
            }
        }
        self.stats.retries += retry as usize;
        Ok((anchor.compose(&pose), score, missed))
    }

    /// The pose predicted for a scan at `stamp` (with its odometry pose, if given).
    fn predict(&self, stamp: f64, odometry: Option<&Pose2>) -> Option<Pose2> {
        let (t, p) = self.last?;
        if let (Some(now), Some(before)) = (odometry, self.last_odometry.as_ref()) {
            return Some(p.compose(&before.between(now)));
        }
        let factor = match self.options.prediction {
            Prediction::PerScan => 1.0,
            Prediction::PerSecond => (stamp - t).max(0.0),
        };
        Some(p.compose(&scale(self.velocity, factor)))
    }

    /// Tracks one scan (`points` in the robot frame, already filtered); `odometry` is
    /// the robot's odometry pose at the scan, if it is to be used for the prediction.
    pub fn add(
        &mut self,
        stamp: f64,
        points: &[[f64; 2]],
        odometry: Option<&Pose2>,
    ) -> Result<Tracked> {
        if odometry.is_some_and(|o| !o.is_finite()) {
            return Err(crate::Error::NonFinite {
                what: "odometry pose",
            });
        }
        let predicted = self.predict(stamp, odometry);
        // With odometry, the constant-velocity prediction is the fallback where the
        // odometry's does not match well (a log's odometry attached at a wrong stamp).
        let fallback = if odometry.is_some() && self.last_odometry.is_some() {
            self.predict(stamp, None)
        } else {
            None
        };
        if odometry.is_some() {
            self.last_odometry = odometry.copied();
        }
        let (local, score) = match predicted {
            None => (Pose2::IDENTITY, 1.0),
            Some(predicted) if points.is_empty() => (predicted, 0.0),
            Some(predicted) => {
                let t0 = std::time::Instant::now();
                let (mut pose, mut score, missed) = self.track(points, &predicted)?;
                if let Some(cv) = fallback {
                    let o = self.options;
                    let d = predicted.between(&cv);
                    let apart = d.x.hypot(d.y) > o.window_m || d.theta.abs() > o.window_deg.rad();
                    if apart && (score < o.retry_below_score || missed) {
                        let (other, other_score, _) = self.track(points, &cv)?;
                        self.stats.odometry_fallbacks += 1;
                        if other_score > score + o.odometry_fallback_margin
                            || (missed && other_score >= score)
                        {
                            (pose, score) = (other, other_score);
                        }
                    }
                }
                self.match_seconds.push(t0.elapsed().as_secs_f32());
                (pose, score)
            }
        };
        if let Some((t, p)) = self.last {
            let m = p.between(&local);
            let m = [m.x, m.y, m.theta];
            match self.options.prediction {
                Prediction::PerScan => self.velocity = m,
                Prediction::PerSecond if stamp - t > 0.01 => {
                    self.velocity = m.map(|v| v / (stamp - t))
                }
                Prediction::PerSecond => {}
            }
        }
        self.last = Some((stamp, local));
        let mut out = Tracked {
            local,
            node: None,
            score,
        };
        if points.is_empty() {
            return Ok(out);
        }
        // Step 3: motion filter.
        if let Some(last_node) = self.map.nodes_local().last() {
            let m = last_node.between(&local);
            let moved = m.x.hypot(m.y) >= self.options.min_translation_m
                || m.theta.abs() >= self.options.min_rotation_deg.rad()
                || stamp - self.last_node_stamp >= self.options.max_interval_s;
            if !moved {
                return Ok(out);
            }
        }
        let node = self.map.push_node(local, points.to_vec(), score);
        self.last_node_stamp = stamp;
        out.node = Some(node);
        let half = self.options.scans_per_submap.div_ceil(2);
        let newest_full = self
            .active
            .last()
            .map(|&s| self.map.submaps()[s].scans >= half)
            .unwrap_or(true);
        if newest_full {
            let s = self
                .map
                .push_submap(Submap::new(node, local, &self.options.submap)?);
            self.active.push(s);
        }
        for &s in &self.active {
            let sub = self.map.submap_mut(s);
            let pose = sub.anchor_local.between(&local);
            sub.insert(&pose, points)?;
        }
        if self.map.submaps()[self.active[0]].scans >= self.options.scans_per_submap {
            let s = self.active.remove(0);
            self.map.submap_mut(s).finish()?;
        }
        Ok(out)
    }
}
