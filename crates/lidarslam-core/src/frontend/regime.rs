//! Is the log sparse? The ladder's wide steps (`track.rs`) run only where it is.
//!
//! A scan a metre and tens of degrees from its prediction needs the wide searches; on a
//! dense log (scans centimetres apart) the retry window already holds every true
//! motion, and a far match is a look-alike: a crowd or a door that hides the walls
//! makes every pose fit poorly, and the best of metres of poor fits is not the truth.
//! So the frontend measures which kind of log it tracks, from its own recent motion,
//! as KISS-ICP adapts its correspondence threshold to the deviation of its motion
//! model (Vizzo et al. 2023, Sec. III-C): over the last [`HISTORY`] scans that moved
//! (by a tenth of the motion filter's thresholds: those that stood still say nothing
//! about the motion), the log is sparse if the median step is longer than the retry
//! window, or, once [`MIN_ERRORS`] scans have moved, if four median prediction errors
//! (in translation or in rotation) exceed it, or if a tenth of its moved scans turn by
//! more than half the retry window's angle. The last is a tail, not a median, because
//! a constant-velocity prediction misses the onset of a turn by the whole turn: a log
//! that turns that fast in a tenth of its scans (a dense log kept at every few scans, a
//! low scan rate) meets turns beyond the retry window, while its median step and error
//! stay small. Turns, not prediction errors, for that tail: a dense log's errors have
//! heavy tails of their own (the poorly matching stretches of the hospital's log reach
//! those of Intel's log kept at every 5th scan), its turns do not (BENCHMARKS.md, "The
//! sparse logs' spread"). Otherwise medians, not means or tails: a few bad scans, or a
//! burst of fast motion, do not switch a dense log over. Until
//! [`MIN_ERRORS`] scans have moved, the log may be either, and the wide steps may run:
//! one or a few steps decide nothing. A sparse log's first steps are a metre and tens of
//! degrees, and the tracking of a few of them can be wrong in the direction that makes
//! the log look dense (a metre along a corridor matched as standing still), which, when
//! the first moved scan decided, switched the wide steps off for the very scans that
//! built the first submap. A dense log's first steps are centimetres: its cheap matches
//! score well, so the wide steps rarely run there, and its start from standstill (whose
//! first steps the prediction misses entirely) is over within those scans.

use std::collections::VecDeque;

use super::FrontendOptions;
use crate::geometry::Pose2;

/// Scans that moved over which the medians are taken: about forty seconds of a dense
/// log, two hundred metres of a sparse one.
const HISTORY: usize = 200;
/// A log is sparse if this many median prediction errors exceed the retry window...
const ERRORS_PER_WINDOW: f64 = 4.0;
/// ...measured over at least this many scans that moved; before that, nothing is
/// decided (the log may be sparse).
const MIN_ERRORS: usize = 10;
/// A log is sparse if a tenth of its moved scans turn by more than half the retry
/// window's angle (the 90th percentile of the turns)...
const TURN_QUANTILE: f64 = 0.9;
/// ...that half.
const TURN_SHARE: f64 = 0.5;

/// The recent scans' motion: what [`MotionHistory::sparse`] decides from.
#[derive(Clone, Debug, Default)]
pub(super) struct MotionHistory {
    /// (prediction error m, prediction error rad, step m, turn rad) of the last
    /// [`HISTORY`] scans that moved, oldest first.
    recent: VecDeque<[f64; 4]>,
}

impl MotionHistory {
    /// Records a tracked scan: `step` its motion since the previous scan, `error` the
    /// prediction's error. Scans that moved less than a tenth of the motion filter's
    /// thresholds are not recorded.
    pub fn record(&mut self, step: &Pose2, error: &Pose2, options: &FrontendOptions) {
        let moved = step.x.hypot(step.y) >= 0.1 * options.min_translation_m
            || step.theta.abs() >= 0.1 * options.min_rotation_deg.rad();
        if !moved {
            return;
        }
        if self.recent.len() == HISTORY {
            self.recent.pop_front();
        }
        self.recent.push_back([
            error.x.hypot(error.y),
            error.theta.abs(),
            step.x.hypot(step.y),
            step.theta.abs(),
        ]);
    }

    /// The root mean square of the recorded steps, metres: how much the motion between
    /// two scans can change, since the robot may start or stop between them (0 before
    /// any scan moved).
    pub fn rms_step(&self) -> f64 {
        let n = self.recent.len().max(1) as f64;
        (self.recent.iter().map(|r| r[2] * r[2]).sum::<f64>() / n).sqrt()
    }

    /// Have enough scans moved ([`MIN_ERRORS`]) for [`sparse`](Self::sparse) to decide,
    /// rather than answer "may be" for a log not yet known?
    pub fn decided(&self) -> bool {
        self.recent.len() >= MIN_ERRORS
    }

