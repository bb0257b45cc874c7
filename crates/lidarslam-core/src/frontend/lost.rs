//! Lost and found: scans the map does not explain are held back from it, and a run of
//! them starts the map afresh, to be tied to the old one by loop closure.
//!
//! A scan whose best match (after the whole ladder of `track.rs`) keeps fewer than
//! [`LOST_SCORE`] of its returns near the submap's surfaces is not where the tracking
//! thinks it is, or sees a place the submap does not hold: it is not inserted (one
//! inserted scan is enough for the next ones to match it, so that the submap follows a
//! teleported robot into a map that is two places overlaid), nor tracked from (tracked
//! from, the next scans drift within the retry window to a look-alike fit of the wrong
//! place: Intel's log with scans 6000-8999 cut out, `benchmarks/every_log.py`'s
//! kidnapped case, was then never found lost): the next scan is predicted from the last one tracked, its motion repeated once
//! per scan since. A single such scan is a passer-by filling the
//! view, a scan taken in a jolt; [`LOST_AFTER`] in a row say that the robot is not where
//! the map puts it (it was carried, the log skipped a stretch, tracking failed beyond
//! what the ladder reaches). Then the frontend is lost: its active submaps are finished
//! as they are (what they hold is right), and the scan starts new ones at the last
//! tracked pose, which means nothing now. The pipeline gives this node's tracking
//! constraint no weight (`pipeline/mod.rs`), and loop closure searches the nodes of the
//! new map against every submap of the old one, however far the estimate puts them,
//! until a closure ties the two (`loop_closure/candidates.rs`): Cartographer's new
//! trajectory joined to the old by its global constraint search (Hess et al. 2016,
//! Sec. V), without a pose the user must give.
//!
//! Until a submap holds [`MIN_SCANS`] scans nothing is held back: the first scans of a
//! map match only a few others and score low for that alone.
//!
//! Off by default (`FrontendOptions::lost_after` = 0): the Freiburg hospital's log has
//! stretches of five and more scans matching below the bar (people, fast turns) that the
//! map absorbs when they are inserted and tracked from, and starting afresh there costs
//! more (BENCHMARKS.md, "A lost state, measured and not kept"). What it lacks is a test
//! that tells a robot carried elsewhere from a poor stretch here.

/// A scan keeping fewer of its returns matched than this is held back...
pub(super) const LOST_SCORE: f64 = 0.4;
/// ...and this many in a row are a robot that is not where the map puts it (the
/// frontend's `lost_after`, 0 by default: never; the kidnapping test sets this).
pub const LOST_AFTER: usize = 5;
/// Nothing is held back while the submap tracked against holds fewer scans.
pub(super) const MIN_SCANS: usize = 10;

/// What to do with a tracked scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Verdict {
    /// It matches: inserted, tracked from.
    Found,
    /// It does not match: not inserted, not tracked from.
    Held,
    /// The last of [`LOST_AFTER`] in a row: the map starts afresh at it.
    Lost,
}

/// The scans held back in a row.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct LostRun {
    held: usize,
}

impl LostRun {
    /// The scans held back since the last one tracked.
    pub fn held(&self) -> usize {
        self.held
    }

    /// The verdict on a scan matched with `score` against a submap of `scans` scans.
    /// `after` scans in a row are lost (0 = never: every scan is found).
    pub fn record(&mut self, score: f64, scans: usize, after: usize) -> Verdict {
        if after == 0 || score >= LOST_SCORE || scans < MIN_SCANS {
            self.held = 0;
            return Verdict::Found;
        }
        self.held += 1;
        if self.held < after {
            return Verdict::Held;
        }
        self.held = 0;
        Verdict::Lost
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_of_poor_matches_is_lost_and_a_good_one_ends_it() {
        let mut run = LostRun::default();
        for _ in 0..LOST_AFTER - 1 {
            assert_eq!(run.record(0.1, 50, LOST_AFTER), Verdict::Held);
        }
        assert_eq!(
            run.record(0.9, 50, LOST_AFTER),
            Verdict::Found,
            "a good match ends the run"
        );
        for _ in 0..LOST_AFTER - 1 {
            assert_eq!(run.record(0.1, 50, LOST_AFTER), Verdict::Held);
        }
        assert_eq!(run.record(0.1, 50, LOST_AFTER), Verdict::Lost);
        assert_eq!(
            run.record(0.1, 50, LOST_AFTER),
            Verdict::Held,
            "a new run starts"
        );
    }

    #[test]
    fn off_nothing_is_held_back() {
        let mut run = LostRun::default();
        for _ in 0..2 * LOST_AFTER {
            assert_eq!(run.record(0.0, 50, 0), Verdict::Found);
        }
    }

    #[test]
    fn a_young_submap_holds_nothing_back() {
        let mut run = LostRun::default();
        assert_eq!(run.record(0.0, MIN_SCANS - 1, LOST_AFTER), Verdict::Found);
        assert_eq!(run.record(LOST_SCORE, 50, LOST_AFTER), Verdict::Found);
    }
}
