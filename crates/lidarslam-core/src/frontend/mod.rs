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
//!    the better-scoring match is kept; on a sparse log (`regime.rs`: scans far apart,
//!    or a prediction that misses by tens of centimetres), a match still poor is
//!    searched by branch and bound over metres and tens of degrees (`track.rs`, the
//!    ladder's step 4). With odometry, a match scoring below
//!    `retry_below_score` whose odometry prediction lies outside the window of the
//!    constant-velocity one is tracked again from the latter, which wins if it scores
//!    better by `odometry_fallback_margin`: a log's odometry can be attached at a wrong
//!    stamp (the Intel bag's bursty IPC stamps), and the ICP prior would hold a
//!    corridor's axis to it.
//!    A scan still matching poorly is held back from the map, and a run of them starts
//!    it afresh (`lost.rs`).
//! 3. Motion filter: the scan becomes a pose-graph node only if it moved or turned
//!    enough since the last node (or enough time passed); nodes are inserted into the
//!    active submaps. A new submap starts when the newest holds half its scans; the
//!    oldest is finished (frozen, ready for loop closure) when it holds them all.

mod lost;
pub use lost::LOST_AFTER;
mod options;
mod regime;
mod track;

pub use options::{Correlative, FrontendOptions, Prediction};

use crate::error::Result;
use crate::geometry::{wrap_angle, Pose2};
use crate::map_store::MapStore;
use crate::matching::branch_and_bound::MotionPrior;
use crate::submap::Submap;

/// What the frontend did with one scan.
#[derive(Clone, Copy, Debug)]
pub struct Tracked {
    /// Pose in the local (frontend) frame.
    pub local: Pose2,
    /// The node this scan became, if the motion filter let it through.
    pub node: Option<usize>,
    /// Match score (ICP inlier fraction), 1 for the first scan.
    pub score: f64,
    /// The frontend was lost at this scan (`lost.rs`): its node starts a new map, and
    /// its pose relative to the node before says nothing.
    pub lost: bool,
    /// Held back: its best match was poor (`lost.rs`), it was neither inserted nor
    /// tracked from, and its pose is that poor match.
    pub held: bool,
}

/// Counters of what the frontend did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrontendStats {
    /// Scans that needed the correlative search.
    pub correlative_runs: usize,
    /// Scans searched again in the retry window.
    pub retries: usize,
    /// Branch-and-bound searches of the ladder's wide steps (up to two per scan).
    pub wide_searches: usize,
    /// Wide searches whose match replaced the narrower ones'.
    pub wide_matches: usize,
    /// Scans (with odometry) tracked again from the constant-velocity prediction.
    pub odometry_fallbacks: usize,
    /// Scans held back from the map: their best match was poor (`lost.rs`)...
    pub held_scans: usize,
    /// ...and the times a run of them started the map afresh.
    pub lost: usize,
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
    /// Running mean of the squared prediction errors (translation m², rotation rad²).
    spread: [f64; 2],
    /// The recent scans' steps and prediction errors: is the log sparse?
    motion: regime::MotionHistory,
    /// The poorly matching scans in a row: is the frontend lost?
    lost_run: lost::LostRun,
    /// Wall time of each scan-to-submap match (step 2), seconds.
    match_seconds: Vec<f32>,
    /// Going on with a saved map ([`Frontend::resumed`]) and no scan with returns since.
    resumed: bool,
    /// Tracking on a fixed map ([`Frontend::on_map`]): nothing is inserted, no node made.
    fixed: bool,
}