    /// Is the log sparse (see the module's doc)?
    pub fn sparse(&self, options: &FrontendOptions) -> bool {
        if self.recent.len() < MIN_ERRORS {
            return true;
        }
        // The `rank`-th smallest of the `i`-th figures. Called for every scan tracked: a
        // selection, not a sort.
        let n = self.recent.len();
        let nth = |i: usize, rank: usize| {
            let mut v: Vec<f64> = self.recent.iter().map(|r| r[i]).collect();
            *v.select_nth_unstable_by(rank, f64::total_cmp).1
        };
        let median = |i: usize| nth(i, n / 2);
        // Nearest rank: the smallest value with at least `q` of the values at or below it.
        let quantile = |i: usize, q: f64| nth(i, ((q * n as f64).ceil() as usize).clamp(1, n) - 1);
        let retry = options.retry_window();
        if quantile(3, TURN_QUANTILE) > TURN_SHARE * retry.angular {
            return true;
        }
        median(2) > retry.linear
            || ERRORS_PER_WINDOW * median(0) > retry.linear
            || ERRORS_PER_WINDOW * median(1) > retry.angular
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn history(steps: &[(Pose2, Pose2)]) -> MotionHistory {
        let options = FrontendOptions::default();
        let mut h = MotionHistory::default();
        for (step, error) in steps {
            h.record(step, error, &options);
        }
        h
    }

    #[test]
    fn a_dense_log_is_not_sparse() {
        let o = FrontendOptions::default();
        // 5 cm steps predicted to 1 cm and 0.5 degrees, with a few bad scans among them.
        let mut steps = vec![(Pose2::new(0.05, 0.0, 0.0), Pose2::new(0.01, 0.0, 0.009)); 180];
        steps.extend(vec![
            (Pose2::new(0.5, 0.0, 0.0), Pose2::new(0.6, 0.0, 0.5));
            20
        ]);
        assert!(!history(&steps).sparse(&o));
        // A start from standstill: the first steps are missed entirely by the prediction,
        // then the motion is predicted well.
        let mut start = vec![(Pose2::new(0.2, 0.0, 0.0), Pose2::new(0.2, 0.0, 0.0)); 3];
        start.extend(vec![
            (Pose2::new(0.2, 0.0, 0.0), Pose2::new(0.01, 0.0, 0.0));
            MIN_ERRORS
        ]);
        assert!(!history(&start).sparse(&o));
    }

    #[test]
    fn a_log_that_often_turns_fast_between_scans_is_sparse() {
        let o = FrontendOptions::default();
        // 25 cm steps predicted to 2 cm; one scan in five turns by 20 degrees (Intel at
        // every 5th scan) or by 10 degrees (the hospital's fastest stretch).
        let turning = |deg: f64| {
            let mut steps = Vec::new();
            for k in 0..100 {
                let turn = if k % 5 == 0 { deg.to_radians() } else { 0.0 };
                steps.push((Pose2::new(0.25, 0.0, turn), Pose2::new(0.02, 0.0, 0.01)));
            }
            history(&steps)
        };
        assert!(turning(20.0).sparse(&o));
        assert!(!turning(10.0).sparse(&o));
    }

    #[test]
    fn a_few_scans_decide_nothing() {
        let o = FrontendOptions::default();
        // A sparse log's first steps tracked as short ones (a metre along a corridor
        // matched as standing still): until enough scans have moved, still maybe sparse.
        let short = vec![(Pose2::new(0.05, 0.0, 0.0), Pose2::new(0.01, 0.0, 0.0)); MIN_ERRORS - 1];
        assert!(history(&short).sparse(&o));
        let decided = vec![(Pose2::new(0.05, 0.0, 0.0), Pose2::new(0.01, 0.0, 0.0)); MIN_ERRORS];
        assert!(!history(&decided).sparse(&o));
    }

    #[test]
    fn long_steps_or_large_prediction_errors_make_a_log_sparse() {
        let o = FrontendOptions::default();
        assert!(MotionHistory::default().sparse(&o), "nothing known yet");
        let long = vec![(Pose2::new(1.0, 0.0, 0.0), Pose2::new(0.01, 0.0, 0.0)); MIN_ERRORS];
        assert!(history(&long).sparse(&o), "a metre per scan");
        // 20 cm steps (a dense log's), but predicted only to 10 cm: four errors exceed
        // the 0.3 m retry window.
        let erratic = vec![(Pose2::new(0.2, 0.0, 0.0), Pose2::new(0.1, 0.0, 0.0)); 10];
        assert!(history(&erratic).sparse(&o), "10 cm prediction errors");
        let turning = vec![(Pose2::new(0.2, 0.0, 0.3), Pose2::new(0.0, 0.0, 0.15)); 10];
        assert!(history(&turning).sparse(&o), "8.6 degree prediction errors");
    }

    #[test]
    fn the_rms_step_and_when_the_regime_is_decided() {
        let o = FrontendOptions::default();
        assert_eq!(MotionHistory::default().rms_step(), 0.0);
        let ok = Pose2::IDENTITY;
        let mut steps = vec![(Pose2::new(1.0, 0.0, 0.0), ok); MIN_ERRORS - 2];
        steps.push((Pose2::new(0.0, 0.0, 0.5), ok));
        let h = history(&steps);
        assert!(
            (h.rms_step() - ((MIN_ERRORS - 2) as f64 / (MIN_ERRORS - 1) as f64).sqrt()).abs()
                < 1e-15
        );
        assert!(h.sparse(&o) && !h.decided(), "undecided, not known");
        steps.push((Pose2::new(1.0, 0.0, 0.0), ok));
        let h = history(&steps);
        assert!(h.sparse(&o) && h.decided(), "known sparse");
    }

    #[test]
    fn standing_still_is_not_recorded_and_old_motion_is_forgotten() {
        let o = FrontendOptions::default();
        let mut steps = vec![(Pose2::new(1.0, 0.0, 0.0), Pose2::new(0.5, 0.0, 0.0)); 10];
        // Standing still, however noisy the prediction: not recorded.
        steps.extend(vec![(Pose2::IDENTITY, Pose2::new(0.001, 0.0, 0.0)); 1000]);
        assert!(history(&steps).sparse(&o));
        // A full history of dense motion replaces the sparse one.
        steps.extend(vec![
            (Pose2::new(0.1, 0.0, 0.0), Pose2::new(0.01, 0.0, 0.0));
            HISTORY
        ]);
        assert!(!history(&steps).sparse(&o));
    }
}
