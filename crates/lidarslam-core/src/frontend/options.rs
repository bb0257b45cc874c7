//! The frontend's options: prediction, the ladder of searches, the motion filter, submaps.

use crate::matching::icp::IcpOptions;
use crate::matching::search::SearchWindow;
use crate::options::Angle;
use crate::submap::SubmapOptions;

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
        internal correlative: Correlative = Correlative::Always;
        /// Correlative search window around the prediction, metres (each way)...
        pub window_m: f64 = 0.15 => within(0.0, MAX_WINDOW_M);
        /// ...and degrees (each way).
        pub window_deg: Angle = Angle::degrees(10.0) => angle_up_to(180.0);
        /// The correlative search uses only returns within this range, metres (ICP uses all).
        internal search_range_m: f64 = 1000.0 => positive_or_inf;
        /// Below this ICP score (fraction of points matched) the correlative search runs
        /// (with `correlative = "fallback"`; above 1: always).
        internal icp_min_score: f64 = 0.7 => non_negative;
        /// A match scoring below this is searched again in the retry window (a turn or a
        /// jump the prediction missed); the better of the two is kept (0 = never, above
        /// 1 = always).
        internal retry_below_score: f64 = 0.9 => non_negative;
        /// Retry window, metres (each way)...
        internal retry_window_m: f64 = 0.3 => within(0.0, MAX_WINDOW_M);
        /// ...and degrees (each way).
        internal retry_window_deg: Angle = Angle::degrees(25.0) => angle_up_to(180.0);
        /// Wide window of the ladder's last search (branch and bound on a coarse grid,
        /// `frontend/track.rs`), metres (each way; 0 = never, as is any window no wider
        /// than the retry search's 0.3 m, `retry_window_m` in `frontend/options.rs`). It
        /// runs only where the log is sparse (`frontend/regime.rs`: scans far apart, a
        /// prediction that misses by a sizeable part of the retry window, or turns beyond
        /// half its angle in a tenth of the scans; undecided in the first ten scans that
        /// move), not on a dense log, where a far match is a look-alike. Once the log is
        /// known to be sparse it runs for every scan (a cheap match can score well a metre
        /// off along a corridor); before, only when the cheaper searches match poorly.
        pub wide_window_m: f64 = 3.5 => within(0.0, MAX_WINDOW_M);
        /// ...and degrees (each way).
        pub wide_window_deg: Angle = Angle::degrees(90.0) => angle_up_to(180.0);
        /// Cell size of the wide searches' coarse grid, metres.
        internal wide_cell_m: f64 = 0.1 => within(MIN_CELL_M, MAX_CELL_M);
        /// The wide searches' motion prior: how many independent observations a scan's
        /// points count as (its cost is a Gaussian's negative log divided by this, in
        /// units of the fit, a mean over the points). Smaller holds the match nearer the
        /// prediction.
        internal prior_observations: f64 = 20.0 => positive;
        /// With odometry: how much better (in score) the match from the constant-velocity
        /// prediction must be to replace the one from the odometry's. Measured on the
        /// three logs with odometry (BENCHMARKS.md): 0 swapped good odometry away on the
        /// hospital; 0.05 improved every run there.
        internal odometry_fallback_margin: f64 = 0.05 => fraction;
        /// Motion filter: a scan becomes a node after this much translation, metres...
        pub min_translation_m: f64 = 0.1 => finite;
        /// ...or this much rotation, degrees...
        pub min_rotation_deg: Angle = Angle::degrees(2.0) => angle_up_to(360.0);
        /// ...or this much time, seconds.
        pub max_interval_s: f64 = 5.0 => non_negative_or_inf;
        /// Nodes per submap.
        pub scans_per_submap: usize = 40 => count_within(2, 1000);
        /// Scans in a row matching below `frontend/lost.rs`'s bar after which the frontend
        /// is lost and starts the map afresh (0 = never: poor scans are inserted and
        /// tracked from as any other). Off by default: on the Freiburg hospital's log it
        /// starts afresh where tracking through a poor stretch does better (BENCHMARKS.md,
        /// "A lost state, measured and not kept").
        internal lost_after: usize = 0 => count_within(0, 1000);
        /// Submaps: grids, fused points, range.
        pub submap: SubmapOptions = SubmapOptions::default();
        /// ICP refinement of each scan against its submap, held toward the prediction.
        internal icp: IcpOptions = IcpOptions {
            max_correspondence_m: 0.3,
            kernel_scale_m: 0.05,
            prior_translation: 10.0,
            prior_rotation: 1.0,
            prior_fade: 3.0,
            ..IcpOptions::default()
        };
    }
    check Self::check_windows;
}

impl FrontendOptions {
    /// Each correlative window (exhaustive, every scan) must stay within
    /// [`MAX_CANDIDATES_PER_POINT`](crate::options::MAX_CANDIDATES_PER_POINT) candidates
    /// per point on the submaps' grid, its angular step taken at their grid range: each
    /// field's bound alone still allows a product that would take minutes per scan.
    fn check_windows(&self, section: &str) -> crate::Result<()> {
        use crate::matching::search::candidates_per_point;
        use crate::options::{apply_check, MAX_CANDIDATES_PER_POINT};
        let (cell, range) = (self.submap.cell_m, self.submap.grid_range_m);
        for (key, window) in [
            ("window_m", self.window()),
            ("retry_window_m", self.retry_window()),
        ] {
            let n = candidates_per_point(&window, cell, range);
            let check = |_: &f64| {
                if n <= MAX_CANDIDATES_PER_POINT {
                    Ok(())
                } else {
                    Err(format!(
                        "with its angle, {n:.3e} candidates per point on cells of {cell} m \
                         (at most {MAX_CANDIDATES_PER_POINT:.3e}): a smaller window"
                    ))
                }
            };
            apply_check(&window.linear, check, section, key)?;
        }
        Ok(())
    }

    /// The correlative search window.
    pub fn window(&self) -> SearchWindow {
        SearchWindow {
            linear: self.window_m,
            angular: self.window_deg.rad(),
        }
    }

    /// The wide window (step 4 of the ladder, `track.rs`).
    pub fn wide_window(&self) -> SearchWindow {
        SearchWindow {
            linear: self.wide_window_m,
            angular: self.wide_window_deg.rad(),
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