/// Before any motion is seen, the prior spans the wide window.
fn initial_spread(options: &FrontendOptions) -> [f64; 2] {
    [
        (0.5 * options.wide_window_m).powi(2),
        (0.5 * options.wide_window_deg.rad()).powi(2),
    ]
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
            spread: initial_spread(&options),
            motion: regime::MotionHistory::default(),
            lost_run: lost::LostRun::default(),
            match_seconds: Vec::new(),
            resumed: false,
            fixed: false,
        })
    }

    /// A frontend that goes on with a saved map (`pipeline/state.rs`), every submap
    /// finished: its next scan with returns starts new submaps at `last`, the pose of
    /// the saved run's last scan, as a frontend that was lost does (`lost.rs`), since
    /// where the new log starts against the old map is for loop closure to find.
    pub(crate) fn resumed(
        options: FrontendOptions,
        map: MapStore,
        last: (f64, Pose2),
    ) -> Result<Frontend> {
        let mut frontend = Frontend::new(options)?;
        frontend.map = map;
        frontend.last = Some(last);
        frontend.resumed = true;
        Ok(frontend)
    }

    /// A frontend that tracks on a fixed map (`localization.rs`): `map` is its one
    /// submap, always active; scans are tracked by the same ladder, but none is inserted
    /// or becomes a node, and a run of poor matches is reported lost (`lost_after` in a
    /// row, at least one) for the caller to find the robot again ([`Frontend::place`]).
    pub(crate) fn on_map(options: FrontendOptions, map: Submap) -> Result<Frontend> {
        let mut frontend = Frontend::new(FrontendOptions {
            lost_after: options.lost_after.max(1),
            ..options
        })?;
        frontend.active.push(frontend.map.push_submap(map));
        frontend.fixed = true;
        Ok(frontend)
    }

    /// The robot is at `pose` (on the fixed map) at `stamp`: the next scan is predicted
    /// from there, with no motion (the recent motion and its statistics are forgotten).
    pub(crate) fn place(&mut self, stamp: f64, pose: Pose2) {
        self.last = Some((stamp, pose));
        self.velocity = [0.0; 3];
        self.last_odometry = None;
        self.spread = initial_spread(&self.options);
        self.motion = regime::MotionHistory::default();
        self.lost_run = lost::LostRun::default();
    }

    pub fn options(&self) -> &FrontendOptions {
        &self.options
    }

    /// The fixed map's submap (`on_map`).
    pub(crate) fn fixed_map_mut(&mut self) -> &mut Submap {
        self.map.submap_mut(0)
    }

    /// The last scan tracked: its stamp and local pose.
    pub fn last(&self) -> Option<(f64, Pose2)> {
        self.last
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

    /// The wide search's motion prior: flat over the retry window, Gaussian beyond it
    /// with the spread of the recent prediction errors (at least the retry window's), so
    /// that a log whose motion the prediction misses by metres lets the search reach as
    /// far, and a dense log keeps it near (the adaptive threshold of KISS-ICP, Vizzo et
    /// al. 2023, Sec. III-C, applied to the search). In translation the spread is at
    /// least the log's root mean square step: the robot may start or stop between two
    /// scans, so a constant-velocity prediction can miss by a whole step however well it
    /// did of late (a log kept at every metre or half radian: the first metre after a
    /// turn on the spot is a metre from the prediction, another turn).
    fn prior(&self) -> MotionPrior {
        let o = &self.options;
        MotionPrior {
            flat_m: o.retry_window_m,
            flat_rad: o.retry_window_deg.rad(),
            sigma_m: self.spread[0]
                .sqrt()
                .max(self.motion.rms_step())
                .max(o.retry_window_m)
                .max(1e-3),
            sigma_rad: self.spread[1]
                .sqrt()
                .max(o.retry_window_deg.rad())
                .max(1e-3),
            observations: o.prior_observations,
        }
    }

    /// The pose predicted for a scan at `stamp` (with its odometry pose, if given).
    fn predict(&self, stamp: f64, odometry: Option<&Pose2>) -> Option<Pose2> {
        let (t, p) = self.last?;
        if let (Some(now), Some(before)) = (odometry, self.last_odometry.as_ref()) {
            return Some(p.compose(&before.between(now)));
        }
        let factor = match self.options.prediction {
            // Over the scans held back since the last tracked one too (`lost.rs`).
            Prediction::PerScan => (1 + self.lost_run.held()) as f64,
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
        if self.resumed && !points.is_empty() {
            self.resumed = false;
            self.last_odometry = odometry.copied();
            return self.start_afresh(stamp, points, 1.0);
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
            // Nothing to match against yet (every earlier scan was empty): this scan
            // starts the map where the prediction puts it.
            Some(predicted) if self.active.is_empty() => (predicted, 1.0),
            Some(predicted) => {
                let t0 = std::time::Instant::now();
                let track::Track {
                    mut pose,
                    mut score,
                    missed,
                    ..
                } = self.track(points, &predicted, self.prior())?;
                if let Some(cv) = fallback {
                    let o = self.options;
                    let d = predicted.between(&cv);
                    let apart = d.x.hypot(d.y) > o.window_m || d.theta.abs() > o.window_deg.rad();
                    if apart && (score < o.retry_below_score || missed) {
                        let other = self.track(points, &cv, self.prior())?;
                        let (other, other_score) = (other.pose, other.score);
                        self.stats.odometry_fallbacks += 1;
                        if other_score > score + o.odometry_fallback_margin
                            || (missed && other_score >= score)
                        {
                            (pose, score) = (other, other_score);
                        }
                    }
                }
                self.match_seconds.push(t0.elapsed().as_secs_f32());
                // A fixed map is whole from the start.
                let scans = if self.fixed {
                    usize::MAX
                } else {
                    self.map.submaps()[self.active[0]].scans
                };
                match self.lost_run.record(score, scans, self.options.lost_after) {
                    lost::Verdict::Found => {}
                    lost::Verdict::Held => {
                        // Not inserted, not tracked from: the next scan is predicted from
                        // the last one that matched (see `lost.rs`).
                        self.stats.held_scans += 1;
                        return Ok(Tracked {
                            local: pose,
                            node: None,
                            score,
                            lost: false,
                            held: true,
                        });
                    }
                    lost::Verdict::Lost if self.fixed => {
                        self.stats.held_scans += 1;
                        self.stats.lost += 1;
                        return Ok(Tracked {
                            local: pose,
                            node: None,
                            score,
                            lost: true,
                            held: true,
                        });
                    }
                    lost::Verdict::Lost => {
                        self.stats.held_scans += 1;
                        self.stats.lost += 1;
                        return self.start_afresh(stamp, points, score);
                    }
                }
                // The running mean over about the last ten scans.
                let e = predicted.between(&pose);
                let a = 0.1;
                self.spread[0] += a * (e.x * e.x + e.y * e.y - self.spread[0]);
                self.spread[1] += a * (e.theta * e.theta - self.spread[1]);
                if let Some((_, last)) = self.last {
                    self.motion.record(&last.between(&pose), &e, &self.options);
                }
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
            lost: false,
            held: false,
        };
        if points.is_empty() || self.fixed {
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
            let pose = self.map.submaps()[s].anchor_local.between(&local);
            self.map.insert_node(s, node, &pose)?;
        }
        if self.map.submaps()[self.active[0]].scans >= self.options.scans_per_submap {
            let s = self.active.remove(0);
            self.map.submap_mut(s).finish()?;
        }
        Ok(out)
    }
}

impl Frontend {
    /// The frontend is lost at this scan (`lost.rs`): the active submaps are finished as
    /// they are, and the scan becomes a node at the last tracked pose (which means
    /// nothing now) that starts new ones; the motion is forgotten.
    fn start_afresh(&mut self, stamp: f64, points: &[[f64; 2]], score: f64) -> Result<Tracked> {
        for s in std::mem::take(&mut self.active) {
            self.map.submap_mut(s).finish()?;
        }
        let local = self.last.map_or(Pose2::IDENTITY, |(_, p)| p);
        self.velocity = [0.0; 3];
        self.last = Some((stamp, local));
        self.motion = regime::MotionHistory::default();
        let node = self.map.push_node(local, points.to_vec(), score);
        self.last_node_stamp = stamp;
        let s = self
            .map
            .push_submap(Submap::new(node, local, &self.options.submap)?);
        self.active.push(s);
        self.map.insert_node(s, node, &Pose2::IDENTITY)?;
        Ok(Tracked {
            local,
            node: Some(node),
            score,
            lost: true,
            held: false,
        })
    }
}
